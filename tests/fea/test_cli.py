"""`fea reduce` and `fea bench` end to end (the CLI entry point main(argv))."""

import json
from pathlib import Path

import pytest
import yaml

from worm_sim.fea.cli import main

DESIGN = Path(__file__).resolve().parents[2] / "config" / "robot.yaml"


@pytest.fixture(scope="module")
def reduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("fea") / "reduced.json"
    assert main(["reduce", "--design", str(DESIGN), "--out", str(out)]) == 0
    return out


def test_reduce_writes_the_contract_schema_with_its_design_inputs(reduced):
    m = json.loads(reduced.read_text())
    assert set(m) == {"schema", "source", "design", "bellow", "cellular", "poisson_fit"}
    assert m["schema"] == "worm_sim.reduced_model/1" and m["source"] == "fea"
    assert m["design"]["bellow"] == yaml.safe_load(DESIGN.read_text())["bellow"]
    assert m["bellow"]["count"] == 8
    assert m["bellow"]["compliance_m_per_pa"] * 3000 == pytest.approx(1.19e-3, rel=1e-5)
    assert m["cellular"]["cs2"]["angle_deg"] == 149 and m["cellular"]["cs1"]["angle_deg"] == 220
    assert m["poisson_fit"]["slope_per_deg"] < 0
    # default calibration: the paper's cells give the paper's 3 mm outputs
    assert m["cellular"]["cs2"]["output_m"][-1] == pytest.approx(5.236e-3, rel=1e-6)
    assert m["cellular"]["cs1"]["output_low_m"][-1] == pytest.approx(3.498e-3, rel=1e-6)
    assert m["cellular"]["cs1"]["output_high_m"][-1] == pytest.approx(6.05e-3, rel=1e-6)
    assert m["design"]["derived"]["cellular"]["cs2"]["gain"]["output_m"] > 5


def test_reduced_model_loads_in_the_twin(reduced):
    from worm_sim.reduced_model import load_reduced_model
    rm = load_reduced_model(reduced)
    assert rm.source == "fea" and rm.cs2_curve is not None and rm.cs1_high_curve is not None


def test_bad_design_key_fails_with_its_name(tmp_path, capsys):
    data = yaml.safe_load(DESIGN.read_text())
    data["bellow"]["wall_mm"] = 1.0
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    assert main(["reduce", "--design", str(bad), "--out", str(tmp_path / "x.json")]) == 1
    assert "bellow.wall_mm" in capsys.readouterr().err


def _reduce_with(tmp_path, edit) -> tuple[int, dict | None]:
    data = yaml.safe_load(DESIGN.read_text())
    data["cellular"]["elements_per_strut"] = 2
    edit(data)
    path, out = tmp_path / "d.yaml", tmp_path / "m.json"
    path.write_text(yaml.safe_dump(data))
    code = main(["reduce", "--design", str(path), "--out", str(out)])
    return code, json.loads(out.read_text()) if code == 0 else None


def test_measured_compliance_mode_is_used_verbatim(tmp_path):
    code, m = _reduce_with(tmp_path, lambda d: d["bellow"]["calibration"].update(
        mode="measured_compliance", measured_compliance_m_per_pa=3e-7))
    assert code == 0 and m["bellow"]["compliance_m_per_pa"] == 3e-7


def test_uncalibrated_modes_give_the_first_principles_numbers(tmp_path):
    def raw(d):
        d["bellow"]["calibration"]["mode"] = "none"
        d["cellular"]["calibration"]["mode"] = "none"

    code, m = _reduce_with(tmp_path, raw)
    assert code == 0
    assert m["bellow"]["compliance_m_per_pa"] * 3000 < 0.1e-3  # thin shell: ~0.061 mm
    assert 0 < m["cellular"]["cs2"]["output_m"][-1] < 2e-3      # would not close the 2 mm gap


def test_infeasible_design_angle_fails_with_a_message(tmp_path, capsys):
    code, _ = _reduce_with(tmp_path, lambda d: d["cellular"].update(cs2_angle_deg=280))
    assert code == 1 and "angle_deg=280" in capsys.readouterr().err


def test_bench_quick_writes_table_csv_and_json(tmp_path, capsys):
    assert main(["bench", "--quick", "--json", "--out-dir", str(tmp_path)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert (tmp_path / "bench.csv").exists() and (tmp_path / "bench.json").exists()
    models = {r["model"] for r in report["rows"]}
    assert {"unit_cell_149deg_poisson", "angle_study_13", "bellow_thin_shell_3kpa"} <= models
    assert "err vs finest" in report["table"]


def test_study_reports_the_paper_comparison(capsys):
    assert main(["study", "--quick", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["paper"]["slope_per_deg"] == -0.028
    assert len(r["cellular"]["poisson"]) == 13
    assert all(15 < b["paper_over_shell"] and b["solid_m"] > 0 for b in r["bellow"][:1])
    assert {s["case"] for s in r["cell_sensitivity"]} >= {"t=1.0mm", "t=3.0mm"}


def test_worm_sim_cli_dispatches_to_fea(tmp_path, capsys):
    from worm_sim import cli
    missing = tmp_path / "missing.yaml"
    assert cli.main(["fea", "reduce", "--design", str(missing), "--out", str(tmp_path / "o.json")]) == 1
    assert "missing.yaml" in capsys.readouterr().err
