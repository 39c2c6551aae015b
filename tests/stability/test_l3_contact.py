"""L3 (MuJoCo) hard cases: the slope and the health checks, against hand references."""

import math

import pytest

import worm_sim
from worm_sim.runner import run

pytestmark = pytest.mark.stability


def test_l3_slope_costs_at_least_the_weight_the_sliding_ends_lift():
    # hand balance: on a slope each phase's sliding end also lifts its weight m g sin(a), so
    # the stroke shrinks by at least 2 m g sin(a) / k per cycle (k = p A / e_free)
    flat = run(worm_sim.load_scene("flat3d"), "L3", 2)
    angle = 5.0
    scene = worm_sim.load_scene("flat3d", {"incline.angle_deg": str(angle)})
    sloped = run(scene, "L3", 2)
    assert flat["stable"] and sloped["stable"], sloped["unstable_reason"]
    plant = worm_sim.Twin(scene, "L2").plant
    bellows = plant.bellows
    k = bellows.area * 3000.0 / bellows.free_elongation(3000.0)
    lift_mm = (plant.mass_front + plant.mass_rear) * 9.81 * math.sin(math.radians(angle)) / k * 1e3
    loss = flat["cycles"][-1]["displacement_mm"] - sloped["cycles"][-1]["displacement_mm"]
    assert loss >= 0.9 * lift_mm


def test_l3_steep_slope_is_not_reported_stable_beside_the_flat_answer():
    flat = run(worm_sim.load_scene("flat3d"), "L3", 2)
    steep = run(worm_sim.load_scene("flat3d", {"incline.angle_deg": "45"}), "L3", 2)
    if steep["stable"]:
        # tan 45 deg = 1 exceeds every pad coefficient: no forward progress is possible
        assert steep["totals"]["displacement_mm"] < 0.0
    else:
        assert steep["unstable_reason"].startswith("L3")
    assert steep["totals"]["displacement_mm"] != pytest.approx(flat["totals"]["displacement_mm"], rel=0.05)


def test_l3_gravity_is_tilted_into_the_ground_frame():
    angle = 12.0
    twin = worm_sim.Twin(worm_sim.load_scene("flat3d", {"incline.angle_deg": str(angle)}), "L3")
    gx, _, gz = twin.tier.model.opt.gravity
    g = twin.scene.robot["gravity_m_s2"]
    assert gx == pytest.approx(-g * math.sin(math.radians(angle)))
    assert gz == pytest.approx(-g * math.cos(math.radians(angle)))


def test_l3_reports_a_casing_through_the_ground():
    twin = worm_sim.Twin("flat3d", "L3")
    tier = twin.tier
    tier.data.qpos[tier._qz[0]] = -5e-3          # the front casing 5 mm below the ground
    state = twin.step(0.002, 0.0, 1)
    assert not state.stable and "into the ground" in state.unstable_reason


def test_l3_reports_a_mujoco_state_reset():
    twin = worm_sim.Twin("flat3d", "L3")
    twin.tier.data.qvel[:] = float("nan")       # MuJoCo resets a state whose velocity is NaN
    state = twin.step(0.002, 0.0, 1)
    assert not state.stable and state.unstable_reason
