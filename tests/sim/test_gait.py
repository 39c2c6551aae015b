"""The gait sequencer on its own, with scripted feedback."""

import pytest

from worm_sim import SceneError
from worm_sim.gait import GaitConfig, GaitSequencer, Phase
from worm_sim.vocabulary import Action


def test_config_validation_names_the_key():
    with pytest.raises(SceneError, match="gait.target_pressure_pa"):
        GaitConfig(target_pressure_pa=-1.0)
    with pytest.raises(ValueError, match="gait.vent_pressure_pa"):
        GaitConfig(target_pressure_pa=100.0, vent_pressure_pa=200.0)
    with pytest.raises(ValueError, match="cycles"):
        GaitSequencer(GaitConfig(), cycles=0)


def test_phase_sequence_and_record():
    seq = GaitSequencer(GaitConfig(settle_time_s=0.05), cycles=1)
    step = seq.start(0.0, 0.0)
    assert step.phase == Phase.INFLATING and step.action == Action.INFLATE
    t = 0.0
    for p in (1000.0, 3000.0):
        t += 0.1
        step = seq.update(t, p, 0.005, 0.005)
    assert step.phase == Phase.ELONGATED and step.action == Action.HOLD
    for _ in range(3):      # elongation constant: settles after settle_time
        t += 0.05
        step = seq.update(t, 3000.0, 0.009, 0.009)
    assert step.phase == Phase.DEFLATING and step.action == Action.DEFLATE
    t += 0.1
    step = seq.update(t, 10.0, 0.001, 0.009)
    assert step.phase == Phase.CONTRACTED
    for _ in range(3):
        t += 0.05
        step = seq.update(t, 0.0, 0.0, 0.009)
    assert step.done and step.cycle == 1 and step.fault == ""
    rec = step.cycle_record
    assert rec.displacement_m == pytest.approx(0.009) and rec.peak_pressure_pa == 3000.0
    assert rec.elongation_m == pytest.approx(0.009) and rec.duration_s == pytest.approx(t)
    assert step.action == Action.DEFLATE       # safe state when done


def test_timeout_names_the_phase():
    seq = GaitSequencer(GaitConfig(inflate_timeout_s=1.0), cycles=1)
    seq.start(0.0, 0.0)
    step = seq.update(0.5, 100.0, 0.0, 0.0)
    assert not step.done
    step = seq.update(1.5, 100.0, 0.0, 0.0)
    assert step.done and "INFLATING" in step.fault


def test_growing_elongation_is_not_settled():
    seq = GaitSequencer(GaitConfig(settle_time_s=0.05), cycles=1)
    seq.start(0.0, 0.0)
    seq.update(0.1, 3000.0, 0.0, 0.0)
    t, e = 0.1, 0.0
    for _ in range(20):
        t += 0.05
        e += 0.001          # 20 mm/s, above the 2 mm/s settle rate
        step = seq.update(t, 3000.0, e, e)
        assert step.phase == Phase.ELONGATED


def test_gait_config_is_the_gait_params_with_their_defaults():
    from dataclasses import fields

    from worm_sim.gait import PARAMS
    assert {f.name: f.default for f in fields(GaitConfig)} == {
        name: param.default for name, param in PARAMS.by_name.items()}
