"""Calibration from bags the twin makes with hidden parameters (issue 13): recovery, what is
reported unidentifiable, the overlay it writes, and clear errors for bad bags."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.sim.bags import twin_bag
from worm_sim import cli, load_scene
from worm_sim.batch.designs import design_batch
from worm_sim.batch.replay import replay_rows, replay_twin
from worm_sim.calibration import PRESSURE_KEYS, calibrate, timeline
from worm_sim.recording import ACTUATOR, CYCLE, PUMP_STATUS, BagError, read_bag
from worm_sim.scene import load_overlay
from worm_sim.sensor import READING_LAG_S

#: hidden plant of the pressure-only bag: 20-50 % off the defaults
PNEUMATIC_FACTORS = {"pneumatics.pump_free_flow_m3_s": 1.3, "pneumatics.orifice_diameter_m": 0.75,
                     "pneumatics.chamber_volume_m3": 1.4, "pneumatics.leak_m3_per_s_pa": 1.5}
#: hidden friction and compliance of the bag with positions
#: s of the leak-down hold a pressure bag starts with: the leak lowers the held pressure by
#: several of the board's 54 Pa counts (in 3 s, two: at what calibrate resolves)
LEAK_DOWN_S = 8.0
POSITION_FACTORS = {"bellows.compliance_m_per_pa": 1.25, "friction.mu_kinetic_casing": 0.7,
                    "friction.mu_static_casing": 0.7}


def _hidden(factors: dict):
    flat = load_scene("flat")
    values = {k: flat.effects[k.split(".")[0]][k.split(".")[1]] * f for k, f in factors.items()}
    return load_scene("flat", values), values


@pytest.fixture(scope="module")
def pressure_bag(tmp_path_factory):
    """A serial-backend bag (its /worm/state is the shadow's, not data): a leak-down test,
    then two cycles, of a plant whose pneumatics are off the twin's defaults."""
    scene, truth = _hidden(PNEUMATIC_FACTORS)
    path = twin_bag(tmp_path_factory.mktemp("bags") / "pressure", scene, cycles=2,
                    backend="serial", hold_s=LEAK_DOWN_S)
    return path, truth


@pytest.fixture(scope="module")
def position_bag(tmp_path_factory):
    scene, truth = _hidden(POSITION_FACTORS)
    return twin_bag(tmp_path_factory.mktemp("bags") / "positions", scene, cycles=2), truth


def test_kernel_replay_matches_the_python_twin(pressure_bag):
    scene = load_scene("flat", {"friction.mu_kinetic_casing": 0.1})
    trace = timeline(read_bag(pressure_bag[0]), 0.003).trace
    reference, stable = replay_twin(scene, trace, reading_lag_s=READING_LAG_S)
    kernel, kernel_stable = replay_rows(design_batch(scene).rows, trace,
                                        reading_lag_s=READING_LAG_S)
    assert stable and kernel_stable[0] and trace.samples == reference.shape[0]
    np.testing.assert_allclose(kernel[0], reference, rtol=1e-9, atol=1e-12)
    assert reference[:, 0].max() > 2000.0            # the replay inflated the chamber


def test_pressure_bag_recovers_the_pneumatics(pressure_bag):
    path, truth = pressure_bag
    recording = read_bag(path)
    assert not recording.has_positions and "shadow" in recording.positions_note
    result = calibrate(load_scene("flat"), recording)
    assert set(result.keys) >= set(PRESSURE_KEYS) and not result.unidentifiable
    for key, value in truth.items():                 # within 5 %, or 3 of calibrate's errors
        error, reported = result.fitted[key] / value - 1.0, result.standard_errors[key] / value
        assert abs(error) < max(0.05, 3.0 * reported), (key, error, reported)
        assert result.start[key] != pytest.approx(value, rel=0.15)      # it had to move
    assert result.rms_after["pressure"] < 0.05 * result.rms_before["pressure"]
    assert result.fitted["command_delay_s"] < 2e-3                      # the twin has none
    for key in truth:                                # correlations are a valid matrix
        assert result.correlations[key][key] == pytest.approx(1.0)


def test_friction_from_a_pressure_only_bag_is_reported_not_fitted(pressure_bag):
    path, _ = pressure_bag
    result = calibrate(load_scene("flat"), read_bag(path), ["pneumatics.orifice_diameter_m",
                                                           "friction.mu_static_casing"],
                       command_delay_s=0.0)
    assert "friction.mu_static_casing" not in result.fitted
    assert "friction.mu_static_casing" in result.unidentifiable
    assert "pneumatics.orifice_diameter_m" in result.fitted


def test_null_space_direction_loses_one_parameter(pressure_bag):
    """Cd and the orifice diameter enter only as Cd * d^2: one of them is reported."""
    path, truth = pressure_bag
    result = calibrate(load_scene("flat"), read_bag(path),
                       ["pneumatics.orifice_diameter_m", "pneumatics.orifice_cd"], command_delay_s=0.0)
    assert len(result.unidentifiable) == 1 and len(result.fitted) == 1
    (why,) = result.unidentifiable.values()
    assert "null space" in why or "correlation" in why


def test_position_bag_recovers_friction_and_compliance(position_bag):
    path, truth = position_bag
    recording = read_bag(path)
    assert recording.has_positions and recording.cycle_end_time_s.size == 2
    result = calibrate(load_scene("flat"), recording)
    assert "bellows.compliance_m_per_pa" in result.fitted
    for key, value in truth.items():
        if key in result.fitted:
            assert result.fitted[key] == pytest.approx(value, rel=0.05), key
        else:
            assert key in result.unidentifiable
    assert "friction.mu_kinetic_casing" in result.fitted
    for name in ("elongation", "front_displacement", "cycle_displacement"):
        assert result.rms_after[name] < 0.1 * result.rms_before[name]


def test_cli_writes_an_overlay_that_scenes_load(pressure_bag, tmp_path, capsys):
    out = tmp_path / "calib" / "plant.yaml"
    code = cli.main(["calibrate", "--bag", str(pressure_bag[0]), "--out", str(out), "--json",
                     "--params", "pneumatics.pump_free_flow_m3_s,pneumatics.orifice_diameter_m"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0
    overlay = load_overlay(out)
    assert set(overlay) == {"pneumatics.pump_free_flow_m3_s", "pneumatics.orifice_diameter_m"}
    assert yaml.safe_load(out.read_text()) == overlay
    for scene in (load_scene("flat", overlay), load_scene("flat", cli.parse_overrides([f"@{out}"]))):
        assert scene.effects["pneumatics"]["orifice_diameter_m"] == overlay["pneumatics.orifice_diameter_m"]
    saved = json.loads(out.with_suffix(".json").read_text())
    assert saved["fitted"] == report["fitted"] and "standard_errors" in saved
    assert saved["rms_after"]["pressure"] < saved["rms_before"]["pressure"]
    assert out.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # --set @FILE: the calibrated twin runs
    assert cli.main(["run", "--scene", "flat", "--cycles", "1", "--set", f"@{out}"]) == 0


def _calibrate_exit(capsys, bag: Path, tmp_path) -> tuple[int, str]:
    code = cli.main(["calibrate", "--bag", str(bag), "--out", str(tmp_path / "o.yaml")])
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return code, captured.err


def test_bag_without_pump_status_names_the_topic(tmp_path, capsys):
    bag = twin_bag(tmp_path / "b", load_scene("flat"), cycles=1, topics=(ACTUATOR, CYCLE))
    code, err = _calibrate_exit(capsys, bag, tmp_path)
    assert code == 2 and "/worm/pump_status" in err and "not in the bag" in err


def test_bag_without_inflate_names_the_time_range(tmp_path, capsys):
    bag = twin_bag(tmp_path / "b", load_scene("flat"), cycles=1, topics=(ACTUATOR, PUMP_STATUS),
                   tail_s=1.0, gait=False)
    code, err = _calibrate_exit(capsys, bag, tmp_path)
    assert code == 2 and "no INFLATE" in err and "/worm/actuator" in err
    assert "between 0.000 s and 0.990 s" in err


def test_truncated_bag_is_a_clear_error(tmp_path, capsys):
    bag = twin_bag(tmp_path / "b", load_scene("flat"), cycles=1)
    (mcap,) = bag.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    code, err = _calibrate_exit(capsys, bag, tmp_path)
    assert code == 2 and str(bag) in err and "truncated" in err


def test_missing_bag_and_bad_params(tmp_path, capsys, pressure_bag):
    code, err = _calibrate_exit(capsys, tmp_path / "nothing", tmp_path)
    assert code == 2 and "no such file" in err
    code = cli.main(["calibrate", "--bag", str(pressure_bag[0]), "--out", str(tmp_path / "o.yaml"),
                     "--params", "pneumatics.no_such_key"])
    assert code == 2 and "pneumatics.no_such_key" in capsys.readouterr().err
    with pytest.raises(BagError):
        read_bag(tmp_path / "nothing")


def test_scenes_the_kernel_cannot_replay_use_the_python_twin():
    from worm_sim.calibration import _choose_engine

    assert _choose_engine(load_scene("flat"), list(PRESSURE_KEYS), "L2", "auto") == "kernel"
    assert _choose_engine(load_scene("flat3d"), list(PRESSURE_KEYS), "L3", "auto") == "python"
    assert _choose_engine(load_scene("flat"), list(PRESSURE_KEYS), "L2", "python") == "python"
    with pytest.raises(ValueError, match="kernel"):
        _choose_engine(load_scene("flat3d"), list(PRESSURE_KEYS), "L3", "kernel")


def test_flows_and_a_volume_seen_only_as_their_ratios_are_not_all_fitted(tmp_path):
    """A chamber whose volume does not follow its pressure (bellows 1000x stiffer) fills and
    vents at flow / volume: scaling the pump's flow, the orifice's and the volume together
    changes nothing, and one of them is reported, not fitted along that valley."""
    stiff = {"bellows.compliance_m_per_pa": 1e-9}
    keys = ["pneumatics.pump_free_flow_m3_s", "pneumatics.orifice_diameter_m",
            "pneumatics.chamber_volume_m3"]
    plant = _hidden({key: 1.3 for key in keys})[1] | stiff
    bag = twin_bag(tmp_path / "stiff", load_scene("flat", plant), cycles=1, backend="serial",
                   hold_s=1.0)
    result = calibrate(load_scene("flat", stiff), read_bag(bag), keys=keys, command_delay_s=0.0)
    assert len(result.fitted) == 2 and len(result.unidentifiable) == 1, result.unidentifiable
    (why,) = result.unidentifiable.values()
    assert "combination" in why or "null space" in why, why
