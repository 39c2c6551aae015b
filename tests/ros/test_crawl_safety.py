"""The crawl is tied to the safety state: every way the plant stops ends the goal with a result
that names the cause, and nothing restarts the pump until a new goal."""
import pytest
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from std_srvs.srv import Trigger
from worm_msgs.action import Crawl
from worm_msgs.msg import (ActuatorCommand, GaitStatus, PumpStatus, ShadowDeviation, ValveCommand,
                           WormState)

from worm_ros.gait_manager import GaitManagerNode
from worm_ros.qos import CONTROL_QOS, STATE_QOS
from worm_ros.safety import GOAL_PRESSURE_MARGIN, check_goal_pressure_margin
from worm_ros.sim_node import WormSimNode
from worm_ros.valve_controller import ValveControllerNode

pytestmark = pytest.mark.ros
SIM_TIME = Parameter('use_sim_time', value=True)
FEEDBACK_TIMEOUT = Parameter('feedback_timeout_s', value=0.5)


class Crawler:
    """Twin, valve controller and gait manager in-process (each on its own executor thread),
    and an action client on the probe."""

    def __init__(self, ros, twin_clock: bool = True, controller_params=(),
                 manager_params=()) -> None:
        self.ros = ros
        self.status = ros.record(PumpStatus, '/worm/pump_status')
        self.gait = ros.record(GaitStatus, '/worm/gait')
        self.twin = ros.add(WormSimNode, parameter_overrides=[
            Parameter('publish_clock', value=twin_clock),
            Parameter('real_time_factor', value=2.0)])
        self.controller = ros.add(ValveControllerNode,
                                  parameter_overrides=[SIM_TIME, *controller_params])
        self.manager = ros.add(GaitManagerNode, parameter_overrides=[
            SIM_TIME, FEEDBACK_TIMEOUT, *manager_params])
        self.client = ActionClient(ros.probe, Crawl, '/worm/crawl')
        ros.wait_for(self.client.server_is_ready, what='the crawl action server')

    def start(self, cycles: int = 20, pressure: float = 3000.0):
        handle = self.ros.wait_future(self.ros.on_probe(
            self.client.send_goal_async, Crawl.Goal(cycles=cycles, pressure=pressure)),
            what='the goal response')
        return handle

    def wait_pumping(self) -> None:
        self.ros.wait_for(lambda: self.status and self.status[-1].pump_duty > 0.0,
                          what='the pump on')

    def result(self, handle):
        return self.ros.wait_future(self.ros.on_probe(handle.get_result_async), what='the result')

    def call(self, name: str) -> Trigger.Response:
        client = self.ros.probe.create_client(Trigger, name)
        self.ros.wait_for(client.service_is_ready, what=f'{name} to be ready')
        return self.ros.wait_future(client.call_async(Trigger.Request()), what=f'{name} reply')


def assert_aborted(result, *words: str) -> None:
    assert result.status == GoalStatus.STATUS_ABORTED, result.result.message
    assert not result.result.success
    for word in words:
        assert word in result.result.message, result.result.message


def test_estop_aborts_the_crawl_and_reset_restarts_nothing(ros):
    crawl = Crawler(ros)
    handle = crawl.start()
    assert handle.accepted
    crawl.wait_pumping()
    assert crawl.call('/worm/estop').success
    assert_aborted(crawl.result(handle), 'ESTOP', 'e-stop')
    assert crawl.call('/worm/reset').message == 'cleared: e-stop'
    seen = len(crawl.status)
    ros.wait_for(lambda: len(crawl.status) > seen + 100, what='100 statuses after the reset')
    assert all(s.pump_duty == 0.0 for s in crawl.status[seen:])
    assert crawl.gait[-1].phase == GaitStatus.IDLE
    again = crawl.start(cycles=1)                      # only a new goal moves the pump again
    assert again.accepted
    crawl.wait_pumping()
    assert crawl.result(again).status == GoalStatus.STATUS_SUCCEEDED


@pytest.mark.parametrize('abort', [True, False], ids=['abort_on_shadow_error', 'default'])
def test_a_shadow_error_aborts_the_crawl_when_asked(ros, abort):
    """The probe plays a shadow twin reporting ERROR once the pump runs: with
    ``abort_on_shadow_error`` the crawl aborts naming it and the valve vents; by default the
    shadow only reports, and a one-cycle crawl completes."""
    actuator = ros.record(ActuatorCommand, '/worm/actuator')
    crawl = Crawler(ros, manager_params=[Parameter('abort_on_shadow_error', value=abort)])
    shadow = ros.probe.create_publisher(ShadowDeviation, '/worm/shadow/deviation', STATE_QOS)
    handle = crawl.start(cycles=1)
    crawl.wait_pumping()
    error = ShadowDeviation(measured_pressure=2500.0, predicted_pressure=900.0, deviation=1600.0,
                            rms_deviation=700.0, window=2.0, level=ShadowDeviation.ERROR)
    timer = ros.probe.create_timer(0.05, lambda: shadow.publish(error))
    result = crawl.result(handle)
    ros.probe.destroy_timer(timer)
    if not abort:
        assert result.status == GoalStatus.STATUS_SUCCEEDED, result.result.message
        return
    assert_aborted(result, 'shadow twin ERROR', '700 Pa')
    ros.wait_for(lambda: actuator and actuator[-1].valve == ActuatorCommand.VALVE_VENT
                 and actuator[-1].pump_duty == 0.0, what='the valve venting after the abort')


def test_killed_twin_ends_the_crawl(ros):
    crawl = Crawler(ros)
    handle = crawl.start()
    crawl.wait_pumping()
    ros.remove(crawl.twin)
    assert_aborted(crawl.result(handle), 'twin')


def test_killed_controller_ends_the_crawl(ros):
    crawl = Crawler(ros)
    handle = crawl.start()
    crawl.wait_pumping()
    ros.remove(crawl.controller)
    assert_aborted(crawl.result(handle), '/worm/pump_status', 'valve controller')


def test_stopped_clock_ends_the_crawl(ros):
    """The probe is the /clock source; when it stops, the twin (on its own steady clock) and the
    controller go on, but the gait's sim-time phase logic would wait forever."""
    clock_pub = ros.probe.create_publisher(ClockMsg, '/clock', 10)
    sim_ns = [0]

    def tick() -> None:
        sim_ns[0] += 5_000_000
        clock_pub.publish(ClockMsg(clock=Time(nanoseconds=sim_ns[0]).to_msg()))
    timer = ros.probe.create_timer(0.005, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
    crawl = Crawler(ros, twin_clock=False)
    handle = crawl.start()
    crawl.wait_pumping()
    ros.probe.destroy_timer(timer)
    assert_aborted(crawl.result(handle), 'clock')


def test_a_goal_waits_for_the_link_to_come_up_before_its_first_command(ros):
    """The probe plays twin, clock and a controller whose board link is still coming up
    (FAULT_LINK only, as before the board's first telemetry). The accepted goal sends no
    INFLATE while the link is down, and crawls once the status is fault-free."""
    commands = ros.record(ValveCommand, '/worm/valve_command')
    status = PumpStatus(max_pressure=15000.0, fault=PumpStatus.FAULT_LINK, active=True,
                        fault_text='no telemetry from the board yet')
    state_pub = ros.probe.create_publisher(WormState, '/worm/state', CONTROL_QOS)
    status_pub = ros.probe.create_publisher(PumpStatus, '/worm/pump_status', CONTROL_QOS)
    clock_pub = ros.probe.create_publisher(ClockMsg, '/clock', 10)
    sim_ns, faulted_sent = [0], [0]

    def tick() -> None:
        sim_ns[0] += 10_000_000
        clock_pub.publish(ClockMsg(clock=Time(nanoseconds=sim_ns[0]).to_msg()))
        state_pub.publish(WormState(stable=True))
        status_pub.publish(status)
        faulted_sent[0] += bool(status.fault)
    ros.probe.create_timer(0.01, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
    ros.add(GaitManagerNode, parameter_overrides=[SIM_TIME])
    client = ActionClient(ros.probe, Crawl, '/worm/crawl')
    ros.wait_for(client.server_is_ready, what='the crawl action server')
    handle = ros.wait_future(ros.on_probe(client.send_goal_async,
                                          Crawl.Goal(cycles=1, pressure=3000.0)),
                             what='the goal response')
    assert handle.accepted
    sent_at_accept = faulted_sent[0]
    ros.wait_for(lambda: faulted_sent[0] >= sent_at_accept + 50, what='50 statuses link down')
    assert all(c.action != ValveCommand.INFLATE for c in commands), 'inflated, link down'
    status.fault, status.fault_text = 0, ''
    ros.wait_for(lambda: any(c.action == ValveCommand.INFLATE for c in commands),
                 what='the first INFLATE once the link is up')
    result = ros.on_probe(handle.get_result_async)
    assert not result.done() or result.result().status != GoalStatus.STATUS_ABORTED, \
        result.result().result.message


def test_goal_above_the_controllers_margin_is_rejected(ros):
    crawl = Crawler(ros, controller_params=[Parameter('max_pressure_pa', value=10000.0)])
    ros.wait_for(lambda: crawl.status, what='a pump status with the limit')
    assert crawl.status[-1].max_pressure == 10000.0
    refused = crawl.start(pressure=GOAL_PRESSURE_MARGIN * 10000.0 + 500.0)
    if refused.accepted:  # the gait manager had not yet heard the limit: it checks at the start
        assert_aborted(crawl.result(refused), 'max_pressure')
    assert all(s.pump_duty == 0.0 for s in crawl.status)
    allowed = crawl.start(cycles=1, pressure=GOAL_PRESSURE_MARGIN * 10000.0 - 500.0)
    assert allowed.accepted
    assert crawl.result(allowed).status == GoalStatus.STATUS_SUCCEEDED


def test_the_goal_margin_check_names_both_parameters():
    check_goal_pressure_margin(12000.0, 15000.0)
    with pytest.raises(ValueError, match='max_goal_pressure.*max_pressure'):
        check_goal_pressure_margin(12000.0, 12000.0)
