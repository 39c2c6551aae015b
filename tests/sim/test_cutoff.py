"""The pump cut-off rule shared by the controller, the twin and the board."""
import math

import pytest

from worm_sim.cutoff import TargetCutoff, check_target
from worm_sim.gait import GaitConfig, GaitSequencer, Phase


def test_the_cutoff_latches_until_a_command_without_the_target():
    cutoff = TargetCutoff()
    cutoff.command(3000.0)
    assert [cutoff.observe(p) for p in (1000.0, 3000.0, 2500.0)] == [False, True, True]
    cutoff.command(3000.0)  # renewed: still latched
    assert cutoff.observe(2500.0)
    cutoff.command(0.0)
    assert not cutoff.observe(5000.0)
    cutoff.command(3000.0)
    assert not cutoff.observe(2500.0)


def test_a_changed_target_rearms():
    cutoff = TargetCutoff()
    cutoff.command(3000.0)
    assert cutoff.observe(3200.0)
    cutoff.command(4000.0)
    assert not cutoff.observe(3200.0)


@pytest.mark.parametrize('bad', [-1.0, math.nan, math.inf])
def test_a_bad_target_is_named(bad):
    with pytest.raises(ValueError, match='target_pressure'):
        check_target(bad)


def test_a_target_reached_elsewhere_ends_inflating_even_below_it():
    """A board that cut at its ADC rate may be read later, once the pressure has fallen."""
    sequencer = GaitSequencer(GaitConfig(target_pressure_pa=3000.0), cycles=1)
    sequencer.start(0.0, 0.0)
    assert sequencer.update(0.1, 2990.0, 0.0, 0.0).phase == Phase.INFLATING
    assert sequencer.update(0.2, 2990.0, 0.0, 0.0, target_reached=True).phase == Phase.ELONGATED


def test_the_twin_cuts_its_pump_at_its_internal_step_whatever_the_control_step():
    """A long control step does not overshoot: the pump stops at the first internal step that
    starts at the target, so the peak exceeds it by at most one internal step of pump flow."""
    from worm_sim.twin import Twin

    free = Twin('flat', 'L2')
    pressures = [0.0]
    while pressures[-1] < 3500.0:
        pressures.append(free.step(free.max_step_s, 1.0, 0).pressure_pa)
    rise = max(b - a for a, b in zip(pressures, pressures[1:]))
    for control_dt_s in (0.005, 0.02, 0.05):
        twin = Twin('flat', 'L2')
        peak = 0.0
        for _ in range(int(1.5 / control_dt_s)):
            twin.step(control_dt_s, 1.0, 0, 3000.0)
            peak = max(peak, twin.tier.p)
        assert twin.cutoff.reached
        assert peak <= 3000.0 + rise, (control_dt_s, peak, rise)


def test_a_cutoff_of_zero_leaves_the_twin_bit_identical():
    from worm_sim.twin import Twin

    a, b = Twin('flat', 'L2'), Twin('flat', 'L2')
    for _ in range(200):
        assert a.step(0.01, 1.0, 0) == b.step(0.01, 1.0, 0, 0.0)


def test_a_bad_cutoff_is_named():
    from worm_sim.twin import Twin

    with pytest.raises(ValueError, match='target_pressure'):
        Twin('flat', 'L2').step(0.01, 1.0, 0, -5.0)


def test_the_offline_runner_with_the_plant_cutoff_peaks_at_the_target():
    from worm_sim import load_scene
    from worm_sim.runner import run

    for control_dt_s in (0.005, 0.01):
        report = run(load_scene('flat'), 'L2', 3, control_dt_s, plant_cutoff=True)
        for cycle in report['cycles']:
            assert abs(cycle['peak_pressure_kpa'] / 3.0 - 1.0) < 0.01, (control_dt_s, cycle)


def test_without_an_elongation_sensor_the_gait_settles_on_time_alone():
    """Real hardware measures only the pressure: an elongation that never settles (here one
    that keeps growing) does not hold the gait, the settle time does."""
    sequencer = GaitSequencer(GaitConfig(target_pressure_pa=3000.0), cycles=1,
                              sensorless_settle_s=0.5)
    sequencer.start(0.0, 0.0)
    assert sequencer.update(0.1, 3000.0, 0.001, 0.0).phase == Phase.ELONGATED
    assert sequencer.update(0.5, 3000.0, 0.002, 0.0).phase == Phase.ELONGATED
    assert sequencer.update(0.61, 3000.0, 0.003, 0.0).phase == Phase.DEFLATING


@pytest.mark.parametrize('bad', [0.0, -1.0, math.nan])
def test_a_bad_sensorless_settle_time_is_named(bad):
    with pytest.raises(ValueError, match='sensorless_settle_s'):
        GaitSequencer(GaitConfig(), cycles=1, sensorless_settle_s=bad)
