"""The system as its users start it: worm_bringup and four node processes on their own domain."""
import json
import signal
import subprocess
import sys

import pytest
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rosbags.highlevel import AnyReader
from worm_msgs.action import Crawl
from worm_msgs.msg import GaitStatus, PumpStatus, ValveCommand, WormState

from tests.ros.crawl_checks import assert_anchoring_and_progress, assert_phase_sequence

pytestmark = pytest.mark.ros
CYCLES = 3
SUMMARY_KEYS = {'cycle', 'elongation_mm', 'displacement_mm', 'peak_pressure_kpa', 'duration_s'}


def bringup(tmp_path, *args, **popen):
    return [sys.executable, '-m', 'worm_ros.bringup', '--runs-dir', str(tmp_path),
            '--run-name', 'run', *args]


def test_bringup_crawls_prints_the_table_and_records_the_bag(ros, tmp_path):
    gait = ros.record(GaitStatus, '/worm/gait')
    states = ros.record(WormState, '/worm/state')
    done = subprocess.run(bringup(tmp_path, '--cycles', str(CYCLES), '--real-time-factor', '4'),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    table = [line.split() for line in done.stdout.splitlines()
             if line.strip() and line.split()[0].isdigit()]
    assert [int(row[0]) for row in table] == list(range(1, CYCLES + 1))
    assert_phase_sequence(list(gait), CYCLES)
    assert_anchoring_and_progress(list(states), list(gait), CYCLES)

    summary = json.loads((tmp_path / 'run' / 'summary.json').read_text())
    assert [c['cycle'] for c in summary['cycles']] == list(range(1, CYCLES + 1))
    assert all(set(c) == SUMMARY_KEYS for c in summary['cycles'])
    assert all(c['displacement_mm'] > 5.0 for c in summary['cycles'])
    assert summary['settings']['pressure_kpa'] == 3.0 and summary['result']['success']
    assert all(code == 0 for code in summary['node_exit_codes'].values())
    with AnyReader([tmp_path / 'run' / 'bag']) as reader:
        topics = {c.topic for c in reader.connections}
        cycle_reports = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(
            connections=[c for c in reader.connections if c.topic == '/worm/cycle'])]
    assert {'/worm/state', '/worm/pump_status', '/worm/gait', '/worm/cycle'} <= topics
    assert [r.cycle for r in cycle_reports] == list(range(1, CYCLES + 1))


def test_serving_bringup_gives_feedback_cancels_and_stops_on_sigint(ros, tmp_path):
    status = ros.record(PumpStatus, '/worm/pump_status')
    serving = subprocess.Popen(bringup(tmp_path, '--cycles', '0', '--real-time-factor', '2'),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        client = ActionClient(ros.probe, Crawl, '/worm/crawl')
        ros.wait_for(client.server_is_ready, 60.0, 'the crawl action server')
        feedback = []
        goal = ros.wait_future(client.send_goal_async(Crawl.Goal(cycles=5),
                                                      feedback_callback=feedback.append),
                               30.0, 'goal acceptance')
        assert goal.accepted
        ros.wait_for(lambda: any(f.feedback.phase == GaitStatus.ELONGATED for f in feedback),
                     60.0, 'feedback of the largest elongation')
        ros.wait_future(goal.cancel_goal_async(), 30.0, 'the cancel reply')
        result = ros.wait_future(goal.get_result_async(), 30.0, 'the cancelled result')
        assert result.status == GoalStatus.STATUS_CANCELED
        assert result.result.cycles_completed < 5
        ros.wait_for(lambda: status and status[-1].action == ValveCommand.DEFLATE, 30.0,
                     'the valve venting after the cancel')
    finally:
        serving.send_signal(signal.SIGINT)
        out, err = serving.communicate(timeout=20.0)
    assert serving.returncode == 0, err[-3000:]
    summary = json.loads((tmp_path / 'run' / 'summary.json').read_text())
    assert all(code == 0 for code in summary['node_exit_codes'].values()), summary
