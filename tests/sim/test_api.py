"""The worm_sim API the ROS nodes depend on (docs/contracts.md)."""

import dataclasses

import pytest

import worm_sim
from worm_sim.gait import GaitConfig, GaitSequencer, Phase
from worm_sim.vocabulary import actuation



def crawl(twin, cycles, dt=0.01, config=None):
    seq = GaitSequencer(config or GaitConfig(), cycles=cycles)
    s = twin.state
    step = seq.start(s.time_s, s.front_position_m)
    phases, records, states = [], [], []
    while not step.done:
        s = twin.step(dt, *actuation(step.action, 1.0))
        step = seq.update(s.time_s, s.pressure_pa, s.elongation_m, s.front_position_m)
        phases.append(step.phase)
        states.append((step.phase, s))
        if step.cycle_record:
            records.append(step.cycle_record)
    return step, records, phases, states


def test_exports():
    for name in ("Twin", "TwinState", "load_scene", "SceneError"):
        assert hasattr(worm_sim, name)
    assert issubclass(worm_sim.SceneError, ValueError)


def test_state_fields_and_rest():
    twin = worm_sim.Twin(worm_sim.load_scene("flat"), tier="L2")
    s = twin.state
    assert dataclasses.is_dataclass(s)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.time_s = 1.0
    assert s.rest_length_m == pytest.approx(0.16014)
    assert s.body_length_m == pytest.approx(s.front_position_m - s.rear_position_m)
    assert s.elongation_m == pytest.approx(0.0)
    assert s.front_anchor and not s.rear_anchor and s.stable and s.unstable_reason == ""


@pytest.mark.parametrize("kwargs, word", [
    ({"tier": "L9"}, "tier"),
    ({"max_step_s": -1.0}, "max_step_s"),
])
def test_bad_twin_arguments_name_themselves(kwargs, word):
    with pytest.raises(ValueError, match=word):
        worm_sim.Twin("flat", **kwargs)


@pytest.mark.parametrize("args, word", [
    ((-0.1, 0.0, 0), "dt_s"), ((float("nan"), 0.0, 0), "dt_s"),
    ((0.01, 1.5, 0), "pump_duty"), ((0.01, 0.0, 7), "valve"),
])
def test_bad_step_arguments_name_themselves(args, word):
    twin = worm_sim.Twin("flat", tier="L1")
    with pytest.raises(ValueError, match=word):
        twin.step(*args)


def test_overrides_reach_the_scene():
    scene = worm_sim.load_scene("flat", overrides={"friction.mu_static_pad": "0.8"})
    assert scene.effects["friction"]["mu_static_pad"] == 0.8


@pytest.mark.parametrize("tier", ["L0", "L1", "L2"])
def test_gait_cycles_follow_the_paper(tier):
    twin = worm_sim.Twin("flat", tier=tier)
    step, records, phases, states = crawl(twin, cycles=2)
    assert step.fault == "" and step.cycle == 2 and len(records) == 2
    order = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    assert order[:4] == [Phase.INFLATING, Phase.ELONGATED, Phase.DEFLATING, Phase.CONTRACTED]
    for rec in records:
        assert 0.5 < rec.duration_s < 3.0              # a realistic cycle at 3 kPa
        assert rec.displacement_m > 0.008               # near the paper's 9 mm
        assert rec.peak_pressure_pa >= 3000.0
    longest = max((s for p, s in states if p == Phase.ELONGATED), key=lambda s: s.elongation_m)
    assert longest.rear_anchor and not longest.front_anchor
    contracted = [s for p, s in states if p == Phase.CONTRACTED]
    assert contracted[-1].front_anchor and not contracted[-1].rear_anchor


def test_pressure_lags_the_pump():
    twin = worm_sim.Twin("flat", tier="L2")
    p1 = twin.step(0.05, 1.0, 0).pressure_pa
    p2 = twin.step(0.05, 1.0, 0).pressure_pa
    assert 0.0 < p1 < p2 < 3000.0                       # a lag, not a jump
    p3 = twin.step(0.4, 1.0, 0).pressure_pa
    twin.step(0.5, 0.0, 0)                               # let the body settle, sealed
    held = twin.step(0.2, 0.0, 0).pressure_pa
    assert held == pytest.approx(twin.step(0.2, 0.0, 0).pressure_pa, rel=0.02)   # slow leak
    assert held > 0.8 * p3
    assert twin.step(2.0, 0.0, 1).pressure_pa < 50.0     # vented
