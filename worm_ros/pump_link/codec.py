"""The one codec of the pump-driver protocol (docs/protocol.md), host side.

Pure Python, no I/O and no ROS. Its twin on the board is ``firmware/src/proto.c`` + ``app.c``;
both are tested against ``firmware/test/vectors.txt``.
"""
from __future__ import annotations

import binascii
import enum
from collections.abc import Iterator
from dataclasses import dataclass

PROTO_VERSION = 2  # the newest version this host speaks, offered first in HELLO
PROTO_VERSION_MIN = 1  # the oldest, offered to a board that refuses the newer ones
#: The version that added ``INFLATE`` and the telemetry's target field (firmware/src/proto.h).
PROTO_TARGETS = 2
MAX_LINE = 80  # '$' through the last CRC digit
SEQ_MAX = 65535

DUTY_FULL = 1000  # permille
UPTIME_MODULUS_MS = 1 << 32  # the board's uptime is a 32-bit count of ms
#: Inclusive ranges of the board's ARM and LIM arguments and its highest RATE
#: (firmware/src/control.h, app.h; a test compares).
ARM_TIMEOUT_MS_RANGE = (50, 5000)
LIM_PRESSURE_PA_RANGE = (500, 40000)
LIM_ON_MS_RANGE = (100, 60000)
TELEMETRY_HZ_MAX = 200


class State(enum.IntEnum):
    DISARMED = 0
    ARMED = 1
    FAULT = 2


class BoardFault(enum.IntFlag):
    """The board's latched fault bits on the wire (docs/protocol.md, firmware/src/control.h).
    Not the worm_msgs/PumpStatus FAULT_* bits (``worm_ros.safety.Fault``), which the serial
    backend maps them to."""

    LINK = 0x01
    OVERPRESSURE = 0x02
    ONTIME = 0x04
    SENSOR = 0x08
    ESTOP = 0x10


class Verb(enum.Enum):
    """The commands of the protocol; the value is the word on the wire."""
    HELLO = 'HELLO'
    ARM = 'ARM'
    DISARM = 'DISARM'
    SET = 'SET'
    LIM = 'LIM'
    RATE = 'RATE'
    PING = 'PING'
    ESTOP = 'ESTOP'
    CLEAR = 'CLEAR'
    INFLATE = 'INFLATE'

    @property
    def since(self) -> int:
        """The protocol version that added this command (a board answers UNKNOWN before)."""
        return PROTO_TARGETS if self is Verb.INFLATE else PROTO_VERSION_MIN


ERROR_CODES = ('CRC', 'SYNTAX', 'UNKNOWN', 'RANGE', 'STATE', 'VERSION')


class FrameEvent(enum.Enum):
    LINE = 'LINE'
    GARBAGE = 'GARBAGE'
    RESYNC = 'RESYNC'
    OVERLONG = 'OVERLONG'


class ProtocolError(ValueError):
    """A line that is not a valid frame; ``code`` is 'CRC' or 'SYNTAX'."""

    def __init__(self, code: str, detail: str) -> None:
        super().__init__(f'{code}: {detail}')
        self.code = code


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final XOR), which is
    what ``binascii.crc_hqx`` computes when started at 0xFFFF."""
    return binascii.crc_hqx(data, 0xFFFF)


def encode_frame(body: str) -> bytes:
    """'$<body>*<CRC>\\n' for an ASCII body."""
    raw = body.encode('ascii')
    line = b'$%s*%04X' % (raw, crc16(raw))
    if len(line) > MAX_LINE:
        raise ValueError(f'frame of {len(line)} characters exceeds {MAX_LINE}')
    return line + b'\n'


def encode_command(seq: int, verb: Verb | str, *args: int) -> bytes:
    """A host command frame; arguments are unsigned integers."""
    if not 1 <= seq <= SEQ_MAX:
        raise ValueError(f'seq {seq} outside 1..{SEQ_MAX}')
    word = verb.value if isinstance(verb, Verb) else verb
    return encode_frame(' '.join([str(seq), word, *(str(int(a)) for a in args)]))


def next_seq(seq: int) -> int:
    return 1 if seq >= SEQ_MAX else seq + 1


class FrameAssembler:
    """Byte stream -> candidate lines, with the receiving rules of the protocol."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._state = 'hunt'  # 'hunt' | 'frame' | 'skip'

    def push(self, data: bytes) -> Iterator[tuple[FrameEvent, bytes]]:
        for byte in data:
            if byte == 0x0D:
                continue
            if byte == 0x24:  # '$'
                resync = self._state != 'hunt'
                self._buf = bytearray(b'$')
                self._state = 'frame'
                if resync:
                    yield FrameEvent.RESYNC, b''
            elif self._state == 'hunt':
                if byte != 0x0A:
                    yield FrameEvent.GARBAGE, b''
            elif self._state == 'frame':
                if byte == 0x0A:
                    self._state = 'hunt'
                    yield FrameEvent.LINE, bytes(self._buf)
                elif len(self._buf) >= MAX_LINE:
                    self._state = 'skip'
                else:
                    self._buf.append(byte)
            elif byte == 0x0A:  # skip: the end of an over-long frame
                self._state = 'hunt'
                yield FrameEvent.OVERLONG, b''


_HEX = frozenset(b'0123456789ABCDEF')


def check_frame(line: bytes) -> str:
    """Validate one complete line ('$'...CRC digits); return its body or raise ProtocolError."""
    if len(line) < 7 or line[:1] != b'$' or line[-5:-4] != b'*' or not _HEX.issuperset(line[-4:]):
        raise ProtocolError('SYNTAX', 'not a $...*XXXX frame')
    body = line[1:-5]
    if crc16(body) != int(line[-4:], 16):
        raise ProtocolError('CRC', 'CRC mismatch')
    if any(b < 0x20 or b > 0x7E or b == 0x2A for b in body):
        raise ProtocolError('SYNTAX', 'non-printable byte in body')
    text = body.decode('ascii')
    tokens = text.split(' ')
    if not text or any(t == '' for t in tokens):
        raise ProtocolError('SYNTAX', 'empty field')
    return text


@dataclass(frozen=True)
class Telemetry:
    uptime_ms: int
    pressure_pa: int
    duty: int  # permille
    valve: int
    state: State
    faults: BoardFault
    last_seq: int
    #: Pa: the target of the INFLATE in force, 0 for none (version 2); None in a version-1
    #: session, whose telemetry has no such field. duty 0 with a target: stopped there.
    target_pa: int | None = None


@dataclass(frozen=True)
class Reply:
    seq: int | None  # None: the board could not trust the seq ('$?')
    ok: bool
    error: str | None = None
    args: tuple[str, ...] = ()


@dataclass(frozen=True)
class Event:
    name: str  # BOOT, FAULT, or one this host does not know
    args: tuple[str, ...] = ()


@dataclass(frozen=True)
class Boot:
    proto: int
    fw_name: str
    fw_version: str
    reset_cause: str


@dataclass(frozen=True)
class FaultEvent:
    faults: BoardFault
    name: str


Message = Telemetry | Reply | Boot | FaultEvent | Event


def _int(token: str) -> int:
    if not token.lstrip('-').isdigit():
        raise ProtocolError('SYNTAX', f'not a number: {token!r}')
    return int(token)


def decode_body(body: str) -> Message:
    """Decode the body of a board line."""
    kind, *fields = body.split(' ')
    try:
        if kind == 'T':
            if len(fields) < 7:  # later versions may append fields
                raise ProtocolError('SYNTAX', 'short telemetry')
            up, p, duty, valve, state = (_int(f) for f in fields[:5])
            target_pa = _int(fields[7]) if len(fields) > 7 else None
            return Telemetry(up, p, duty, valve, State(state), BoardFault(int(fields[5], 16)),
                             _int(fields[6]), target_pa)
        if kind == 'E':
            name, *args = fields or ['']
            if name == 'BOOT' and len(args) >= 4:
                return Boot(_int(args[0]), args[1], args[2], args[3])
            if name == 'FAULT' and len(args) >= 2:
                return FaultEvent(BoardFault(int(args[0], 16)), args[1])
            return Event(name, tuple(args))
        seq = None if kind == '?' else _int(kind)
        if fields[:1] == ['OK']:
            return Reply(seq, True, None, tuple(fields[1:]))
        if fields[:1] == ['ERR'] and len(fields) >= 2:
            return Reply(seq, False, fields[1], tuple(fields[2:]))
    except ValueError as error:  # a bad hex field or an unknown state
        if isinstance(error, ProtocolError):
            raise
        raise ProtocolError('SYNTAX', str(error)) from None
    raise ProtocolError('SYNTAX', f'unknown board line {body!r}')


def decode_line(line: bytes) -> Message:
    """Validate and decode one complete board line ('$'...CRC digits)."""
    return decode_body(check_frame(line))
