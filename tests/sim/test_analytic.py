"""Physics against references worked independently of the code."""

import json
import math
from pathlib import Path

import pytest

import worm_sim
from worm_sim.fea.reduce import bellow_reduced, load_design
from worm_sim.runner import run
from worm_sim.static import static_model
from worm_sim.scene import build_plant

G = 9.81
PA = 101325.0
ROBOT_DESIGN = Path(__file__).resolve().parents[2] / "config" / "robot.yaml"


def pneumatics(**overrides):
    over = {f"pneumatics.{k}": str(v) for k, v in overrides.items()}
    return build_plant(worm_sim.load_scene("flat", over)).pneumatics


def integrate(pneu, p, h, t_end, duty, valve, volume):
    for _ in range(round(t_end / h)):
        p = pneu.step(p, h, duty, valve, volume)
    return p


def test_fill_of_a_rigid_chamber_matches_the_closed_form():
    # V dp/dt = pa Q0 (1 - p/ps)  =>  p = ps (1 - exp(-pa Q0 t / (V ps)))
    pneu = pneumatics(leak_m3_per_s_pa=0)
    q0, v, ps = 1.0e-3 / 60, 60e-6, 150e3
    errors = []
    for h in (0.01, 0.005, 0.0025):
        for t in (0.1, 0.5, 2.0):
            exact = ps * (1 - math.exp(-PA * q0 * t / (v * ps)))
            errors.append(abs(integrate(pneu, 0.0, h, t, 1.0, 0, v) - exact) / exact)
    assert max(errors) < 5e-3
    assert errors[6] < 0.6 * errors[0]       # backward Euler: error shrinks with h (first order)


def test_vent_of_a_rigid_chamber_matches_the_closed_form():
    # V dp/dt = -pa Cd A sqrt(2 p / rho)  =>  sqrt(p) = sqrt(p0) - pa Cd A sqrt(2/rho) t / (2 V)
    pneu = pneumatics(leak_m3_per_s_pa=0)
    v, p0 = 60e-6, 3000.0
    a = 0.6 * math.pi * 0.25e-6 * math.sqrt(2 / 1.204)
    t_empty = 2 * math.sqrt(p0) * v / (PA * a)
    for frac in (0.2, 0.5, 0.8):
        t = frac * t_empty
        exact = (math.sqrt(p0) - PA * a * t / (2 * v)) ** 2
        assert integrate(pneu, p0, 1e-4, t, 0.0, 1, v) == pytest.approx(exact, abs=1e-3 * p0)
    after = integrate(pneu, p0, 1e-3, 1.5 * t_empty, 0.0, 1, v)
    assert 0.0 <= after < 1.0            # empties in finite time, never below atmosphere


def test_pump_and_open_valve_settle_where_the_flows_balance():
    # Q0 (1 - p/ps) = Cd A sqrt(2 p / rho) + g p, solved by bisection here
    pneu = pneumatics(leak_m3_per_s_pa=1e-10)
    q0, ps, g = 1.0e-3 / 60, 150e3, 1e-10
    a = 0.6 * math.pi * 0.25e-6 * math.sqrt(2 / 1.204)
    lo, hi = 0.0, ps
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if q0 * (1 - mid / ps) - a * math.sqrt(mid) - g * mid > 0 else (lo, mid)
    for h in (1e-3, 1e-2, 1e-1):
        assert integrate(pneu, 0.0, h, 5.0, 1.0, 1, 60e-6) == pytest.approx(lo, rel=1e-6)


def fe_reduced_bellows(tmp_path):
    """A reduced-model file holding only the FE bellows of ``config/robot.yaml`` (thin-shell FE
    of one bellow at the paper's geometry, its modulus fitted to the paper's FEA of ONE bellow,
    1.19 mm at 3 kPa): (path, one bellow's compliance [m/Pa])."""
    entry, _ = bellow_reduced(load_design(ROBOT_DESIGN)["bellow"])
    path = tmp_path / "fe_bellows.json"
    path.write_text(json.dumps({"schema": "worm_sim.reduced_model/1", "source": "fea",
                                "bellow": entry}))
    return path, entry["compliance_m_per_pa"]


def test_l0_distance_is_the_fe_reduced_stack_elongation(tmp_path):
    """L0 against the FE-reduced bellows, a reference independent of the default compliance
    (which is the paper's stack figure, 9.5504 mm at 3 kPa).

    * With the FE-reduced bellows, L0's distance per cycle is 8 bellows times the FE elongation
      at the peak pressure (ideal anchors: distance = free elongation), to round-off.
    * The default scene's L0 agrees with 8 times the FE bellow (8 x 1.19 = 9.52 mm): the
      paper's two figures are independent outputs of its FEA, and 1.19 mm is given to 0.01 mm,
      so they agree within its rounding, 0.005 / 1.19 = 0.42 %. A changed bellow count,
      compliance, pressure or L0 update leaves that band.
    """
    path, compliance = fe_reduced_bellows(tmp_path)
    fe = worm_sim.load_scene("flat", {"robot.reduced_model": str(path)})
    for peak in (3000.0, 6000.0):
        scene = worm_sim.load_scene("flat", {"robot.reduced_model": str(path),
                                             "gait.target_pressure_pa": str(peak)})
        for c in run(scene, "L0", 3)["cycles"]:
            assert c["displacement_mm"] * 1e-3 == pytest.approx(8 * compliance * peak, rel=1e-9)
    fe_l0 = run(fe, "L0", 3)["cycles"][-1]["displacement_mm"]
    default_l0 = run(worm_sim.load_scene("flat"), "L0", 3)["cycles"][-1]["displacement_mm"]
    assert default_l0 == pytest.approx(fe_l0, rel=0.005 / 1.19)


def test_the_static_model_is_the_papers_model():
    model = static_model(worm_sim.load_scene("flat"), 3000.0)
    assert model["bellow_elongation_mm"] == pytest.approx(1.19, abs=0.005)
    assert model["rear_cs_output_mm"] == pytest.approx(5.236)
    assert model["front_cs_output_mm"] == pytest.approx(3.498)
    assert model["front_cs_output_high_mm"] == pytest.approx(6.05)


def test_l1_slip_matches_a_force_balance_by_hand():
    # k = A / (8 c); the front casing slides at mu_k N_f while extending, the rear casing at
    # mu_k N_r while contracting; cycle 1 starts unstrained, later cycles start with the rear
    # short by mu_k N_r / k.
    k = math.pi * 0.015 ** 2 / (9.5504e-3 / 3000)
    m = 0.030 + 0.020
    kinetic = 0.125 * m * G
    free = 9.5504e-3
    res = run(worm_sim.load_scene("flat"), "L1", 3)
    c1, c2, c3 = res["cycles"]
    assert c1["elongation_mm"] == pytest.approx((free - kinetic / k) * 1e3, rel=1e-9)
    assert c1["displacement_mm"] == pytest.approx((free - kinetic / k) * 1e3, rel=1e-9)
    assert c2["displacement_mm"] == pytest.approx((free - 2 * kinetic / k) * 1e3, rel=1e-9)
    assert c3["displacement_mm"] == pytest.approx(c2["displacement_mm"], rel=1e-12)
    assert c2["backslip_extension_mm"] == 0.0 and c2["backslip_contraction_mm"] == 0.0


@pytest.mark.parametrize("peak_pa, mu_casing, payload_kg", [
    (3000.0, 0.125, 0.02), (6000.0, 0.125, 0.02), (3000.0, 0.25, 0.02), (3000.0, 0.125, 0.05)])
def test_l1_loses_the_casing_friction_over_the_stiffness_per_phase(peak_pa, mu_casing, payload_kg):
    # a steady cycle loses F/k twice: the sliding casing's kinetic friction mu_k m g stored as
    # strain while extending (front) and while contracting (rear), whatever the peak pressure;
    # the loss scales with the coefficient and the weight, the distance with the pressure
    scene = worm_sim.load_scene("flat", {
        "gait.target_pressure_pa": str(peak_pa), "friction.mu_static_casing": str(1.2 * mu_casing),
        "friction.mu_kinetic_casing": str(mu_casing), "payload.front_kg": str(payload_kg),
        "payload.rear_kg": str(payload_kg)})
    k = math.pi * 0.015 ** 2 / (9.5504e-3 / 3000)
    m = 0.030 + payload_kg
    steady = run(scene, "L1", 3)["cycles"][-1]
    assert steady["lost_elongation_mm"] * 1e-3 == pytest.approx(mu_casing * m * G / k, rel=1e-9)
    free = 9.5504e-3 * peak_pa / 3000
    assert steady["displacement_mm"] * 1e-3 == pytest.approx(free - 2 * mu_casing * m * G / k, rel=1e-9)


def test_contraction_back_slip_where_the_pads_grip_less_than_the_casings():
    # low_grip: pads 0.12/0.1, casings 0.15/0.125. Contracting, the front pad yields first
    # (0.12 m g < the rear casing's 0.15 m g) and slides back until the pull is back at its
    # kinetic 0.1 m g, i.e. from the peak elongation e_free - 0.1 m g / k (the rear pad slid
    # while extending) to 0.1 m g / k: back-slip = e_free - 2 mu_k_pad m g / k per cycle.
    scene = worm_sim.load_scene("low_grip")
    k = math.pi * 0.015 ** 2 / (9.5504e-3 / 3000)
    mu_pad, m, vent_pa = 0.1, 0.030 + 0.020, scene.gait["vent_pressure_pa"]
    for c in run(scene, "L1", 3)["cycles"]:                 # quasi-static: exactly the balance
        assert c["backslip_contraction_mm"] * 1e-3 == pytest.approx(
            9.5504e-3 - 2 * mu_pad * m * G / k, rel=1e-9)
    # closed loop: from the peak the gait reached down to the vent pressure (<= 50 Pa) or below
    for c in run(scene, "L1", 3, closed_loop=True)["cycles"]:
        hand = 9.5504e-3 * c["peak_pressure_kpa"] / 3 - 2 * mu_pad * m * G / k
        assert hand - 9.5504e-3 * vent_pa / 3000 <= c["backslip_contraction_mm"] * 1e-3 <= hand + 1e-12
    # L2 adds inertia (the front overshoots each slide), and tends to the balance when driven
    # slowly (pump at a tenth, 0.2 mm vent orifice): the gap shrinks and stays one-sided
    gaps = []
    for over in ({}, {"gait.inflate_duty": "0.1", "pneumatics.orifice_diameter_m": "0.0002",
                      "gait.inflate_timeout_s": "60", "gait.deflate_timeout_s": "60"}):
        last = run(worm_sim.load_scene("low_grip", over), "L2", 2)["cycles"][-1]
        hand = 9.5504e-3 * last["peak_pressure_kpa"] / 3 - 2 * mu_pad * m * G / k
        gaps.append(1.0 - last["backslip_contraction_mm"] * 1e-3 / hand)
    assert 0.0 < gaps[1] < gaps[0] / 3 and gaps[0] < 0.2


def test_l1_on_a_slope_by_hand():
    # uphill by 5 deg: the sliding casing also lifts its weight, m g sin(a)
    a = math.radians(5.0)
    k = math.pi * 0.015 ** 2 / (9.5504e-3 / 3000)
    m = 0.050
    resist = 0.125 * m * G * math.cos(a) + m * G * math.sin(a)
    res = run(worm_sim.load_scene("incline"), "L1", 3)
    assert res["cycles"][2]["displacement_mm"] == pytest.approx((9.5504e-3 - 2 * resist / k) * 1e3, rel=1e-9)


def test_equal_friction_everywhere_creates_no_distance():
    over = {"friction.mu_static_pad": "0.15", "friction.mu_kinetic_pad": "0.125"}
    for tier in ("L1", "L2"):
        res = run(worm_sim.load_scene("flat", over), tier, 3)
        assert res["stable"]
        assert abs(res["totals"]["displacement_mm"]) < 0.01 * 3 * 9.55
