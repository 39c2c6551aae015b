"""Topic-level tests of worm_valve_controller on the sim backend, with a scripted twin."""
import signal
import subprocess
import sys

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger
from worm_msgs.msg import ActuatorCommand, PumpStatus, ValveCommand, WormState

from worm_ros.params import ParameterError
from worm_ros.qos import STATE_QOS
from worm_ros.runtime import PARTICIPANT_LEFT_RUNNING
from worm_ros.valve_controller import ValveControllerNode

pytestmark = pytest.mark.ros
TIMEOUT_S = 30.0
PROBE_COMMANDS = Parameter('commander', value='/test_probe')  # the test's probe is the commander


class ScriptedTwin:
    """Publishes WormState at 100 Hz with whatever pressure the test sets."""

    def __init__(self, ros) -> None:
        self.pressure_pa = 1000.0
        self._pub = ros.probe.create_publisher(WormState, '/worm/state', STATE_QOS)
        ros.probe.create_timer(0.01, self._publish)

    def _publish(self) -> None:
        self._pub.publish(WormState(pressure=self.pressure_pa, stable=True))


@pytest.fixture
def controller(ros):
    twin = ScriptedTwin(ros)
    node = ros.add(ValveControllerNode, parameter_overrides=[
        Parameter('command_timeout_s', value=0.3), Parameter('max_pressure_pa', value=12000.0),
        Parameter('inflate_duty', value=0.6), PROBE_COMMANDS])
    status = ros.record(PumpStatus, '/worm/pump_status')
    actuator = ros.record(ActuatorCommand, '/worm/actuator')
    commands = ros.probe.create_publisher(ValveCommand, '/worm/valve_command', STATE_QOS)
    ros.wait_for(lambda: ros.probe.count_subscribers('/worm/valve_command') > 0, TIMEOUT_S,
                 'the controller to subscribe')
    ros.wait_for(lambda: status and status[-1].link_ok, TIMEOUT_S, 'a fresh twin reading')
    return node, twin, status, actuator, commands


def test_the_twins_state_runs_the_control_step_without_a_guard_condition(controller):
    """The sim backend's readings come in on the executor's thread, so each state runs the
    control step in its own callback: no guard condition, no second wake of the executor per
    state (a guard is for a backend's I/O thread, the serial link's)."""
    node = controller[0]
    assert node._backend.readings_on_executor
    assert not list(node.guards)


def send(commands, action: int) -> None:
    commands.publish(ValveCommand(action=action))


def last(messages):
    return messages[-1]


def test_inflate_command_reaches_the_actuator_topic(ros, controller):
    _, _, status, actuator, commands = controller
    send(commands, ValveCommand.INFLATE)
    ros.wait_for(lambda: last(actuator).pump_duty == pytest.approx(0.6), TIMEOUT_S,
                 'the pump at the inflate duty')
    assert last(actuator).valve == ActuatorCommand.VALVE_CLOSED
    assert last(status).backend == 'sim' and last(status).pressure == pytest.approx(1000.0)


def test_watchdog_vents_when_commands_stop(ros, controller):
    _, _, status, actuator, commands = controller
    send(commands, ValveCommand.INFLATE)
    ros.wait_for(lambda: last(status).action == ValveCommand.INFLATE, TIMEOUT_S, 'inflating')
    inflating_at = len(status)
    ros.wait_for(lambda: last(status).fault & PumpStatus.FAULT_WATCHDOG, TIMEOUT_S,
                 'the watchdog to trip')
    tripped = last(status)
    assert tripped.valve == ActuatorCommand.VALVE_VENT and tripped.pump_duty == 0.0
    assert 'valve command' in tripped.fault_text
    # It tripped only after some statuses showed inflation without a renewed command.
    assert len(status) - inflating_at > 1
    ros.wait_for(lambda: last(actuator).valve == ActuatorCommand.VALVE_VENT, TIMEOUT_S,
                 'the vent on /worm/actuator')


def call(ros, name: str) -> Trigger.Response:
    client = ros.probe.create_client(Trigger, name)
    ros.wait_for(client.service_is_ready, TIMEOUT_S, f'{name} to be ready')
    return ros.wait_future(client.call_async(Trigger.Request()), TIMEOUT_S, f'{name} reply')


def test_estop_latches_until_reset(ros, controller):
    _, _, status, _, commands = controller
    send(commands, ValveCommand.INFLATE)
    ros.wait_for(lambda: last(status).action == ValveCommand.INFLATE, TIMEOUT_S, 'inflating')
    assert call(ros, '/worm/estop').success
    ros.wait_for(lambda: last(status).fault & PumpStatus.FAULT_ESTOP, TIMEOUT_S, 'e-stop')
    # Commands after the e-stop do not restart the pump.
    send(commands, ValveCommand.INFLATE)
    seen = len(status)
    ros.wait_for(lambda: len(status) > seen + 20, TIMEOUT_S, 'more statuses')
    assert all(s.fault & PumpStatus.FAULT_ESTOP and s.pump_duty == 0.0 for s in status[seen:])
    assert call(ros, '/worm/reset').message == 'cleared: e-stop'
    ros.wait_for(lambda: not last(status).fault & PumpStatus.FAULT_ESTOP, TIMEOUT_S, 'reset')
    assert last(status).action == ValveCommand.DEFLATE
    send(commands, ValveCommand.INFLATE)
    ros.wait_for(lambda: last(status).pump_duty > 0.0, TIMEOUT_S, 'pump on after reset')


def test_overpressure_stops_the_pump(ros, controller):
    _, twin, status, _, commands = controller
    send(commands, ValveCommand.INFLATE)
    ros.wait_for(lambda: last(status).pump_duty > 0.0, TIMEOUT_S, 'inflating')
    twin.pressure_pa = 13000.0
    ros.wait_for(lambda: last(status).fault & PumpStatus.FAULT_OVERPRESSURE, TIMEOUT_S,
                 'the over-pressure trip')
    assert last(status).pump_duty == 0.0 and last(status).valve == ActuatorCommand.VALVE_VENT


@pytest.mark.parametrize('name, value', [('max_pressure', -5.0), ('backend', 'usb'),
                                         ('inflate_duty', 2.0), ('command_timeout', 0.0)])
def test_bad_parameters_are_refused_by_name(ros, name, value):
    with pytest.raises(ParameterError, match=name):
        ros.add(ValveControllerNode, parameter_overrides=[Parameter(name, value=value)])


def test_bad_parameter_stops_the_process_with_its_name(ros_domain):
    result = subprocess.run(
        [sys.executable, '-m', 'worm_ros.valve_controller', '--ros-args', '-p',
         'max_pressure_pa:=-5.0'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert 'max_pressure' in result.stderr


def test_limits_cannot_change_behind_the_controllers_back(ros, controller):
    node = controller[0]
    [result] = node.set_parameters([Parameter('max_pressure_pa', value=50000.0)])
    assert not result.successful
    assert node.get_parameter('max_pressure_pa').value == 12000.0


def test_reset_with_nothing_latched_says_so(ros, controller):
    reply = call(ros, '/worm/reset')
    assert reply.success and reply.message == 'nothing was latched here'


def test_status_carries_the_limit_in_force(ros, controller):
    _, _, status, _, _ = controller
    assert last(status).max_pressure == 12000.0


def test_destroy_node_publishes_the_vent_last(ros, controller):
    node, _, status, actuator, commands = controller
    send(commands, ValveCommand.INFLATE)
    ros.wait_for(lambda: last(actuator).pump_duty > 0.0, TIMEOUT_S, 'the pump on')
    ros.remove(node)
    ros.wait_for(lambda: last(actuator).pump_duty == 0.0, TIMEOUT_S, 'the final command')
    assert last(actuator).valve == ActuatorCommand.VALVE_VENT


@pytest.mark.parametrize('signum', [signal.SIGTERM, signal.SIGINT, signal.SIGHUP])
def test_a_signalled_controller_vents_before_it_exits(ros, signum):
    """A controller process stopped by a signal mid-inflation: its last /worm/actuator
    message, the one the twin keeps obeying, is pump off and vent, and every subscriber
    acknowledged it before the process ended."""
    ScriptedTwin(ros)
    actuator = ros.record(ActuatorCommand, '/worm/actuator')
    commands = ros.probe.create_publisher(ValveCommand, '/worm/valve_command', STATE_QOS)
    node = subprocess.Popen(
        [sys.executable, '-m', 'worm_ros.valve_controller', '--ros-args',
         '-p', 'commander:=/test_probe', '-p', 'command_timeout_s:=30.0'],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        ros.wait_for(lambda: ros.probe.count_subscribers('/worm/valve_command') > 0, TIMEOUT_S,
                     'the controller process to subscribe')
        for _ in range(50):
            commands.publish(ValveCommand(action=7))  # unknown: refused, logged once a second
        send(commands, ValveCommand.INFLATE)
        ros.wait_for(lambda: actuator and last(actuator).pump_duty == 1.0, TIMEOUT_S,
                     'the pump on')
        node.send_signal(signum)
        _, stderr = node.communicate(timeout=TIMEOUT_S)
    finally:
        node.kill()
        node.wait()
    assert node.returncode == 0, stderr
    ros.wait_for(lambda: last(actuator).pump_duty == 0.0, TIMEOUT_S, 'the final command')
    assert last(actuator).valve == ActuatorCommand.VALVE_VENT
    assert 1 <= stderr.count('unknown action 7') <= 2, stderr
    # Every reader acknowledged the vent before the process ended, so none can have lost it
    # (a sample lost on its first send is sent again only when a reader asks for it).
    assert 'not yet acknowledged' not in stderr, stderr
    assert PARTICIPANT_LEFT_RUNNING not in stderr, stderr  # its DDS participant ended first


def test_a_second_writer_is_refused_and_named(ros, controller):
    _, _, status, actuator, commands = controller
    send(commands, ValveCommand.INFLATE)
    ros.wait_for(lambda: last(status).pump_duty > 0.0, TIMEOUT_S, 'the pump on')
    intruder = ros.add(Node, node_name='intruder')
    rogue = intruder.create_publisher(ValveCommand, '/worm/valve_command', STATE_QOS)
    ros.wait_for(lambda: last(status).fault & PumpStatus.FAULT_COMMANDER, TIMEOUT_S,
                 'the commander fault')
    for _ in range(3):
        rogue.publish(ValveCommand(action=ValveCommand.INFLATE))
        send(commands, ValveCommand.INFLATE)
    seen = len(status)
    ros.wait_for(lambda: len(status) > seen + 10, TIMEOUT_S, 'more statuses')
    refused = status[seen:]
    assert all(s.pump_duty == 0.0 and s.valve == ActuatorCommand.VALVE_VENT for s in refused)
    assert all(s.fault & PumpStatus.FAULT_COMMANDER for s in refused)
    assert '/intruder' in last(status).fault_text
    ros.remove(intruder)
    ros.wait_for(lambda: not last(status).fault & PumpStatus.FAULT_COMMANDER, TIMEOUT_S,
                 'the intruder gone')
    assert last(status).pump_duty == 0.0            # nothing restarts by itself
    send(commands, ValveCommand.INFLATE)            # the commander's next command is obeyed
    ros.wait_for(lambda: last(status).pump_duty > 0.0, TIMEOUT_S, 'the pump on again')


def test_a_lost_commander_vents_before_the_watchdog(ros):
    ScriptedTwin(ros)
    ros.add(ValveControllerNode, parameter_overrides=[
        Parameter('command_timeout_s', value=60.0), Parameter('commander', value='/gait')])
    status = ros.record(PumpStatus, '/worm/pump_status')
    gait = ros.add(Node, node_name='gait')
    commands = gait.create_publisher(ValveCommand, '/worm/valve_command', STATE_QOS)
    ros.wait_for(lambda: gait.count_subscribers('/worm/valve_command') > 0, TIMEOUT_S,
                 'the controller to subscribe')
    commands.publish(ValveCommand(action=ValveCommand.INFLATE))
    ros.wait_for(lambda: status and last(status).pump_duty > 0.0, TIMEOUT_S, 'the pump on')
    ros.remove(gait)
    ros.wait_for(lambda: last(status).valve == ActuatorCommand.VALVE_VENT, TIMEOUT_S,
                 'the vent after the commander left')
    assert not last(status).fault & PumpStatus.FAULT_WATCHDOG


def test_unknown_fault_bits_are_named_by_value():
    from worm_ros.safety import fault_names
    assert fault_names(PumpStatus.FAULT_ESTOP | 0x100) == 'ESTOP|0x100'
    assert fault_names(0) == 'none'


def test_a_controller_that_was_itself_stalled_does_not_fault_on_readings_it_has_not_read(
        ros, controller):
    """The controller's executor is held for 1 s once (twice sim_state_timeout_s, as a loaded
    machine deschedules it) while the twin goes on publishing: the states wait in its queue,
    taken after its next control step, which must not call the twin lost."""
    import time
    node, _, status, _, _ = controller
    stall = node.create_timer(0.05, lambda: (stall.cancel(), time.sleep(1.0)))
    ros.wait_for(stall.is_canceled, TIMEOUT_S, 'the stall')
    resumed_at = len(status)
    ros.wait_for(lambda: len(status) > resumed_at + 50, TIMEOUT_S, '50 statuses after the stall')
    assert not any(s.fault & PumpStatus.FAULT_LINK for s in status[resumed_at:]), \
        [s.fault_text for s in status[resumed_at:] if s.fault]
