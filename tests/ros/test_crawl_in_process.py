"""The whole loop in one process on one executor: twin, valve controller, gait manager."""
import pytest
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.parameter import Parameter
from worm_msgs.action import Crawl
from worm_msgs.msg import GaitStatus, WormState

from tests.ros.crawl_checks import assert_anchoring_and_progress, assert_phase_sequence
from worm_ros.gait_manager import GaitManagerNode
from worm_ros.sim_node import WormSimNode
from worm_ros.valve_controller import ValveControllerNode

pytestmark = pytest.mark.ros
CYCLES = 2
SIM_TIME = [Parameter('use_sim_time', value=True)]


def test_two_cycles_on_executors(ros):
    gait = ros.record(GaitStatus, '/worm/gait')
    states = ros.record(WormState, '/worm/state')
    ros.add(WormSimNode, parameter_overrides=[Parameter('publish_clock', value=True),
                                              Parameter('real_time_factor', value=2.0)])
    ros.add(ValveControllerNode, parameter_overrides=SIM_TIME)
    ros.add(GaitManagerNode, parameter_overrides=SIM_TIME)
    client = ActionClient(ros.probe, Crawl, '/worm/crawl')
    ros.wait_for(client.server_is_ready, 20.0, 'the crawl action server')
    feedback = []
    goal = ros.wait_future(ros.on_probe(
        client.send_goal_async, Crawl.Goal(cycles=CYCLES, pressure=3000.0),
        feedback_callback=feedback.append), 20.0, 'goal acceptance')
    assert goal.accepted
    result = ros.wait_future(ros.on_probe(goal.get_result_async), 120.0, 'the crawl result')
    assert result.status == GoalStatus.STATUS_SUCCEEDED, result.result.message
    assert result.result.cycles_completed == CYCLES
    assert result.result.distance > 0.5 * CYCLES * 9.55e-3
    assert_phase_sequence(list(gait), CYCLES)
    assert_anchoring_and_progress(list(states), list(gait), CYCLES)
    phases = [f.feedback.phase for f in feedback]
    assert GaitStatus.ELONGATED in phases and GaitStatus.CONTRACTED in phases
    assert feedback[-1].feedback.cycle == CYCLES - 1 or feedback[-1].feedback.cycle == CYCLES
