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
from worm_msgs.msg import GaitStatus, PumpStatus, ValveCommand

from tests.ros.crawl_checks import assert_anchoring_and_progress, assert_phase_sequence

pytestmark = pytest.mark.ros
CYCLES = 3
SUMMARY_KEYS = {'cycle', 'elongation_mm', 'displacement_mm', 'peak_pressure_kpa', 'duration_s',
                'backslip_extension_mm', 'backslip_contraction_mm'}


def bringup(tmp_path, *args, **popen):
    return [sys.executable, '-m', 'worm_ros.bringup', '--runs-dir', str(tmp_path),
            '--run-name', 'run', *args]


def read_bag(path):
    """Every message of the bag, deserialized, by topic, in bag order."""
    with AnyReader([path]) as reader:
        by_topic = {}
        for connection, _, raw in reader.messages():
            by_topic.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype))
    return by_topic


def test_bringup_crawls_prints_the_table_and_records_the_bag(ros_domain, tmp_path):
    done = subprocess.run(bringup(tmp_path, '--cycles', str(CYCLES), '--real-time-factor', '4'),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    table = [line.split() for line in done.stdout.splitlines()
             if line.strip() and line.split()[0].isdigit()]
    assert [int(row[0]) for row in table] == list(range(1, CYCLES + 1))

    summary = json.loads((tmp_path / 'run' / 'summary.json').read_text())
    assert [c['cycle'] for c in summary['cycles']] == list(range(1, CYCLES + 1))
    assert all(set(c) == SUMMARY_KEYS for c in summary['cycles'])
    assert [round(c['displacement_mm'], 3) for c in summary['cycles']] == \
        [float(row[2]) for row in table]
    assert summary['settings']['pressure_kpa'] == 3.0 and summary['result']['success']
    assert all(code == 0 for code in summary['node_exit_codes'].values())

    bag = read_bag(tmp_path / 'run' / 'bag')
    assert_phase_sequence(bag['/worm/gait'], CYCLES)
    assert_anchoring_and_progress(bag['/worm/state'], bag['/worm/gait'], CYCLES)
    assert [r.cycle for r in bag['/worm/cycle']] == list(range(1, CYCLES + 1))
    assert bag['/worm/pump_status'] and bag['/worm/actuator'] and bag['/worm/valve_command']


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
