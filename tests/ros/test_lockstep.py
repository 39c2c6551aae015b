"""``worm_bringup --lockstep``: the system on sim time, reproducible to the last digit and equal
to the offline runner, and the arguments lockstep and real hardware refuse."""
import json
import subprocess

import pytest
import yaml
from rclpy.event_handler import EventHandler
from rclpy.parameter import Parameter

from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock

from tests.ros.test_bringup import bringup, read_bag
from worm_ros import bringup as bringup_module
from worm_ros.bringup import LOCKSTEP_MARKER_PERIOD_S, ClockMeter, node_overrides, parse_args
from worm_ros.config import default_params_file
from worm_ros.gait_manager import GaitManagerNode
from worm_ros.recorder import RecorderNode
from worm_ros.sim_node import WormSimNode
from worm_ros.valve_controller import ValveControllerNode
from worm_sim import load_scene
from worm_sim.runner import learned_settle_time_s, run

pytestmark = pytest.mark.ros
CYCLES = 2


def lockstep_run(tmp_path, name: str) -> tuple[dict, dict]:
    """One lockstep crawl as fast as the messages go: its summary and its bag's messages."""
    done = subprocess.run(
        bringup(tmp_path, '--cycles', str(CYCLES), '--lockstep', '--real-time-factor', '0',
                '--run-name', name), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((tmp_path / name / 'summary.json').read_text())
    return summary, read_bag(tmp_path / name / 'bag')


def test_two_lockstep_runs_are_identical_and_equal_the_offline_runner(ros_domain, tmp_path):
    (first, first_bag), (second, second_bag) = (lockstep_run(tmp_path, 'one'),
                                                 lockstep_run(tmp_path, 'two'))
    assert first['settings']['lockstep'] is True
    assert [c['cycle'] for c in first['cycles']] == list(range(1, CYCLES + 1))
    assert first['cycles'] == second['cycles']  # every digit
    assert {t: len(m) for t, m in first_bag.items()} == \
        {t: len(m) for t, m in second_bag.items()}

    # Each answer is stamped with the sim time of the state it answers.
    states = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in first_bag['/worm/state']}
    answers = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in first_bag['/worm/valve_command']}
    assert answers <= states

    # Markers and transforms once per LOCKSTEP_MARKER_PERIOD_S of sim time (not every 0.04 s
    # as free-running), and still in every phase of the gait.
    def stamps_s(topic, header=lambda m: m.header):
        return [header(m).stamp.sec + 1e-9 * header(m).stamp.nanosec for m in first_bag[topic]]
    marker_s = stamps_s('/worm/markers', lambda m: m.markers[0].header)
    assert min(b - a for a, b in zip(marker_s, marker_s[1:])) >= LOCKSTEP_MARKER_PERIOD_S - 1e-9
    assert stamps_s('/tf', lambda m: m.transforms[0].header) == marker_s
    phase_starts_s = sorted(set(stamps_s('/worm/gait')))
    for start_s, end_s in zip(phase_starts_s, phase_starts_s[1:]):
        assert any(start_s <= t < end_s for t in marker_s), (start_s, end_s)

    # The offline runner with the twin's control step and the pump's own cut-off at the target.
    params = yaml.safe_load(default_params_file().read_text())
    step_s = params['/**/worm_sim_node']['ros__parameters']['step_period_s']
    offline = run(load_scene('flat'), 'L2', CYCLES, control_dt_s=step_s, plant_cutoff=True)
    for ros_cycle, offline_cycle in zip(first['cycles'], offline['cycles'], strict=True):
        assert ros_cycle['displacement_mm'] == pytest.approx(offline_cycle['displacement_mm'],
                                                             rel=1e-3)
        assert ros_cycle['peak_pressure_kpa'] == pytest.approx(3.0, rel=0.01)


class NoSubscriptions:
    def create_subscription(self, *args, **kwargs):
        return None


@pytest.mark.parametrize('start_sim_s', [None, 0.0])
def test_the_reached_factor_counts_from_the_goal_not_from_the_clock_before_it(monkeypatch,
                                                                                start_sim_s):
    """A lockstep twin's first /clock comes with its first state, seconds before the goal, and
    sim time stands still until the goal's first answer: the crawl's factor counts from the
    goal (at the newest /clock's sim time, or the one given: the first state's), not from
    that /clock's arrival (which gave 1.2x for a loop that ran at 4x)."""
    wall_s = [100.0]
    monkeypatch.setattr(bringup_module.time, 'monotonic', lambda: wall_s[0])
    meter = ClockMeter(NoSubscriptions())
    meter._on_clock(Clock())  # sim time 0, at the twin's start
    wall_s[0] = 103.0  # the goal, 3 s of start-up later
    meter.start(start_sim_s)
    wall_s[0] = 103.5
    meter._on_clock(Clock(clock=Time(sec=5)))
    meter.sample_now()
    assert meter.achieved == pytest.approx(10.0)


@pytest.mark.parametrize('argv, refused', [
    (['--cycles', '1', '--real-time-factor', '0'], '--real-time-factor'),
    (['--cycles', '1', '--lockstep', '--backend', 'serial'], '--lockstep'),
    (['--cycles', '1', '--backend', 'serial', '--real-time-factor', '5'], 'wall time'),
])
def test_bringup_refuses_what_lockstep_and_real_hardware_cannot_do(argv, refused, capsys):
    with pytest.raises(SystemExit) as stopped:
        parse_args(argv)
    assert stopped.value.code == 2
    assert refused in capsys.readouterr().err


def test_on_real_hardware_every_node_runs_on_wall_time_and_the_gait_on_a_learned_settle():
    overrides = node_overrides(parse_args(['--cycles', '1', '--backend', 'serial']), None)
    assert all('use_sim_time:=false' in overrides[node] for node in
               ('worm_valve_controller', 'worm_gait_manager', 'worm_recorder'))
    assert 'publish_clock:=false' in overrides['worm_sim_node']
    settle = [a for a in overrides['worm_gait_manager'] if a.startswith('sensorless_settle')]
    assert settle == [f'sensorless_settle_time_s:={learned_settle_time_s(load_scene("flat"))!r}']
    simulated = node_overrides(parse_args(['--cycles', '1']), None)
    assert not any(a.startswith('sensorless') for a in simulated['worm_gait_manager'])
    assert 'publish_clock:=true' in simulated['worm_sim_node']



@pytest.mark.parametrize('make_node', [WormSimNode, GaitManagerNode, ValveControllerNode,
                                       RecorderNode])
def test_in_lockstep_the_streams_have_no_qos_event_handlers(ros, tmp_path, make_node):
    """rclpy makes two QoS event handlers (incompatible QoS, incompatible type) per publisher
    and subscription, and its executor enters each on every wake. In lockstep the node's own
    streams have none; what remains is rclpy's own publishers', made before the node reads
    its parameters: the two of /parameter_events. Free-running nodes keep them all, and their
    warnings."""
    def event_handlers(lockstep: bool) -> int:
        overrides = [Parameter('lockstep', value=lockstep)]
        if make_node is RecorderNode:
            overrides.append(Parameter('output', value=str(tmp_path / str(lockstep) / 'bag')))
        node = ros.add(make_node, parameter_overrides=overrides)
        count = sum(isinstance(waitable, EventHandler) for waitable in node.waitables)
        ros.remove(node)
        return count
    assert event_handlers(True) == 2
    assert event_handlers(False) > 2
