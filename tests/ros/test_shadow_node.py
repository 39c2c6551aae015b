"""The shadow twin as a node: its deviation messages, its /diagnostics levels under a leak the
plant develops mid-run, and the gait manager's crawl aborted on ERROR when it is configured to."""
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from worm_msgs.msg import ActuatorCommand, PumpStatus, ShadowDeviation

from worm_ros.qos import STATE_QOS
from worm_ros.shadow_node import ShadowNode
from worm_sim import Twin
from worm_sim.gait import GaitSequencer
from worm_sim.runner import gait_config
from worm_sim.vocabulary import Action, actuation

pytestmark = pytest.mark.ros
LEAK_AT_S = 2.5
#: the plant's clock starts here (a robot's stamps are not at 0)
START_S = 500.0


def _stamp(t_s: float):
    from builtin_interfaces.msg import Time
    ns = round((START_S + t_s) * 1e9)
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def _drive(ros, deviations, cycles=4, dt=0.01, stop=lambda: False):
    """A plant (a twin that develops a leak at LEAK_AT_S) under the gait, publishing what the
    valve controller would, in lockstep with the shadow's replies (no message is dropped)."""
    status_pub = ros.probe.create_publisher(PumpStatus, '/worm/pump_status', STATE_QOS)
    actuator_pub = ros.probe.create_publisher(ActuatorCommand, '/worm/actuator', STATE_QOS)
    ros.wait_for(lambda: status_pub.get_subscription_count() and actuator_pub.get_subscription_count(),
                 what='the shadow subscribing')
    plant = Twin('flat')
    cfg = gait_config(plant.scene)
    seq = GaitSequencer(cfg, cycles)
    s = plant.state
    step = seq.start(s.time_s, s.front_position_m, s.rear_position_m)
    first = True
    while not step.done and not stop():
        if s.time_s >= LEAK_AT_S:
            plant.plant.chamber.leak = 3e-9
        duty, valve = actuation(step.action, cfg.inflate_duty)
        cutoff = cfg.target_pressure_pa if step.action == Action.INFLATE else 0.0
        if not first:
            expected = len(deviations) + 1
            status = PumpStatus(pressure=s.pressure_pa, pump_duty=duty, valve=int(valve),
                                backend='serial', link_ok=True)
            status.header.stamp = _stamp(s.time_s)
            status_pub.publish(status)
            ros.wait_for(lambda: len(deviations) >= expected, what=f'deviation {expected}')
        command = ActuatorCommand(pump_duty=duty, valve=int(valve), pump_cutoff_pressure=cutoff)
        command.header.stamp = _stamp(s.time_s)
        actuator_pub.publish(command)
        first = False
        s = plant.step(dt, duty, valve, cutoff)
        step = seq.update(s.time_s, s.pressure_pa, s.elongation_m, s.front_position_m,
                          s.rear_position_m, plant.cutoff.reached)


def test_shadow_reports_the_leak_as_warn_then_error(ros):
    deviations = ros.record(ShadowDeviation, '/worm/shadow/deviation')
    diagnostics = ros.record(DiagnosticArray, '/diagnostics')
    # reorder_s 0: _drive waits for each reading's deviation before it sends the next message,
    # so nothing arrives out of order and nothing stamped later would release a held reading
    ros.add(ShadowNode, parameter_overrides=[Parameter('window_s', value=1.0),
                                             Parameter('reorder_s', value=0.0)])
    _drive(ros, deviations, stop=lambda: deviations and deviations[-1].level == ShadowDeviation.ERROR)
    levels = [d.level for d in deviations]
    times = [d.header.stamp.sec + 1e-9 * d.header.stamp.nanosec - START_S for d in deviations]
    assert {lv for lv, t in zip(levels, times) if t < LEAK_AT_S} == {ShadowDeviation.OK}
    first_warn, first_error = levels.index(ShadowDeviation.WARN), levels.index(ShadowDeviation.ERROR)
    assert times[first_warn] >= LEAK_AT_S and first_warn < first_error
    ok = [d for d, t in zip(deviations, times) if t < LEAK_AT_S]
    assert max(abs(d.deviation) for d in ok) < 1e-6 and max(d.predicted_pressure for d in ok) > 2900
    last = deviations[-1]
    assert last.deviation == pytest.approx(last.measured_pressure - last.predicted_pressure)
    assert last.rms_deviation >= 300.0 and last.window == 1.0 and last.horizon > LEAK_AT_S
    ros.wait_for(lambda: any(st.level == bytes([2]) for a in diagnostics for st in a.status),
                 what='an ERROR on /diagnostics')
    seen = [st.level[0] for a in diagnostics for st in a.status if 'shadow' in st.name]
    assert seen.index(1) < seen.index(2)            # WARN was reported before ERROR


def test_a_shadow_error_aborts_the_crawl_of_the_gait_manager(ros):
    """The whole loop (twin, valve controller, gait manager) with a shadow that expects a split
    bellow: the healthy chamber's pressure is far above its prediction, ERROR aborts the crawl of
    a gait manager set to ``abort_on_shadow_error``, and the valve controller vents."""
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient
    from worm_msgs.action import Crawl

    from worm_ros.gait_manager import GaitManagerNode
    from worm_ros.sim_node import WormSimNode
    from worm_ros.valve_controller import ValveControllerNode

    sim_time = [Parameter('use_sim_time', value=True)]
    deviations = ros.record(ShadowDeviation, '/worm/shadow/deviation')
    statuses = ros.record(PumpStatus, '/worm/pump_status')
    ros.add(WormSimNode, parameter_overrides=[Parameter('publish_clock', value=True),
                                              Parameter('real_time_factor', value=2.0)])
    ros.add(ValveControllerNode, parameter_overrides=sim_time)
    ros.add(GaitManagerNode, parameter_overrides=[
        *sim_time, Parameter('abort_on_shadow_error', value=True)])
    ros.add(ShadowNode, parameter_overrides=[Parameter('window_s', value=0.5),
        Parameter('scene_overrides', value=['pneumatics.leak_m3_per_s_pa=3e-9'])])
    client = ActionClient(ros.probe, Crawl, '/worm/crawl')
    ros.wait_for(client.server_is_ready, 20.0, 'the crawl action server')
    goal = ros.wait_future(ros.on_probe(client.send_goal_async,
                                        Crawl.Goal(cycles=5, pressure=3000.0)), 20.0,
                           'goal acceptance')
    assert goal.accepted
    result = ros.wait_future(ros.on_probe(goal.get_result_async), 120.0, 'the crawl result')
    assert result.status == GoalStatus.STATUS_ABORTED, result.result.message
    assert 'shadow twin ERROR' in result.result.message, result.result.message
    assert result.result.cycles_completed < 5
    assert any(d.level == ShadowDeviation.ERROR for d in deviations)
    assert min(d.deviation for d in deviations if d.level == ShadowDeviation.ERROR) > 0.0
    ros.wait_for(lambda: statuses and statuses[-1].valve == ActuatorCommand.VALVE_VENT,
                 what='the controller venting after the abort')
