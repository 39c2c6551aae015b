"""The twin as a node: its own actuator watchdog, and the real-time factor it reaches."""
import re
import signal
import subprocess
import sys
import time

import pytest
from rcl_interfaces.msg import Log
from worm_msgs.msg import ActuatorCommand, WormState

from worm_ros.qos import STATE_QOS
from worm_ros.real_time import RealTimeFactorMeter
from worm_ros.stall import STALL_S
from worm_ros.sim_node import RTF_WARN_FRACTION, WormSimNode

pytestmark = pytest.mark.ros
ACTUATOR_TIMEOUT_S = 0.5  # the default, as on the board
FEED_PERIOD_S = 0.02


def seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def test_twin_stops_the_pump_and_vents_when_the_actuator_commands_stop(ros):
    states = ros.record(WormState, '/worm/state')
    twin = ros.add(WormSimNode)
    assert twin.get_parameter('actuator_timeout_s').value == ACTUATOR_TIMEOUT_S
    publisher = ros.probe.create_publisher(ActuatorCommand, '/worm/actuator', STATE_QOS)
    sent = []  # system time of every command sent (the twin stamps its states in system time)

    def feed() -> None:
        publisher.publish(ActuatorCommand(pump_duty=1.0, valve=ActuatorCommand.VALVE_CLOSED))
        sent.append(time.time())

    ros.wait_for(lambda: states, what='the first /worm/state')
    assert states[0].actuator_timeout, 'before any command the twin must hold the pump off'
    feeder = ros.probe.create_timer(FEED_PERIOD_S, feed)
    ros.wait_for(lambda: not states[-1].actuator_timeout and states[-1].pressure > 1000.0,
                 what='the fed pump raising the pressure past 1 kPa')
    feeder.cancel()
    stopped_at = len(states)
    last_sent_s = sent[-1]
    ros.wait_for(lambda: any(s.actuator_timeout for s in states[stopped_at:]),
                 what='the twin watchdog tripping')
    tripped_at = next(i for i in range(stopped_at, len(states)) if states[i].actuator_timeout)
    trip_s = seconds(states[tripped_at].header.stamp)
    # It heard the last command after it was sent, so it cannot trip sooner than this.
    assert trip_s - last_sent_s > ACTUATOR_TIMEOUT_S, trip_s - last_sent_s
    # Nor much later, counted as the twin counts: from its own resume when its process stalled
    # meanwhile (a gap between two of its ticks, each of which publishes a state), since what
    # was sent during the stall is still queued (worm_ros/stall.py). The allowance is for
    # delivery and a tick on a loaded machine.
    stamps = [seconds(s.header.stamp) for s in states[stopped_at - 1:tripped_at + 1]]
    resumed_s = max((b for a, b in zip(stamps, stamps[1:]) if b - a > STALL_S), default=0.0)
    assert trip_s - max(last_sent_s, resumed_s) < ACTUATOR_TIMEOUT_S + 0.5, \
        (trip_s - last_sent_s, trip_s - resumed_s)
    peak_pa = states[tripped_at - 1].pressure
    ros.wait_for(lambda: states[-1].pressure < 0.5 * peak_pa,
                 what='the vent halving the pressure')
    after_trip = states[tripped_at:]
    assert all(s.actuator_timeout for s in after_trip)
    # Pump off: from the trip on the pressure never again exceeds its value when it tripped.
    assert max(s.pressure for s in after_trip) <= peak_pa * (1 + 1e-6)

    resumed_at = len(states)
    feeder.reset()
    ros.wait_for(lambda: any(not s.actuator_timeout for s in states[resumed_at:]),
                 what='actuator_timeout clearing once commands resume')
    feeder.cancel()


def test_a_twin_that_was_itself_stalled_does_not_trip_on_the_commands_it_has_not_read(ros):
    """The twin's executor is held for twice the watchdog's timeout once (as a loaded machine
    deschedules it) while the probe goes on commanding at 50 Hz. The commands wait in its
    queue, taken after its next step: that step must not read them as silence."""
    states = ros.record(WormState, '/worm/state')
    twin = ros.add(WormSimNode)
    publisher = ros.probe.create_publisher(ActuatorCommand, '/worm/actuator', STATE_QOS)
    ros.probe.create_timer(FEED_PERIOD_S, lambda: publisher.publish(
        ActuatorCommand(pump_duty=0.5, valve=ActuatorCommand.VALVE_CLOSED)))
    ros.wait_for(lambda: states and not states[-1].actuator_timeout, what='the fed twin')
    stall = twin.create_timer(0.05, lambda: (stall.cancel(), time.sleep(2 * ACTUATOR_TIMEOUT_S)))
    ros.wait_for(lambda: stall.is_canceled(), what='the stall')
    resumed_at = len(states)
    ros.wait_for(lambda: len(states) > resumed_at + 50, what='50 states after the stall')
    assert not any(s.actuator_timeout for s in states[resumed_at - 5:])


def test_twin_warns_when_it_falls_short_of_the_requested_real_time_factor(ros):
    """A factor no machine reaches (one 5 ms step every 50 us of wall time): the warning names
    the request and an achieved factor that agrees with the sim time of the states the probe
    received in the second before the warning."""
    requested = 100.0
    logs = ros.record(Log, '/rosout')
    clock_samples = []  # (system time of reception s, the state's sim time s)
    ros.probe.create_subscription(
        WormState, '/worm/state',
        lambda s: clock_samples.append((time.time(), seconds(s.header.stamp))), STATE_QOS)
    twin = subprocess.Popen([sys.executable, '-m', 'worm_ros.sim_node', '--ros-args',
                             '-p', f'real_time_factor:={requested}', '-p', 'publish_clock:=true'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        def warning():
            return next((m for m in logs if m.name == 'worm_sim_node' and m.level == Log.WARN
                         and 'real-time factor' in m.msg), None)
        ros.wait_for(lambda: warning() is not None, what='the real-time factor warning')
        message = warning().msg
        assert f'{requested:g} requested' in message, message
        achieved = float(re.search(r'real-time factor ([0-9.]+) reached', message).group(1))
        assert achieved < RTF_WARN_FRACTION * requested
        logged_s = seconds(warning().stamp)
        window = [(wall, sim) for wall, sim in clock_samples if logged_s - 1.0 <= wall <= logged_s]
        assert len(window) > 10, 'too few states received in the window the warning measured'
        seen = (window[-1][1] - window[0][1]) / (window[-1][0] - window[0][0])
        assert 0.5 * seen < achieved < 2.0 * seen, (achieved, seen)
    finally:
        twin.send_signal(signal.SIGTERM)
        twin.wait(timeout=10.0)
    assert twin.returncode == 0


def test_real_time_factor_meter_reports_each_window_and_the_whole_run():
    meter = RealTimeFactorMeter(window_s=1.0)
    # 0.5 sim s per wall s for 1 s, then 2 sim s per wall s for 1 s, sampled every 0.1 s.
    windows = []
    for tick in range(21):
        wall = 0.1 * tick
        sim = 0.5 * min(wall, 1.0) + 2.0 * max(wall - 1.0, 0.0)
        factor = meter.sample(wall, sim)
        if factor is not None:
            windows.append(factor)
    assert windows == pytest.approx([0.5, 2.0])
    assert meter.achieved == pytest.approx((0.5 + 2.0) / 2.0)
    with pytest.raises(ValueError, match='window_s'):
        RealTimeFactorMeter(window_s=0.0)
