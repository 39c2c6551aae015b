"""The system as its users start it: worm_bringup and four node processes on their own domain."""
import contextlib
import json
import os
import signal
import subprocess
import sys
import re
import time
import warnings
from pathlib import Path

import pytest
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rosbags.highlevel import AnyReader
from worm_msgs.action import Crawl
from worm_msgs.msg import ActuatorCommand, CycleReport, GaitStatus, PumpStatus, ValveCommand

from tests.children import alive, command_line, live_descendants, wait_gone
from tests.report.html_tables import PageContents
from tests.ros.crawl_checks import assert_anchoring_and_progress, assert_phase_sequence
from worm_ros import topics
from worm_ros.bag import WORM_TOPICS
from worm_ros.bringup import STAGE_GRACE_S, NodeProcesses, apply_discovery_range
from worm_ros.qos import RECORD_QOS, REPORT_QOS
from worm_ros.runtime import (DDS_PROFILE_ENVS, DISCOVERY_RANGE_ENV, PARTICIPANT_LEFT_RUNNING,
                              STACK_DUMP_SIGNAL, SUPERVISOR_PID_ENV, use_dds_profile)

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
    done = subprocess.run(bringup(tmp_path, '--cycles', str(CYCLES), '--real-time-factor', '4',
                                  '--report'),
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
    assert summary['interrupted'] is False and summary['reason'] == 'completed'
    # The twin paces itself on a timer, so it can fall short of the request but not exceed it.
    assert 0.0 < summary['achieved_real_time_factor'] <= 1.1 * 4.0
    assert all(code == 0 for code in summary['node_exit_codes'].values())

    bag = read_bag(tmp_path / 'run' / 'bag')
    assert_phase_sequence(bag['/worm/gait'], CYCLES)
    assert_anchoring_and_progress(bag['/worm/state'], bag['/worm/gait'], CYCLES)
    assert [r.cycle for r in bag['/worm/cycle']] == list(range(1, CYCLES + 1))
    assert bag['/worm/pump_status'] and bag['/worm/actuator'] and bag['/worm/valve_command']

    # --report: the run's report, its path printed last, with every cycle and no banner
    report = (tmp_path / 'run' / 'report.html').resolve()
    assert done.stdout.splitlines()[-1] == f'report: {report}'
    page = PageContents(report.read_text())
    assert page.banner == ''
    assert [row[0] for row in page.table('cycles')[1:]] == [*map(str, range(1, CYCLES + 1)),
                                                            'total']


def test_two_robots_in_namespaces_crawl_at_once_each_on_its_own_clock(ros_domain, tmp_path):
    """``--namespace r1`` and ``--namespace r2`` in one domain: each robot crawls, records only
    its own topics, and runs on its own twin's clock (/r1/clock, /r2/clock), so its sim time
    never jumps back (two twins on one /clock would interleave their times)."""
    # Two whole systems on this 2-core machine starve each other (each takes about 1.9 cores
    # at real-time factor 1): they run at a quarter of real time, and with steady-clock
    # watchdogs of 5 s, as this test is about names and clocks, not about timing.
    patient = ['--real-time-factor', '0.25',
               '--node-arg', 'worm_gait_manager:feedback_timeout_s:=5.0',
               '--node-arg', 'worm_valve_controller:command_timeout_s:=5.0',
               '--node-arg', 'worm_valve_controller:sim_state_timeout_s:=5.0',
               '--node-arg', 'worm_sim_node:actuator_timeout_s:=5.0']
    runs = {}
    for name in ('r1', 'r2'):
        runs[name] = subprocess.Popen(
            bringup(tmp_path, '--cycles', '2', '--namespace', name, '--run-name', name,
                    *patient),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    outputs = {name: run.communicate(timeout=300) for name, run in runs.items()}
    for name, run in runs.items():
        assert run.returncode == 0, outputs[name][1][-3000:]
    for name in runs:
        summary = json.loads((tmp_path / name / 'summary.json').read_text())
        assert summary['settings']['namespace'] == f'/{name}'
        assert [c['cycle'] for c in summary['cycles']] == [1, 2]
        assert all(c['displacement_mm'] > 1.0 for c in summary['cycles']), summary['cycles']
        bag = read_bag(tmp_path / name / 'bag')
        published = set(WORM_TOPICS) - {topics.SHADOW_DEVIATION}  # no shadow beside a twin
        assert set(bag) == {f'/{name}/{topic}' for topic in published}, set(bag)
        stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
                  for m in bag[f'/{name}/worm/state']]
        assert all(b >= a for a, b in zip(stamps, stamps[1:])), 'sim time went back'
        assert_phase_sequence(bag[f'/{name}/worm/gait'], 2)


def test_a_failed_configure_of_the_controller_is_reported_and_stops_the_run(ros_domain, tmp_path):
    """Bringup drives the controller's lifecycle: with no board on the port, configure fails
    (no handshake within configure_timeout_s), bringup says which transition failed, the
    controller's log says why, and every node is stopped."""
    port = tmp_path / 'no-board'
    done = subprocess.run(bringup(
        tmp_path, '--cycles', '1', '--backend', 'serial',
        '--node-arg', f'worm_valve_controller:serial_port:={port}',
        '--node-arg', 'worm_valve_controller:configure_timeout_s:=1.0'),
        capture_output=True, text=True, timeout=120)
    assert done.returncode == 1, done.stderr[-3000:]
    assert 'worm_valve_controller: the configure transition failed' in done.stderr
    assert f'no handshake with the pump driver on {port}' in done.stderr
    summary = json.loads((tmp_path / 'run' / 'summary.json').read_text())
    assert 'configure' in summary['reason'] and summary['cycles'] == []
    assert all(code == 0 for code in summary['node_exit_codes'].values()), summary


def test_a_bad_namespace_is_refused_by_name(tmp_path):
    done = subprocess.run(bringup(tmp_path, '--cycles', '1', '--namespace', '2robots'),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and '--namespace' in done.stderr, done.stderr
    assert not (tmp_path / 'run').exists()


#: bringup's log of a node it killed at its stop, and where that node's main thread was
KILLED_NODE = re.compile(r"worm_bringup: (\S+) did not stop in time, killing it; its threads were "
                         r"at:.*?Current thread [^\n]*\n\s*File \"([^\"]+)\"", re.S)


def killed_inside_rclpy(killed: list[str], log: str) -> bool:
    """Whether every node bringup killed at its stop (``killed``, at least one) was, by the
    stacks in bringup's ``log``, inside rclpy's C extension: a Fast DDS call (a write, the
    node's destruction) that blocked past the stage's grace, which no code of ours can end."""
    where = dict(KILLED_NODE.findall(log))
    return bool(killed) and all(f'{os.sep}rclpy{os.sep}' in where.get(name, '') for name in killed)


def retry_for_rclpy(killed: list[str], log: str) -> bool:
    """Whether to run a stop test once more: only for ``killed_inside_rclpy``, and said as a
    warning in the test report. (The issue allows one logged retry for what we cannot control.)
    The known cause, the controller's participant left running into its exit, is fixed; a
    process killed, or ended by its teardown backstop on a loaded machine, still dies with its
    participant running and may leave a shared-memory lock held (README, test reliability)."""
    if not killed_inside_rclpy(killed, log):
        return False
    warnings.warn(f'retrying once: bringup killed {", ".join(killed)} at its stop while inside '
                  f'rclpy (Fast DDS blocked past the grace):\n{log[-3000:]}', stacklevel=2)
    return True


def test_only_a_node_killed_inside_rclpy_earns_a_retry():
    def killed(name: str, frame: str) -> str:
        return (f'worm_bringup: {name} did not stop in time, killing it; its threads were at:\n'
                'Thread 0x1 (most recent call first):\n  File "/x/threading.py", line 1 in wait\n'
                f'\nCurrent thread 0x2 (most recent call first):\n  File "{frame}", line 9 in f\n')
    in_rclpy, in_ours = '/venv/site-packages/rclpy/node.py', '/repo/worm_ros/sim_node.py'
    log = killed('worm_sim_node', in_rclpy) + killed('worm_gait_manager', in_ours)
    assert killed_inside_rclpy(['worm_sim_node'], log)
    assert not killed_inside_rclpy(['worm_sim_node', 'worm_gait_manager'], log)
    assert not killed_inside_rclpy(['worm_recorder'], log)  # no stacks: not known to be rclpy
    assert not killed_inside_rclpy([], log)


def serve_cancel_and_stop(ros, tmp_path) -> tuple[dict, str]:
    """A serving bringup takes a goal, gives feedback, is cancelled and stopped by SIGINT;
    its summary and bringup's log from the stop on."""
    tmp_path.mkdir()
    status = ros.record(PumpStatus, '/worm/pump_status')
    serving = subprocess.Popen(bringup(tmp_path, '--cycles', '0', '--real-time-factor', '2'),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    failure = None
    try:
        client = ActionClient(ros.probe, Crawl, '/worm/crawl')
        ros.wait_for(client.server_is_ready, 60.0, 'the crawl action server')
        ros.wait_discovered_by('worm_gait_manager')
        feedback = []
        goal = ros.wait_future(ros.on_probe(client.send_goal_async, Crawl.Goal(cycles=5),
                                            feedback_callback=feedback.append),
                               30.0, 'goal acceptance')
        assert goal.accepted
        ros.wait_for(lambda: any(f.feedback.phase == GaitStatus.ELONGATED for f in feedback),
                     60.0, 'feedback of the largest elongation')
        ros.wait_future(ros.on_probe(goal.cancel_goal_async), 30.0, 'the cancel reply')
        result = ros.wait_future(ros.on_probe(goal.get_result_async), 30.0, 'the cancelled result')
        assert result.status == GoalStatus.STATUS_CANCELED
        assert result.result.cycles_completed < 5
        ros.wait_for(lambda: status and status[-1].action == ValveCommand.DEFLATE, 30.0,
                     'the valve venting after the cancel')
    except Exception as error:  # what the nodes said is the clue: keep it with the failure
        failure = error
    finally:
        serving.send_signal(signal.SIGINT)
        out, err = serving.communicate(timeout=20.0)
    if failure is not None:
        raise AssertionError(f'{failure}\nbringup said:\n{err[-4000:]}') from failure
    assert serving.returncode == 0, err[-3000:]
    summary = json.loads((tmp_path / 'run' / 'summary.json').read_text())
    return summary, err[err.rfind('\n', 0, err.find('stopping the nodes')) + 1:]


def test_serving_bringup_gives_feedback_cancels_and_stops_on_sigint(ros, tmp_path):
    summary, stop_log = serve_cancel_and_stop(ros, tmp_path / 'run-1')
    if retry_for_rclpy(summary['nodes_killed'], stop_log):
        summary, stop_log = serve_cancel_and_stop(ros, tmp_path / 'run-2')
    assert all(code == 0 for code in summary['node_exit_codes'].values()), \
        (summary['node_exit_codes'], stop_log)  # which node, and bringup's log of its stop


#: How bringup is stopped: the signals sent, and whether it may still write its summary.
STOPS = {
    'SIGINT': [signal.SIGINT],
    'SIGTERM': [signal.SIGTERM],
    'SIGHUP': [signal.SIGHUP],
    'double SIGINT': [signal.SIGINT, signal.SIGINT],
    'SIGINT inherited as ignored': [signal.SIGINT],
    'SIGKILL': [signal.SIGKILL],
}
STOP_DEADLINE_S = 5.0  # every node gone after a stop signal to bringup, or after its death
REPO = Path(__file__).resolve().parents[2]


def is_vent(msg: ActuatorCommand) -> bool:
    return msg.pump_duty == 0.0 and msg.valve == ActuatorCommand.VALVE_VENT


def node_processes(bringup_pid: int) -> dict[str, int]:
    """Node name -> pid of bringup's children, from /proc."""
    found = {}
    for pid in live_descendants(bringup_pid):
        name = next((n for n, module in NodeProcesses.MODULES.items()
                     if f'-m {module} ' in command_line(pid)), None)
        if name:
            found[name] = pid
    return found


def proc_state(pid: int) -> str:
    """A process's scheduler state and the kernel function it sleeps in, from /proc."""
    try:
        state = Path(f'/proc/{pid}/status').read_text().split('State:')[1].split()[0]
        return f'state {state}, in {Path(f"/proc/{pid}/wchan").read_text() or "?"}'
    except (OSError, IndexError):
        return 'gone while looked at'


def environment(pid: int) -> dict[str, str]:
    raw = Path(f'/proc/{pid}/environ').read_bytes()
    return dict(item.split('=', 1) for item in raw.decode().split('\0') if '=' in item)


class StoppedRun:
    """A bringup that crawled one cycle and inflates again, then stopped by ``signals``
    (after a whole cycle, so every node, the recorder too, is matched with every other)."""

    def __init__(self, ros, tmp_path, signals, *, wrap=(), second_after_vent=False,
                 mode=('--real-time-factor', '4')) -> None:
        self.actuator = []  # (probe's steady clock s, message)
        ros.probe.create_subscription(ActuatorCommand, '/worm/actuator',
                                      lambda msg: self.actuator.append((time.monotonic(), msg)),
                                      RECORD_QOS)
        cycles = ros.record(CycleReport, '/worm/cycle', REPORT_QOS)
        self.run_dir = tmp_path / 'run'
        self.log = tmp_path / 'bringup.log'
        with open(self.log, 'w') as log:
            self.process = subprocess.Popen(
                [*wrap, *bringup(tmp_path, '--cycles', '1000', *mode)],
                stdout=log, stderr=subprocess.STDOUT)
        self.nodes = {}
        try:
            ros.wait_for(lambda: cycles or self.process.poll() is not None, 60.0,
                         'the first cycle')
            assert cycles, f'bringup exited ({self.process.returncode}): {self.log_tail()}'
            ros.wait_for(lambda: self.actuator and self.actuator[-1][1].pump_duty > 0.0, 30.0,
                         'the pump inflating during the crawl')
            self.nodes = node_processes(self.process.pid)
            # the shadow twin runs beside real hardware only
            assert set(self.nodes) == set(NodeProcesses.MODULES) - {'worm_shadow'}, self.nodes
            self.environments = {name: environment(pid) for name, pid in self.nodes.items()}
            self.stopped_s = time.monotonic()
            if second_after_vent:  # the second Ctrl-C comes while the first stop is under way
                self.process.send_signal(signals[0])
                assert not wait_gone({self.nodes['worm_valve_controller']}, STOP_DEADLINE_S)
                self.process.send_signal(signals[1])
            else:
                for signum in signals:
                    self.process.send_signal(signum)
            left = wait_gone(set(self.nodes.values()), STOP_DEADLINE_S)
            self.gone_s = time.monotonic() - self.stopped_s
            assert not left, self.describe_left(left)
            self.process.wait(timeout=STOP_DEADLINE_S)
            # the probe takes what DDS delivered on its own thread, after the nodes are gone
            ros.wait_for(lambda: self.actuator and is_vent(self.actuator[-1][1]), 10.0,
                         'the last /worm/actuator to be the vent')
        except AssertionError as error:
            raise AssertionError(f'{error}\nbringup log: {self.log_tail()}') from None
        finally:
            for pid in alive(set(self.nodes.values()) | {self.process.pid}):
                os.kill(pid, signal.SIGKILL)
            self.process.wait()

    def describe_left(self, left: set[int]) -> str:
        """What each node still alive at the deadline was doing, and whether it ended later."""
        where = {pid: proc_state(pid) for pid in left}
        for pid in alive(left):
            os.kill(pid, STACK_DUMP_SIGNAL)  # its threads' stacks go to the bringup log
        late = wait_gone(left, STOP_DEADLINE_S)
        return f'still running {STOP_DEADLINE_S} s after the stop: ' + ', '.join(
            f'{name} ({where[pid]}; '
            + (f'still running {STOP_DEADLINE_S} s later)' if pid in late else 'ended later)')
            for name, pid in self.nodes.items() if pid in left)

    def log_tail(self, lines: int = 80) -> str:
        return '\n'.join(self.log.read_text(errors='replace').splitlines()[-lines:])

    def vent_s(self) -> float:
        """s from the stop to the first of the final run of pump-off-and-vent messages."""
        assert self.actuator and is_vent(self.actuator[-1][1]), \
            f'last /worm/actuator: {self.actuator[-1][1] if self.actuator else None}'
        last_on = max(i for i, (_, msg) in enumerate(self.actuator) if not is_vent(msg))
        return self.actuator[last_on + 1][0] - self.stopped_s

    def summary(self) -> dict:
        return json.loads((self.run_dir / 'summary.json').read_text())


@pytest.mark.parametrize('stop', list(STOPS))
def test_every_stop_of_bringup_vents_and_leaves_no_node(ros, tmp_path, monkeypatch, stop):
    """Stopped mid-inflation, bringup vents first and takes every node with it, in time; a
    killed bringup's nodes stop on their own. Prints the seconds from the signal to the vent
    and to the last node gone (``pytest -rP`` shows them)."""
    monkeypatch.delenv(DISCOVERY_RANGE_ENV)  # bringup must limit discovery by itself
    signals = STOPS[stop]

    def stopped(folder: Path) -> StoppedRun:
        folder.mkdir()
        return StoppedRun(ros, folder, signals, second_after_vent=len(signals) > 1,
                          wrap=['sh', '-c', 'trap "" INT; exec "$0" "$@"']  # a script's
                          if stop == 'SIGINT inherited as ignored' else [])  # background
    run = stopped(tmp_path / 'run-1')
    if signals[0] != signal.SIGKILL and \
            retry_for_rclpy(run.summary()['nodes_killed'], run.log.read_text()):
        run = stopped(tmp_path / 'run-2')
    for env in run.environments.values():
        assert env[SUPERVISOR_PID_ENV] == str(run.process.pid)
        assert env[DISCOVERY_RANGE_ENV] == 'LOCALHOST'
    print(f'{stop}: vent {run.vent_s():.3f} s, every node gone {run.gone_s:.3f} s after the '
          'signal')
    if signals[0] == signal.SIGKILL:
        assert run.process.returncode == -signal.SIGKILL
        assert not (run.run_dir / 'summary.json').exists()
    else:
        assert run.process.returncode == 128 + signals[0], run.log.read_text()
        summary = run.summary()
        assert summary['interrupted'] is True
        assert summary['reason'] == signals[0].name
        assert summary['signals'] == [s.name for s in signals]
        assert summary['achieved_real_time_factor'] > 0.0
        assert summary['nodes_killed'] == [], run.log.read_text()  # with the killed one's stacks
        assert summary['bag_repair'] is None
        # Every node ended its DDS participant before its process ended (the controller's
        # ran on into its exit, and left a shared-memory lock held that stalled the twin).
        assert PARTICIPANT_LEFT_RUNNING not in run.log.read_text(), run.log.read_text()
    bag = read_bag(run.run_dir / 'bag')
    if signals[0] != signal.SIGKILL:  # stopped in order: the bag closed after the vent
        assert is_vent(bag['/worm/actuator'][-1])


@pytest.mark.parametrize('stop', ['SIGINT', 'SIGKILL'])
def test_a_lockstep_bringup_stops_as_free_running_does(ros, tmp_path, stop):
    """In lockstep the recorder spins on the events executor (worm_ros.runtime.make_executor):
    stopped by bringup, or by bringup's death, it still drains and closes its bag after the
    controller's vent, and every node is gone in time."""
    signals = STOPS[stop]
    run = StoppedRun(ros, tmp_path, signals, mode=('--lockstep', '--real-time-factor', '0'))
    print(f'lockstep, {stop}: vent {run.vent_s():.3f} s, every node gone {run.gone_s:.3f} s')
    if signals[0] != signal.SIGKILL:
        assert run.process.returncode == 128 + signals[0], run.log_tail()
        summary = run.summary()
        assert summary['settings']['lockstep'] is True
        assert summary['nodes_killed'] == [], run.log_tail()
        assert summary['bag_repair'] is None
    bag = read_bag(run.run_dir / 'bag')  # closed by the recorder itself: no repair needed
    assert bag['/worm/state']
    if signals[0] != signal.SIGKILL:  # stopped in order: the bag closed after the vent
        assert is_vent(bag['/worm/actuator'][-1])


def test_a_third_signal_kills_all_but_the_controller_and_the_bag_is_repaired(ros, tmp_path):
    """Three signals at once: the controller still gets its grace and vents; the later stages
    are killed at once, so the recorder dies without closing its bag, which bringup repairs
    before it writes the summary."""
    signals = [signal.SIGHUP, signal.SIGINT, signal.SIGTERM]
    run = StoppedRun(ros, tmp_path, signals)
    print(f'three signals: vent {run.vent_s():.3f} s, every node gone {run.gone_s:.3f} s')
    summary = run.summary()
    # Sent one after the other, they may be pending together, and then Python runs their
    # handlers in its own order: a fresh clone's make test recorded SIGINT, SIGTERM, SIGHUP.
    assert summary['interrupted'] is True
    assert sorted(summary['signals']) == sorted(s.name for s in signals), summary['signals']
    assert summary['node_exit_codes']['worm_valve_controller'] == 0
    assert summary['node_exit_codes']['worm_recorder'] == -signal.SIGKILL
    assert 'worm_recorder' in summary['nodes_killed']
    assert ': repaired (' in summary['bag_repair'], summary['bag_repair']
    bag = read_bag(run.run_dir / 'bag')
    assert bag['/worm/actuator'] and bag['/worm/state']


@contextlib.contextmanager
def started_controller():
    """A valve controller run by hand (sim backend), once it has logged its start; killed
    after the block whatever happened. Yields the process and its stderr lines."""
    node = subprocess.Popen([sys.executable, '-m', 'worm_ros.valve_controller'],
                            stderr=subprocess.PIPE, text=True)
    try:
        lines = iter(node.stderr.readline, '')
        assert any('backend sim' in line for line in lines), 'the controller never started'
        yield node, lines
    finally:
        node.kill()
        node.wait()


#: A node whose teardown blocks in C with the GIL held (ctypes.PyDLL keeps it, as a call into
#: rclpy's extension that waits on Fast DDS does), for longer than any grace.
GIL_HOLDING_NODE = """
import ctypes, sys
from rclpy.node import Node
from worm_ros.runtime import run_node

class Stuck(Node):
    def __init__(self, **kwargs):
        super().__init__('stuck_teardown', **kwargs)
        print('started', file=sys.stderr, flush=True)

    def destroy_node(self):
        ctypes.PyDLL(None).sleep(30)

run_node(Stuck)
"""


def test_a_teardown_that_holds_the_gil_still_ends_within_the_grace(ros_domain):
    """The node's own budget timer is a Python thread and cannot run while the GIL is held; a
    soak's twin hung so in rclpy's destroy_service and was killed by bringup."""
    node = subprocess.Popen([sys.executable, "-c", GIL_HOLDING_NODE], cwd=REPO,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert node.stderr.readline().strip() == 'started'
        stopped = time.monotonic()
        node.send_signal(signal.SIGINT)
        code = node.wait(timeout=STOP_DEADLINE_S)
        took_s = time.monotonic() - stopped
    finally:
        node.kill()
        node.wait()
    assert code == 1 and took_s < STAGE_GRACE_S, (code, took_s)
    assert 'destroy_node' in node.stderr.read()     # the stacks at the backstop


def test_a_node_dumps_its_threads_stacks_on_sigusr1_and_goes_on(ros_domain):
    """What an operator (or the stop tests above) does with a node that seems stuck."""
    with started_controller() as (node, lines):
        node.send_signal(STACK_DUMP_SIGNAL)
        dump = []
        for line in lines:
            dump.append(line)
            if '_spin_node' in line:
                break
        assert any('Thread 0x' in line or 'Current thread' in line for line in dump), dump
        assert node.poll() is None, 'the dump stopped the node'
        node.send_signal(signal.SIGTERM)
        assert node.wait(timeout=STOP_DEADLINE_S) == 0


def test_a_burst_of_stop_signals_still_stops_a_node(ros_domain):
    """Signals that interrupt the stop handler itself (a killed bringup's parent-death SIGTERM
    beside an operator's Ctrl-C, a supervisor's repeated SIGTERM) must not deadlock it: a
    handler that took a lock hung the twin in a futex wait, so its pump ran on."""
    for _ in range(3):
        with started_controller() as (node, _lines):
            for _ in range(200):
                node.send_signal(signal.SIGTERM)
            assert node.wait(timeout=STOP_DEADLINE_S) == 0


def test_discovery_stays_on_this_host_unless_opened(monkeypatch):
    monkeypatch.delenv(DISCOVERY_RANGE_ENV)
    assert apply_discovery_range(None) == 'LOCALHOST'
    monkeypatch.setenv(DISCOVERY_RANGE_ENV, 'SUBNET')
    assert apply_discovery_range(None) == 'SUBNET'  # the environment's choice is kept
    monkeypatch.delenv(DISCOVERY_RANGE_ENV)
    assert apply_discovery_range('subnet') == os.environ[DISCOVERY_RANGE_ENV] == 'SUBNET'


def test_every_process_loads_the_worms_dds_profile_unless_told_another(monkeypatch, tmp_path):
    def forget_profiles():
        for name in DDS_PROFILE_ENVS:
            monkeypatch.delenv(name, raising=False)
    forget_profiles()
    ours = use_dds_profile()
    assert os.environ[DDS_PROFILE_ENVS[0]] == ours
    assert '<heartbeatPeriod>' in Path(ours).read_text()
    for name in DDS_PROFILE_ENVS:  # a user's own profile, by either name, is kept
        forget_profiles()
        monkeypatch.setenv(name, str(tmp_path / 'mine.xml'))
        assert use_dds_profile() == str(tmp_path / 'mine.xml')


def test_the_worms_data_goes_over_udp_not_shared_memory(ros):
    """No process of the worm opens a Fast DDS shared-memory port (``config/fastdds.xml``): a
    port's lock left held by a process that died inside it costs every send to it 1 s."""
    status = ros.record(PumpStatus, topics.PUMP_STATUS)
    with started_controller() as (node, _lines):
        ros.wait_for(lambda: len(status) >= 3, 30.0, 'the controller\'s pump status')
        ports = {pid: [line.split()[-1] for line in Path(f'/proc/{pid}/maps').read_text()
                       .splitlines() if '/dev/shm/fastrtps_port' in line]
                 for pid in (node.pid, os.getpid())}
    assert ports == {node.pid: [], os.getpid(): []}


@pytest.mark.parametrize('extra', [
    ['--params-file', 'PARAMS'],
    ['--node-arg', 'worm_valve_controller:max_pressure:=10000.0'],
])
def test_a_goal_limit_the_controller_would_trip_is_refused_at_start(tmp_path, extra):
    params = tmp_path / 'worm.yaml'
    params.write_text('worm_valve_controller:\n  ros__parameters:\n    max_pressure: 12000.0\n'
                      'worm_gait_manager:\n  ros__parameters:\n    max_goal_pressure: 12000.0\n')
    done = subprocess.run(bringup(tmp_path, '--cycles', '1',
                                  *[str(params) if a == 'PARAMS' else a for a in extra]),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert 'max_goal_pressure' in done.stderr and 'max_pressure' in done.stderr
    assert not (tmp_path / 'run').exists()                 # nothing was started
