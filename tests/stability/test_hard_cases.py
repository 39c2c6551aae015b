"""Hard cases: the twin stays finite, bounded and physical, and says so when it cannot."""

import math

import pytest

import worm_sim
from worm_sim.bench import SCHEDULE
from worm_sim.runner import run

pytestmark = pytest.mark.stability
PA = 101325.0


def drive(twin, schedule, cycles, sample_s=0.01):
    """Open-loop schedule; returns every sampled state."""
    states = []
    for _ in range(cycles):
        for duration, duty, valve in schedule:
            for _ in range(round(duration / sample_s)):
                states.append(twin.step(sample_s, duty, valve))
    return states


def assert_physical(states, stall=150e3):
    for s in states:
        values = (s.pressure_pa, s.front_position_m, s.rear_position_m, s.force_n, s.elongation_m)
        assert all(math.isfinite(v) for v in values), s
        assert s.stable, s.unstable_reason
        assert -PA <= s.pressure_pa <= stall * (1 + 1e-9), s.pressure_pa    # never below vacuum
        assert s.front_pad_clearance_m >= 0.0 and s.rear_pad_clearance_m >= 0.0   # not through the ground
        assert abs(s.front_position_m) < 10 and abs(s.rear_position_m) < 10
        assert 0.05 < s.body_length_m < 1.0


@pytest.mark.parametrize("tier", ["L1", "L2"])
@pytest.mark.parametrize("step", [1e-3, 1e-2, 5e-2])
def test_stiff_pneumatics_tiny_chamber_large_orifice(tier, step):
    scene = worm_sim.load_scene("flat", {"pneumatics.chamber_volume_m3": "1e-7",
                                         "pneumatics.orifice_diameter_m": "5e-3"})
    twin = worm_sim.Twin(scene, tier, max_step_s=step)
    states = drive(twin, SCHEDULE, 2, sample_s=max(step, 0.01))
    assert_physical(states)
    assert max(s.pressure_pa for s in states) > 2000.0
    assert states[-1].pressure_pa < 1.0                       # vented


@pytest.mark.parametrize("tier", ["L1", "L2"])
def test_valve_chattering_at_the_step_rate(tier):
    twin = worm_sim.Twin("flat", tier, max_step_s=1e-3)
    states = []
    for i in range(3000):
        states.append(twin.step(1e-3, 1.0, i % 2))
    assert_physical(states)
    late = [s.pressure_pa for s in states[-1000:]]
    assert max(late) - min(late) < 0.2 * max(late)             # a mean level, no growing swing


@pytest.mark.parametrize("tier", ["L1", "L2", "L3"])
def test_friction_exactly_at_the_stick_slip_threshold(tier):
    # the anchoring pad's friction equals the sliding casing's: fa = f2 (and f3)
    over = {"friction.mu_static_pad": "0.15", "friction.mu_kinetic_pad": "0.125"}
    twin = worm_sim.Twin(worm_sim.load_scene("flat3d", over), tier)
    states = drive(twin, SCHEDULE, 3)
    assert states[-1].stable, states[-1].unstable_reason
    assert_physical(states)
    flips = sum(a.front_slipping != b.front_slipping for a, b in zip(states, states[1:]))
    assert flips < 20 * 3                                      # no chatter at the threshold
    # equal friction at both ends: no distance from nothing
    assert abs(states[-1].front_position_m - states[0].front_position_m) < 0.3e-3


@pytest.mark.parametrize("tier", ["L1", "L2"])
def test_zero_friction_moves_no_centre_of_mass(tier):
    over = {f"friction.{k}": "0" for k in ("mu_static_pad", "mu_kinetic_pad", "mu_static_casing",
                                           "mu_kinetic_casing")}
    twin = worm_sim.Twin(worm_sim.load_scene("flat", over), tier)
    s0 = twin.state
    states = drive(twin, SCHEDULE, 2)
    assert_physical(states)
    mid0 = 0.5 * (s0.front_position_m + s0.rear_position_m)     # equal masses
    for s in states:
        assert 0.5 * (s.front_position_m + s.rear_position_m) == pytest.approx(mid0, abs=1e-9)


@pytest.mark.parametrize("tier", ["L1", "L2", "L3"])
@pytest.mark.parametrize("payload, moves", [("0", True), ("10", False)])
def test_zero_and_very_heavy_payload(tier, payload, moves):
    scene = worm_sim.load_scene("flat3d", {"payload.front_kg": payload, "payload.rear_kg": payload})
    res = run(scene, tier, 2)
    assert res["stable"], res["unstable_reason"]
    disp = res["cycles"][-1]["displacement_mm"]
    if moves:
        assert 8.5 < disp < 9.6          # lighter: the casings cost less elongation
    else:
        assert abs(disp) < 0.01          # 10 kg: the casings' friction exceeds the actuator force


@pytest.mark.parametrize("tier", ["L1", "L2"])
def test_pump_at_its_stall(tier):
    # sealed, pumping for 20 min: without a leak the pressure creeps up to the 150 kPa stall;
    # with the default leak it settles where Q0 (1 - p/ps) = g p
    for leak, level in (("0", 150e3), ("2e-11", 1.0 / (1.0 / 150e3 + 2e-11 * 60 / 1.0e-3))):
        scene = worm_sim.load_scene("flat", {"pneumatics.leak_m3_per_s_pa": leak})
        twin = worm_sim.Twin(scene, tier, max_step_s=0.05)
        states = [twin.step(10.0, 1.0, 0) for _ in range(120)]
        assert_physical(states)
        assert max(s.pressure_pa for s in states) <= 150e3
        assert states[-1].pressure_pa == pytest.approx(level, rel=2e-3)


def test_target_above_the_stall_is_refused():
    with pytest.raises(worm_sim.SceneError, match="gait.target_pressure_pa"):
        worm_sim.load_scene("flat", {"gait.target_pressure_pa": "150001"})


def test_ten_thousand_cycles_without_drift_l1():
    res = run(worm_sim.load_scene("flat"), "L1", 10_000)
    disp = [c["displacement_mm"] for c in res["cycles"]]
    assert res["stable"] and len(disp) == 10_000
    assert disp[-1] == pytest.approx(disp[1], rel=1e-9)
    elong = [c["elongation_mm"] for c in res["cycles"]]
    assert max(elong[1:]) - min(elong[1:]) < 1e-9


def test_ten_thousand_cycles_without_drift_l2():
    # ideal supply keeps each cycle short; a 10 ms step is far beyond what explicit schemes take
    scene = worm_sim.load_scene("flat", {"pneumatics.model": "ideal", "pneumatics.ideal_pressure_pa": "3100",
                                         "pneumatics.ideal_time_constant_s": "0.02"})
    twin = worm_sim.Twin(scene, "L2", max_step_s=0.01)
    k = twin.plant.bellows.stiffness
    ends, energies = [], []
    for n in range(10_000):
        for duration, duty, valve in ((0.15, 1.0, 0), (0.05, 0.0, 0), (0.15, 0.0, 1), (0.05, 0.0, 0)):
            s = twin.step(duration, duty, valve)
        ends.append((s.front_position_m, s.body_length_m))
        t = twin.tier
        energies.append(0.5 * k * s.elongation_m ** 2 + 0.5 * (twin.plant.mass_front * t.vf ** 2
                                                               + twin.plant.mass_rear * t.vr ** 2))
        assert s.stable, s.unstable_reason
    step = [b[0] - a[0] for a, b in zip(ends, ends[1:])]
    assert step[-1] == pytest.approx(step[10], rel=1e-6)          # same distance per cycle
    assert ends[-1][1] == pytest.approx(ends[10][1], abs=1e-9)    # rest length does not drift
    assert energies[-1] == pytest.approx(energies[10], rel=1e-6, abs=1e-12)


def test_step_swept_over_three_decades():
    scene = worm_sim.load_scene("flat")
    results = {}
    for step in (1e-5, 1e-4, 1e-3, 1e-2):
        twin = worm_sim.Twin(scene, "L2", max_step_s=step)
        states = drive(twin, SCHEDULE, 2)
        assert_physical(states)
        results[step] = states
    finest = results[1e-5]
    disp = lambda st: st[-1].front_position_m - st[len(st) // 2 - 1].front_position_m
    for step, states in results.items():
        assert disp(states) == pytest.approx(disp(finest), rel=0.03)
    # steady states do not depend on the step: pump against the open vent, and at rest
    levels = []
    for step in (1e-4, 1e-3, 1e-2, 1e-1):
        twin = worm_sim.Twin(scene, "L2", max_step_s=step)
        twin.step(5.0, 1.0, 1)
        levels.append(twin.state.pressure_pa)
    assert max(levels) - min(levels) < 1e-6 * max(levels)


def test_unstable_runs_say_so():
    scene = worm_sim.load_scene("flat", {"incline.angle_deg": "45"})
    res = run(scene, "L1", 2)
    assert res["stable"] is False and "slope" in res["unstable_reason"]
    state = worm_sim.Twin(scene, "L1").step(1.0, 1.0, 0)
    assert not state.stable and state.unstable_reason


def test_stiff_mechanics_light_ends_large_step():
    scene = worm_sim.load_scene("flat", {"robot.front_mass_kg": "1e-5", "robot.rear_mass_kg": "1e-5",
                                         "payload.front_kg": "0", "payload.rear_kg": "0"})
    twin = worm_sim.Twin(scene, "L2", max_step_s=0.01)
    states = drive(twin, SCHEDULE, 2)
    assert_physical(states)
    assert states[-1].front_position_m > states[0].front_position_m + 5e-3


def test_l3_stiff_chamber_is_either_physical_or_says_why():
    scene = worm_sim.load_scene("flat3d", {"pneumatics.chamber_volume_m3": "1e-7",
                                           "pneumatics.orifice_diameter_m": "5e-3"})
    twin = worm_sim.Twin(scene, "L3")
    states = drive(twin, SCHEDULE, 1)
    if states[-1].stable:
        assert_physical(states)
    else:
        assert "contact3d.timestep_s" in states[-1].unstable_reason
        bad = next(i for i, s in enumerate(states) if not s.stable)
        assert_physical(states[:bad])
        assert states[-1] == states[bad]            # the twin stops instead of returning garbage
