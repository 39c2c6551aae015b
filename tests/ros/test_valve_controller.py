"""Topic-level tests of worm_valve_controller on the sim backend, with a scripted twin."""
import subprocess
import sys

import pytest
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger
from worm_msgs.msg import ActuatorCommand, PumpStatus, ValveCommand, WormState

from worm_ros.params import ParameterError
from worm_ros.qos import STATE_QOS
from worm_ros.valve_controller import ValveControllerNode

pytestmark = pytest.mark.ros
TIMEOUT_S = 30.0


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
        Parameter('command_timeout', value=0.3), Parameter('max_pressure', value=12000.0),
        Parameter('inflate_duty', value=0.6)])
    status = ros.record(PumpStatus, '/worm/pump_status')
    actuator = ros.record(ActuatorCommand, '/worm/actuator')
    commands = ros.probe.create_publisher(ValveCommand, '/worm/valve_command', STATE_QOS)
    ros.wait_for(lambda: ros.probe.count_subscribers('/worm/valve_command') > 0, TIMEOUT_S,
                 'the controller to subscribe')
    ros.wait_for(lambda: status and status[-1].link_ok, TIMEOUT_S, 'a fresh twin reading')
    return node, twin, status, actuator, commands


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
    assert call(ros, '/worm/reset').message == 'e-stop cleared'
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
         'max_pressure:=-5.0'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert 'max_pressure' in result.stderr


def test_limits_cannot_change_behind_the_controllers_back(ros, controller):
    node = controller[0]
    [result] = node.set_parameters([Parameter('max_pressure', value=50000.0)])
    assert not result.successful
    assert node.get_parameter('max_pressure').value == 12000.0
