"""The pneumatics effect: the shared air-spring predictor, and the pump's check valve."""

import math

import pytest

import worm_sim
from worm_sim.effects.roles import InstantSupply
from worm_sim.plant import build_plant
from worm_sim.vocabulary import Valve

PA = 101325.0


def pneumatics(**overrides):
    over = {f"pneumatics.{k}": str(v) for k, v in overrides.items()}
    return build_plant(worm_sim.load_scene("flat", over)).pneumatics


def hold(pneu, p, h, t_end, volume, duty=0.0):
    """Pressure [Pa] after ``t_end`` [s] of steps ``h`` with the valve closed."""
    for _ in range(round(t_end / h)):
        p = pneu.step(p, h, duty, Valve.CLOSED, volume)
    return p


# -- the air-spring predictor (Pneumatics.predict, shared by L2 and L3) ------------------------

def test_predictor_stiffness_is_the_sealed_chamber_dp_de():
    # isothermal sealed chamber: (p + pa) V = const, V = V0 + A e  =>  dp/de = -(p + pa) A / V
    pneu = pneumatics(leak_m3_per_s_pa=0)
    area, v0, p0 = pneu.area, pneu.v0, 3000.0

    def sealed(de):
        return (p0 + PA) * v0 / (v0 + area * de) - PA

    delta = 1e-6
    fd = -(sealed(delta) - sealed(-delta)) / (2 * delta)
    _, beta = pneu.predict(p0, 1e-3, 0.0, Valve.CLOSED, v0, area, 0.0)
    assert beta == pytest.approx(fd, rel=1e-7)


def test_predictor_follows_a_moving_sealed_chamber_at_second_order():
    # the tier takes p1 = pressure - beta * (e1 - e0); for a sealed chamber moving at u the exact
    # answer is (p0 + pa) V0 / (V0 + A u h) - pa: the linearised volume errs by O(h^2)
    pneu = pneumatics(leak_m3_per_s_pa=0)
    area, v0, p0, u = pneu.area, pneu.v0, 3000.0, 0.05
    errors = []
    for h in (4e-3, 2e-3, 1e-3):
        p_pred, beta = pneu.predict(p0, h, 0.0, Valve.CLOSED, v0, area, u)
        p1 = p_pred - beta * u * h
        errors.append(abs(p1 - ((p0 + PA) * v0 / (v0 + area * u * h) - PA)))
    assert errors[-1] < 1e-3 * abs(p0 - ((p0 + PA) * v0 / (v0 + area * u * 1e-3) - PA))
    for coarse, fine in zip(errors, errors[1:]):
        assert math.log2(coarse / fine) == pytest.approx(2.0, abs=0.1)


@pytest.mark.parametrize("duty, valve", [(1.0, Valve.CLOSED), (0.0, Valve.CLOSED), (0.0, Valve.VENT),
                                         (0.6, Valve.VENT)])
def test_predictor_of_a_still_chamber_is_the_pneumatic_step(duty, valve):
    pneu = pneumatics()
    for p in (0.0, 800.0, 3000.0):
        p_pred, _ = pneu.predict(p, 2e-3, duty, valve, pneu.v0, pneu.area, 0.0)
        assert p_pred == pneu.step(p, 2e-3, duty, valve, pneu.v0)


def test_a_prescribed_supply_predicts_no_air_spring():
    ideal = pneumatics(model="ideal", ideal_pressure_pa=3100, ideal_time_constant_s=0.05)
    p_pred, beta = ideal.predict(1000.0, 0.01, 1.0, Valve.CLOSED, 60e-6, ideal.area, 0.2)
    assert beta == 0.0
    assert p_pred == pytest.approx(3100 + (1000 - 3100) * math.exp(-0.01 / 0.05), rel=1e-12)
    supply = InstantSupply(3000.0).predict(0.0, 0.01, 1.0, Valve.CLOSED, 0.0, 0.0, 0.2)
    assert supply == (3000.0, 0.0)


# -- the 370-B pump and its check valve --------------------------------------------------------

def test_the_check_valve_lets_no_air_back_through_the_pump():
    pneu = pneumatics()
    stall, q0 = pneu.stall, pneu.q0
    for p in (0.0, 3000.0, 100e3, stall, 1.2 * stall):
        assert pneu.flows(p, 0.0, Valve.CLOSED).pump_m3_s == 0.0      # stopped pump
    for p in (stall, 1.2 * stall):
        assert pneu.flows(p, 1.0, Valve.CLOSED).pump_m3_s == 0.0      # running, beyond its stall
    assert pneu.flows(3000.0, 1.0, Valve.CLOSED).pump_m3_s == pytest.approx(q0 * (1 - 3000 / stall))


@pytest.mark.parametrize("h", [1e-3, 1e-2, 0.1, 1.0])
def test_a_sealed_chamber_with_the_pump_off_holds_its_pressure(h):
    # pump off, valve closed, no leak: no path for the air, so 3 kPa stays 3 kPa for a minute
    pneu = pneumatics(leak_m3_per_s_pa=0)
    assert hold(pneu, 3000.0, h, 60.0, pneu.v0) == pytest.approx(3000.0, rel=1e-12)


def test_with_the_pump_off_only_the_leak_lets_air_out():
    # valve closed, pump off: V dp/dt = -pa g p  =>  p = p0 exp(-pa g t / V), tau = 29.6 s; a
    # stopped pump that let air back (no check valve) would add its conductance Q0 / p_stall,
    # 5.6 times the leak's. Backward Euler at 1 ms errs by t h / (2 tau^2) = 6e-6 after 10 s.
    pneu = pneumatics()
    v0, g = pneu.v0, pneu.leak
    assert hold(pneu, 3000.0, 1e-3, 10.0, v0) == pytest.approx(
        3000.0 * math.exp(-PA * g * 10.0 / v0), rel=1e-4)


def test_a_running_pump_beyond_its_stall_takes_no_air_out():
    # a chamber charged above the stall (160 kPa > 150 kPa): the pump cannot push more in and
    # the check valve lets none back, so without a leak the pressure stays where it is
    pneu = pneumatics(leak_m3_per_s_pa=0)
    for h in (1e-3, 0.1):
        assert hold(pneu, 160e3, h, 5.0, pneu.v0, duty=1.0) == pytest.approx(160e3, rel=1e-12)


@pytest.mark.parametrize("tier", ["L1", "L2"])
def test_the_twin_holds_its_pressure_with_the_pump_off(tier):
    # pump to 3 kPa, then hold: once the front has come to rest (0.2 s) both ends stay put (for
    # a while: the leak's 1 % per 0.3 s unloads the bellows by 0.02 N, within the front casing's
    # static friction), so the chamber is rigid and loses air only through the leak,
    # p = p0 exp(-pa g t / V(e)). A stopped pump passing air back would lose 6.6 % instead.
    twin = worm_sim.Twin("flat", tier)
    state = twin.step(0.01, 1.0, Valve.CLOSED)
    while state.pressure_pa < 3000.0:
        state = twin.step(0.01, 1.0, Valve.CLOSED)
    start = twin.step(0.2, 0.0, Valve.CLOSED)
    assert not (start.front_slipping or start.rear_slipping)
    pneu = twin.plant.pneumatics
    volume = pneu.volume(start.elongation_m)[0]
    for _ in range(30):
        state = twin.step(0.01, 0.0, Valve.CLOSED)
    assert state.stable
    assert state.elongation_m == pytest.approx(start.elongation_m, abs=1e-9)
    expected = start.pressure_pa * math.exp(-PA * pneu.leak * 0.3 / volume)
    assert state.pressure_pa == pytest.approx(expected, rel=1e-3)
