"""The pump link in a process of its own, so that the board's watchdog is fed by a process that
does nothing else.

A ROS node's threads share one GIL. Beside two busy loops on two cores the link's I/O thread in
the valve controller went 0.46 s without a step, and the board's 0.5 s link watchdog vented in
mid-crawl; the process itself was not short of CPU (a sleeper at the same priority woke within
70 ms), its threads were short of the GIL. ``LinkProcess`` has ``PumpLink``'s owner API and runs
the ``PumpLink`` in a child (``python -m worm_ros.pump_link.process FD``), talking over a socket
pair:

- the owner's wishes go in (``arm``, ``set_output``, ``estop``, ``clear``, ``safe_stop``), and
  a keepalive at least every ``KEEPALIVE_S`` while the owner's ``set_output`` is called;
- a ``LinkSnapshot`` of the link comes out on every telemetry frame and at least every
  ``SNAPSHOT_PERIOD_S``, with the link's log records.

The owner reads the newest snapshot, draining what is queued first, so an owner that was itself
late still sees the link as it is now. Fail safe:

- the owner gone (its end closed: the node exited or was killed): the child vents, disarms and
  exits;
- the owner alive but silent for ``host_timeout_s`` while the board is to be armed (a hung
  executor): the child stops the pump and vents, and the snapshot says so until the owner's
  next wish, which the owner's reading reports as a lost link;
- the child gone: the owner's ``link_ok`` is false, and the board's own watchdog vents.

The child asks for the real-time scheduler (``SCHED_FIFO`` at ``rt_priority``): beside two
busy loops a process on the normal scheduler overslept a 10 ms sleep by up to 0.27 s, and the
link process by 0.7 s, past the board's 0.5 s watchdog; on ``SCHED_FIFO`` the same sleeper
never overslept by 0.1 s. Where the user may not have it (no ``CAP_SYS_NICE``, no ``rtprio``
limit) the child says so in a warning and runs on the normal scheduler. It sleeps in ``select``
between frames, so it takes a few per cent of a core.
No ROS in here.
"""
from __future__ import annotations

import logging
import os
import pickle
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection

from worm_sim.vocabulary import Valve
from worm_ros.pump_link import codec
from worm_ros.pump_link.codec import BoardFault, State
from worm_ros.pump_link.link import LinkConfig, PumpLink, log_at
from worm_ros.pump_link.session import Level

__all__ = ['LinkProcess', 'LinkSnapshot', 'KEEPALIVE_S', 'SNAPSHOT_PERIOD_S']

#: s: the owner's keepalive period while it calls ``set_output``.
KEEPALIVE_S = 0.1
#: s: the child sends a snapshot at least this often.
SNAPSHOT_PERIOD_S = 0.05
#: s: the link's statistics go with a snapshot at most this often (they are for diagnostics).
STATS_PERIOD_S = 1.0
#: bytes the child queues for an owner that does not read; beyond it log lines are dropped
OUT_LIMIT_BYTES = 1 << 20
#: s the owner waits for the child to end on ``close`` before it kills it.
CHILD_EXIT_S = 2.0
#: the highest SCHED_FIFO priority on Linux
RT_PRIORITY_MAX = 99


@dataclass(frozen=True)
class LinkSnapshot:
    """What the owner may ask of the link, as the child saw it at ``taken_s`` (monotonic, the
    same clock in every process)."""
    taken_s: float
    ready: bool = False
    cuts_at_target: bool = False
    stopped_at_target: bool = False
    board_state: tuple[State, BoardFault] | None = None
    telemetry: codec.Telemetry | None = None
    telemetry_s: float | None = None
    telemetry_sample_s: float | None = None
    link_ok: bool = False
    boot: codec.Boot | None = None
    #: the link's statistics, sent at most every ``STATS_PERIOD_S`` (None: unchanged)
    stats: dict[str, float] | None = None
    #: the child stopped the pump because the owner fell silent (cleared by its next wish)
    owner_silent_s: float = 0.0


class LinkProcess:
    """``PumpLink``'s owner API, with the link in a child process (see the module docstring).
    ``host_timeout_s``: how long the owner may be silent while the board is armed before the
    child stops the pump."""

    def __init__(self, config: LinkConfig, logger=None,
                 on_telemetry: Callable[[codec.Telemetry], None] | None = None,
                 host_timeout_s: float = 1.0, rt_priority: int = 0) -> None:
        if not host_timeout_s > KEEPALIVE_S:
            raise ValueError(f'host_timeout_s: must exceed the {KEEPALIVE_S:g} s keepalive, '
                             f'got {host_timeout_s!r}')
        if not (isinstance(rt_priority, int) and 0 <= rt_priority <= RT_PRIORITY_MAX):
            raise ValueError(f'rt_priority: must be an integer in 0..{RT_PRIORITY_MAX}, '
                             f'got {rt_priority!r}')
        self.config = config
        self._logger = logger or logging.getLogger('pump_link')
        self._on_telemetry = on_telemetry
        self._lock = threading.RLock()  # guards the snapshot and the receiving end
        self._changed = threading.Condition(self._lock)
        self._send_lock = threading.Lock()
        self._snapshot = LinkSnapshot(taken_s=time.monotonic())
        self._stats: dict[str, float] = {}
        self._ended: str | None = None  # why the child is gone
        self._sent_s = 0.0
        self._output: tuple | None = None  # the last output wish sent
        self._closing = False
        ours, theirs = socket.socketpair()
        self._conn = Connection(ours.detach())
        child_fd = theirs.detach()
        try:
            self._child = subprocess.Popen(
                [sys.executable, '-m', 'worm_ros.pump_link.process', str(child_fd)],
                pass_fds=(child_fd,))
        finally:
            os.close(child_fd)
        self._send(('config', config, host_timeout_s, rt_priority))
        self._reader = threading.Thread(target=self._read, name='pump-link-owner', daemon=True)

    # ---- owner API, as PumpLink's -----------------------------------------------------------

    @property
    def pid(self) -> int:
        """The link process's pid."""
        return self._child.pid

    def start(self) -> LinkProcess:
        self._reader.start()
        return self

    def arm(self) -> None:
        self._send(('arm',))

    def set_output(self, duty: float, valve: int, target_pa: float = 0.0) -> None:
        """As ``PumpLink.set_output``. Sent on a change, and again every ``KEEPALIVE_S``: the
        owner's calls are what proves it alive to the child."""
        output = ('output', float(duty), int(valve), float(target_pa))
        if output != self._output or time.monotonic() - self._sent_s >= KEEPALIVE_S:
            self._output = output
            self._send(output)

    def estop(self) -> None:
        self._send(('estop',))

    def clear(self) -> None:
        self._send(('clear',))

    def safe_stop(self, timeout_s: float = 0.3) -> bool:
        """Pump off, vent and disarm; waits up to timeout_s for the board to confirm."""
        self._send(('safe_stop',))
        return self.wait_for(lambda: not self.ready or self.board_state is not None
                             and self.board_state[0] != State.ARMED, timeout_s)

    def close(self) -> None:
        """End the child (it closes the port) and wait for it (idempotent). An armed board
        stops on its own watchdog; call ``safe_stop`` first to disarm it at once."""
        with self._lock:
            if self._closing:
                return
            self._closing = True
        self._send(('close',))
        try:
            self._child.wait(CHILD_EXIT_S)
        except subprocess.TimeoutExpired:
            self._child.kill()
            self._child.wait()
        self._conn.close()

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Wait until predicate() holds (re-checked on every snapshot) or the timeout."""
        with self._changed:
            return self._changed.wait_for(lambda: self._drained() or predicate(), timeout_s)

    @property
    def ready(self) -> bool:
        return self._now().ready

    @property
    def cuts_at_target(self) -> bool:
        return self._now().cuts_at_target

    @property
    def stopped_at_target(self) -> bool:
        return self._now().stopped_at_target

    @property
    def board_state(self) -> tuple[State, BoardFault] | None:
        return self._now().board_state

    def latest(self) -> tuple[codec.Telemetry | None, float | None]:
        snapshot = self._now()
        return snapshot.telemetry, snapshot.telemetry_s

    def latest_sampled(self) -> tuple[codec.Telemetry | None, float | None, float | None]:
        snapshot = self._now()
        return snapshot.telemetry, snapshot.telemetry_s, snapshot.telemetry_sample_s

    def link_ok(self) -> bool:
        """The child's verdict, if the child is alive, spoke within the link's staleness limit
        and has not stopped the pump for the owner's silence."""
        snapshot = self._now()
        return (self._ended is None and snapshot.link_ok and not snapshot.owner_silent_s
                and time.monotonic() - snapshot.taken_s <= self.config.stale_s)

    @property
    def boot(self) -> codec.Boot | None:
        return self._now().boot

    def stats(self) -> dict[str, float]:
        with self._lock:
            self._drained()
            return dict(self._stats)

    def why_not_ok(self) -> str:
        """Why ``link_ok`` is false beyond the board's own link: the child gone or the owner
        silent; '' otherwise."""
        snapshot = self._now()
        if self._ended is not None:
            return self._ended
        if snapshot.owner_silent_s:
            return (f'the link process stopped the pump: no word from this node for '
                    f'{snapshot.owner_silent_s:.2f} s')
        return ''

    # ---- internals --------------------------------------------------------------------------

    def _send(self, message: tuple) -> None:
        with self._send_lock:
            if self._ended is not None:
                return
            try:
                self._conn.send(message)
                self._sent_s = time.monotonic()
            except (OSError, EOFError, ValueError):
                pass  # the child is gone: the reader says so

    def _now(self) -> LinkSnapshot:
        with self._lock:
            self._drained()
            return self._snapshot

    def _drained(self) -> bool:
        """Take every queued message (lock held); False, for wait_for's predicate."""
        try:
            while not self._conn.closed and self._conn.poll(0):
                self._handle(self._conn.recv())
        except (EOFError, OSError):
            self._child_ended()
        return False

    def _handle(self, message: tuple) -> None:
        kind = message[0]
        if kind == 'snapshot':
            old, self._snapshot = self._snapshot, message[1]
            if self._snapshot.stats is not None:
                self._stats = self._snapshot.stats
            self._changed.notify_all()
            tlm = self._snapshot.telemetry
            if tlm is not None and self._snapshot.telemetry_s != old.telemetry_s \
                    and self._on_telemetry is not None:
                self._on_telemetry(tlm)
        elif kind == 'log':
            log_at(self._logger, *message[1:])

    def _child_ended(self) -> None:
        if self._ended is None:
            code = self._child.poll()
            self._ended = (f'the pump link process ended (exit status {code}); the board\'s '
                           'watchdog vents' if not self._closing else 'closed')
            if not self._closing:
                self._logger.error(f'pump link: {self._ended}')
            self._changed.notify_all()

    def _read(self) -> None:
        while True:
            try:
                self._conn.poll(None)  # until something arrives, or the child's end closes
            except (OSError, EOFError, ValueError):
                with self._lock:
                    self._child_ended()
                return
            with self._lock:
                self._drained()
                if self._ended is not None:
                    return


# ---- the child ----------------------------------------------------------------------------

#: s the child gives the board to confirm it disarmed before it exits.
STOP_CONFIRM_S = 0.3


class _RelayLog:
    """The logger ``PumpLink`` writes to, relayed to the owner (already rate-limited)."""

    def __init__(self, send: Callable[[tuple], None]) -> None:
        self._send = send

    def info(self, text: str) -> None:
        self._send(('log', Level.INFO.value, text))

    def warning(self, text: str) -> None:
        self._send(('log', Level.WARNING.value, text))

    def error(self, text: str) -> None:
        self._send(('log', Level.ERROR.value, text))


class _OwnerRelay:
    """The owner's end of the child, a ``link.Companion``: it runs in the link's own I/O
    thread, so the child has one thread and no GIL to wait for. It applies the owner's wishes,
    sends snapshots, stops the pump when the owner falls silent, and ends the link (vented and
    disarmed) when the owner is gone or says close."""

    def __init__(self, conn: Connection, host_timeout_s: float) -> None:
        self._conn = conn
        # Sent without blocking (MSG_DONTWAIT) from a buffer of framed messages: an owner
        # slow to read must never stop this thread, which feeds the board's watchdog.
        self._sock = socket.socket(fileno=os.dup(conn.fileno()))
        self._out = bytearray()
        self._stats_s = float('-inf')
        self._host_timeout_s = host_timeout_s
        self.link: PumpLink | None = None
        self._armed_wanted = False
        self._heard_s = time.monotonic()
        self._owner_silent_s = 0.0
        self._snapshot_s = 0.0
        self._news = False
        self._stop_by: float | None = None  # ending: the deadline for the board's disarm

    def send(self, message: tuple) -> None:
        """Queue ``message`` in ``Connection``'s framing (a 4-byte big-endian length, then
        the pickle) and send what the socket takes now."""
        if self._stop_by is not None or len(self._out) > OUT_LIMIT_BYTES:
            return
        data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
        self._out += struct.pack('!i', len(data)) + data
        self._flush()

    def _flush(self) -> None:
        while self._out:
            try:
                sent = self._sock.send(self._out, socket.MSG_DONTWAIT)
            except BlockingIOError:
                return  # the owner is behind: the rest goes on a later wake
            except OSError:
                self._out.clear()
                self._end(time.monotonic())
                return
            del self._out[:sent]

    def close(self) -> None:
        self._sock.close()

    def telemetry_arrived(self, _tlm: codec.Telemetry) -> None:
        self._news = True

    def fileno(self) -> int:
        return self._conn.fileno()

    def deadline_s(self, now: float) -> float:
        return max(0.0, self._snapshot_s + SNAPSHOT_PERIOD_S - now)

    def service(self, now: float, readable: bool) -> None:
        link = self.link
        if readable and self._stop_by is None:
            try:
                while self._stop_by is None and self._conn.poll(0):
                    self._apply(self._conn.recv(), now)
            except (EOFError, OSError):
                self._end(now)  # the owner is gone
        if self._stop_by is not None:
            board = link.board_state
            if not link.ready or board is None or board[0] != State.ARMED or now >= self._stop_by:
                link.stop()
            return
        if self._armed_wanted and not self._owner_silent_s \
                and now - self._heard_s > self._host_timeout_s:
            self._owner_silent_s, self._news = now - self._heard_s, True
            link.set_output(0.0, Valve.VENT)
        self._flush()
        # A snapshot is queued only behind an empty buffer: one the owner has not read yet is
        # superseded by the next, not piled up.
        if (self._news or now - self._snapshot_s >= SNAPSHOT_PERIOD_S) and not self._out:
            self._news, self._snapshot_s = False, now
            self.send(('snapshot', self._snapshot(now)))

    def _apply(self, message: tuple, now: float) -> None:
        self._heard_s, self._owner_silent_s = now, 0.0
        verb, link = message[0], self.link
        self._news = self._news or verb != 'output'
        if verb == 'output':
            link.set_output(*message[1:])
        elif verb == 'arm':
            self._armed_wanted = True
            link.arm()
        elif verb == 'estop':
            link.estop()
        elif verb == 'clear':
            link.clear()
        elif verb == 'safe_stop':
            self._armed_wanted = False
            link.safe_stop(timeout_s=0.0)
        elif verb == 'close':
            self._end(now)

    def _end(self, now: float) -> None:
        """Vent and disarm, then stop once the board confirms (or ``STOP_CONFIRM_S``)."""
        if self._stop_by is None:
            self._stop_by = now + STOP_CONFIRM_S
            self.link.safe_stop(timeout_s=0.0)

    def _snapshot(self, now: float) -> LinkSnapshot:
        link = self.link
        tlm, tlm_s, sample_s = link.latest_sampled()
        return LinkSnapshot(taken_s=now, ready=link.ready, cuts_at_target=link.cuts_at_target,
                            stopped_at_target=link.stopped_at_target,
                            board_state=link.board_state, telemetry=tlm, telemetry_s=tlm_s,
                            telemetry_sample_s=sample_s,
                            link_ok=link.link_ok(), boot=link.boot, stats=self._stats(now),
                            owner_silent_s=self._owner_silent_s)

    def _stats(self, now: float) -> dict[str, float] | None:
        if now - self._stats_s < STATS_PERIOD_S:
            return None
        self._stats_s = now
        return self.link.stats()


def take_real_time_priority(priority: int) -> str | None:
    """Put this process on ``SCHED_FIFO`` at ``priority`` (0: leave it as it is); None when
    done, else why it could not be."""
    if priority == 0:
        return None
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as error:  # EPERM without CAP_SYS_NICE or an rtprio limit
        return f'real-time priority {priority} (SCHED_FIFO) refused: {error.strerror}'
    return None


def serve(conn: Connection) -> int:
    """Run a ``PumpLink`` for the owner at the other end of ``conn``, in this thread, until the
    owner closes it or says 'close'; 0 on a clean end."""
    kind, config, host_timeout_s, rt_priority = conn.recv()
    if kind != 'config':
        raise ValueError(f'pump link process: expected its configuration first, got {kind!r}')
    relay = _OwnerRelay(conn, host_timeout_s)
    log = _RelayLog(relay.send)
    refused = take_real_time_priority(rt_priority)
    if refused:
        log.warning(f'pump link: {refused}; on the normal scheduler a busy machine can delay '
                    "the link past the board's watchdog")
    link = PumpLink(config, log, on_telemetry=relay.telemetry_arrived)
    relay.link = link
    link.set_output(0.0, Valve.VENT)
    try:
        link.serve(relay)
    finally:
        link.close()
        relay.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or not args[0].isdigit():
        print('usage: python -m worm_ros.pump_link.process FD (started by LinkProcess)',
              file=sys.stderr)
        return 2
    with Connection(int(args[0])) as conn:
        return serve(conn)


if __name__ == '__main__':
    # Serve from the module under its package name, so that what is pickled to the owner is
    # worm_ros.pump_link.process.LinkSnapshot, not __main__.LinkSnapshot.
    from worm_ros.pump_link import process
    sys.exit(process.main())
