"""The one ``main()`` every node shares: init, build, spin, and a clean, fail-safe exit.

Also what every process of the system does before it joins ROS: discovery is limited to this
host unless the environment opens it (``limit_discovery``), Fast DDS loads the worm's profile
unless the environment names another (``use_dds_profile``), and a node started by
``worm_bringup`` stops on its own when bringup dies (``SUPERVISOR_PID_ENV``).
"""
from __future__ import annotations

import ctypes
import faulthandler
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from worm_ros.config import config_dir
from worm_ros.params import ParameterError


SPIN_PERIOD_S = 0.1
#: s a stopped node's teardown (destroy_node, rclpy shutdown) may take before the process ends
#: without it: within worm_bringup's grace of 1.5 s per stage
TEARDOWN_BUDGET_S = 1.0
#: s after which a teardown that holds the GIL (a call into rclpy's C extension that blocks)
#: ends the process all the same: faulthandler's watchdog is a C thread, it prints every
#: thread's stack and exits with status 1, still within the grace
TEARDOWN_BACKSTOP_S = 1.3
#: The signals that stop a node (and bringup): Ctrl-C, supervisors' stop, a closed terminal.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: Dumps the Python stack of every thread to stderr, for a node that seems stuck.
STACK_DUMP_SIGNAL = signal.SIGUSR1
#: Set by ``worm_bringup`` in its nodes' environment to its own pid: such a node stops when
#: bringup is gone. A node started by hand has no such variable and runs until it is stopped.
SUPERVISOR_PID_ENV = 'WORM_BRINGUP_PID'
DISCOVERY_RANGE_ENV = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
#: Where Fast DDS looks for a profiles file: the name of Fast DDS 2 (Jazzy's) and of 3.
DDS_PROFILE_ENVS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
#: Fast DDS names its threads ``dds.<role>.<n>``; its shared-memory watchdog is one per process
#: and lives until the process ends, whatever the participants do.
DDS_THREAD_PREFIX = 'dds.'
DDS_PROCESS_THREADS = ('dds.shm.wdog',)
#: What a node prints when it ends with a DDS participant still running (see ``_spin_node``).
PARTICIPANT_LEFT_RUNNING = 'ending with a Fast DDS participant still running'


class TransitionFailed(RuntimeError):
    """A lifecycle node could not reach the state it starts in; the node logged why."""


def limit_discovery() -> str:
    """Keep DDS discovery on this host (``LOCALHOST``) unless the environment already chose a
    range; return the range in force. Must run before ``rclpy.init``."""
    return os.environ.setdefault(DISCOVERY_RANGE_ENV, 'LOCALHOST')


def use_dds_profile() -> str:
    """Have Fast DDS load ``config/fastdds.xml`` (reliable writers' heartbeat every 50 ms)
    unless the environment already names a profiles file; return the file in force. Must run
    before ``rclpy.init``; the processes this one starts inherit it."""
    for name in DDS_PROFILE_ENVS:
        if os.environ.get(name):
            return os.environ[name]
    path = str(config_dir() / 'fastdds.xml')
    os.environ[DDS_PROFILE_ENVS[0]] = path
    return path


def supervisor_pid() -> int | None:
    """The pid of the ``worm_bringup`` that started this process, None if started by hand.

    On Linux the kernel is also asked to send SIGTERM to this process when that parent dies
    (``prctl(PR_SET_PDEATHSIG)``); the caller must compare ``os.getppid()`` with the returned
    pid right after, since the parent may have died before the request was made. The signal
    is tied to the parent *thread* that forked this process; bringup starts its nodes from its
    main thread, whose end is the end of bringup.
    """
    value = os.environ.get(SUPERVISOR_PID_ENV)
    if not value:
        return None
    try:
        pid = int(value)
    except ValueError:
        raise SystemExit(f'{sys.argv[0]}: {SUPERVISOR_PID_ENV}={value!r} is not a process id')
    if sys.platform.startswith('linux'):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
            print(f'{sys.argv[0]}: prctl(PR_SET_PDEATHSIG) failed '
                  f'({os.strerror(ctypes.get_errno())}); watching the parent pid only',
                  file=sys.stderr)
    return pid


def participant_threads() -> list[str]:
    """The names of this process's Fast DDS participant threads (events, receivers, flow
    control), sorted; empty once every node of the process is destroyed (Linux: read from
    ``/proc/self/task``; empty elsewhere)."""
    names = []
    for task in Path('/proc/self/task').glob('*/comm'):
        try:
            name = task.read_text().strip()
        except OSError:  # a thread that ended while being listed
            continue
        if name.startswith(DDS_THREAD_PREFIX) and name not in DDS_PROCESS_THREADS:
            names.append(name)
    return sorted(names)


def end_process(status: int) -> NoReturn:
    """End the process now, its output flushed, without the interpreter's teardown.

    Once a node is destroyed and rclpy shut down nothing is left to do, but the teardown
    (module finalisers of numpy, scipy and Fast DDS) takes 0.2 to 0.8 s on a loaded two-core
    machine, per process; bringup stops its nodes one stage after another within 5 s.
    """
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed terminal, a closed stream
            pass
    ctypes.CDLL(None).fflush(None)  # C stdio buffers (rcutils logging) as well
    os._exit(status)


def make_executor(node: Node):
    """The executor ``node`` spins on: rclpy's events executor if the node asks for it (a true
    ``events_executor`` attribute), else the single-threaded one.

    The single-threaded executor builds its wait set anew, entity by entity in Python, for
    every wake; the events executor (``rclpy.experimental``, C++) runs each callback as its
    event comes. In this rclpy it takes no guard conditions, no subscription callback with
    message info, and it spins without pause while a coroutine awaits a future (an action's
    goal): only a node with none of them may ask for it.
    """
    if getattr(node, 'events_executor', False):
        return EventsExecutor()
    return SingleThreadedExecutor()


def run_node(make_node: Callable[..., Node], args: Sequence[str] | None = None) -> NoReturn:
    """Run one node as the whole program: create it, spin it until SIGINT, SIGTERM, SIGHUP,
    shutdown or (when started by ``worm_bringup``) the death of bringup, destroy it, and end
    the process (``end_process``) with status 0, 1 if bringup was gone at the start or a
    lifecycle node failed its start-up transitions (``TransitionFailed``), or 2.

    ``kill -USR1`` makes a node print every thread's Python stack to stderr and go on.
    A node whose parameters are refused exits with status 2 and a message naming the
    parameter. Nodes spin on one thread (rclpy's multi-threaded executor costs more than the
    work of these nodes), so their callbacks never run concurrently. A stop signal ends the
    spin within ``SPIN_PERIOD_S`` but leaves the context valid, so ``destroy_node`` can still
    publish its last command: the valve controller brings the pump to its safe state there, on
    every exit path. A node whose bringup died gets SIGTERM from the kernel (parent-death
    signal) and, should that be lost, sees its parent pid change within ``SPIN_PERIOD_S``.
    """
    end_process(_spin_node(make_node, args))


def _spin_node(make_node: Callable[..., Node], args: Sequence[str] | None) -> int:
    faulthandler.register(STACK_DUMP_SIGNAL, all_threads=True)
    # A plain flag: a handler that took a lock (threading.Event.set does) deadlocks when a
    # second signal interrupts it inside the lock, as a burst of signals does.
    stop: list[int] = []
    for signum in STOP_SIGNALS:
        signal.signal(signum, lambda signum, _frame: stop.append(signum))
    parent = supervisor_pid()
    if parent is not None and os.getppid() != parent:
        print(f'{sys.argv[0]}: worm_bringup (pid {parent}) is already gone, not starting',
              file=sys.stderr)
        return 1
    limit_discovery()
    use_dds_profile()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = executor = None
    try:
        node = make_node()
        executor = make_executor(node)
        executor.add_node(node)
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
            if parent is not None and os.getppid() != parent:
                node.get_logger().warning(f'worm_bringup (pid {parent}) is gone: stopping')
                break
    except ParameterError as error:
        print(f'{sys.argv[0]}: bad parameter: {error}', file=sys.stderr)
        return 2
    except TransitionFailed as error:
        print(f'{sys.argv[0]}: {error}', file=sys.stderr)
        return 1
    except ExternalShutdownException:
        pass
    finally:
        if node is not None:
            # Fast DDS's teardown can block for seconds on a loaded machine (seen: a twin still
            # in destroy_node when bringup's grace ran out). The node's last command is out by
            # now (the controller vents first thing in destroy_node), so the process ends after
            # TEARDOWN_BUDGET_S whether or not the teardown has finished (the timer needs the
            # GIL; TEARDOWN_BACKSTOP_S does not).
            threading.Timer(TEARDOWN_BUDGET_S, end_process, args=(0,)).start()
            faulthandler.dump_traceback_later(TEARDOWN_BACKSTOP_S, exit=True)
            if executor is not None:  # an events executor lets go of the node's callbacks
                executor.remove_node(node)
            node.destroy_node()
        rclpy.try_shutdown()
        # A participant still running here dies with the process, and a thread of it killed
        # inside a shared-memory port's lock leaves that lock held: every other process's
        # sends to that port then wait 1 s each (Fast DDS's timed lock), so they miss their
        # own stop's grace. A node whose destroy_node leaves its rcl node alive (an rclpy
        # object still holding it) shows here.
        running = participant_threads()
        if running:
            print(f'{sys.argv[0]}: {PARTICIPANT_LEFT_RUNNING} ({" ".join(running)}): '
                  'destroy_node left its rcl node alive', file=sys.stderr)
    return 0
