"""The host end of the pump-driver link: the transport around ``session.LinkSession``.

One I/O thread owns the serial port: it connects (retrying about once a second, with
rate-limited logging), feeds the session what it reads and the monotonic time, writes the
frames the session returns and hands its events on (telemetry to ``on_telemetry``, log records
to the logger). ``set_output`` and the other owner calls only record a wish in the session and
wake the thread. Garbage, partial, over-long and corrupted lines are counted, never fatal.
No ROS in here.
"""
from __future__ import annotations

import logging
import os
import select
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import serial

from worm_sim.vocabulary import Valve
from worm_ros.pump_link import codec
from worm_ros.pump_link.codec import BoardFault, State
from worm_ros.pump_link.session import (Level, LinkSession, LogRecord, Phase, SessionConfig,
                                        fault_names, target_on_wire)

__all__ = ['Companion', 'LinkConfig', 'PumpLink', 'RateLimitedLog', 'WRITE_TIMEOUT_S',
           'fault_names', 'log_at']


#: s the port may take none of the bytes waiting for it before it counts as lost. Writes never
#: block: pyserial's blocking write waited for the port to be writable, and a pty is not while
#: its reader lags (a board emulator descheduled on a busy machine), so the link thread stood
#: still for 0.5 s with no CPU used, neither reading telemetry nor sending its heartbeat, and the
#: board's 500 ms watchdog vented. The board's own watchdog bounds the harm of a port that
#: really stopped taking bytes.
WRITE_TIMEOUT_S = 2.0


@dataclass(frozen=True, kw_only=True)
class LinkConfig(SessionConfig):
    """The session's settings plus the port's."""
    port: str
    baud: int = 115200
    reconnect_s: float = 1.0        # between attempts to open a missing port
    log_period_s: float = 30.0      # repeated link complaints are logged at most this often


class RateLimitedLog:
    """Logs a message of a given key at most once per period, counting what it held back.

    rclpy's ``throttle_duration_sec`` throttles per call site and only on an rclpy logger; the
    link has no ROS (its tests log to ``logging``), and one call site here carries many keys
    (every board fault, every refusal), each limited on its own, with a count of what was held.
    """

    def __init__(self, logger, period_s: float, clock: Callable[[], float] = time.monotonic):
        self._logger, self._period_s, self._clock = logger, period_s, clock
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def __call__(self, key: str, level: Level | str, message: str) -> None:
        now = self._clock()
        if now - self._last.get(key, -1e9) < self._period_s:
            self._held[key] = self._held.get(key, 0) + 1
            return
        held = self._held.pop(key, 0)
        self._last[key] = now
        log_at(self._logger, level, message + (f' ({held} similar messages held back)'
                                               if held else ''))


def log_at(logger, level: Level | str, text: str) -> None:
    """``text`` to ``logger`` (``info``/``warning``/``error`` methods) at ``level``."""
    # One call site per severity: rclpy's logger refuses a site that changes severity.
    level = Level(level)
    if level is Level.INFO:
        logger.info(text)
    elif level is Level.WARNING:
        logger.warning(text)
    else:
        logger.error(text)


class Companion(Protocol):
    """Work that shares the link's I/O thread (``PumpLink.serve``): a file descriptor waited on
    beside the port's, and a step after every wake. It must never block."""

    def fileno(self) -> int: ...

    def deadline_s(self, now: float) -> float:
        """How long (s) the thread may wait before ``service`` is due again."""

    def service(self, now: float, readable: bool) -> None:
        """Called after every wake; ``readable``: its descriptor has data."""


class PumpLink:
    """Keeps one pump-driver board in the state its owner asks for."""

    def __init__(self, config: LinkConfig, logger=None,
                 on_telemetry: Callable[[codec.Telemetry], None] | None = None) -> None:
        self.config = config
        self._log = RateLimitedLog(logger or logging.getLogger('pump_link'), config.log_period_s)
        self._on_telemetry = on_telemetry
        self._lock = threading.RLock()  # guards the session; predicates of wait_for take it
        self._changed = threading.Condition(self._lock)
        self._session = LinkSession(config)
        # I/O thread only
        self._ser: serial.Serial | None = None
        self._next_connect_s = 0.0
        self._connect_failures = 0
        self._tx = bytearray()  # framed bytes the port has not taken yet
        self._tx_stuck_s: float | None = None  # since when it has taken none of them
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._stop = False
        self._companion: Companion | None = None
        self._thread = threading.Thread(target=self._run, name='pump-link', daemon=True)

    # ---- owner API (any thread, non-blocking unless stated) -------------------------------

    def start(self) -> PumpLink:
        """Run the I/O in a thread of its own."""
        self._thread.start()
        return self

    def serve(self, companion: Companion) -> None:
        """Run the I/O in this thread, with ``companion``'s work, until ``stop`` (instead of
        ``start``: one thread, so nothing waits for another's GIL); the port is closed on
        return."""
        self._companion = companion
        try:
            self._run()
        finally:
            self._disconnect()

    def stop(self) -> None:
        """End ``serve`` after the current step (callable from the companion)."""
        self._stop = True
        self._wake()

    def arm(self) -> None:
        self._wish(lambda s: s.set_wish(armed=True))

    def set_output(self, duty: float, valve: int, target_pa: float = 0.0) -> None:
        """Pump duty in [0, 1], valve ``worm_sim.vocabulary.Valve``, and the pressure (Pa
        gauge) at which a version-2 board stops the pump itself, 0 for none
        (``LinkSession.set_wish``)."""
        permille = max(0, min(codec.DUTY_FULL, round(duty * codec.DUTY_FULL)))
        wish = (permille, int(valve), target_on_wire(target_pa))
        with self._lock:
            s = self._session
            unchanged = (s.want_duty, s.want_valve, s.want_target_pa) == wish
        if not unchanged:
            self._wish(lambda s: s.set_wish(duty=permille, valve=valve, target_pa=target_pa))

    def estop(self) -> None:
        """Latch an e-stop on the board (pump off, vent) until ``clear``."""
        self._wish(LinkSession.request_estop)

    def clear(self) -> None:
        """Clear the board's latched faults (and an e-stop); it re-arms if armed is wanted."""
        self._wish(LinkSession.request_clear)

    def safe_stop(self, timeout_s: float = 0.3) -> bool:
        """Pump off, vent and disarm; waits up to timeout_s for the board to confirm."""
        self._wish(lambda s: s.set_wish(armed=False, duty=0, valve=Valve.VENT))
        s = self._session
        return self.wait_for(lambda: s.phase is not Phase.READY or s.board_known and
                             s.board.state != State.ARMED, timeout_s)

    def close(self) -> None:
        """Stop the I/O thread and close the port (idempotent). Sends nothing: an armed board
        stops on its own watchdog; call ``safe_stop`` first to disarm it at once."""
        if self._stop:
            return
        self._stop = True
        self._wake()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._disconnect()
        for fd in (self._wake_r, self._wake_w):
            os.close(fd)

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Wait until predicate() holds (re-checked on every link event) or the timeout."""
        with self._changed:
            return self._changed.wait_for(predicate, timeout_s)

    @property
    def ready(self) -> bool:
        return self._session.phase is Phase.READY

    @property
    def cuts_at_target(self) -> bool:
        """True while the board stops the pump at a pressure target itself (protocol 2)."""
        with self._lock:
            return self._session.cuts_at_target

    @property
    def stopped_at_target(self) -> bool:
        """True when the board's latest telemetry shows it stopped the pump at the wanted
        target (``LinkSession.stopped_at_target``)."""
        with self._lock:
            return self._session.stopped_at_target

    @property
    def board_state(self) -> tuple[State, BoardFault] | None:
        with self._lock:
            s = self._session
            return (s.board.state, s.board.faults) if s.board_known else None

    def latest(self) -> tuple[codec.Telemetry | None, float | None]:
        """The latest telemetry and the monotonic time it arrived."""
        with self._lock:
            return self._session.telemetry, self._session.telemetry_s

    def latest_sampled(self) -> tuple[codec.Telemetry | None, float | None, float | None]:
        """The latest telemetry, the monotonic time it arrived and the monotonic time of its
        sample (the board's uptime on the host's clock, ``session.BoardClock``)."""
        with self._lock:
            session = self._session
            return session.telemetry, session.telemetry_s, session.telemetry_sample_s

    def link_ok(self) -> bool:
        with self._lock:
            return self._session.link_ok(time.monotonic())

    @property
    def boot(self) -> codec.Boot | None:
        return self._session.boot

    def stats(self) -> dict[str, float]:
        with self._lock:
            return self._session.stats()

    # ---- internals ------------------------------------------------------------------------

    def _wish(self, change: Callable[[LinkSession], None]) -> None:
        with self._changed:
            change(self._session)
            self._changed.notify_all()
        self._wake()

    def _wake(self) -> None:
        try:
            os.write(self._wake_w, b'x')
        except (BlockingIOError, OSError):
            pass  # already woken, or closing

    def _run(self) -> None:
        while not self._stop:
            if self._ser is None:
                self._try_connect()
                if self._ser is None:
                    self._idle(max(0.0, self._next_connect_s - time.monotonic()))
                    continue
            try:
                fds = [self._ser.fileno()]
                with self._lock:
                    timeout_s = self._session.next_deadline_s(time.monotonic())
                ready = self._select(fds, timeout_s)
                data = b''
                if fds[0] in ready:
                    data = os.read(fds[0], 4096)
                    if not data:
                        raise OSError('port closed')
                self._step(data)
                self._service_companion(ready)
            except (OSError, serial.SerialException) as error:
                self._lost(error)
            except Exception as error:  # a bug here must not end the link for good
                self._log('bug', Level.ERROR, f'pump link: unexpected {error!r}; reconnecting')
                self._lost(error)

    def _step(self, data: bytes) -> None:
        """Feed the session, write its frames, hand its events on."""
        with self._changed:
            out = self._session.step(time.monotonic(), data)
            self._changed.notify_all()
        for frame in out.frames:
            self._tx += frame
        self._write_pending()
        for event in out.events:
            if isinstance(event, LogRecord):
                self._log(event.key, event.level, event.message)
            elif isinstance(event, codec.Telemetry) and self._on_telemetry is not None:
                self._on_telemetry(event)

    def _write_pending(self) -> None:
        """Write what the port takes now, never waiting; OSError if it took nothing for
        ``WRITE_TIMEOUT_S``."""
        wrote = False
        while self._tx:
            try:
                written = os.write(self._ser.fileno(), self._tx)
            except BlockingIOError:
                break
            del self._tx[:written]
            wrote = True
        now = time.monotonic()
        if not self._tx or wrote:
            self._tx_stuck_s = now if self._tx else None
        elif self._tx_stuck_s is not None and now - self._tx_stuck_s > WRITE_TIMEOUT_S:
            raise OSError(f'the port took no bytes for {WRITE_TIMEOUT_S:g} s')
        elif self._tx_stuck_s is None:
            self._tx_stuck_s = now

    def _idle(self, seconds: float) -> None:
        self._service_companion(self._select([], seconds))

    def _select(self, fds: list[int], timeout_s: float) -> list[int]:
        """Wait for ``fds``, the wake pipe or the companion, at most ``timeout_s``."""
        fds = fds + [self._wake_r]
        if self._companion is not None:
            fds.append(self._companion.fileno())
            timeout_s = min(timeout_s, self._companion.deadline_s(time.monotonic()))
        ready, _, _ = select.select(fds, [], [], max(0.0, timeout_s))
        if self._wake_r in ready:
            self._drain_wake()
        return ready

    def _service_companion(self, ready: list[int]) -> None:
        companion = self._companion
        if companion is not None:
            companion.service(time.monotonic(), companion.fileno() in ready)

    def _drain_wake(self) -> None:
        try:
            while os.read(self._wake_r, 64):
                pass
        except BlockingIOError:
            pass

    def _try_connect(self) -> None:
        now = time.monotonic()
        if now < self._next_connect_s:
            return
        self._next_connect_s = now + self.config.reconnect_s
        try:
            ser = serial.Serial(self.config.port, self.config.baud, timeout=0, exclusive=True)
            ser.reset_input_buffer()
            os.set_blocking(ser.fileno(), False)  # writes go through _write_pending
        except (OSError, serial.SerialException) as error:
            self._connect_failures += 1
            with self._changed:
                self._session.counts['connect_failures'] += 1
                self._changed.notify_all()
            self._log('connect', Level.WARNING,
                      f'pump link: cannot open {self.config.port} ({error}); retrying every '
                      f'{self.config.reconnect_s:g} s, attempt {self._connect_failures}')
            return
        with self._changed:
            counts = self._session.counts
            if self._connect_failures or counts['handshakes']:
                counts['reconnects'] += 1
            self._session.connected()
            self._changed.notify_all()
        self._log('connected', Level.INFO,
                  f'pump link: opened {self.config.port} after {self._connect_failures + 1} '
                  f'attempt(s)')
        self._connect_failures = 0
        self._ser = ser

    def _disconnect(self) -> None:
        ser, self._ser = self._ser, None
        self._tx.clear()
        self._tx_stuck_s = None
        if ser is not None:
            try:
                ser.close()
            except (OSError, serial.SerialException):
                pass
        with self._changed:
            self._session.disconnected()
            self._changed.notify_all()

    def _lost(self, error: Exception) -> None:
        self._log('lost', Level.WARNING,
                  f'pump link: lost {self.config.port} ({error}); reconnecting')
        self._disconnect()
        self._next_connect_s = time.monotonic() + self.config.reconnect_s
