"""worm_bringup: start the twin, the valve controller, the gait manager and the recorder (with
``--backend serial`` also the shadow twin, ``worm_shadow``, which watches the board's pressure),
crawl N cycles through the ``/worm/crawl`` action, print a per-cycle table, stop cleanly;
with ``--report``, write the run's report (``worm_ros.report``) and print its path.

Each node runs as its own process (as a launch file would start them), all on sim time from the
twin's ``/clock``. The run folder ``runs/<run>/`` receives the bag (``bag/``) and
``summary.json``. With ``--cycles 0`` the system keeps serving the action until stopped.

Stopping: SIGINT (Ctrl-C, also when the shell started bringup with SIGINT ignored), SIGTERM and
SIGHUP stop every node in a fixed order: the valve controller first (it vents on exit), then the
gait manager and the twin, then the recorder (so the bag is closed last and holds the vent),
each given ``STAGE_GRACE_S`` before it is killed; then ``summary.json`` is written with
``"interrupted": true`` and the signal as ``"reason"``. A second signal cuts the graces of the
stages after the controller's to ``ESCALATED_GRACE_S``, a third to none (the controller always
gets its grace to vent); the summary is written in every case. The
nodes run in sessions of their own, so a terminal's Ctrl-C reaches bringup alone and the order
holds. Should bringup itself be killed (SIGKILL), every node stops on its own within
``worm_ros.runtime.SPIN_PERIOD_S`` (parent-death signal, parent-pid watch), the controller
venting. A bag whose recorder had to be killed is repaired (``worm_ros.bag_repair``) before the
summary is written, and so is any damaged bag of an earlier run in the runs folder at start-up.

Exit status: 0 for a completed crawl, and for a serving bringup (``--cycles 0``) stopped by a
signal; 128 + the signal number for a crawl a signal cut short; 1 when a node died or the goal
failed. Discovery stays on this host unless ``--discovery-range subnet`` (or the environment's
``ROS_AUTOMATIC_DISCOVERY_RANGE``) opens it.
"""
from __future__ import annotations

import argparse
import functools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
import yaml
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from rclpy.exceptions import InvalidNamespaceException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.time import Time
from rclpy.validate_namespace import validate_namespace
from rosbags.rosbag2.errors import ReaderError
from rosgraph_msgs.msg import Clock as ClockMsg
from worm_msgs.action import Crawl
from worm_msgs.msg import CycleReport, WormState

from worm_sim import load_scene
from worm_sim.gait import cycle_in_display_units
from worm_sim.runner import learned_settle_time_s
from worm_sim.tiers import TIERS
from worm_ros import topics
from worm_ros.backends import BACKEND_NAMES
from worm_ros.bag import STORAGE_PLUGINS, WORM_TOPICS, BagInUseError, cycle_record
from worm_ros.bag_repair import BagRepairError, repair, repair_runs
from worm_ros.config import default_params_file, scene_reference
from worm_ros.discovery import PeerHandshake
from worm_ros.qos import LOCKSTEP_CONTROL_QOS, REPORT_QOS
from worm_ros.real_time import RealTimeFactorMeter
from worm_ros.safety import (DEFAULT_MAX_GOAL_PRESSURE_PA, DEFAULT_MAX_PRESSURE_PA,
                             check_goal_pressure_margin)
from worm_ros.runtime import (DISCOVERY_RANGE_ENV, STACK_DUMP_SIGNAL, STOP_SIGNALS,
                              SUPERVISOR_PID_ENV, limit_discovery, use_dds_profile)

#: Node groups in the order they are stopped: vent first (the valve controller vents on exit),
#: close the bag last.
STOP_STAGES = (('worm_valve_controller',),
               ('worm_gait_manager', 'worm_sim_node', 'worm_shadow'),
               ('worm_recorder',))
RECORDER_NODE = 'worm_recorder'
SHADOW_NODE = 'worm_shadow'
#: what the shadow twin must hear from the first command on
SHADOW_TOPICS = (topics.ACTUATOR, topics.PUMP_STATUS)
#: s each stage may take to exit after SIGINT before it is killed; the three stages and
#: bringup's own reaction (< 0.2 s) stay within the 5 s a stop may take.
STAGE_GRACE_S = 1.5
#: s left to each later stage after a second stop signal; a third kills them at once.
ESCALATED_GRACE_S = 0.5
#: nice(2) increment of the nodes that only watch real hardware (``NodeProcesses.OBSERVERS``)
OBSERVER_NICENESS = 5
#: s a node that outlived its grace is given to print its stacks before it is killed.
STACK_DUMP_WAIT_S = 0.1
SPIN_PERIOD_S = 0.1
#: s of sim time between the twin's /worm/markers and /tf in lockstep (free-running: the
#: twin's marker_period_s, 0.04 s). A lockstep step costs its messages, not its physics, and
#: markers were two of the step's seven at a 50 ms step; one set per 0.1 s still draws every
#: phase in the bag: the shortest, ELONGATED and CONTRACTED, last the gait's settle time
#: (0.1 s in flat) and more. /worm/state and /clock stay at every step: they are the loop.
LOCKSTEP_MARKER_PERIOD_S = 0.1
DISCOVERY_RANGES = ('localhost', 'subnet')
TABLE_HEADER = (f'{"cycle":>5}  {"elongation mm":>13}  {"displacement mm":>15}  '
                f'{"peak pressure kPa":>17}  {"duration s":>10}')


def table_line(row: dict) -> str:
    """A row of the printed table from a cycle in display units (``cycle_in_display_units``)."""
    return (f'{row["cycle"]:>5}  {row["elongation_mm"]:>13.3f}  {row["displacement_mm"]:>15.3f}  '
            f'{row["peak_pressure_kpa"]:>17.3f}  {row["duration_s"]:>10.3f}')


def emit(text: str, stream=None) -> None:
    """Print a line, ignoring a terminal that is gone (after SIGHUP writes fail with EIO)."""
    try:
        print(text, file=stream or sys.stdout, flush=True)
    except OSError:
        pass


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='worm_bringup', description=__doc__.split('\n\n')[0])
    parser.add_argument('--cycles', type=int, required=True,
                        help='cycles to crawl; 0 = serve the action until stopped')
    parser.add_argument('--pressure-kpa', type=float, default=3.0,
                        help='inflation target, kPa gauge (default 3)')
    parser.add_argument('--real-time-factor', type=float, default=1.0,
                        help='sim seconds per wall second (default 1; with --lockstep at most '
                             'this, and 0 for as fast as the messages go)')
    parser.add_argument('--lockstep', action='store_true',
                        help='deterministic: the twin advances one step only once the valve '
                             'controller has answered its state, with the gait manager\'s '
                             'command for it (sim backend only)')
    parser.add_argument('--scene', default='flat', help='twin scene name or path')
    parser.add_argument('--tier', default='L2', choices=tuple(TIERS))
    parser.add_argument('--backend', default='sim', choices=BACKEND_NAMES)
    parser.add_argument('--params-file', type=Path, default=None,
                        help='node parameters (default config/worm.yaml)')
    parser.add_argument('--storage', default='mcap', choices=tuple(STORAGE_PLUGINS))
    parser.add_argument('--runs-dir', type=Path, default=Path('runs'))
    parser.add_argument('--run-name', default=None, help='default: UTC time')
    parser.add_argument('--discovery-range', default=None, choices=DISCOVERY_RANGES,
                        help='where bringup and its nodes discover ROS peers: localhost (this '
                             'host only) or subnet (the network); default: '
                             f'{DISCOVERY_RANGE_ENV} of the environment, else localhost')
    parser.add_argument('--namespace', default='/',
                        help='ROS namespace of this robot: its nodes, topics, services and '
                             'action move under it (/r1/worm/state), and its twin\'s sim time '
                             'to /<namespace>/clock; default / (topics /worm/...)')
    parser.add_argument('--report', action='store_true',
                        help='write the run report (runs/<run>/report.html, worm_report) at '
                             'the end and print its path')
    parser.add_argument('--node-arg', action='append', default=[], metavar='NODE:NAME:=VALUE',
                        help='extra parameter for one node, e.g. worm_valve_controller:'
                             'serial_port:=/dev/ttyACM0 (repeatable)')
    args = parser.parse_args(argv)
    if args.cycles < 0:
        parser.error('--cycles: must be >= 0')
    if not args.pressure_kpa > 0:
        parser.error('--pressure-kpa: must be > 0')
    if not (args.real_time_factor > 0 or (args.lockstep and args.real_time_factor == 0)):
        parser.error('--real-time-factor: must be > 0 (0, as fast as the messages go, only '
                     'with --lockstep)')
    if args.backend == 'serial' and args.lockstep:
        parser.error('--lockstep: the board runs on wall time and cannot wait for the twin; '
                     'lockstep needs --backend sim')
    if args.backend == 'serial' and args.real_time_factor != 1.0:
        parser.error(f'--real-time-factor {args.real_time_factor:g}: real hardware runs on '
                     'wall time; with --backend serial the twin follows at 1')
    args.namespace = '/' + args.namespace.strip('/')
    try:
        validate_namespace(args.namespace)
    except InvalidNamespaceException as error:
        parser.error(f'--namespace {args.namespace!r}: {str(error).splitlines()[0]}')
    return args


def apply_discovery_range(choice: str | None) -> str:
    """Set the discovery range of bringup and of the nodes it starts, and their Fast DDS
    profile (``use_dds_profile``); return the range."""
    if choice is not None:
        os.environ[DISCOVERY_RANGE_ENV] = choice.upper()
    use_dds_profile()
    return limit_discovery()


class StopRequest:
    """The stop signals bringup received, in order. The handlers only record them: the
    stop itself runs in the main flow, so a signal can never interrupt it half-way."""

    def __init__(self) -> None:
        self.signals: list[str] = []

    def install(self) -> None:
        """Handle every stop signal explicitly, also one inherited as ignored (a background
        job of a non-interactive shell starts with SIGINT ignored)."""
        for signum in STOP_SIGNALS:
            signal.signal(signum, self._on_signal)

    def _on_signal(self, signum: int, _frame) -> None:
        self.signals.append(signal.Signals(signum).name)

    @property
    def requested(self) -> bool:
        return bool(self.signals)

    @property
    def reason(self) -> str | None:
        """The first stop signal's name, None if none came."""
        return self.signals[0] if self.signals else None

    def grace_s(self, venting: bool) -> float:
        """How long a stage may take to exit after SIGINT, given the signals so far. Further
        signals never shorten the venting stage's: its orderly exit is the vent."""
        if venting:
            return STAGE_GRACE_S
        return {0: STAGE_GRACE_S, 1: STAGE_GRACE_S, 2: ESCALATED_GRACE_S}.get(len(self.signals),
                                                                               0.0)


class Interrupted(Exception):
    """A stop signal arrived while bringup was waiting on the system."""


class NodeProcesses:
    """The node processes (the four, and the shadow twin on hardware: those ``overrides``
    names), started together and stopped stage by stage (``STOP_STAGES``).

    Each runs in a session of its own, so a terminal's Ctrl-C or hang-up reaches bringup only,
    and carries bringup's pid in ``SUPERVISOR_PID_ENV``, so it stops when bringup dies.
    """

    #: Beside real hardware these only watch (the twin and the shadow follow the commands): they
    #: run at a lower priority, so that on a busy machine the controller's link to the board is
    #: served first (the board vents when the host is silent for 0.5 s).
    OBSERVERS = ('worm_sim_node', 'worm_shadow')

    MODULES = {
        'worm_sim_node': 'worm_ros.sim_node',
        'worm_valve_controller': 'worm_ros.valve_controller',
        'worm_gait_manager': 'worm_ros.gait_manager',
        'worm_recorder': 'worm_ros.recorder',
        'worm_shadow': 'worm_ros.shadow_node',
    }

    def __init__(self, params_file: Path, overrides: dict[str, list[str]],
                 namespace: str = '/') -> None:
        self.processes: dict[str, subprocess.Popen] = {}
        self.killed: list[str] = []
        env = {**os.environ, SUPERVISOR_PID_ENV: str(os.getpid())}
        for name, module in self.MODULES.items():
            if name not in overrides:                   # the shadow runs on hardware only
                continue
            command = [sys.executable, '-m', module, '--ros-args',
                       *namespace_remaps(namespace), '--params-file', str(params_file)]
            for item in overrides.get(name, []):
                command += ['-p', item]
            self.processes[name] = subprocess.Popen(
                command, env=env, start_new_session=True,
                preexec_fn=functools.partial(os.nice, OBSERVER_NICENESS)
                if name in self.OBSERVERS and 'worm_shadow' in overrides else None)

    def first_exited(self) -> tuple[str, int] | None:
        for name, process in self.processes.items():
            if process.poll() is not None:
                return name, process.returncode
        return None

    def stop(self, request: StopRequest) -> dict[str, int]:
        """Stop the stages in order: SIGINT, then SIGKILL whatever outlives its grace (which
        further signals shorten); return every node's exit code."""
        for stage in STOP_STAGES:
            venting = stage is STOP_STAGES[0]
            started = time.monotonic()
            running = [self.processes[name] for name in stage if name in self.processes]
            for process in running:
                if process.poll() is None:
                    process.send_signal(signal.SIGINT)
            while True:
                running = [p for p in running if p.poll() is None]
                if not running or time.monotonic() - started >= request.grace_s(venting):
                    break
                try:
                    running[0].wait(timeout=0.02)
                except subprocess.TimeoutExpired:
                    pass
            for name in filter(self.processes.__contains__, stage):
                process = self.processes[name]
                if process.poll() is None:
                    if request.grace_s(venting) > 0:  # a third signal kills at once
                        emit(f'worm_bringup: {name} did not stop in time, killing it; its '
                             'threads were at:', sys.stderr)
                        dump_stacks(process)
                    process.kill()
                    process.wait()
                    self.killed.append(name)
        return {name: process.returncode for name, process in self.processes.items()}


def dump_stacks(process: subprocess.Popen) -> None:
    """Have a node print every thread's Python stack to the shared stderr (``kill -USR1``),
    and give it ``STACK_DUMP_WAIT_S`` to do so: the dump is written from the signal handler,
    so even a node stuck in a lock answers."""
    process.send_signal(STACK_DUMP_SIGNAL)
    try:
        process.wait(timeout=STACK_DUMP_WAIT_S)
    except subprocess.TimeoutExpired:
        pass


def namespace_remaps(namespace: str) -> list[str]:
    """``--ros-args`` remaps that put a node in ``namespace``, on that robot's own clock."""
    if namespace == '/':
        return []
    return ['-r', f'__ns:={namespace}', '-r', f'{topics.CLOCK}:={topics.clock_topic(namespace)}']


def node_overrides(args: argparse.Namespace, bag_path: Path) -> dict[str, list[str]]:
    # A twin slower than real time stretches every phase in wall time: so do the gait's
    # steady-clock phase timeouts.
    wall_timeout_scale = max(1.0, 1.0 / args.real_time_factor) if args.real_time_factor else 1.0
    lockstep = f'lockstep:={str(args.lockstep).lower()}'
    # Real hardware runs on wall time: the twin is a shadow, not the clock, and the gait
    # decides on measured pressure and time alone (a settle time learned from the twin).
    sim_time = f'use_sim_time:={str(not on_hardware(args)).lower()}'
    gait = [sim_time, f'wall_timeout_scale:={wall_timeout_scale!r}', lockstep]
    if on_hardware(args):
        gait.append(f'sensorless_settle_time_s:={learned_settle_time(args)!r}')
    twin = [f'publish_clock:={str(not on_hardware(args)).lower()}',
            f'real_time_factor:={args.real_time_factor}', f'scene:={args.scene}',
            f'tier:={args.tier}', lockstep]
    if args.lockstep:
        twin.append(f'marker_period_s:={LOCKSTEP_MARKER_PERIOD_S!r}')
    overrides = {
        'worm_sim_node': twin,
        'worm_valve_controller': [sim_time, f'backend:={args.backend}', 'autostart:=false',
                                  lockstep],
        'worm_gait_manager': gait,
        'worm_recorder': [sim_time, f'output:={bag_path}', f'storage:={args.storage}',
                          lockstep],
    }
    if on_hardware(args):       # the shadow twin watches the board's pressure (worm_shadow)
        overrides['worm_shadow'] = [sim_time, f'scene:={args.scene}', f'tier:={args.tier}']
    for item in args.node_arg:
        node, sep, assignment = item.partition(':')
        if not sep or node not in overrides or ':=' not in assignment:
            raise SystemExit(f'worm_bringup: --node-arg {item!r} is not NODE:NAME:=VALUE with '
                             f'NODE one of {", ".join(overrides)}')
        overrides[node].append(assignment)
    return overrides


def on_hardware(args: argparse.Namespace) -> bool:
    """Whether the pump is real (the serial backend): then every node runs on wall time."""
    return args.backend == 'serial'


def learned_settle_time(args: argparse.Namespace) -> float:
    """s the gait of a robot without an elongation sensor waits in ELONGATED and CONTRACTED:
    the twin's, for the scene of this run (``worm_sim.runner.learned_settle_time_s``)."""
    try:
        return learned_settle_time_s(load_scene(scene_reference(args.scene)))
    except ValueError as error:
        raise SystemExit(f'worm_bringup: --scene {args.scene}: {error}') from None


def check_pressure_limits(params_file: Path, overrides: dict[str, list[str]]) -> None:
    """Refuse (SystemExit 2, naming both parameters) a configuration whose goals could ask for
    a pressure that trips the valve controller: ``max_goal_pressure_pa`` above
    GOAL_PRESSURE_MARGIN of ``max_pressure_pa``, as the parameter file and ``--node-arg`` set
    them (under their current or their deprecated names)."""
    try:
        sections = yaml.safe_load(params_file.read_text()) or {}
    except (OSError, yaml.YAMLError) as error:
        raise SystemExit(f'worm_bringup: --params-file {params_file}: {error}') from None

    def value(node: str, names: tuple[str, ...], default: float) -> float:
        """The parameter under any of ``names``: the last --node-arg, else the file."""
        for item in reversed(overrides.get(node, [])):
            key, _, text = item.partition(':=')
            if key in names:
                break
        else:
            text = default
            for key in (node, f'/{node}', f'/**/{node}'):  # as rcl matches a root node
                section = sections.get(key) if isinstance(sections, dict) else None
                given = (section or {}).get('ros__parameters') or {}
                text = next((given[name] for name in names if name in given), text)
        try:
            return float(text)
        except (TypeError, ValueError):
            raise SystemExit(f'worm_bringup: {node}.{names[0]}: {text!r} is not a number') \
                from None
    try:
        check_goal_pressure_margin(
            value('worm_gait_manager', ('max_goal_pressure_pa', 'max_goal_pressure'),
                  DEFAULT_MAX_GOAL_PRESSURE_PA),
            value('worm_valve_controller', ('max_pressure_pa', 'max_pressure'),
                  DEFAULT_MAX_PRESSURE_PA))
    except ValueError as error:
        print(f'worm_bringup: refused configuration: {error}', file=sys.stderr)
        raise SystemExit(2) from None


class ClockMeter(RealTimeFactorMeter):
    """The real-time factor ``/clock`` reaches, measured from the ``/clock`` messages themselves
    (each stamp against the wall time it arrived), not from the node's time source."""

    def __init__(self, node: Node) -> None:
        super().__init__()
        self._latest: tuple[float, float] | None = None  # (wall s, sim s) of the newest /clock
        node.create_subscription(ClockMsg, topics.CLOCK, self._on_clock,
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))

    def _on_clock(self, msg: ClockMsg) -> None:
        self._latest = (time.monotonic(), msg.clock.sec + msg.clock.nanosec * 1e-9)

    def receiving(self) -> bool:
        """Whether a ``/clock`` message has arrived."""
        return self._latest is not None

    def sample_now(self) -> None:
        """Take the newest ``/clock`` as a sample (nothing before the first one)."""
        if self._latest is not None:
            self.sample(*self._latest)

    def start(self, sim_s: float | None = None) -> None:
        """Begin the measurement now, at sim time ``sim_s`` (s; default: the newest
        ``/clock``'s). Not at that ``/clock``'s arrival: in lockstep sim time stands still
        until the goal's first answer, so a ``/clock`` that came with the twin's first state,
        seconds before the goal, would count the start-up as crawl time."""
        if sim_s is None and self._latest is not None:
            sim_s = self._latest[1]
        if sim_s is not None:
            self.sample(time.monotonic(), sim_s)


class CrawlClient:
    """Sends one Crawl goal and collects the cycle reports while it runs."""

    SERVER_NODE = 'worm_gait_manager'

    def __init__(self, node: Node) -> None:
        self.node = node
        self.rows: list[dict] = []  # completed cycles in display units, for summary.json
        self._client = ActionClient(node, Crawl, topics.CRAWL)
        node.create_subscription(CycleReport, topics.CYCLE, self._on_cycle, REPORT_QOS)

    def _subscribed(self, node_name: str, topic_names) -> bool:
        """Whether ``node_name``'s subscriptions to every one of ``topic_names`` are discovered."""
        return all(any(info.node_name == node_name
                       for info in self.node.get_subscriptions_info_by_topic(
                           self.node.resolve_topic_name(topic)))
                   for topic in topic_names)

    def _on_cycle(self, msg: CycleReport) -> None:
        row = cycle_in_display_units(cycle_record(msg))
        self.rows.append(row)
        emit(table_line(row))

    def run(self, spin_until: SpinUntil, cycles: int, pressure_pa: float, meter: ClockMeter,
            controller: ControllerLifecycle, lockstep: bool = False, wall_time: bool = False):
        """Return the action result; raises RuntimeError if a node dies, a transition or the
        goal fails, Interrupted on a stop signal. ``meter`` is sampled while the goal runs.
        The controller is activated (its board armed) just before the goal is sent."""
        spin_until(self._client.server_is_ready,
                   f'waiting for the {self.node.resolve_topic_name(topics.CRAWL)} server', 30.0)
        spin_until(PeerHandshake(self.node, self.SERVER_NODE),
                   'waiting for the gait manager to discover bringup', 30.0)
        spin_until(functools.partial(self._subscribed, RECORDER_NODE, WORM_TOPICS),
                   'waiting for the recorder to subscribe', 30.0)
        # A recorder that answers a request spins: its start-up (imports, the bag's creation,
        # a second of CPU), which ends after its subscriptions are made, no longer competes
        # with the crawl for the two cores (a first run after a pause crawled at a third of
        # the speed of the next ones).
        spin_until(PeerHandshake(self.node, RECORDER_NODE), 'waiting for the recorder to spin',
                   30.0)
        if wall_time:
            # The shadow twin replays the commands it receives: one that subscribed after the
            # first INFLATE (it starts niced, beside the others) predicted 0 Pa against the
            # board's 2.8 kPa and raised ERROR, aborting a crawl told to abort on it.
            spin_until(functools.partial(self._subscribed, SHADOW_NODE, SHADOW_TOPICS),
                       'waiting for the shadow twin to subscribe', 30.0)
            spin_until(PeerHandshake(self.node, SHADOW_NODE), 'waiting for the shadow twin to spin',
                       30.0)
        # Discovery between two participants can take a few seconds on a loaded machine; the
        # crawl is measured against /clock, so it starts once bringup receives it. A lockstep
        # twin sends its first state once and waits: bringup takes it as a late joiner.
        # On real hardware nothing runs on the twin's clock.
        start_s = None  # sim time at the goal: in lockstep the first state's
        if lockstep:
            first = []
            subscription = self.node.create_subscription(WormState, topics.STATE, first.append,
                                                         LOCKSTEP_CONTROL_QOS)
            spin_until(lambda: bool(first), 'waiting for the first state of the twin', 30.0)
            # one state is all bringup needs: every further one would be taken and
            # deserialised here, a wake of this process per step of the loop
            self.node.destroy_subscription(subscription)
            start_s = Time.from_msg(first[0].header.stamp).nanoseconds * 1e-9
        elif not wall_time:
            spin_until(meter.receiving, 'waiting for /clock from the twin', 30.0)
        controller.transition(spin_until, Transition.TRANSITION_ACTIVATE)
        meter.start(start_s)  # before the goal: a lockstep gait answers as it accepts it
        sent = self._client.send_goal_async(Crawl.Goal(cycles=cycles, pressure=pressure_pa))
        spin_until(sent.done, 'sending the goal', 30.0)
        goal = sent.result()
        if not goal.accepted:
            raise RuntimeError('the gait manager rejected the goal (see its log)')
        emit(TABLE_HEADER)
        finished = goal.get_result_async()
        spin_until(finished.done, 'during the crawl', float('inf'), meter.sample_now)
        result = finished.result().result
        # The last cycle report and the result travel on different topics, in either order.
        spin_until(lambda: len(self.rows) >= result.cycles_completed,
                   'waiting for the last cycle report', 10.0)
        return result


class SpinUntil:
    """Spin bringup's node until a condition holds; a stop signal raises Interrupted, a node
    that exits or the timeout RuntimeError, each naming what was waited for."""

    def __init__(self, executor, processes: NodeProcesses, request: StopRequest) -> None:
        self._executor, self._processes, self._request = executor, processes, request

    def __call__(self, done, what: str, timeout_s: float, each=lambda: None) -> None:
        deadline = time.monotonic() + timeout_s
        while not done():
            self._executor.spin_once(timeout_sec=SPIN_PERIOD_S)
            each()
            if self._request.requested:
                raise Interrupted(what)
            exited = self._processes.first_exited()
            if exited:
                raise RuntimeError(f'{exited[0]} exited with status {exited[1]} {what}')
            if time.monotonic() > deadline:
                raise RuntimeError(f'timed out {what}')


class ControllerLifecycle:
    """Drives the valve controller (started with ``autostart:=false``) through its lifecycle
    transitions over its ``change_state`` service."""

    NODE = 'worm_valve_controller'
    LABELS = {Transition.TRANSITION_CONFIGURE: 'configure',
              Transition.TRANSITION_ACTIVATE: 'activate'}
    #: s a transition may take: configure waits for the board's handshake (its
    #: ``configure_timeout_s``, 10 s by default) and answers then, success or not.
    TIMEOUT_S = 120.0

    def __init__(self, node: Node) -> None:
        self._client = node.create_client(ChangeState, f'{self.NODE}/change_state')
        self._discovered = PeerHandshake(node, self.NODE)

    def transition(self, spin_until: SpinUntil, transition_id: int) -> None:
        """Make the transition; RuntimeError naming it if the controller refuses."""
        label = self.LABELS[transition_id]
        spin_until(self._client.service_is_ready,
                   f'waiting for {self._client.srv_name}', 30.0)
        spin_until(self._discovered, f'waiting for the {self.NODE} to discover bringup', 30.0)
        reply = self._client.call_async(ChangeState.Request(
            transition=Transition(id=transition_id)))
        spin_until(reply.done, f'waiting for the {self.NODE} to {label}', self.TIMEOUT_S)
        if not reply.result().success:
            raise RuntimeError(f'{self.NODE}: the {label} transition failed (its log says why)')


def repair_bag(bag: Path) -> str:
    """Finish the bag of a recorder that had to be killed; return what was done."""
    try:
        return str(repair(bag))
    except (BagRepairError, BagInUseError, OSError, ReaderError) as error:
        return f'{bag}: not repaired: {error}'


def main(argv: list[str] | None = None) -> int:
    request = StopRequest()
    request.install()
    args = parse_args(argv)
    run_name = args.run_name or time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())
    run_dir = args.runs_dir / run_name
    if run_dir.exists():
        raise SystemExit(f'worm_bringup: run folder {run_dir} already exists')
    overrides = node_overrides(args, run_dir / 'bag')
    params_file = args.params_file or default_params_file()
    check_pressure_limits(params_file, overrides)
    for report in repair_runs(args.runs_dir) if args.runs_dir.is_dir() else []:
        if report.repaired or report.problem:
            emit(f'worm_bringup: earlier run: {report}', sys.stderr)
    run_dir.mkdir(parents=True)
    apply_discovery_range(args.discovery_range)
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)  # argv is ours, not rcl's
    # On wall time: bringup reads no ROS time (ClockMeter takes /clock itself), and on sim time
    # its time source would take every /clock once more.
    node = Node('worm_bringup', namespace=args.namespace,
                cli_args=['--ros-args', *namespace_remaps(args.namespace)])
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    processes = NodeProcesses(params_file, overrides, args.namespace)
    status = 0
    result = None
    reason = 'completed'
    client = CrawlClient(node)
    meter = ClockMeter(node)
    controller = ControllerLifecycle(node)
    spin_until = SpinUntil(executor, processes, request)
    started = time.monotonic()
    try:
        controller.transition(spin_until, Transition.TRANSITION_CONFIGURE)
        if args.cycles == 0:
            controller.transition(spin_until, Transition.TRANSITION_ACTIVATE)
            emit(f'worm_bringup: serving {node.resolve_topic_name(topics.CRAWL)}; Ctrl-C stops '
                 'every node')
            while not request.requested and processes.first_exited() is None:
                executor.spin_once(timeout_sec=SPIN_PERIOD_S)
                meter.sample_now()
            if not request.requested:
                name, code = processes.first_exited()
                reason = f'{name} exited with status {code}'
                status = 1
        else:
            result = client.run(spin_until, args.cycles, args.pressure_kpa * 1e3, meter,
                                controller, args.lockstep, on_hardware(args))
            if not result.success:
                reason = f'crawl failed: {result.message}'
                status = 1
    except Interrupted:
        pass
    except RuntimeError as error:
        reason = str(error)
        status = 1
    finally:
        meter.sample_now()
        if request.requested:
            emit(f'worm_bringup: {request.reason}: stopping the nodes', sys.stderr)
        exit_codes = processes.stop(request)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    if request.requested:
        reason = request.reason
        status = 0 if args.cycles == 0 else 128 + signal.Signals[request.reason].value
    elif status:
        emit(f'worm_bringup: {reason}', sys.stderr)
    bag_repair = repair_bag(run_dir / 'bag') if 'worm_recorder' in processes.killed else None
    wall_s = time.monotonic() - started
    summary = {
        'run': run_name,
        'settings': {'cycles': args.cycles, 'pressure_kpa': args.pressure_kpa,
                     'real_time_factor': args.real_time_factor, 'lockstep': args.lockstep,
                     'clock': 'wall' if on_hardware(args) else 'sim', 'scene': args.scene,
                     'tier': args.tier, 'backend': args.backend, 'storage': args.storage,
                     'params_file': str(params_file), 'namespace': args.namespace,
                     'discovery_range': os.environ[DISCOVERY_RANGE_ENV]},
        'achieved_real_time_factor': meter.achieved,
        'interrupted': request.requested,
        'reason': reason,
        'signals': request.signals,
        'cycles': client.rows,
        'result': None if result is None else {
            'success': result.success, 'cycles_completed': result.cycles_completed,
            'distance_mm': result.distance * 1e3, 'message': result.message},
        'wall_time_s': wall_s,
        'bag': 'bag',
        'bag_repair': bag_repair,
        'node_exit_codes': exit_codes,
        'nodes_killed': processes.killed,
    }
    (run_dir / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    if result is not None:
        emit(f'total: {result.cycles_completed} cycle(s), {result.distance * 1e3:.3f} mm in '
             f'{wall_s:.1f} s wall; bag and summary in {run_dir}')
    if args.report:
        report_status = write_run_report(run_dir)
        status = status or report_status
    return status


def write_run_report(run_dir: Path) -> int:
    """Write the run's report (``worm_ros.report``) and print its path; 1 if it failed."""
    from worm_ros.report import RunError, write_report

    try:
        emit(f'report: {write_report(run_dir).resolve()}')
    except (RunError, OSError, ValueError) as error:
        emit(f'worm_bringup: no report: {error}', sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
