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


def test_reduced_model_loads_in_the_twin(reduced):
    loader = pytest.importorskip("worm_sim.reduced_model")
    rm = loader.load_reduced_model(reduced)
    assert rm.source == "fea" and rm.cs2_curve is not None and rm.cs1_high_curve is not None


def test_bad_design_key_fails_with_its_name(tmp_path, capsys):
    data = yaml.safe_load(DESIGN.read_text())
    data["bellow"]["wall_mm"] = 1.0
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    assert main(["reduce", "--design", str(bad), "--out", str(tmp_path / "x.json")]) == 1
    assert "bellow.wall_mm" in capsys.readouterr().err


def test_measured_compliance_mode_is_used_verbatim(tmp_path):
    data = yaml.safe_load(DESIGN.read_text())
    data["bellow"]["calibration"].update(mode="measured_compliance", measured_compliance_m_per_pa=3e-7)
    data["cellular"]["elements_per_strut"] = 2
    path = tmp_path / "d.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["reduce", "--design", str(path), "--out", str(tmp_path / "m.json")]) == 0
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["bellow"]["compliance_m_per_pa"] == 3e-7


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
