"""The valve controller on one host, the twin and the gait manager on another, over DDS.

Two network namespaces joined by a veth pair stand for the robot's computer and the operator's:
each has its own interfaces, addresses and loopback, so the nodes in one reach the other only
through the pair, as two machines through a cable. Fast DDS is held to UDPv4
(``FASTDDS_BUILTIN_TRANSPORTS``) where rmw_fastrtps lets it be: the namespaces share one
``/dev/shm``, and data that took the shared-memory transport would pass a cut link, so the cut
would prove nothing.

Needs root (CAP_NET_ADMIN) and iproute2 (``TEST_PKGS`` of the Makefile, installed by ``make
test``); where the namespaces cannot be made the test is skipped, saying why.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from action_msgs.msg import GoalStatus
from worm_msgs.msg import ActuatorCommand, PumpStatus

from tests.ros.crawl_checks import GAIT_PHASES
from worm_ros.config import default_params_file
from worm_ros.runtime import DISCOVERY_RANGE_ENV, SUPERVISOR_PID_ENV

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]
PARAMS_FILE = default_params_file()
#: Fast DDS >= 2.13 (Jazzy ships 2.14): the transports every participant creates.
TRANSPORTS_ENV = 'FASTDDS_BUILTIN_TRANSPORTS'
STATIC_PEERS_ENV = 'ROS_STATIC_PEERS'
#: How the hosts find each other (``TwoHosts.env``).
DISCOVERIES = ('subnet', 'static-peers')
#: A private /24 inside the pair; nothing outside the two namespaces sees it.
SUBNET_PREFIX = '10.211.7'
#: s: generous bounds on start-up, discovery and a goal on a loaded two-core machine; a
#: condition that holds returns at once. The safety bound is the controller's own watchdog.
START_TIMEOUT_S = 60.0
GOAL_TIMEOUT_S = 60.0
STOP_GRACE_S = 5.0
#: s a loaded machine may add to the controller's reaction after its watchdog expires: its
#: safety check runs every control period (10 ms), on a timer that, beside two busy loops,
#: came up to 0.21 s late (a cut measured 1.21 s before the vent, its watchdog 1 s).
REACTION_ALLOWANCE_S = 0.5


def node_parameter(node: str, name: str) -> float:
    """A node's parameter as ``config/worm.yaml`` sets it."""
    sections = yaml.safe_load(PARAMS_FILE.read_text())
    return float(sections[f'/**/{node}']['ros__parameters'][name])


def ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(['ip', *args], capture_output=True, text=True, timeout=30)


@dataclass(frozen=True)
class Host:
    """A network namespace with one end of the pair."""

    netns: str
    veth: str
    address: str


#: s the veth pair may take to carry traffic once made
LINK_UP_TIMEOUT_S = 10.0
#: The namespaces of a test session: ``worm<pid of the session>-<host>``.
NETNS_NAME = re.compile(r'worm(\d+)-(robot|op)')


def delete_stale_namespaces() -> None:
    """Delete the namespaces a killed test session left (its pid is gone, or is ours)."""
    listed = ip('netns', 'list').stdout.split()
    for name in listed:
        match = NETNS_NAME.fullmatch(name)
        if match and (int(match[1]) == os.getpid() or not Path(f'/proc/{match[1]}').exists()):
            ip('netns', 'delete', name)


class HostPair:
    """Two namespaces, ``robot`` and ``operator``, joined by a veth pair, loopback up in each;
    ``close`` deletes them (and with them the pair)."""

    def __init__(self) -> None:
        tag = os.getpid()
        self.robot = Host(f'worm{tag}-robot', f'wr{tag}', f'{SUBNET_PREFIX}.1')
        self.operator = Host(f'worm{tag}-op', f'wo{tag}', f'{SUBNET_PREFIX}.2')
        self._made: list[str] = []

    def make(self) -> str | None:
        """Create the namespaces and the pair; None, or why they cannot be made."""
        delete_stale_namespaces()
        for host in (self.robot, self.operator):
            done = ip('netns', 'add', host.netns)
            if done.returncode:
                return f'ip netns add {host.netns}: {done.stderr.strip()}'
            self._made.append(host.netns)
        steps = [('link', 'add', self.robot.veth, 'netns', self.robot.netns, 'type', 'veth',
                  'peer', 'name', self.operator.veth, 'netns', self.operator.netns)]
        for host in (self.robot, self.operator):
            steps += [('-n', host.netns, 'address', 'add', f'{host.address}/24', 'dev',
                       host.veth),
                      ('-n', host.netns, 'link', 'set', 'lo', 'up'),
                      ('-n', host.netns, 'link', 'set', host.veth, 'up')]
        for step in steps:
            done = ip(*step)
            if done.returncode:
                return f'ip {" ".join(step)}: {done.stderr.strip()}'
        # Fast DDS takes a participant's interfaces when it is made: a node started before its
        # end of the pair carries traffic never sends on it (seen: one run in two).
        deadline = time.monotonic() + LINK_UP_TIMEOUT_S
        while not all(self.carries(host) for host in (self.robot, self.operator)):
            if time.monotonic() > deadline:
                return f'the veth pair did not come up within {LINK_UP_TIMEOUT_S:g} s'
            time.sleep(0.01)  # polling the condition above
        return None

    @staticmethod
    def carries(host: Host) -> bool:
        """Whether ``host``'s end of the pair is up with a carrier and its address ready."""
        link = ip('-n', host.netns, '-o', 'link', 'show', 'dev', host.veth).stdout
        address = ip('-n', host.netns, '-o', '-4', 'address', 'show', 'dev', host.veth).stdout
        return 'LOWER_UP' in link and 'state UP' in link and host.address in address \
            and 'tentative' not in address

    def set_link(self, up: bool) -> float:
        """Bring the operator's end of the pair down (the cable cut) or up again; returns the
        monotonic time just before the command."""
        before = time.monotonic()
        done = ip('-n', self.operator.netns, 'link', 'set', self.operator.veth,
                  'up' if up else 'down')
        assert done.returncode == 0, done.stderr
        return before

    def close(self) -> list[str]:
        """Delete the namespaces made; return the errors."""
        errors = []
        for netns in self._made:
            done = ip('netns', 'delete', netns)
            if done.returncode:
                errors.append(f'ip netns delete {netns}: {done.stderr.strip()}')
        return errors


class Events:
    """The JSON lines a peer (``tests.ros.netns_peer``) prints, read on a thread of their own;
    ``next`` waits for the first one after the last taken that matches."""

    def __init__(self, stream) -> None:
        self.all: list[dict] = []
        self._taken = 0
        self._condition = threading.Condition()
        threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream) -> None:
        for line in stream:
            with self._condition:
                self.all.append(json.loads(line))
                self._condition.notify_all()

    def wait(self, found: Callable[[list[dict]], object], timeout_s: float, what: str,
             describe: Callable[[], str]):
        """Wait until ``found(events so far)`` is truthy; return it."""
        deadline = time.monotonic() + timeout_s
        with self._condition:
            while not (answer := found(self.all)):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise AssertionError(f'timed out after {timeout_s:g} s waiting for {what}\n'
                                         f'{describe()}')
                self._condition.wait(timeout=remaining)
            return answer

    def next(self, match: Callable[[dict], bool], timeout_s: float, what: str,
             describe: Callable[[], str]) -> dict:
        """The first event after the last one taken that matches, once it has come."""
        def first(events: list[dict]) -> tuple[int, dict] | None:
            return next(((i, e) for i, e in enumerate(events) if i >= self._taken and match(e)),
                        None)
        index, event = self.wait(first, timeout_s, what, describe)
        self._taken = index + 1
        return event

    def skip(self) -> None:
        """Take every event so far: ``next`` waits for later ones."""
        with self._condition:
            self._taken = len(self.all)


class TwoHosts:
    """Processes started inside the namespaces, each in a session of its own, its stderr in a
    log file; ``stop`` ends them all (SIGTERM, then SIGKILL to the process group)."""

    def __init__(self, pair: HostPair, log_dir: Path, discovery: str) -> None:
        self.pair = pair
        self._log_dir = log_dir
        self._discovery = discovery
        self._processes: dict[str, subprocess.Popen] = {}
        self._events: dict[str, Events] = {}

    @property
    def udp_only(self) -> bool:
        """Whether Fast DDS is held to UDPv4. rmw_fastrtps ignores ``TRANSPORTS_ENV`` on the
        LOCALHOST range: it adds a shared-memory transport of its own. Fast DDS takes a remote
        shared-memory locator as reachable only when it carries the process's own host id,
        which it derives from the addresses of the interfaces up at its start: the two hosts'
        ids differ, so their data goes over UDP all the same, as the cut link shows."""
        return self._discovery == 'subnet'

    def env(self, host: Host) -> dict[str, str]:
        """The environment of a process on ``host``: this test's domain, UDPv4 as Fast DDS's
        transport (see ``udp_only``), and the discovery under test: the whole subnet
        (multicast), or this host and the other one named as a static peer (unicast, what a
        network without multicast needs)."""
        # The session as the nodes' supervisor: should it be killed, they stop by themselves.
        env = {**os.environ, 'PYTHONPATH': str(REPO), TRANSPORTS_ENV: 'UDPv4',
               SUPERVISOR_PID_ENV: str(os.getpid()), 'RCUTILS_LOGGING_BUFFERED_STREAM': '0'}
        env.pop(STATIC_PEERS_ENV, None)
        if self._discovery == 'subnet':
            env[DISCOVERY_RANGE_ENV] = 'SUBNET'
        else:
            env[DISCOVERY_RANGE_ENV] = 'LOCALHOST'
            other = self.pair.operator if host == self.pair.robot else self.pair.robot
            env[STATIC_PEERS_ENV] = other.address
        return env

    def start(self, name: str, host: Host, *args: str, pipe: bool = False) -> subprocess.Popen:
        with open(self._log_dir / f'{name}.log', 'w') as log:
            process = subprocess.Popen(
                ['ip', 'netns', 'exec', host.netns, sys.executable, *args], cwd=REPO,
                env=self.env(host), start_new_session=True, stderr=log,
                stdout=subprocess.PIPE if pipe else log,
                stdin=subprocess.PIPE if pipe else subprocess.DEVNULL, text=True)
        self._processes[name] = process
        return process

    def node(self, name: str, host: Host, module: str, *parameters: str) -> subprocess.Popen:
        arguments = [item for p in parameters for item in ('-p', p)]
        return self.start(name, host, '-m', module, '--ros-args', '--params-file',
                          str(PARAMS_FILE), *arguments)

    def peer(self, role: str, host: Host) -> tuple[subprocess.Popen, Events]:
        process = self.start(role, host, '-m', 'tests.ros.netns_peer', role, pipe=True)
        self._events[role] = Events(process.stdout)
        return process, self._events[role]

    def describe(self) -> str:
        """Each process's state and the tail of its log, for a failure message."""
        parts = []
        for name, process in self._processes.items():
            log = (self._log_dir / f'{name}.log').read_text(errors='replace').splitlines()
            state = 'running' if process.poll() is None else f'exited {process.returncode}'
            parts.append(f'--- {name} ({state}):\n' + '\n'.join(log[-15:]))
            if name in self._events:
                parts += [f'  {event}' for event in self._events[name].all[-15:]]
        return '\n'.join(parts)

    def pids(self) -> dict[str, int]:
        return {name: process.pid for name, process in self._processes.items()}

    def stop(self) -> None:
        running = [p for p in self._processes.values() if p.poll() is None]
        for process in running:
            try:
                os.killpg(process.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + STOP_GRACE_S
        for process in running:
            try:
                process.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for process in self._processes.values():
            try:
                os.killpg(process.pid, signal.SIGKILL)  # what a node left in its group, too
            except ProcessLookupError:
                pass
            process.wait()
            for stream in (process.stdin, process.stdout):
                if stream is not None:
                    stream.close()


@pytest.fixture(params=DISCOVERIES)
def two_hosts(request, tmp_path):
    """The robot's and the operator's hosts on this test's own ROS domain, with nothing left
    of them after the test."""
    if os.geteuid() != 0:
        pytest.skip('network namespaces need root (CAP_NET_ADMIN): not root')
    if shutil.which('ip') is None:
        pytest.fail('`ip` (iproute2) is missing: install it (make test does: '
                    'TEST_PKGS in the Makefile)')
    pair = HostPair()
    hosts = TwoHosts(pair, tmp_path, request.param)
    try:
        why = pair.make()
        if why is not None:
            pytest.skip(f'network namespaces cannot be made here: {why}')
        request.getfixturevalue('ros_domain')  # sets ROS_DOMAIN_ID for the processes
        yield hosts
    finally:
        hosts.stop()
        errors = pair.close()
        assert not errors, errors


def is_vent(event: dict) -> bool:
    return event['pump_duty'] == 0.0 and event['valve'] == ActuatorCommand.VALVE_VENT


def shared_memory_segments(pid: int) -> list[str]:
    """The Fast DDS shared-memory segments a process has mapped."""
    maps = Path(f'/proc/{pid}/maps').read_text().splitlines()
    return sorted({line.split()[-1] for line in maps if '/dev/shm/fastrtps' in line})


def test_controller_and_twin_on_two_hosts_crawl_vent_on_a_cut_link_and_crawl_again(two_hosts):
    """(1) a crawl goal sent on the operator's host completes, (2) the cable cut mid-inflation
    makes the controller vent within its watchdog, as its own host sees it, and (3) with the
    link back a new goal crawls again."""
    hosts, pair = two_hosts, two_hosts.pair
    hosts.node('controller', pair.robot, 'worm_ros.valve_controller', 'use_sim_time:=true',
               f'configure_timeout_s:={START_TIMEOUT_S}')
    _, seen = hosts.peer('watch', pair.robot)
    hosts.node('twin', pair.operator, 'worm_ros.sim_node', 'publish_clock:=true')
    hosts.node('gait', pair.operator, 'worm_ros.gait_manager', 'use_sim_time:=true')
    operator, told = hosts.peer('operate', pair.operator)
    describe = hosts.describe

    def crawl(cycles: int) -> list[dict]:
        """Send a goal from the operator's host; return its feedback and result events."""
        operator.stdin.write(f'crawl {cycles}\n')
        operator.stdin.flush()
        assert told.next(lambda e: e['event'] in ('accepted', 'rejected'), GOAL_TIMEOUT_S,
                         'the goal\'s acceptance', describe)['event'] == 'accepted'
        start = len(told.all)
        told.next(lambda e: e['event'] == 'result', GOAL_TIMEOUT_S, 'the goal\'s result',
                  describe)
        return told.all[start:]

    # The controller configures only once it has the twin's state across the pair.
    seen.next(lambda e: e['event'] == 'status' and e['active'] and e['link_ok'],
              START_TIMEOUT_S, 'an active controller with the twin\'s state', describe)
    told.next(lambda e: e['event'] == 'ready', START_TIMEOUT_S, 'the crawl action server',
              describe)
    if hosts.udp_only:
        for name, pid in hosts.pids().items():
            assert not shared_memory_segments(pid), f'{name} maps shared memory: not UDP only'

    # (1) A crawl across the pair.
    events = crawl(1)
    result = events[-1]
    assert result['success'] and result['status'] == GoalStatus.STATUS_SUCCEEDED, result
    assert result['cycles_completed'] == 1 and result['distance_m'] > 0.0, result
    phases = [e['phase'] for e in events if e['event'] == 'feedback' and e['cycle'] == 0]
    # The first feedback (INFLATING) goes out as the goal starts, and action feedback is not
    # kept for a subscription that matches after it across the pair: the rest come in order.
    assert [p for p in phases if p in GAIT_PHASES] in (GAIT_PHASES, GAIT_PHASES[1:]), phases

    # (2) The cable cut while the pump runs.
    seen.skip()
    operator.stdin.write('crawl 1000\n')
    operator.stdin.flush()
    seen.next(lambda e: e['event'] == 'actuator' and e['pump_duty'] > 0.0, GOAL_TIMEOUT_S,
              'the pump inflating for the second goal', describe)
    cut_s = pair.set_link(up=False)

    def after_cut(events: list[dict]) -> tuple[dict, dict] | None:
        """The first vent and the first lost-link status after the cut, once both came."""
        vent = next((e for e in events if e['t'] >= cut_s and e['event'] == 'actuator'
                     and is_vent(e)), None)
        lost = next((e for e in events if e['t'] >= cut_s and e['event'] == 'status'
                     and e['fault'] & PumpStatus.FAULT_LINK), None)
        return (vent, lost) if vent and lost else None

    vent, lost = seen.wait(after_cut, GOAL_TIMEOUT_S, 'the controller to vent on a lost link',
                           describe)
    watchdog_s = node_parameter('worm_valve_controller', 'command_timeout_s')
    vent_s = vent['t'] - cut_s
    print(f'cut -> vent {vent_s:.3f} s (watchdog {watchdog_s:g} s), cut -> FAULT_LINK '
          f'{lost["t"] - cut_s:.3f} s')
    # The watchdog runs from the last command before the cut, so the vent may come at most
    # the watchdog after the cut, and the controller's reaction on top of it.
    assert vent_s <= watchdog_s + REACTION_ALLOWANCE_S, f'vented {vent_s:.3f} s after the cut'
    aborted = told.next(lambda e: e['event'] == 'result', GOAL_TIMEOUT_S,
                        'the second goal to end', describe)
    assert aborted['status'] == GoalStatus.STATUS_ABORTED, aborted
    assert 'valve controller is lost' in aborted['message'], aborted
    restored_s = pair.set_link(up=True)
    pumped = [e for e in seen.all if e['event'] == 'actuator' and e['pump_duty'] > 0.0
              and vent['t'] < e['t'] < restored_s]
    assert not pumped, f'the pump ran while the link was cut: {pumped}'

    # (3) The link back, a new goal crawls again.
    seen.wait(lambda events: any(e['t'] >= restored_s and e['event'] == 'status'
                                 and not e['fault'] and e['link_ok'] for e in events),
              START_TIMEOUT_S, 'the controller to see the twin again', describe)
    result = crawl(1)[-1]
    assert result['success'] and result['cycles_completed'] == 1, result
    assert result['distance_m'] > 0.0, result
