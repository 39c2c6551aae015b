"""L1 and L2 against references computed here: hand force balances and an independent hybrid ODE.

Issue 10, items 2-4: the L2 accuracy guard (the stiff chamber), L1 on slopes (a landing pad
holds with static friction, no dependence on ``--increments``, the critical slope of the
static balance) and anchoring that follows the phase with no dead band.
"""

import math
import sys
from pathlib import Path

import pytest

import worm_sim
from worm_sim.runner import run

sys.path.insert(0, str(Path(__file__).resolve().parent))
from reference_ode import HybridReference, replay  # noqa: E402

pytestmark = pytest.mark.stability
STIFF = {"pneumatics.chamber_volume_m3": "6e-8"}      # 1000x smaller than the default chamber


def scene(**over):
    return worm_sim.load_scene("flat", {k.replace("__", "."): str(v) for k, v in over.items()})


def balance(sc):
    """Steady per-cycle displacement [m] and critical slope [deg] of the static force balance.

    Extending, the rear pad holds while the front casing slides uphill against
    ``mu_k N_f + m_f g sin a``; contracting, the front pad holds while the rear casing is
    pulled up against ``mu_k N_r + m_r g sin a``: ``d = e_free - (both) / k``. The pads hold
    while ``mu_s,pad N_hold >= mu_s,casing N_slide + (m_f + m_r) g sin a`` in both phases.
    """
    eff, rb = sc.effects, sc.robot
    fr, bel, pay = eff["friction"], eff["bellows"], eff["payload"]
    g = rb["gravity_m_s2"]
    a = math.radians(eff.get("incline", {"angle_deg": 0.0})["angle_deg"])
    mf, mr = rb["front_mass_kg"] + pay["front_kg"], rb["rear_mass_kg"] + pay["rear_kg"]
    free_per_pa = bel["count"] * bel["compliance_m_per_pa"]
    k = bel["effective_area_m2"] / free_per_pa
    e_free = free_per_pa * sc.gait["target_pressure_pa"]
    mu_kc = fr["mu_kinetic_casing"]
    d = e_free - ((mu_kc * math.cos(a) + math.sin(a)) * (mf + mr) * g) / k
    mu_sp, mu_sc = fr["mu_static_pad"], fr["mu_static_casing"]
    critical = min(math.atan((mu_sp * mr - mu_sc * mf) / (mf + mr)),
                   math.atan((mu_sp * mf - mu_sc * mr) / (mf + mr)))
    return d, math.degrees(critical)


def steady(sc, tier, **kw):
    res = run(sc, tier, 3, **kw)
    assert res["stable"], res["unstable_reason"]
    assert not res["fault"], res["fault"]
    return res["cycles"][-1]["displacement_mm"] * 1e-3


# -- the independent hybrid ODE -------------------------------------------------------------
REFERENCE_CASES = {
    "flat": {},
    "slope 5 deg": {"incline__angle_deg": 5},
    "slope 10 deg": {"incline__angle_deg": 10},
    "slope 15 deg": {"incline__angle_deg": 15},
    "stiffer chamber": {"pneumatics__chamber_volume_m3": 6e-6},
    "no payload": {"payload__front_kg": 0, "payload__rear_kg": 0},
    "heavy front payload": {"payload__front_kg": 0.08},
}


@pytest.fixture(scope="module")
def references():
    """Reference runs, computed once: {case: (per-cycle displacement, schedule)}."""
    return {name: HybridReference(scene(**over)).run(2)[:2] for name, over in REFERENCE_CASES.items()}


@pytest.mark.parametrize("max_step", [None, 0.01])
@pytest.mark.parametrize("case", list(REFERENCE_CASES))
def test_l2_matches_the_hybrid_ode_within_one_percent(references, case, max_step):
    ref, schedule = references[case]
    twin = worm_sim.Twin(scene(**REFERENCE_CASES[case]), "L2", max_step)
    got, states = replay(twin, schedule)
    assert states[-1].stable, states[-1].unstable_reason
    for cycle_got, cycle_ref in zip(got, ref):
        assert cycle_got == pytest.approx(cycle_ref, rel=0.01, abs=2e-5), case


# -- issue item 2: the stiff chamber ----------------------------------------------------------
def pressure_extremes(sc, max_step):
    """(lowest, highest) pressure [Pa] sampled every 0.1 ms over two open-loop cycles."""
    twin = worm_sim.Twin(sc, "L2", max_step)
    pressures = []
    for duration, duty, valve in ((0.5, 1.0, 0), (0.15, 0.0, 0), (0.55, 0.0, 1), (0.3, 0.0, 0)) * 2:
        for _ in range(round(duration / 1e-4)):
            s = twin.step(1e-4, duty, valve)
            assert s.stable, s.unstable_reason
            pressures.append(s.pressure_pa)
    return min(pressures), max(pressures)


@pytest.mark.parametrize("max_step", [None, 0.01])
def test_stiff_chamber_gives_the_converged_answer(max_step):
    # was 6.35 mm per cycle at the default step and 84.6 mm at 10 ms, both "stable"
    sc = worm_sim.load_scene("flat", STIFF)
    converged = steady(sc, "L2", max_step_s=2e-5)
    assert steady(sc, "L2", max_step_s=max_step) == pytest.approx(converged, rel=0.01)


def test_stiff_chamber_pressure_follows_the_converged_trace():
    # the first fill launches the front on the stiff air spring: a real, brief dip below
    # atmosphere; the guarded default step reproduces it and invents no other (was -11 kPa)
    sc = worm_sim.load_scene("flat", STIFF)
    target = sc.gait["target_pressure_pa"]
    low, high = pressure_extremes(sc, None)
    low_ref, high_ref = pressure_extremes(sc, 2e-5)
    assert low == pytest.approx(low_ref, abs=0.05 * target)
    assert high == pytest.approx(high_ref, abs=0.05 * target)
    assert low > -sc.effects["pneumatics"]["atmosphere_pa"]


def test_stable_means_no_invariant_was_violated():
    for bad, words in ((-2e5, "below vacuum"), (2e5, "beyond the pump"), (math.nan, "not finite")):
        twin = worm_sim.Twin("flat", "L2")
        twin.tier.p = bad
        assert not twin.tier.check()
        assert words in twin.state.unstable_reason and not twin.state.stable


# -- issue item 3: L1 on slopes ---------------------------------------------------------------
def test_a_landing_pad_holds_with_static_friction():
    # kinetic pad 0.5 cannot hold the casing's breakaway on 12 deg, static 0.9 can
    sc = scene(incline__angle_deg=12, friction__mu_kinetic_pad=0.5)
    assert steady(sc, "L1") == pytest.approx(balance(sc)[0], rel=1e-9)        # 8.09 mm, was 0


@pytest.mark.parametrize("angle", [0, 3, 8, 9, 10, 12, 15, 18, 20])
def test_l1_slopes_follow_the_static_balance_at_any_increments(angle):
    sc = scene(incline__angle_deg=angle)
    expected, critical = balance(sc)
    assert angle < critical
    for increments in (1, 2, 7, 200):
        assert steady(sc, "L1", increments=increments) == pytest.approx(expected, rel=1e-9), increments


def test_l1_critical_slope_is_the_static_balance():
    critical = balance(scene())[1]                                  # 20.56 deg, not 18.0
    assert critical == pytest.approx(math.degrees(math.atan((0.9 - 0.15) / 2)), abs=1e-9)
    below = scene(incline__angle_deg=critical - 0.05)
    above = scene(incline__angle_deg=critical + 0.05)
    assert steady(below, "L1") == pytest.approx(balance(below)[0], rel=1e-9)
    for increments in (2, 200):
        assert steady(above, "L1", increments=increments) <= 0.0       # no forward progress


@pytest.mark.parametrize("angle", [0, 5, 10, 15])
def test_l2_slopes_follow_the_static_balance(angle):
    sc = scene(incline__angle_deg=angle)
    assert steady(sc, "L2") == pytest.approx(balance(sc)[0], rel=0.02)


@pytest.mark.parametrize("angle", [22, 26])
def test_l2_past_the_critical_slope_makes_no_progress(angle):
    sc = scene(incline__angle_deg=angle)
    assert angle > balance(sc)[1]
    assert steady(sc, "L2") <= 0.0


# -- issue item 4: anchoring follows the phase, no dead band ----------------------------------
@pytest.mark.parametrize("duty", ["1.0", "0.2"])
def test_l2_on_a_slope_does_not_depend_on_the_pump_rate(duty):
    # with the force-driven CS, slow pumping left both casings down (the dead band) and the
    # robot slid back on any slope above atan(mu_s,casing) = 8.5 deg
    sc = scene(incline__angle_deg=12, gait__inflate_duty=duty, gait__inflate_timeout_s=30)
    assert steady(sc, "L2") == pytest.approx(balance(sc)[0], rel=0.02)


@pytest.mark.parametrize("tier", ["L1", "L2"])
def test_pads_switch_with_the_phase(tier):
    twin = worm_sim.Twin("flat", tier)
    s = twin.state
    assert s.front_anchor and not s.rear_anchor                      # rest: CS1 pad and casing down
    s = twin.step(1e-4, 1.0, 0)                                      # the first instant of pumping
    assert s.rear_anchor and not s.front_anchor and s.pressure_pa < 10.0
    s = twin.step(0.3, 0.0, 0)                                       # holding keeps the CS
    assert s.rear_anchor and not s.front_anchor
    s = twin.step(1e-4, 0.0, 1)                                      # the first instant of venting
    assert s.front_anchor and not s.rear_anchor


# -- references with no net motion -----------------------------------------------------------
@pytest.mark.parametrize("tier", ["L1", "L2"])
def test_zero_gravity_keeps_the_centre_of_mass(tier):
    over = {"robot.gravity_m_s2": "0"}
    if tier == "L2":
        over["payload.front_kg"] = "0.06"           # unequal masses: the centre still stays
    sc = worm_sim.load_scene("flat", over)
    twin = worm_sim.Twin(sc, tier)
    plant = twin.plant
    mf, mr = plant.mass_front, plant.mass_rear
    s0 = twin.state
    centre0 = mf * s0.front_position_m + mr * s0.rear_position_m
    for duration, duty, valve in ((0.5, 1.0, 0), (0.15, 0.0, 0), (0.55, 0.0, 1), (0.3, 0.0, 0)) * 2:
        s = twin.step(duration, duty, valve)
        assert s.stable
        assert mf * s.front_position_m + mr * s.rear_position_m == pytest.approx(centre0, abs=1e-9)
    # a cycle moves the front by its share of the elongation change only
    expected = mr / (mf + mr) * (s.elongation_m - s0.elongation_m)
    assert s.front_position_m - s0.front_position_m == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("tier", ["L1", "L2"])
def test_symmetric_friction_makes_no_distance(tier):
    sc = scene(friction__mu_static_pad=0.15, friction__mu_kinetic_pad=0.125)
    assert abs(steady(sc, tier)) < 1e-6


@pytest.mark.parametrize("tier", ["L1", "L2"])
def test_friction_above_the_actuator_force_makes_no_motion(tier):
    mu = {f"friction__mu_{kind}_{surface}": 5.0 for kind in ("static", "kinetic")
          for surface in ("pad", "casing")}
    sc = scene(**mu)
    plant = worm_sim.Twin(sc, "L1").plant
    blocked = sc.gait["target_pressure_pa"] * plant.bellows.area      # p A, 2.1 N at 3 kPa
    assert blocked < 5.0 * min(plant.normal_front, plant.normal_rear)
    res = run(sc, tier, 3)
    assert res["stable"]
    assert all(abs(c["displacement_mm"]) < 1e-9 for c in res["cycles"])
