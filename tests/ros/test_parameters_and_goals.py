"""Bad parameters and bad goals are refused, with the offending name in the message."""
import pytest
from rclpy.action import ActionClient
from rclpy.parameter import Parameter
from worm_msgs.action import Crawl

from worm_sim.vocabulary import Action
from worm_ros.gait_manager import GaitManagerNode
from worm_ros.params import ParameterError
from worm_ros.sim_node import WormSimNode

pytestmark = pytest.mark.ros


@pytest.mark.parametrize('name, value, match', [
    ('tier', 'L9', 'tier'), ('scene', 'no_such_scene', 'scene'),
    ('real_time_factor', 0.0, 'real_time_factor'), ('step_period_s', 1.0, 'step_period_s'),
    ('scene_overrides', ['friction'], 'scene_overrides'),
    ('scene_overrides', ['no_such_effect.mass=1'], 'no_such_effect')])
def test_sim_node_refuses(ros, name, value, match):
    with pytest.raises(ParameterError, match=match):
        ros.add(WormSimNode, parameter_overrides=[Parameter(name, value=value)])


@pytest.mark.parametrize('overrides, match', [
    ({'target_pressure_pa': -1.0}, 'target_pressure_pa'),
    ({'vent_pressure_pa': 4000.0}, 'vent_pressure_pa'),
    ({'command_period_s': 0.0}, 'command_period'),
    ({'sensorless_settle_time_s': 8.0}, 'sensorless_settle_time_s: 8 s is not below elongated'),
    ({'sensorless_settle_time_s': 3.0, 'contracted_timeout_s': 2.0},
     'not below contracted_timeout_s')])
def test_gait_manager_refuses(ros, overrides, match):
    with pytest.raises(ParameterError, match=match):
        ros.add(GaitManagerNode, parameter_overrides=[
            Parameter(k, value=v) for k, v in overrides.items()])


def test_a_deprecated_parameter_name_is_still_read_with_a_warning(ros):
    """``step_period`` (the previous release's name) sets ``step_period_s``; giving both with
    different values is refused, naming both."""
    node = ros.add(WormSimNode, parameter_overrides=[Parameter('step_period', value=0.004)])
    assert node.get_parameter('step_period_s').value == 0.004
    with pytest.raises(ParameterError, match='step_period_s.*step_period'):
        ros.add(WormSimNode, parameter_overrides=[Parameter('step_period', value=0.004),
                                                  Parameter('step_period_s', value=0.002)])
    with pytest.raises(ParameterError, match='step_period'):
        ros.add(WormSimNode, parameter_overrides=[Parameter('step_period', value='fast')])


@pytest.mark.parametrize('goal', [Crawl.Goal(cycles=0), Crawl.Goal(cycles=1, pressure=-3.0),
                                  Crawl.Goal(cycles=1, pressure=200000.0),
                                  Crawl.Goal(cycles=1, pressure=10.0)])  # below the vent level
def test_bad_goals_are_rejected(ros, goal):
    ros.add(GaitManagerNode)
    client = ActionClient(ros.probe, Crawl, '/worm/crawl')
    ros.wait_for(client.server_is_ready, 20.0, 'the crawl action server')
    handle = ros.wait_future(ros.on_probe(client.send_goal_async, goal), 20.0, 'the goal response')
    assert not handle.accepted


@pytest.mark.parametrize('last, sent_at_exit', [(Action.DEFLATE, []),
                                                (Action.INFLATE, [Action.DEFLATE])])
def test_the_gait_manager_deflates_at_exit_only_as_a_change(ros, last, sent_at_exit):
    node = ros.add(GaitManagerNode)
    node._command(last)
    sent = []
    node._valve_pub.publish = lambda msg: sent.append(Action(msg.action))
    ros.remove(node)
    assert sent == sent_at_exit
