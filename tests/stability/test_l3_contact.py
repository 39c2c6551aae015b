"""L3 (MuJoCo) hard cases: the slope and the health checks, against hand references."""

import math

import mujoco
import numpy as np
import pytest

import worm_sim
from worm_sim.runner import run

pytestmark = pytest.mark.stability


ALL_FRICTION = ("mu_static_pad", "mu_kinetic_pad", "mu_static_casing", "mu_kinetic_casing")


def stack_stiffness(plant, pressure_pa=3000.0):
    """k = p A / e_free [N/m], the hand balance's stack stiffness."""
    bellows = plant.bellows
    return bellows.area * pressure_pa / bellows.free_elongation(pressure_pa)


def anchor_tolerance_mm(scene):
    """What L3 may differ from the hand balance per cycle [mm]: the anchor slip it accepts in
    each of the two phases."""
    return 2 * worm_sim.Twin(scene, "L3").tier.anchor_slip_limit_m * 1e3


def per_cycle_mm(result):
    return result["cycles"][-1]["displacement_mm"]


def assert_refused_as_invalid(result):
    """L3 said it cannot do this case, with a reason, instead of reporting a distance."""
    reason = result["unstable_reason"]
    assert result["stable"] is False and reason.startswith("L3")
    assert "L3 is not valid here" in reason or "no weight holds it" in reason, reason


def test_l3_flat_ground_agrees_with_the_hand_balance():
    # L1 is the hand balance; L3 may differ by the anchor slip it accepts per phase
    scene = worm_sim.load_scene("flat3d")
    l1, l3 = (run(scene, tier, 3) for tier in ("L1", "L3"))
    assert l3["stable"], l3["unstable_reason"]
    assert per_cycle_mm(l3) == pytest.approx(per_cycle_mm(l1), abs=anchor_tolerance_mm(scene))


@pytest.mark.parametrize("pressure_pa", ["6000", "12000"])
def test_l3_agrees_with_the_hand_balance_across_the_bellows_range(pressure_pa):
    scene = worm_sim.load_scene("flat3d", {"gait.target_pressure_pa": pressure_pa})
    l1, l3 = (run(scene, tier, 3) for tier in ("L1", "L3"))
    assert l3["stable"], l3["unstable_reason"]
    assert per_cycle_mm(l3) == pytest.approx(per_cycle_mm(l1), abs=anchor_tolerance_mm(scene))


def test_l3_agrees_with_the_hand_balance_with_heavy_payloads():
    # 0.1 kg on each extreme (2.6x the default weight): the first pad swap hands over a load
    # the ends have settled under (an unsettled start fell freely for a step and broke the
    # energy check)
    scene = worm_sim.load_scene("flat3d", {"payload.front_kg": "0.1", "payload.rear_kg": "0.1"})
    l1, l3 = (run(scene, tier, 3) for tier in ("L1", "L3"))
    assert l3["stable"], l3["unstable_reason"]
    assert per_cycle_mm(l3) == pytest.approx(per_cycle_mm(l1), abs=anchor_tolerance_mm(scene))


def slope_loss_mm(scene, angle):
    """The hand balance's loss per cycle on a slope [mm]: each phase's sliding end also lifts
    its weight, 2 m g sin(a) / k (k = p A / e_free)."""
    plant = worm_sim.Twin(scene, "L1").plant
    weight = plant.mass_front * scene.robot["gravity_m_s2"]
    return 2 * weight * math.sin(math.radians(angle)) / stack_stiffness(plant) * 1e3


@pytest.mark.parametrize("angle", [-5.0, 2.0, 5.0, 10.0, 15.0])
def test_l3_slope_sweep_matches_the_hand_balance(angle):
    # below the critical slope (20.6 deg in the static balance) L3 computes: it agrees with L1
    # at the same slope within the anchor slip it accepts (two phases per cycle), and loses
    # to the slope what the hand balance loses, 2 m g sin(a) / k per cycle
    scene = worm_sim.load_scene("flat3d", {"incline.angle_deg": str(angle)})
    l1, l3 = run(scene, "L1", 3), run(scene, "L3", 3)
    assert l3["stable"], l3["unstable_reason"]
    tolerance_mm = anchor_tolerance_mm(scene)
    assert per_cycle_mm(l3) == pytest.approx(per_cycle_mm(l1), abs=tolerance_mm)
    flat = run(worm_sim.load_scene("flat3d"), "L3", 3)
    assert per_cycle_mm(flat) - per_cycle_mm(l3) == pytest.approx(slope_loss_mm(scene, angle),
                                                                 abs=tolerance_mm)


@pytest.mark.parametrize("angle", [20.0, 25.0])
def test_l3_at_and_past_the_critical_slope_matches_or_says_it_cannot(angle):
    # within a degree or two of the critical slope (and past it, where the anchor cannot hold)
    # the anchor's margin is a few percent: L3's soft friction, kinetic once the anchor
    # creeps, and the ends' momentum break it (L2 too: its critical slope is 18.6 deg). L3
    # either agrees with L1 or reports stable false with the reason
    scene = worm_sim.load_scene("flat3d", {"incline.angle_deg": str(angle)})
    l1, l3 = run(scene, "L1", 3), run(scene, "L3", 3)
    if not l3["stable"]:
        assert_refused_as_invalid(l3)
        return
    assert per_cycle_mm(l3) == pytest.approx(per_cycle_mm(l1), abs=anchor_tolerance_mm(scene))


@pytest.mark.parametrize("case, overrides", [
    ("zero gravity", {"robot.gravity_m_s2": "0"}),
    ("equal friction, low", {"friction.mu_static_pad": "0.15", "friction.mu_kinetic_pad": "0.125"}),
    ("equal friction, high", {"friction.mu_static_casing": "0.9", "friction.mu_kinetic_casing": "0.8"}),
    ("friction above the bellows force", {f"friction.{k}": "5" for k in ALL_FRICTION}),
])
def test_l3_makes_no_distance_from_nothing(case, overrides):
    # the reference gives no net motion beyond a first-cycle transient: without weight
    # nothing presses the pads; with equal friction at both ends the push and the pull slide
    # them alike; friction above the bellows force (5 x 0.49 N > 2.1 N) holds both. L3
    # computes these cases and agrees with L1 from the second cycle on
    scene = worm_sim.load_scene("flat3d", overrides)
    l1, l3 = run(scene, "L1", 3), run(scene, "L3", 3)
    assert l3["stable"], (case, l3["unstable_reason"])
    tolerance_mm = anchor_tolerance_mm(scene)
    assert abs(per_cycle_mm(l1)) < 1e-6, case
    assert per_cycle_mm(l3) == pytest.approx(per_cycle_mm(l1), abs=tolerance_mm), case
    assert l3["cycles"][-2]["displacement_mm"] == pytest.approx(0.0, abs=tolerance_mm), case


@pytest.mark.parametrize("angle", [0.0, 15.0])
def test_l3_pads_land_without_a_spike_or_a_hop(angle):
    # the pads change over with the phase (the CS's instantaneous transit) with each end's
    # load handed from one surface to the other: no end is thrown off the ground (the 20 ms
    # CS lag lifted an end 2.5 mm off it at a pad swap) and no end's ground load, over 5 ms,
    # rises far above its weight (with the lag it reached 2.8 to 6.5 times it). Over single
    # steps a sliding casing's contact chatters about its weight, so the load is averaged
    scene = worm_sim.load_scene("flat3d", {"incline.angle_deg": str(angle)})
    twin = worm_sim.Twin(scene, "L3")
    tier = twin.tier
    m, d = tier.model, tier.data
    front_geoms = {m.geom("front_casing").id, m.geom("front_pad").id}
    loads, airborne = [], 0.0
    force = np.zeros(6)
    for phase_s, duty, valve in ((0.6, 1.0, 0), (0.6, 0.0, 1)) * 2:
        for _ in range(round(phase_s / 0.001)):
            state = twin.step(0.001, duty, valve)
            assert state.stable, state.unstable_reason
            load = [0.0, 0.0]
            for i in range(d.ncon):
                geom = d.contact[i].geom2 if d.contact[i].geom1 == 0 else d.contact[i].geom1
                mujoco.mj_contactForce(m, d, i, force)
                load[0 if geom in front_geoms else 1] += force[0]
            loads.append(load)
            heights = tier.heights()
            airborne = max(airborne, min(heights[:2]), min(heights[2:]))
    assert airborne < 0.05e-3
    loads = np.array(loads)
    over_5_ms = loads[: len(loads) // 5 * 5].reshape(-1, 5, 2).mean(axis=1)
    assert over_5_ms.max() < 1.5 * twin.plant.normal_front


def test_l3_pad_load_comes_from_the_weight_through_the_cs_stiffness():
    # pumped and holding: the rear stands on its CS2 pad alone, so the pad carries the rear's
    # weight m g cos(a) and CS2 is compressed by that load over its stiffness
    angle = 3.0
    scene = worm_sim.load_scene("flat3d", {"incline.angle_deg": str(angle)})
    twin = worm_sim.Twin(scene, "L3")
    twin.step(0.5, 1.0, 0)
    twin.step(0.15, 0.0, 0)
    tier = twin.tier
    m, d = tier.model, tier.data
    assert twin.state.stable and twin.state.rear_anchor
    rear_pad, rear_casing = m.geom("rear_pad").id, m.geom("rear_casing").id
    normal = {rear_pad: 0.0, rear_casing: 0.0}
    force = np.zeros(6)
    for i in range(d.ncon):
        geom = d.contact[i].geom2 if d.contact[i].geom1 == 0 else d.contact[i].geom1
        if geom in normal:
            mujoco.mj_contactForce(m, d, i, force)
            normal[geom] += force[0]
    weight = twin.plant.mass_rear * scene.robot["gravity_m_s2"] * math.cos(math.radians(angle))
    assert normal[rear_casing] == 0.0
    assert normal[rear_pad] == pytest.approx(weight, rel=0.02)
    compression = float(d.actuator("rear_cs").ctrl[0] - d.joint("rear_cs").qpos[0])  # pad pushed up by the load
    stiffness = scene.effects["contact3d"]["cs2_stiffness_n_per_m"]
    pad_weight = m.body("rear_cs_body").mass[0] * scene.robot["gravity_m_s2"] * math.cos(math.radians(angle))
    assert -compression * stiffness == pytest.approx(normal[rear_pad] - pad_weight, rel=0.02)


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
    tier.data.joint("front_z").qpos[0] = -5e-3          # the front casing 5 mm below the ground
    state = twin.step(0.002, 0.0, 1)
    assert not state.stable and "into the ground" in state.unstable_reason


def test_l3_reports_a_mujoco_state_reset():
    twin = worm_sim.Twin("flat3d", "L3")
    twin.tier.data.qvel[:] = float("nan")       # MuJoCo resets a state whose velocity is NaN
    state = twin.step(0.002, 0.0, 1)
    assert not state.stable and state.unstable_reason
