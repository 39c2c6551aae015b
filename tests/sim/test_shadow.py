"""The shadow twin (issue 13): its deviation, its levels, and the loop closing through
calibration (a calibrated shadow of a hidden plant deviates at least 10x less)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.sim.bags import twin_bag
from tests.sim.test_calibration import LEAK_DOWN_S, PNEUMATIC_FACTORS, _hidden
from worm_sim import Twin, load_scene
from worm_sim.calibration import calibrate
from worm_sim.gait import GaitSequencer
from worm_sim.recording import read_bag
from worm_sim.runner import gait_config
from worm_sim.shadow import VENTED_PA, Level, Shadow
from worm_sim.vocabulary import Action, Valve, actuation


def _replay(shadow: Shadow, recording) -> list:
    """Feed a recording's commands and pressures to ``shadow`` in stamp order (a command and a
    pressure of the same stamp: the pressure first, as the controller reads before it sends)."""
    events = sorted([(t, 1, i) for i, t in enumerate(recording.command_time_s)]
                    + [(t, 0, i) for i, t in enumerate(recording.pressure_time_s)])
    readings = []
    for t, kind, i in events:
        if kind:
            shadow.command(t, recording.pump_duty[i], recording.valve[i],
                           recording.pump_cutoff_pa[i])
        else:
            readings.append(shadow.measure(t, recording.pressure_pa[i]))
    return [r for r in readings if r is not None]


def _crawl(plant: Twin, shadow: Shadow, cycles: int, on_tick=None, dt: float = 0.01) -> list:
    """Run the gait on ``plant`` (the robot, cutting its pump at the INFLATE target as the ROS
    system has it) with ``shadow`` watching; returns the readings."""
    cfg = gait_config(plant.scene)
    seq = GaitSequencer(cfg, cycles)
    s = plant.state
    step = seq.start(s.time_s, s.front_position_m, s.rear_position_m)
    readings = []
    while not step.done:
        if on_tick:
            on_tick(plant)
        readings.append(shadow.measure(plant.state.time_s, plant.state.pressure_pa))
        duty, valve = actuation(step.action, cfg.inflate_duty)
        cutoff = cfg.target_pressure_pa if step.action == Action.INFLATE else 0.0
        shadow.command(plant.state.time_s, duty, valve, cutoff)
        s = plant.step(dt, duty, valve, cutoff)
        step = seq.update(s.time_s, s.pressure_pa, s.elongation_m, s.front_position_m,
                          s.rear_position_m, plant.cutoff.reached)
    return [r for r in readings if r is not None]


def test_a_shadow_of_its_own_scene_agrees():
    plant = Twin("flat")
    readings = _crawl(plant, Shadow("flat"), cycles=2)
    assert len(readings) > 100 and all(r.level == Level.OK for r in readings)
    assert max(abs(r.deviation_pa) for r in readings) < 1e-6
    assert max(r.predicted_pa for r in readings) > 2900.0
    # open loop since the first command, at the plant's t = 0
    assert all(r.horizon_s == pytest.approx(r.time_s) for r in readings)
    assert readings[-1].horizon_s == pytest.approx(plant.state.time_s - 0.01)


def test_an_injected_leak_raises_warn_then_error():
    leak_at_s = 2.5

    def inject(plant):
        if plant.state.time_s >= leak_at_s:
            plant.plant.chamber.leak = 3e-9          # 150 x the model's: a split bellow

    readings = _crawl(Twin("flat"), Shadow("flat", window_s=1.0), cycles=4, on_tick=inject)
    levels = [r.level for r in readings]
    before = [r.level for r in readings if r.time_s < leak_at_s]
    assert before and set(before) == {Level.OK}
    first_warn, first_error = levels.index(Level.WARN), levels.index(Level.ERROR)
    assert readings[first_warn].time_s >= leak_at_s and first_warn < first_error
    assert "error threshold" in readings[first_error].message
    assert readings[first_error].rms_pa >= 300.0


def test_thresholds_are_checked():
    with pytest.raises(ValueError, match="error_rms_pa"):
        Shadow("flat", warn_rms_pa=200.0, error_rms_pa=100.0)
    with pytest.raises(ValueError, match="window_s"):
        Shadow("flat", window_s=0.0)
    with pytest.raises(ValueError, match="pump_duty"):
        Shadow("flat").command(0.0, 1.5, 0)
    assert Shadow("flat").measure(0.0, 100.0) is None     # nothing commanded yet


def test_a_command_that_arrives_after_later_readings_still_acts_at_its_stamp():
    """Readings every 10 ms, an INFLATE at 0.1 s and a vent at 0.6 s that each arrive 50 ms
    late (after five readings stamped later): held back 0.1 s, the shadow compares every
    reading as one fed in stamp order does; compared at once, it predicts no pump until the
    INFLATE arrives."""
    commands = [(0.0, 0.0, 1), (0.1, 1.0, 0), (0.6, 0.0, 1)]
    times = [0.01 * i for i in range(1, 100)]
    in_order, held, at_once = Shadow("flat"), Shadow("flat", reorder_s=0.1), Shadow("flat")
    reference = []
    for stamp, kind, item in sorted([(c[0], 1, c) for c in commands]
                                    + [(t, 0, t) for t in times]):   # stamp order
        if kind:
            in_order.command(*item)
        else:
            reference.append(in_order.measure(item, 1000.0))
    arrivals = sorted([(c[0] + (0.05 if c[0] else 0.0), 1, c) for c in commands]
                      + [(t, 0, t) for t in times])
    got_held, got_at_once = [], []
    for arrival, kind, item in arrivals:          # each command 50 ms late
        if kind:
            held.command(*item)
            at_once.command(*item)
        else:
            got_held += held.observe(item, 1000.0)
            got_at_once += at_once.observe(item, 1000.0)
    expected = {r.time_s: r.predicted_pa for r in reference if r is not None}
    assert len(got_held) == len([t for t in times if t <= times[-1] - 0.1 + 1e-12])
    assert all(r.predicted_pa == pytest.approx(expected[r.time_s]) for r in got_held)
    late = [r for r in got_at_once if 0.1 < r.time_s < 0.15]
    assert late and all(r.predicted_pa < expected[r.time_s] - 10.0 for r in late)
    with pytest.raises(ValueError, match="reorder_s"):
        Shadow("flat", reorder_s=-1.0)


def test_calibrated_overlay_cuts_the_shadow_deviation_tenfold(tmp_path):
    """The loop: a hidden plant's bag, calibrated; the shadow with the overlay deviates >= 10x
    less on a new run of that plant than the shadow with the defaults."""
    hidden, _ = _hidden(PNEUMATIC_FACTORS)
    bag = twin_bag(tmp_path / "calibration", hidden, cycles=2, backend="serial", hold_s=LEAK_DOWN_S)
    result = calibrate(load_scene("flat"), read_bag(bag))
    run = read_bag(twin_bag(tmp_path / "run", hidden, cycles=3, backend="serial"))
    delay = result.fitted.get("command_delay_s", 0.0)
    default = _replay(Shadow("flat"), run)
    calibrated = _replay(Shadow(load_scene("flat", result.overlay()), command_delay_s=delay), run)
    rms = [np.sqrt(np.mean([r.deviation_pa ** 2 for r in rs])) for rs in (default, calibrated)]
    assert rms[0] > 100.0 and rms[1] < rms[0] / 10.0
    assert {r.level for r in calibrated} == {Level.OK}
    assert Level.ERROR in {r.level for r in default}


def test_a_shadow_that_joins_an_inflated_robot_starts_at_the_next_vented_chamber():
    """Its twin starts vented and at rest: a first command heard while the chamber holds
    2.8 kPa (the shadow subscribed after the INFLATE) would make it predict 0 Pa against it."""
    shadow = Shadow("flat")
    shadow.observe(0.0, 2800.0)
    shadow.command(0.01, 0.0, int(Valve.CLOSED))          # a hold of an inflation it missed
    assert shadow.time_s is None and shadow.measure(0.02, 2800.0) is None
    shadow.command(0.5, 0.0, int(Valve.VENT))             # venting, still above VENTED_PA
    assert shadow.time_s is None
    shadow.observe(1.0, 40.0)
    shadow.command(1.01, 0.0, int(Valve.VENT))            # vented: the twin's start state
    assert shadow.time_s == pytest.approx(1.01)
    assert abs(shadow.measure(1.2, 0.0).deviation_pa) < VENTED_PA
