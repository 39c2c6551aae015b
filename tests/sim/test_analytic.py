"""Physics against references worked independently of the code."""

import math

import pytest

import worm_sim
from worm_sim.runner import run
from worm_sim.static import static_model
from worm_sim.scene import build_plant

G = 9.81
PA = 101325.0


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


def test_l0_is_the_papers_model():
    res = run(worm_sim.load_scene("flat"), "L0", 3)
    for c in res["cycles"]:
        assert c["displacement_mm"] == pytest.approx(9.5504, abs=1e-6)
        assert c["elongation_mm"] == pytest.approx(9.5504, abs=1e-6)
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
    assert c2["displacement_mm"] == pytest.approx(9.0, abs=0.05)     # the paper measured 9 mm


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
