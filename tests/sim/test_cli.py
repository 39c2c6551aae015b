"""The command line, as tests and people use it (JSON field names are part of the interface)."""

import json
import subprocess
import sys
import types
from pathlib import Path

import pytest

from worm_sim import cli


def cli_json(capsys, *argv):
    assert cli.main(list(argv) + ["--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_model_at_3_kpa(capsys):
    res = cli_json(capsys, "model", "--pressure-kpa", "3")
    for key in ("elongation_mm", "bellow_elongation_mm", "rear_cs_output_mm", "front_cs_output_mm",
                "front_anchor", "rear_anchor"):
        assert key in res
    assert res["elongation_mm"] == pytest.approx(9.5504)
    assert round(res["bellow_elongation_mm"], 2) == 1.19
    assert res["rear_anchor"] is True and res["front_anchor"] is False
    rest = cli_json(capsys, "model", "--pressure-kpa", "0")
    assert rest["front_anchor"] is True and rest["rear_anchor"] is False and rest["elongation_mm"] == 0


def test_poisson_fit_and_inverse(capsys):
    res = cli_json(capsys, "poisson", "--angle-deg", "149")
    assert res["poisson_ratio"] == pytest.approx(-0.028 * 149 + 5.16538)
    back = cli_json(capsys, "poisson", "--ratio", str(res["poisson_ratio"]))
    assert back["angle_deg"] == pytest.approx(149.0)


def test_run_json(capsys):
    res = cli_json(capsys, "run", "--scene", "flat", "--cycles", "2", "--tier", "L2",
                   "--set", "payload.front_kg=0.03")
    assert res["stable"] is True and res["unstable_reason"] == "" and res["fault"] == ""
    assert len(res["cycles"]) == 2 and res["sim_time_s"] > 1.0 and res["wall_time_s"] > 0
    for key in ("cycle", "displacement_mm", "elongation_mm", "backslip_extension_mm",
                "backslip_contraction_mm", "peak_pressure_kpa", "duration_s"):
        assert key in res["cycles"][0]
    assert res["totals"]["cycles"] == 2


def test_unstable_run_exits_nonzero_and_says_why(capsys):
    code = cli.main(["run", "--scene", "flat", "--cycles", "1", "--tier", "L1",
                     "--set", "incline.angle_deg=45", "--json"])
    res = json.loads(capsys.readouterr().out)
    assert code == 1 and res["stable"] is False and "slope" in res["unstable_reason"]


def test_bad_set_names_the_key(capsys):
    assert cli.main(["run", "--scene", "flat", "--cycles", "1", "--set", "robot.rear_mass_kg=-2"]) == 2
    assert "robot.rear_mass_kg" in capsys.readouterr().err


def test_fea_is_dispatched_lazily(monkeypatch):
    seen = []
    fake = types.ModuleType("worm_sim.fea.cli")
    fake.main = lambda argv: seen.append(argv) or 7
    monkeypatch.setitem(sys.modules, "worm_sim.fea.cli", fake)
    assert cli.main(["fea", "reduce", "--x", "1"]) == 7
    assert seen == [["reduce", "--x", "1"]]


def test_fea_missing_is_a_clear_error(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "worm_sim.fea.cli", None)     # import fails
    assert cli.main(["fea", "reduce"]) == 2
    assert "fea" in capsys.readouterr().err


def test_python_m_entry_point():
    out = subprocess.run([sys.executable, "-m", "worm_sim", "model", "--pressure-kpa", "3", "--json"],
                         capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[2])
    assert json.loads(out.stdout)["elongation_mm"] == pytest.approx(9.5504)
