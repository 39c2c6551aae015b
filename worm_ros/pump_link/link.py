"""The host end of the pump-driver link: one I/O thread that owns the serial port.

It connects (retrying about once a second, with rate-limited logging), handshakes, sets the
limits and the telemetry rate, arms, and then keeps the board in the state its owner wants:
``set_output`` only records the wish and wakes the thread, which sends ``SET`` (or ``PING`` as
heartbeat), one command in flight at a time, retransmitted with the same sequence number when
no reply comes. Garbage, partial, over-long and corrupted lines are counted, never fatal. A
board reset (``BOOT``, or uptime going backwards) restarts the handshake. No ROS in here.
"""
from __future__ import annotations

import logging
import os
import random
import select
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import serial

from worm_ros.bits import flag_names
from worm_ros.pump_link import codec
from worm_ros.pump_link.codec import Fault, FrameEvent, State


#: s a write may block before the port counts as lost. pyserial also raises when the thread
#: was merely descheduled that long mid-write (the bytes were written), so it is kept well
#: above a busy machine's stalls; the board's own watchdog (``ARM`` timeout) bounds the harm
#: of a port that really stopped taking bytes.
WRITE_TIMEOUT_S = 2.0


@dataclass(frozen=True)
class LinkConfig:
    port: str
    baud: int = 115200
    arm_timeout_ms: int = 500       # the board's link watchdog
    heartbeat_s: float = 0.1        # a command or PING at least this often while armed
    reply_timeout_s: float = 0.2    # then retransmit
    max_retries: int = 3            # then the command is lost; 3 lost in a row: re-handshake
    reconnect_s: float = 1.0
    telemetry_hz: int = 50
    stale_s: float = 0.25           # telemetry older than this: link not ok
    max_pressure_pa: int = 15000    # board's own over-pressure vent
    max_on_ms: int = 10000          # board's pump on-time limit
    max_duty: int = codec.DUTY_FULL
    log_period_s: float = 30.0      # repeated link complaints are logged at most this often


class RateLimitedLog:
    """Logs a message of a given key at most once per period, counting what it held back."""

    def __init__(self, logger, period_s: float) -> None:
        self._logger, self._period_s = logger, period_s
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def __call__(self, key: str, level: str, message: str) -> None:
        now = time.monotonic()
        if now - self._last.get(key, -1e9) < self._period_s:
            self._held[key] = self._held.get(key, 0) + 1
            return
        held = self._held.pop(key, 0)
        self._last[key] = now
        text = message + (f' ({held} similar messages held back)' if held else '')
        # One call site per severity: rclpy's logger refuses a site that changes severity.
        if level == 'info':
            self._logger.info(text)
        elif level == 'warning':
            self._logger.warning(text)
        else:
            self._logger.error(text)


class _Stat:
    """A window of latency samples (s) reported in ms."""

    def __init__(self) -> None:
        self.samples: deque[float] = deque(maxlen=500)

    def add(self, seconds: float) -> None:
        self.samples.append(seconds)

    def summary(self, prefix: str) -> dict[str, float]:
        if not self.samples:
            return {}
        ordered = sorted(self.samples)
        return {f'{prefix}_ms_mean': 1e3 * sum(ordered) / len(ordered),
                f'{prefix}_ms_p50': 1e3 * ordered[len(ordered) // 2],
                f'{prefix}_ms_p99': 1e3 * ordered[min(len(ordered) - 1, int(len(ordered) * 0.99))],
                f'{prefix}_ms_max': 1e3 * ordered[-1]}


@dataclass
class _Inflight:
    seq: int
    verb: str
    args: tuple[int, ...]
    frame: bytes
    first_sent_s: float
    sent_s: float
    tries: int = 1


@dataclass
class _Board:
    """What the host knows of the board, from replies and current telemetry."""
    state: State = State.DISARMED
    faults: Fault = Fault(0)
    duty: int = 0
    valve: int = codec.VALVE_VENT


COUNTERS = ('frames_rx', 'frames_tx', 'crc_errors', 'syntax_errors', 'garbage_bytes', 'resyncs',
            'overlong', 'board_crc_errors', 'board_errors', 'retransmits', 'lost_commands',
            'stray_replies', 'connect_failures', 'reconnects', 'handshakes', 'board_resets', 'link_faults_cleared',
            'telemetry')


class PumpLink:
    """Keeps one pump-driver board in the state its owner asks for."""

    def __init__(self, config: LinkConfig, logger=None,
                 on_telemetry: Callable[[codec.Telemetry], None] | None = None) -> None:
        self.config = config
        self._log = RateLimitedLog(logger or logging.getLogger('pump_link'), config.log_period_s)
        self._on_telemetry = on_telemetry
        self._lock = threading.RLock()  # predicates of wait_for take it again
        self._changed = threading.Condition(self._lock)
        # the owner's wishes
        self._want_armed = False
        self._want_duty, self._want_valve = 0, codec.VALVE_VENT
        self._estop_pending = False
        self._clear_pending = False
        # link state (I/O thread; read by others under the lock)
        self._ser: serial.Serial | None = None
        self._phase = 'down'  # down | hello | setup | ready
        self._board = _Board()
        self._board_known = False
        self._telemetry: codec.Telemetry | None = None
        self._telemetry_s: float | None = None
        self._boot: codec.Boot | None = None
        self._counts = dict.fromkeys(COUNTERS, 0)
        self._rtt, self._cmd_to_tlm = _Stat(), _Stat()
        self._tlm_times: deque[float] = deque(maxlen=400)
        self._tlm_uptimes_ms: deque[int] = deque(maxlen=400)
        self._set_sent: dict[int, float] = {}
        self._last_fault_text = ''
        # I/O thread only
        self._assembler = codec.FrameAssembler()
        self._seq = random.randint(1, codec.SEQ_MAX)
        self._inflight: _Inflight | None = None
        self._last_answered: int | None = None
        self._setup: list[tuple[str, tuple[int, ...]]] = []
        self._last_ok_s = 0.0
        self._last_tx_s: float | None = None  # monotonic s of the last frame written
        self._tx_gap_max_s = 0.0  # the longest the host was silent on an open port
        self._lost_in_row = 0
        self._next_connect_s = 0.0
        self._connect_failures = 0
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._stop = False
        self._thread = threading.Thread(target=self._run, name='pump-link', daemon=True)

    # ---- owner API (any thread, non-blocking unless stated) -------------------------------

    def start(self) -> PumpLink:
        self._thread.start()
        return self

    def arm(self) -> None:
        self._wish(_want_armed=True)

    def set_output(self, duty: float, valve: int) -> None:
        """Pump duty in [0, 1], valve VALVE_CLOSED/VALVE_VENT."""
        permille = max(0, min(codec.DUTY_FULL, round(duty * codec.DUTY_FULL)))
        with self._lock:
            unchanged = (self._want_duty, self._want_valve) == (permille, int(valve))
        if not unchanged:
            self._wish(_want_duty=permille, _want_valve=int(valve))

    def estop(self) -> None:
        """Latch an e-stop on the board (pump off, vent) until ``clear``."""
        self._wish(_estop_pending=True, _clear_pending=False)

    def clear(self) -> None:
        """Clear the board's latched faults (and an e-stop); it re-arms if armed is wanted."""
        self._wish(_clear_pending=True, _estop_pending=False)

    def safe_stop(self, timeout_s: float = 0.3) -> bool:
        """Pump off, vent and disarm; waits up to timeout_s for the board to confirm."""
        self._wish(_want_armed=False, _want_duty=0, _want_valve=codec.VALVE_VENT)
        return self.wait_for(lambda: self._phase != 'ready' or self._board_known and
                             self._board.state != State.ARMED, timeout_s)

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
        return self._phase == 'ready'

    @property
    def board_state(self) -> tuple[State, Fault] | None:
        with self._lock:
            return (self._board.state, self._board.faults) if self._board_known else None

    def latest(self) -> tuple[codec.Telemetry | None, float | None]:
        """The latest telemetry and the monotonic time it arrived."""
        with self._lock:
            return self._telemetry, self._telemetry_s

    def link_ok(self) -> bool:
        with self._lock:
            fresh = (self._telemetry_s is not None and
                     time.monotonic() - self._telemetry_s <= self.config.stale_s)
            return self._phase == 'ready' and fresh

    @property
    def boot(self) -> codec.Boot | None:
        return self._boot

    def stats(self) -> dict[str, float]:
        with self._lock:
            out: dict[str, float] = dict(self._counts)
            out.update(self._rtt.summary('rtt'))
            out.update(self._cmd_to_tlm.summary('cmd_to_telemetry'))
            out['tx_gap_max_s'] = self._tx_gap_max_s
            times = list(self._tlm_times)
            uptimes_ms = list(self._tlm_uptimes_ms)
        if len(times) > 1 and times[-1] > times[0]:
            out['telemetry_hz'] = (len(times) - 1) / (times[-1] - times[0])
        if len(uptimes_ms) > 1 and uptimes_ms[-1] > uptimes_ms[0]:
            # Frames per second of the board's own clock: below the configured rate only if
            # frames were lost. (A simulated board may run slower than the wall clock, which
            # lowers telemetry_hz but not this.)
            span_s = (uptimes_ms[-1] - uptimes_ms[0]) * 1e-3
            out['telemetry_hz_board'] = (len(uptimes_ms) - 1) / span_s
        return out

    # ---- internals ------------------------------------------------------------------------

    def _wish(self, **changes) -> None:
        with self._changed:
            for name, value in changes.items():
                setattr(self, name, value)
            self._changed.notify_all()
        self._wake()

    def _wake(self) -> None:
        try:
            os.write(self._wake_w, b'x')
        except (BlockingIOError, OSError):
            pass  # already woken, or closing

    def _count(self, name: str) -> None:
        self._counts[name] += 1

    def _run(self) -> None:
        while not self._stop:
            if self._ser is None:
                self._try_connect()
                if self._ser is None:
                    self._idle(max(0.0, self._next_connect_s - time.monotonic()))
                    continue
            try:
                fds = [self._ser.fileno(), self._wake_r]
                ready, _, _ = select.select(fds, [], [], self._poll_timeout())
                if self._wake_r in ready:
                    self._drain_wake()
                if fds[0] in ready:
                    data = os.read(fds[0], 4096)
                    if not data:
                        raise OSError('port closed')
                    self._receive(data)
                self._service(time.monotonic())
            except (OSError, serial.SerialException) as error:
                self._lost(error)
            except Exception as error:  # a bug here must not end the link for good
                self._log('bug', 'error', f'pump link: unexpected {error!r}; reconnecting')
                self._lost(error)

    def _idle(self, seconds: float) -> None:
        select.select([self._wake_r], [], [], seconds)
        self._drain_wake()

    def _drain_wake(self) -> None:
        try:
            while os.read(self._wake_r, 64):
                pass
        except BlockingIOError:
            pass

    def _poll_timeout(self) -> float:
        if self._inflight is not None:
            due = self._inflight.sent_s + self.config.reply_timeout_s - time.monotonic()
            return max(0.0, min(due, self.config.heartbeat_s))
        return self.config.heartbeat_s / 2

    def _try_connect(self) -> None:
        now = time.monotonic()
        if now < self._next_connect_s:
            return
        self._next_connect_s = now + self.config.reconnect_s
        try:
            ser = serial.Serial(self.config.port, self.config.baud, timeout=0,
                                write_timeout=WRITE_TIMEOUT_S, exclusive=True)
            ser.reset_input_buffer()
        except (OSError, serial.SerialException) as error:
            self._connect_failures += 1
            with self._changed:
                self._counts['connect_failures'] += 1
                self._changed.notify_all()
            self._log('connect', 'warning',
                      f'pump link: cannot open {self.config.port} ({error}); retrying every '
                      f'{self.config.reconnect_s:g} s, attempt {self._connect_failures}')
            return
        if self._connect_failures or self._counts['handshakes']:
            self._count('reconnects')
        self._log('connected', 'info',
                  f'pump link: opened {self.config.port} after {self._connect_failures + 1} '
                  f'attempt(s)')
        self._connect_failures = 0
        self._ser = ser
        self._last_tx_s = None  # the time unplugged was no silence of this host
        self._assembler = codec.FrameAssembler()
        self._restart_handshake()

    def _disconnect(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.close()
            except (OSError, serial.SerialException):
                pass
        with self._changed:
            self._phase = 'down'
            self._board_known = False
            self._changed.notify_all()
        self._inflight = None

    def _lost(self, error: Exception) -> None:
        self._log('lost', 'warning', f'pump link: lost {self.config.port} ({error}); reconnecting')
        self._disconnect()
        self._next_connect_s = time.monotonic() + self.config.reconnect_s

    def _restart_handshake(self) -> None:
        with self._changed:
            self._phase = 'hello'
            self._board_known = False
            self._changed.notify_all()
        self._inflight = None
        self._last_answered = None

    # -- receiving

    def _receive(self, data: bytes) -> None:
        for event, line in self._assembler.push(data):
            if event is FrameEvent.LINE:
                self._line(line)
            elif event is FrameEvent.GARBAGE:
                self._count('garbage_bytes')
            elif event is FrameEvent.RESYNC:
                self._count('resyncs')
            else:
                self._count('overlong')

    def _line(self, line: bytes) -> None:
        try:
            msg = codec.decode_line(line)
        except codec.ProtocolError as error:
            self._count('crc_errors' if error.code == 'CRC' else 'syntax_errors')
            return
        self._count('frames_rx')
        now = time.monotonic()
        if isinstance(msg, codec.Telemetry):
            self._telemetry_line(msg, now)
        elif isinstance(msg, codec.Reply):
            self._reply(msg, now)
        elif isinstance(msg, codec.Boot):
            self._boot = msg
            self._board_reset(f'board booted ({msg.reset_cause})')
        elif isinstance(msg, codec.FaultEvent):
            with self._changed:
                self._board.state, self._board.faults = State.FAULT, msg.faults
                self._changed.notify_all()
            silent = ''
            if msg.faults & Fault.LINK and self._last_tx_s is not None:
                silent = (f'; this host last wrote {now - self._last_tx_s:.3f} s ago, '
                          f'its longest silence so far {self._tx_gap_max_s:.3f} s')
            self._log('fault-' + msg.name, 'warning', f'pump link: board latched fault '
                      f'{msg.name} (faults {int(msg.faults):02X}){silent}')

    def _board_reset(self, why: str) -> None:
        self._count('board_resets')
        self._log('reset', 'warning', f'pump link: {why}; handshaking again')
        self._restart_handshake()

    def _telemetry_line(self, tlm: codec.Telemetry, now: float) -> None:
        previous = self._telemetry
        if previous is not None and tlm.uptime_ms < previous.uptime_ms and self._phase != 'hello':
            self._board_reset('board uptime went backwards')
        with self._changed:
            if previous is not None and tlm.uptime_ms < previous.uptime_ms:
                self._tlm_uptimes_ms.clear()  # a new boot: its clock starts again
            self._telemetry, self._telemetry_s = tlm, now
            self._tlm_times.append(now)
            self._tlm_uptimes_ms.append(tlm.uptime_ms)
            self._counts['telemetry'] += 1
            sent = self._set_sent.pop(tlm.last_seq, None)
            if sent is not None:
                self._cmd_to_tlm.add(now - sent)
            current = self._inflight is None and tlm.last_seq == self._last_answered
            if self._phase in ('setup', 'ready') and current:
                self._board = _Board(tlm.state, tlm.faults, tlm.duty, tlm.valve)
                self._board_known = True
            self._changed.notify_all()
        if self._on_telemetry is not None:
            self._on_telemetry(tlm)

    def _reply(self, reply: codec.Reply, now: float) -> None:
        inflight = self._inflight
        if reply.seq is None:  # the board saw a corrupted frame: ours, most likely
            self._count('board_crc_errors' if reply.error == 'CRC' else 'board_errors')
            if inflight is not None:
                self._send_frame(inflight, now, retransmit=True)
            return
        if inflight is None or reply.seq != inflight.seq:
            self._count('stray_replies')
            return
        self._inflight = None
        self._last_answered = reply.seq
        self._lost_in_row = 0
        with self._changed:
            self._rtt.add(now - inflight.sent_s)
            if reply.ok:
                self._last_ok_s = now
                self._apply_ok(inflight, reply)
            else:
                self._count('board_errors')
                self._board_known = False  # learn the truth from the next telemetry
            self._changed.notify_all()
        if not reply.ok:
            self._refused(inflight, reply)

    def _apply_ok(self, cmd: _Inflight, reply: codec.Reply) -> None:
        """Update the board model for an accepted command (lock held)."""
        board = self._board
        if cmd.verb == 'HELLO':
            self._phase = 'setup'
            self._setup = [('LIM', (self.config.max_pressure_pa, self.config.max_on_ms,
                                    self.config.max_duty)),
                           ('RATE', (self.config.telemetry_hz,))]
            self._counts['handshakes'] += 1  # the board's state is learnt from telemetry
        elif cmd.verb == 'ARM':
            board.state, board.duty, board.valve = State.ARMED, 0, codec.VALVE_VENT
        elif cmd.verb == 'SET':
            board.duty, board.valve = cmd.args
        elif cmd.verb == 'DISARM':
            board.state, board.duty, board.valve = State.DISARMED, 0, codec.VALVE_VENT
        elif cmd.verb == 'ESTOP':
            board.state, board.faults = State.FAULT, board.faults | Fault.ESTOP
            board.duty, board.valve = 0, codec.VALVE_VENT
            self._estop_pending = False
        elif cmd.verb == 'CLEAR':
            board.state, board.faults = State.DISARMED, Fault(0)
            self._clear_pending = False
        if cmd.verb == 'CLEAR':
            self._board_known = True

    def _refused(self, cmd: _Inflight, reply: codec.Reply) -> None:
        if cmd.verb == 'HELLO':
            self._log('hello', 'error', f'pump link: board refused HELLO ({reply.error}); '
                      f'it speaks protocol {self._boot.proto if self._boot else "?"}')
        elif cmd.verb == 'CLEAR':
            with self._changed:
                self._clear_pending = False
            self._log('clear', 'warning', 'pump link: board refused CLEAR: a fault condition '
                      'persists (pressure above the limit or an implausible sensor)')
        elif cmd.verb in ('LIM', 'RATE'):
            self._log('setup', 'error', f'pump link: board refused {cmd.verb} {cmd.args} '
                      f'({reply.error})')
        else:
            self._log('refused', 'warning',
                      f'pump link: board refused {cmd.verb} {cmd.args} ({reply.error})')

    # -- sending

    def _send(self, verb: str, *args: int, now: float) -> None:
        self._seq = codec.next_seq(self._seq)
        cmd = _Inflight(self._seq, verb, args, codec.encode_command(self._seq, verb, *args),
                        now, now)
        self._inflight = cmd
        if verb == 'SET':
            with self._lock:
                self._set_sent[cmd.seq] = now
                if len(self._set_sent) > 64:
                    self._set_sent.pop(next(iter(self._set_sent)))
        self._send_frame(cmd, now, retransmit=False)

    def _send_frame(self, cmd: _Inflight, now: float, retransmit: bool) -> None:
        if retransmit:
            if cmd.tries > self.config.max_retries:
                self._command_lost(cmd)
                return
            cmd.tries += 1
            self._count('retransmits')
        cmd.sent_s = now
        self._ser.write(cmd.frame)
        self._count('frames_tx')
        with self._lock:
            if self._last_tx_s is not None:
                self._tx_gap_max_s = max(self._tx_gap_max_s, now - self._last_tx_s)
            self._last_tx_s = now

    def _command_lost(self, cmd: _Inflight) -> None:
        self._inflight = None
        self._count('lost_commands')
        self._lost_in_row += 1
        if self._phase != 'hello' and self._lost_in_row >= 3:
            self._lost_in_row = 0
            self._log('silent', 'warning', 'pump link: board stopped answering; handshaking again')
            self._restart_handshake()

    def _service(self, now: float) -> None:
        cmd = self._inflight
        if cmd is not None:
            if now - cmd.sent_s >= self.config.reply_timeout_s:
                if cmd.verb == 'HELLO' and cmd.tries > self.config.max_retries:
                    self._inflight = None  # the board may be in its bootloader: keep trying
                    self._log('hello', 'warning', 'pump link: board does not answer HELLO yet')
                else:
                    self._send_frame(cmd, now, retransmit=True)
            return
        nxt = self._next_command(now)
        if nxt is not None:
            self._send(nxt[0], *nxt[1], now=now)

    def _next_command(self, now: float) -> tuple[str, tuple[int, ...]] | None:
        if self._phase == 'hello':
            return 'HELLO', (codec.PROTO_VERSION,)
        if self._phase == 'setup':
            if self._setup:
                return self._setup.pop(0)
            with self._changed:
                self._phase = 'ready'
                self._changed.notify_all()
        with self._lock:
            want_armed, duty, valve = self._want_armed, self._want_duty, self._want_valve
            estop, clear = self._estop_pending, self._clear_pending
            board, known = self._board, self._board_known
        if estop:
            return 'ESTOP', ()
        if clear:
            return 'CLEAR', ()
        if not known:  # wait for current telemetry, but keep the watchdog fed
            return ('PING', ()) if now - self._last_ok_s >= self.config.heartbeat_s else None
        if board.state == State.FAULT:
            if board.faults == Fault.LINK:
                # The board vented because it heard nothing; we are back, so resume.
                self._count('link_faults_cleared')
                self._log('linkfault', 'warning', 'pump link: board had tripped its link '
                          'watchdog (it vented); clearing and re-arming')
                return 'CLEAR', ()
            text = f'board fault {fault_names(board.faults)}'
            if text != self._last_fault_text:
                self._last_fault_text = text
                self._log('boardfault', 'warning', f'pump link: {text}; needs a reset')
            return None
        self._last_fault_text = ''
        if board.state == State.DISARMED:
            return ('ARM', (self.config.arm_timeout_ms,)) if want_armed else None
        if not want_armed:
            return 'DISARM', ()
        if (board.duty, board.valve) != (duty, valve):
            return 'SET', (duty, valve)
        if now - self._last_ok_s >= self.config.heartbeat_s:
            return 'PING', ()
        return None


def fault_names(faults: Fault) -> str:
    """``OVERPRESSURE|ESTOP``; a bit no ``Fault`` names is given by its value (``0x40``)."""
    return flag_names(faults, Fault)
