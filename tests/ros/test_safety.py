"""The valve controller's safety policy, rule by rule (no ROS needed)."""
import pytest

from worm_sim.vocabulary import Action, Valve
from worm_ros.safety import Fault, SafetyLimits, SafetySupervisor

LIMITS = SafetyLimits(max_pressure_pa=10000.0, command_timeout_s=1.0, inflate_duty=0.8)


def supervisor(**changes) -> SafetySupervisor:
    return SafetySupervisor(SafetyLimits(**{**LIMITS.__dict__, **changes}))


def test_vents_without_fault_before_the_first_command():
    d = supervisor().decide(0.0, 0.0, link_ok=True)
    assert (d.pump_duty, d.valve, d.action, d.fault) == (0.0, Valve.VENT, Action.DEFLATE, 0)


@pytest.mark.parametrize('action, duty, valve', [
    (Action.INFLATE, 0.8, Valve.CLOSED), (Action.HOLD, 0.0, Valve.CLOSED),
    (Action.DEFLATE, 0.0, Valve.VENT)])
def test_actions_map_to_pump_and_valve(action, duty, valve):
    s = supervisor()
    s.command(action, 0.0)
    d = s.decide(0.5, 1000.0, link_ok=True)
    assert (d.pump_duty, d.valve, d.action, d.fault) == (duty, valve, action, 0)


@pytest.mark.parametrize('action', [Action.INFLATE, Action.HOLD])
def test_watchdog_vents_a_stale_inflate_or_hold(action):
    s = supervisor()
    s.command(action, 0.0)
    assert s.decide(0.99, 0.0, link_ok=True).fault == 0
    d = s.decide(1.01, 0.0, link_ok=True)
    assert d.fault & Fault.WATCHDOG and d.valve == Valve.VENT and d.pump_duty == 0.0
    s.command(action, 1.02)
    assert s.decide(1.03, 0.0, link_ok=True).fault == 0


def test_watchdog_leaves_deflate_alone():
    s = supervisor()
    s.command(Action.DEFLATE, 0.0)
    assert s.decide(100.0, 0.0, link_ok=True).fault == 0


@pytest.mark.parametrize('vent, expected_valve', [(True, Valve.VENT), (False, Valve.CLOSED)])
def test_overpressure_stops_the_pump_until_pressure_falls_below_rearm(vent, expected_valve):
    s = supervisor(vent_on_overpressure=vent)
    s.command(Action.INFLATE, 0.0)
    d = s.decide(0.1, 10001.0, link_ok=True)
    assert d.fault & Fault.OVERPRESSURE and d.pump_duty == 0.0 and d.valve == expected_valve
    # Between the rearm level (9 kPa) and the limit the latch holds.
    assert s.decide(0.2, 9500.0, link_ok=True).pump_duty == 0.0
    d = s.decide(0.3, 8900.0, link_ok=True)
    assert d.fault == 0 and d.pump_duty == 0.8


def test_estop_latches_until_reset_and_reset_needs_a_new_command():
    s = supervisor()
    s.command(Action.INFLATE, 0.0)
    s.estop()
    s.command(Action.INFLATE, 0.1)
    d = s.decide(0.2, 0.0, link_ok=True)
    assert d.fault & Fault.ESTOP and d.pump_duty == 0.0 and d.valve == Valve.VENT
    s.reset()
    d = s.decide(0.3, 0.0, link_ok=True)
    assert d.fault == 0 and d.action == Action.DEFLATE
    s.command(Action.INFLATE, 0.4)
    assert s.decide(0.5, 0.0, link_ok=True).pump_duty == 0.8


def test_lost_link_and_backend_faults_vent():
    s = supervisor()
    s.command(Action.INFLATE, 0.0)
    assert s.decide(0.1, 0.0, link_ok=False).fault & Fault.LINK
    d = s.decide(0.1, 0.0, link_ok=True, backend_fault=Fault.SENSOR, backend_fault_text='x')
    assert d.valve == Valve.VENT and d.fault_text == 'x'


@pytest.mark.parametrize('key, value', [('max_pressure_pa', 0.0), ('command_timeout_s', -1.0),
                                        ('inflate_duty', 1.5)])
def test_bad_limits_name_the_parameter(key, value):
    name = key.removesuffix('_pa').removesuffix('_s')
    with pytest.raises(ValueError, match=name):
        SafetyLimits(**{**LIMITS.__dict__, key: value})


def test_a_foreign_writer_vents_and_its_commands_never_count():
    s = supervisor()
    s.command(Action.INFLATE, 0.0, sent_ns=0)
    s.writers(('/intruder',), commander_lost=False, now_ns=100)
    s.command(Action.INFLATE, 0.1, sent_ns=150)          # cannot be told from the commander's
    d = s.decide(0.2, 1000.0, link_ok=True)
    assert (d.pump_duty, d.valve) == (0.0, Valve.VENT) and d.fault & Fault.COMMANDER
    assert '/intruder' in d.fault_text
    s.writers((), commander_lost=False, now_ns=300)      # gone: nothing restarts by itself
    d = s.decide(0.3, 1000.0, link_ok=True)
    assert (d.pump_duty, d.valve, d.fault) == (0.0, Valve.VENT, 0)
    s.command(Action.INFLATE, 0.4, sent_ns=250)          # sent before it was seen gone: still queued
    assert s.decide(0.4, 1000.0, link_ok=True).pump_duty == 0.0
    s.command(Action.INFLATE, 0.5, sent_ns=350)          # the commander's next command counts
    assert s.decide(0.5, 1000.0, link_ok=True).pump_duty > 0.0


def test_a_lost_commander_drops_its_command():
    s = supervisor()
    s.command(Action.INFLATE, 0.0)
    s.writers((), commander_lost=True, now_ns=0)
    d = s.decide(0.1, 1000.0, link_ok=True)
    assert (d.pump_duty, d.valve, d.fault) == (0.0, Valve.VENT, 0)


def test_reset_reports_what_it_cleared():
    s = supervisor()
    assert s.reset() == []
    s.estop()
    assert s.reset() == ['e-stop']


def test_an_inflate_target_stops_the_pump_at_the_reading_and_stays_stopped():
    """The cut-off where the sample is: HOLD from the first reading at the target, latched
    while the pressure falls back (the bellows stretching) and the same INFLATE is renewed."""
    s = supervisor()
    s.command(Action.INFLATE, 0.0, target_pa=3000.0)
    d = s.decide(0.1, 2999.0, link_ok=True)
    assert (d.pump_duty, d.action, d.target_pa, d.target_reached) == (0.8, Action.INFLATE,
                                                                      3000.0, False)
    d = s.decide(0.2, 3000.0, link_ok=True)
    assert (d.pump_duty, d.valve, d.action, d.target_reached) == (0.0, Valve.CLOSED,
                                                                  Action.HOLD, True)
    s.command(Action.INFLATE, 0.3, target_pa=3000.0)  # the gait renews, not yet aware
    d = s.decide(0.4, 2900.0, link_ok=True)
    assert d.action == Action.HOLD and d.target_reached and d.fault == 0


def test_a_command_without_the_target_rearms_the_cutoff():
    s = supervisor()
    s.command(Action.INFLATE, 0.0, target_pa=3000.0)
    assert s.decide(0.1, 3100.0, link_ok=True).target_reached
    s.command(Action.DEFLATE, 0.2)
    d = s.decide(0.3, 40.0, link_ok=True)
    assert d.action == Action.DEFLATE and not d.target_reached and d.target_pa == 0.0
    s.command(Action.INFLATE, 0.4, target_pa=3000.0)
    assert s.decide(0.5, 40.0, link_ok=True).pump_duty == 0.8


def test_an_inflate_without_a_target_pumps_past_any_pressure_below_the_limit():
    s = supervisor()
    s.command(Action.INFLATE, 0.0)
    d = s.decide(0.1, 9000.0, link_ok=True)
    assert d.pump_duty == 0.8 and not d.target_reached


def test_a_hold_or_deflate_never_takes_a_target():
    s = supervisor()
    s.command(Action.HOLD, 0.0, target_pa=3000.0)
    d = s.decide(0.1, 3500.0, link_ok=True)
    assert d.target_pa == 0.0 and not d.target_reached and d.action == Action.HOLD


def test_a_plant_that_cut_at_the_target_stops_the_controller_too():
    """The plant's own sample reached the target (this reading, later, is below it)."""
    s = supervisor()
    s.command(Action.INFLATE, 0.0, target_pa=3000.0)
    d = s.decide(0.1, 2950.0, link_ok=True, plant_target_reached=True)
    assert d.action == Action.HOLD and d.target_reached


def test_a_controller_that_was_itself_stalled_reads_its_queued_commands_first():
    """Steps every 10 ms, then none for 2 s (the process descheduled): the first decision after
    that is not a watchdog trip, since the commands sent meanwhile are still queued. A
    controller late at every step gets no such grace, and trips."""
    s = supervisor()
    s.command(Action.HOLD, 0.0)
    for i in range(50):
        assert s.decide(0.01 * i, 0.0, link_ok=True).fault == 0
    assert s.decide(2.5, 0.0, link_ok=True).fault == 0        # the stall's first step
    s.command(Action.HOLD, 2.505)                            # the queued command, taken after it
    assert s.decide(2.51, 0.0, link_ok=True).fault == 0
    late = supervisor()
    late.command(Action.HOLD, 0.0)
    faults = [late.decide(0.5 * i, 0.0, link_ok=True).fault for i in range(6)]
    assert faults[-1] & Fault.WATCHDOG, faults
