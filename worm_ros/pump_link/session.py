"""The host's protocol session with one pump-driver board (docs/protocol.md), without I/O.

``LinkSession`` is fed the bytes the board sent and the current monotonic time, and returns the
frames to write and the events that happened; it never touches a port, a thread or the clock,
so it is tested with a fake clock (tests/serial/test_session.py). ``PumpLink`` (link.py) is the
transport that drives it. Not thread-safe: its owner serialises the calls.

What it does: handshakes (``HELLO`` with the newest protocol version, the older one to a board
that refuses it with ``ERR VERSION``, then ``LIM`` and ``RATE``), keeps one command in flight,
retransmits it with the same seq when no reply comes (at once on ``$? ERR CRC``), restarts the
handshake after three lost commands in a row or a board reset (``BOOT``, or uptime going
backwards other than its 32-bit wrap), clears a LINK-only fault by itself and otherwise drives
the board towards the owner's wishes: ``ESTOP``, ``CLEAR``, ``ARM``, ``DISARM``, ``SET`` or
(a pressure target with a version-2 board) ``INFLATE`` on a change, ``PING`` as heartbeat.
"""
from __future__ import annotations

import enum
import random
import statistics
from collections import deque
from dataclasses import dataclass, field

from worm_ros.bits import flag_names
from worm_sim.vocabulary import Valve
from worm_ros.pump_link import codec
from worm_ros.pump_link.codec import BoardFault, FrameEvent, State, Verb


class Phase(enum.Enum):
    DOWN = 'down'    # no port
    HELLO = 'hello'  # sending HELLO until answered
    SETUP = 'setup'  # sending LIM and RATE
    READY = 'ready'  # driving the board towards the owner's wishes


class Level(enum.Enum):
    INFO = 'info'
    WARNING = 'warning'
    ERROR = 'error'


@dataclass(frozen=True)
class SessionConfig:
    """What the session needs to know; ``link.LinkConfig`` adds the port's settings."""
    arm_timeout_ms: int = 500       # the board's link watchdog
    heartbeat_s: float = 0.1        # a command or PING at least this often while armed
    reply_timeout_s: float = 0.2    # then retransmit
    max_retries: int = 3            # then the command is lost; 3 lost in a row: re-handshake
    telemetry_hz: int = 50
    stale_s: float = 0.25           # telemetry older than this: link not ok
    max_pressure_pa: int = 15000    # board's own over-pressure vent
    max_on_ms: int = 10000          # board's pump on-time limit
    max_duty: int = codec.DUTY_FULL

    def __post_init__(self) -> None:
        """Refuse, by name, what the board would refuse at every handshake."""
        ranges = {'arm_timeout_ms': codec.ARM_TIMEOUT_MS_RANGE,
                  'telemetry_hz': (1, codec.TELEMETRY_HZ_MAX),
                  'max_pressure_pa': codec.LIM_PRESSURE_PA_RANGE,
                  'max_on_ms': codec.LIM_ON_MS_RANGE,
                  'max_duty': (0, codec.DUTY_FULL),
                  'max_retries': (0, 100)}
        for name, (low, high) in ranges.items():
            value = getattr(self, name)
            if not (isinstance(value, int) and low <= value <= high):
                raise ValueError(f'{name}: must be an integer in {low}..{high}, got {value!r}')
        if not 0.0 < self.heartbeat_s < self.arm_timeout_ms / 1000:
            raise ValueError(f'heartbeat_s: must be in (0, arm_timeout_ms = '
                             f'{self.arm_timeout_ms} ms), got {self.heartbeat_s} s')
        for name in ('reply_timeout_s', 'stale_s'):
            if not getattr(self, name) > 0.0:
                raise ValueError(f'{name}: must be > 0 s, got {getattr(self, name)}')


#: Lost commands in a row after which the board counts as gone and the handshake restarts.
LOST_IN_ROW_LIMIT = 3
#: ms: an uptime that goes backwards by less than this past 2**32 ms is the counter's wrap
#: (every 49.7 days), not a reset; a telemetry gap longer than this across a wrap reads as one.
UPTIME_WRAP_WINDOW_MS = 60_000
#: s of telemetry over which the board's clock is mapped onto the host's (:class:`BoardClock`)
BOARD_CLOCK_WINDOW_S = 10.0


class BoardClock:
    """The host's monotonic time [s] at which the board took a sample, from the board's uptime.

    A telemetry line arrives some time after its sample: the board's transmit queue, the wire,
    the host's scheduling, and the telemetry period when the host reads the newest line later.
    Its arrival minus the uptime it reports is the two clocks' offset plus that delay; the
    smallest over the last ``window_s`` of arrivals is the offset plus the link's shortest
    delay (a line sent at once and read at once), so ``uptime + that minimum`` is the sample's
    host time within the shortest delay, free of the jitter of the rest. The window follows a
    board crystal's drift (100 ppm is 1 ms in 10 s). ``reset`` at a new boot.
    """

    def __init__(self, window_s: float = BOARD_CLOCK_WINDOW_S) -> None:
        self.window_s = window_s
        self._offsets: deque[tuple[float, float]] = deque()  # (arrival, offset), offsets rising

    def reset(self) -> None:
        self._offsets.clear()

    def sample_s(self, uptime_s: float, arrival_s: float) -> float:
        """The host time [s] of the sample the board stamped ``uptime_s`` [s] (unwrapped),
        whose line arrived at ``arrival_s`` [s]; never after the arrival."""
        offsets, offset = self._offsets, arrival_s - uptime_s
        while offsets and offsets[-1][1] >= offset:
            offsets.pop()
        offsets.append((arrival_s, offset))
        while offsets[0][0] < arrival_s - self.window_s:
            offsets.popleft()
        return min(uptime_s + offsets[0][1], arrival_s)


@dataclass(frozen=True)
class LogRecord:
    key: str  # messages of one key are rate-limited together
    level: Level
    message: str


@dataclass(frozen=True)
class Replied:
    verb: Verb
    args: tuple[int, ...]
    reply: codec.Reply
    rtt_s: float


@dataclass(frozen=True)
class BoardReset:
    why: str


@dataclass(frozen=True)
class FaultLatched:
    faults: BoardFault
    name: str


Event = codec.Telemetry | Replied | BoardReset | FaultLatched | LogRecord


@dataclass
class Output:
    frames: list[bytes] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)


@dataclass
class _Inflight:
    seq: int
    verb: Verb
    args: tuple[int, ...]
    frame: bytes
    sent_s: float
    tries: int = 1


@dataclass
class BoardModel:
    """What the host knows of the board, from replies and current telemetry."""
    state: State = State.DISARMED
    faults: BoardFault = BoardFault(0)
    duty: int = 0
    valve: int = Valve.VENT
    target_pa: int = 0  # INFLATE's target in force (version 2); duty 0 with one: stopped there


COUNTERS = ('frames_rx', 'frames_tx', 'crc_errors', 'syntax_errors', 'garbage_bytes', 'resyncs',
            'overlong', 'board_crc_errors', 'board_errors', 'retransmits', 'lost_commands',
            'stray_replies', 'connect_failures', 'reconnects', 'handshakes', 'board_resets',
            'link_faults_cleared', 'telemetry', 'protocol_fallbacks')


class LatencyWindow:
    """The latest latency samples (s), summarised in ms."""

    def __init__(self, size: int = 500) -> None:
        self.samples: deque[float] = deque(maxlen=size)

    def add(self, seconds: float) -> None:
        self.samples.append(seconds)

    def summary(self, prefix: str) -> dict[str, float]:
        if not self.samples:
            return {}
        data = list(self.samples) * (2 if len(self.samples) == 1 else 1)  # quantiles needs two
        cuts = statistics.quantiles(data, n=100, method='inclusive')
        return {f'{prefix}_ms_mean': 1e3 * statistics.fmean(data),
                f'{prefix}_ms_p50': 1e3 * cuts[49],
                f'{prefix}_ms_p99': 1e3 * cuts[98],
                f'{prefix}_ms_max': 1e3 * max(data)}


def uptime_went_back(previous_ms: int, now_ms: int) -> bool:
    """True when the board's uptime went backwards: a reset, not the 32-bit wrap."""
    if now_ms >= previous_ms:
        return False
    forward_ms = (now_ms - previous_ms) % codec.UPTIME_MODULUS_MS
    return forward_ms > UPTIME_WRAP_WINDOW_MS


def target_on_wire(target_pa: float) -> int:
    """A pressure target (Pa gauge, 0 = none) as ``INFLATE`` carries it: whole Pa, at least 1,
    at most the board's highest limit; ValueError for a negative or NaN target."""
    if not target_pa >= 0.0:
        raise ValueError(f'target_pa: must be >= 0 Pa (0 = none), got {target_pa!r}')
    if target_pa == 0.0:
        return 0
    return max(1, round(min(target_pa, codec.LIM_PRESSURE_PA_RANGE[1])))


def fault_names(faults: BoardFault) -> str:
    """``OVERPRESSURE|ESTOP``; a bit no ``BoardFault`` names is given by its value (``0x40``)."""
    return flag_names(faults, BoardFault)


class LinkSession:
    """The protocol state machine of one host-board session; see the module docstring."""

    def __init__(self, config: SessionConfig, first_seq: int | None = None) -> None:
        self.config = config
        # the owner's wishes
        self.want_armed = False
        self.want_duty, self.want_valve = 0, Valve.VENT
        self.want_target_pa = 0
        self.estop_pending = False
        self.clear_pending = False
        # what is known of the board
        self.phase = Phase.DOWN
        self.board = BoardModel()
        self.board_known = False
        self.telemetry: codec.Telemetry | None = None
        self.telemetry_s: float | None = None
        #: the host's monotonic time of the latest telemetry's sample (:class:`BoardClock`)
        self.telemetry_sample_s: float | None = None
        self._board_clock = BoardClock()
        self.boot: codec.Boot | None = None
        self.proto: int | None = None  # the version of the current session, once HELLO is answered
        self._offer = codec.PROTO_VERSION  # the version the next HELLO offers
        # statistics
        self.counts = dict.fromkeys(COUNTERS, 0)
        self.rtt, self.cmd_to_telemetry = LatencyWindow(), LatencyWindow()
        self._tlm_times: deque[float] = deque(maxlen=400)
        self._tlm_uptimes_ms: deque[int] = deque(maxlen=400)  # unwrapped
        self._uptime_wraps = 0
        self._set_sent: dict[int, float] = {}
        self.last_tx_s: float | None = None  # when the last frame was handed out
        self.tx_gap_max_s = 0.0  # the longest the host was silent on an open port
        # protocol state
        self._assembler = codec.FrameAssembler()
        self._seq = random.randint(1, codec.SEQ_MAX) if first_seq is None else first_seq - 1
        self._inflight: _Inflight | None = None
        self._last_answered: int | None = None
        self._setup: list[tuple[Verb, tuple[int, ...]]] = []
        self._last_ok_s = float('-inf')
        self._lost_in_row = 0
        self._last_fault_text = ''

    # ---- the owner's wishes ---------------------------------------------------------------

    def set_wish(self, armed: bool | None = None, duty: int | None = None,
                 valve: int | None = None, target_pa: float | None = None) -> None:
        """Armed or not; pump duty in permille; valve ``worm_sim.vocabulary.Valve``; the
        pressure (Pa gauge) at which the board is to stop the pump by itself, 0 for none.

        A target counts only with the pump on and the valve closed, and only with a board that
        speaks version 2 (``cuts_at_target``): it is sent as ``INFLATE``, else the outputs as
        ``SET`` and the owner's own cut-off stops the pump. A target above the board's limit
        (``max_pressure_pa``, which the board refuses a target above) is sent as that limit."""
        if armed is not None:
            self.want_armed = armed
        if duty is not None:
            self.want_duty = max(0, min(codec.DUTY_FULL, int(duty)))
        if valve is not None:
            self.want_valve = int(valve)
        if target_pa is not None:
            self.want_target_pa = target_on_wire(target_pa)

    def request_estop(self) -> None:
        self.estop_pending, self.clear_pending = True, False

    def request_clear(self) -> None:
        self.clear_pending, self.estop_pending = True, False

    # ---- the transport's calls ------------------------------------------------------------

    def connected(self) -> None:
        """A port was opened: handshake from scratch."""
        self.last_tx_s = None  # the time unplugged was no silence of this host
        self._assembler = codec.FrameAssembler()
        self._restart_handshake()

    def disconnected(self) -> None:
        self.phase = Phase.DOWN
        self.board_known = False
        self._inflight = None

    def step(self, now: float, data: bytes = b'') -> Output:
        """Take the bytes received (if any) at monotonic time ``now`` (s), then send what is
        due: a retransmission, or the next command."""
        out = Output()
        if self.phase is Phase.DOWN:
            return out
        for event, line in self._assembler.push(data):
            if event is FrameEvent.LINE:
                self._line(line, now, out)
            elif event is FrameEvent.GARBAGE:
                self.counts['garbage_bytes'] += 1
            elif event is FrameEvent.RESYNC:
                self.counts['resyncs'] += 1
            else:
                self.counts['overlong'] += 1
        self._service(now, out)
        return out

    def next_deadline_s(self, now: float) -> float:
        """How long the transport may wait for bytes before calling ``step`` again (s)."""
        if self._inflight is not None:
            due = self._inflight.sent_s + self.config.reply_timeout_s - now
            return max(0.0, min(due, self.config.heartbeat_s))
        return self.config.heartbeat_s / 2

    @property
    def cuts_at_target(self) -> bool:
        """True while the board of this session stops the pump at a pressure target itself
        (a version-2 session); False for an older board and before the handshake."""
        return (self.proto is not None and self.proto >= codec.PROTO_TARGETS
                and self.phase in (Phase.SETUP, Phase.READY))

    @property
    def stopped_at_target(self) -> bool:
        """True when the latest telemetry shows the board stopped the pump (valve closed,
        armed) at the very target of the ``INFLATE`` the owner wants now."""
        verb, args = self._wanted_output()
        tlm = self.telemetry
        return (verb is Verb.INFLATE and tlm is not None and tlm.state == State.ARMED
                and tlm.valve == Valve.CLOSED and tlm.duty == 0 and tlm.target_pa == args[1])

    def link_ok(self, now: float) -> bool:
        fresh = self.telemetry_s is not None and now - self.telemetry_s <= self.config.stale_s
        return self.phase is Phase.READY and fresh

    def stats(self) -> dict[str, float]:
        out: dict[str, float] = dict(self.counts)
        out.update(self.rtt.summary('rtt'))
        out.update(self.cmd_to_telemetry.summary('cmd_to_telemetry'))
        out['tx_gap_max_s'] = self.tx_gap_max_s
        out['protocol'] = self.proto or 0  # 0: no session
        times, uptimes_ms = self._tlm_times, self._tlm_uptimes_ms
        if len(times) > 1 and times[-1] > times[0]:
            out['telemetry_hz'] = (len(times) - 1) / (times[-1] - times[0])
        if len(uptimes_ms) > 1 and uptimes_ms[-1] > uptimes_ms[0]:
            # Frames per second of the board's own clock: below the configured rate only if
            # frames were lost. (A simulated board may run slower than the wall clock, which
            # lowers telemetry_hz but not this.)
            span_s = (uptimes_ms[-1] - uptimes_ms[0]) * 1e-3
            out['telemetry_hz_board'] = (len(uptimes_ms) - 1) / span_s
        return out

    # ---- receiving ------------------------------------------------------------------------

    def _line(self, line: bytes, now: float, out: Output) -> None:
        try:
            msg = codec.decode_line(line)
        except codec.ProtocolError as error:
            self.counts['crc_errors' if error.code == 'CRC' else 'syntax_errors'] += 1
            return
        self.counts['frames_rx'] += 1
        if isinstance(msg, codec.Telemetry):
            self._telemetry(msg, now, out)
        elif isinstance(msg, codec.Reply):
            self._reply(msg, now, out)
        elif isinstance(msg, codec.Boot):
            self.boot = msg
            self._board_reset(f'board booted ({msg.reset_cause})', out)
        elif isinstance(msg, codec.FaultEvent):
            self.board.state, self.board.faults = State.FAULT, msg.faults
            out.events.append(FaultLatched(msg.faults, msg.name))
            silent = ''
            if msg.faults & BoardFault.LINK and self.last_tx_s is not None:
                silent = (f'; this host last wrote {now - self.last_tx_s:.3f} s ago, '
                          f'its longest silence so far {self.tx_gap_max_s:.3f} s')
            self._log(out, 'fault-' + msg.name, Level.WARNING, f'pump link: board latched fault '
                      f'{msg.name} (faults {int(msg.faults):02X}){silent}')

    def _board_reset(self, why: str, out: Output) -> None:
        self.counts['board_resets'] += 1
        out.events.append(BoardReset(why))
        self._log(out, 'reset', Level.WARNING, f'pump link: {why}; handshaking again')
        self._restart_handshake()

    def _telemetry(self, tlm: codec.Telemetry, now: float, out: Output) -> None:
        previous = self.telemetry
        if previous is not None and uptime_went_back(previous.uptime_ms, tlm.uptime_ms):
            if self.phase is not Phase.HELLO:
                self._board_reset('board uptime went backwards', out)
            self._tlm_uptimes_ms.clear()  # a new boot: its clock starts again
            self._board_clock.reset()
            self._uptime_wraps = 0
        elif previous is not None and tlm.uptime_ms < previous.uptime_ms:
            self._uptime_wraps += 1
        self.telemetry, self.telemetry_s = tlm, now
        self._tlm_times.append(now)
        self._tlm_uptimes_ms.append(tlm.uptime_ms + self._uptime_wraps * codec.UPTIME_MODULUS_MS)
        self.telemetry_sample_s = self._board_clock.sample_s(self._tlm_uptimes_ms[-1] * 1e-3, now)
        self.counts['telemetry'] += 1
        sent = self._set_sent.pop(tlm.last_seq, None)
        if sent is not None:
            self.cmd_to_telemetry.add(now - sent)
        current = self._inflight is None and tlm.last_seq == self._last_answered
        if self.phase in (Phase.SETUP, Phase.READY) and current:
            self.board = BoardModel(tlm.state, tlm.faults, tlm.duty, tlm.valve,
                                    tlm.target_pa or 0)
            self.board_known = True
        out.events.append(tlm)

    def _reply(self, reply: codec.Reply, now: float, out: Output) -> None:
        inflight = self._inflight
        if reply.seq is None:  # the board saw a corrupted frame: ours, most likely
            self.counts['board_crc_errors' if reply.error == 'CRC' else 'board_errors'] += 1
            if inflight is not None:
                self._retransmit(inflight, now, out)
            return
        if inflight is None or reply.seq != inflight.seq:
            self.counts['stray_replies'] += 1
            return
        self._inflight = None
        self._last_answered = reply.seq
        self._lost_in_row = 0
        self.rtt.add(now - inflight.sent_s)
        out.events.append(Replied(inflight.verb, inflight.args, reply, now - inflight.sent_s))
        if reply.ok:
            self._last_ok_s = now
            self._apply_ok(inflight)
        else:
            self.counts['board_errors'] += 1
            self.board_known = False  # learn the truth from the next telemetry
            self._refused(inflight, reply, out)

    def _apply_ok(self, cmd: _Inflight) -> None:
        """Update the board model for an accepted command."""
        board = self.board
        if cmd.verb in (Verb.HELLO, Verb.ARM, Verb.SET, Verb.DISARM, Verb.ESTOP, Verb.CLEAR):
            board.target_pa = 0  # each sets the outputs anew, without a target
        if cmd.verb is Verb.HELLO:
            self.proto = cmd.args[0]
            self.phase = Phase.SETUP
            self._setup = [(Verb.LIM, (self.config.max_pressure_pa, self.config.max_on_ms,
                                       self.config.max_duty)),
                           (Verb.RATE, (self.config.telemetry_hz,))]
            self.counts['handshakes'] += 1  # the board's state is learnt from telemetry
        elif cmd.verb is Verb.ARM:
            board.state, board.duty, board.valve = State.ARMED, 0, Valve.VENT
        elif cmd.verb is Verb.SET:
            board.duty, board.valve = cmd.args
        elif cmd.verb is Verb.INFLATE:
            (board.duty, board.target_pa), board.valve = cmd.args, Valve.CLOSED
        elif cmd.verb is Verb.DISARM:
            if board.state is State.ARMED:
                board.state = State.DISARMED
            board.duty, board.valve = 0, Valve.VENT
        elif cmd.verb is Verb.ESTOP:
            board.state, board.faults = State.FAULT, board.faults | BoardFault.ESTOP
            board.duty, board.valve = 0, Valve.VENT
            self.estop_pending = False
        elif cmd.verb is Verb.CLEAR:
            board.state, board.faults = State.DISARMED, BoardFault(0)
            board.duty, board.valve = 0, Valve.VENT
            self.clear_pending = False
            self.board_known = True

    def _refused(self, cmd: _Inflight, reply: codec.Reply, out: Output) -> None:
        offered = cmd.args[0] if cmd.verb is Verb.HELLO else None
        if reply.error == 'VERSION' and offered is not None and offered > codec.PROTO_VERSION_MIN:
            self._offer = offered - 1
            self.counts['protocol_fallbacks'] += 1
            self._log(out, 'hello', Level.WARNING, f'pump link: board refused protocol {offered}; '
                      f'offering {self._offer}' + (': it cannot stop the pump at a pressure '
                      'target itself, the host does' if self._offer < codec.PROTO_TARGETS else ''))
        elif cmd.verb is Verb.HELLO:
            self._log(out, 'hello', Level.ERROR, f'pump link: board refused HELLO ({reply.error}); '
                      f'it speaks protocol {self.boot.proto if self.boot else "?"}')
        elif cmd.verb is Verb.CLEAR:
            self.clear_pending = False
            self._log(out, 'clear', Level.WARNING, 'pump link: board refused CLEAR: a fault '
                      'condition persists (pressure above the limit or an implausible sensor)')
        elif cmd.verb in (Verb.LIM, Verb.RATE):
            self._log(out, 'setup', Level.ERROR, f'pump link: board refused {cmd.verb.value} '
                      f'{cmd.args} ({reply.error})')
        else:
            self._log(out, 'refused', Level.WARNING, f'pump link: board refused '
                      f'{cmd.verb.value} {cmd.args} ({reply.error})')

    # ---- sending --------------------------------------------------------------------------

    def _send(self, verb: Verb, args: tuple[int, ...], now: float, out: Output) -> None:
        self._seq = codec.next_seq(self._seq)
        cmd = _Inflight(self._seq, verb, args, codec.encode_command(self._seq, verb, *args), now)
        self._inflight = cmd
        if verb in (Verb.SET, Verb.INFLATE):
            self._set_sent[cmd.seq] = now
            if len(self._set_sent) > 64:
                self._set_sent.pop(next(iter(self._set_sent)))
        self._emit(cmd, now, out)

    def _retransmit(self, cmd: _Inflight, now: float, out: Output) -> None:
        if cmd.tries > self.config.max_retries:
            self._command_lost(out)
            return
        cmd.tries += 1
        self.counts['retransmits'] += 1
        self._emit(cmd, now, out)

    def _emit(self, cmd: _Inflight, now: float, out: Output) -> None:
        cmd.sent_s = now
        out.frames.append(cmd.frame)
        self.counts['frames_tx'] += 1
        if self.last_tx_s is not None:
            self.tx_gap_max_s = max(self.tx_gap_max_s, now - self.last_tx_s)
        self.last_tx_s = now

    def _command_lost(self, out: Output) -> None:
        self._inflight = None
        self.counts['lost_commands'] += 1
        self._lost_in_row += 1
        if self.phase is not Phase.HELLO and self._lost_in_row >= LOST_IN_ROW_LIMIT:
            self._lost_in_row = 0
            self._log(out, 'silent', Level.WARNING,
                      'pump link: board stopped answering; handshaking again')
            self._restart_handshake()

    def _restart_handshake(self) -> None:
        self.phase = Phase.HELLO
        self.proto, self._offer = None, codec.PROTO_VERSION  # the board may have been replaced
        self.board_known = False
        self._inflight = None
        self._last_answered = None

    def _service(self, now: float, out: Output) -> None:
        cmd = self._inflight
        if cmd is not None:
            if now - cmd.sent_s >= self.config.reply_timeout_s:
                if cmd.verb is Verb.HELLO and cmd.tries > self.config.max_retries:
                    self._inflight = None  # the board may be in its bootloader: keep trying
                    self._log(out, 'hello', Level.WARNING,
                              'pump link: board does not answer HELLO yet')
                else:
                    self._retransmit(cmd, now, out)
            return
        nxt = self._next_command(now, out)
        if nxt is not None:
            self._send(*nxt, now, out)

    def _next_command(self, now: float, out: Output) -> tuple[Verb, tuple[int, ...]] | None:
        if self.phase is Phase.HELLO:
            return Verb.HELLO, (self._offer,)
        if self.phase is Phase.SETUP:
            if self._setup:
                return self._setup.pop(0)
            self.phase = Phase.READY
        if self.estop_pending:
            return Verb.ESTOP, ()
        if self.clear_pending:
            return Verb.CLEAR, ()
        heartbeat_due = now - self._last_ok_s >= self.config.heartbeat_s
        if not self.board_known:  # wait for current telemetry, but keep the watchdog fed
            return (Verb.PING, ()) if heartbeat_due else None
        board = self.board
        if board.state is State.FAULT:
            if board.faults == BoardFault.LINK:
                # The board vented because it heard nothing; we are back, so resume.
                self.counts['link_faults_cleared'] += 1
                self._log(out, 'linkfault', Level.WARNING, 'pump link: board had tripped its '
                          'link watchdog (it vented); clearing and re-arming')
                return Verb.CLEAR, ()
            text = f'board fault {fault_names(board.faults)}'
            if text != self._last_fault_text:
                self._last_fault_text = text
                self._log(out, 'boardfault', Level.WARNING, f'pump link: {text}; needs a reset')
            return None
        self._last_fault_text = ''
        if board.state is State.DISARMED:
            return (Verb.ARM, (self.config.arm_timeout_ms,)) if self.want_armed else None
        if not self.want_armed:
            return Verb.DISARM, ()
        wanted = self._wanted_output()
        if not self._board_has(*wanted):
            return wanted
        return (Verb.PING, ()) if heartbeat_due else None

    def _wanted_output(self) -> tuple[Verb, tuple[int, ...]]:
        """The command that sets the outputs the owner wants (see ``set_wish``)."""
        duty, valve, target_pa = self.want_duty, self.want_valve, self.want_target_pa
        if target_pa and duty and valve == Valve.CLOSED and self.cuts_at_target:
            return Verb.INFLATE, (duty, min(target_pa, self.config.max_pressure_pa))
        return Verb.SET, (duty, valve)

    def _board_has(self, verb: Verb, args: tuple[int, ...]) -> bool:
        """Whether the board's outputs are already those of the command ``verb args``."""
        board = self.board
        if verb is Verb.INFLATE:  # pumping towards the target, or stopped there by the board
            duty, target_pa = args
            return (board.valve == Valve.CLOSED and board.target_pa == target_pa
                    and board.duty in (duty, 0))
        return (board.duty, board.valve, board.target_pa) == (*args, 0)

    @staticmethod
    def _log(out: Output, key: str, level: Level, message: str) -> None:
        out.events.append(LogRecord(key, level, message))
