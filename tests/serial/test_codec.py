"""The host codec against the vectors the firmware's C codec is tested with."""
from __future__ import annotations

import dataclasses

import pytest

from worm_ros.pump_link import codec
from tests.serial.vectors import records, unescape

RECORDS = list(records())


def describe(msg: codec.Message) -> str:
    """The canonical text the vectors use for a decoded board line."""
    if isinstance(msg, codec.Telemetry):
        target = '' if msg.target_pa is None else f' target_pa={msg.target_pa}'
        return (f'telemetry uptime_ms={msg.uptime_ms} pressure_pa={msg.pressure_pa} '
                f'duty={msg.duty} valve={msg.valve} state={int(msg.state)} '
                f'faults={int(msg.faults):02X} last_seq={msg.last_seq}{target}')
    if isinstance(msg, codec.Boot):
        return (f'event BOOT proto={msg.proto} fw={msg.fw_name} version={msg.fw_version} '
                f'cause={msg.reset_cause}')
    if isinstance(msg, codec.FaultEvent):
        return f'event FAULT faults={int(msg.faults):02X} name={msg.name}'
    assert isinstance(msg, codec.Reply)
    seq = '?' if msg.seq is None else msg.seq
    text = f'reply seq={seq} ok={int(msg.ok)}'
    if msg.error:
        text += f' error={msg.error}'
    if msg.args:
        text += ' args=' + ','.join(msg.args)
    return text


def of_kind(*kinds):
    return [pytest.param(r, id=f'line{r[0]}') for r in RECORDS if r[1] in kinds]


def test_vectors_cover_every_kind():
    kinds = {r[1] for r in RECORDS}
    assert {'crc', 'frame', 'check', 'in', 'raw', 'out'} <= kinds
    assert len(RECORDS) > 50


def test_vectors_cover_both_protocol_versions():
    """Version-1 sessions (seven telemetry fields) and version-2 ones (the target field), the
    HELLO of each version answered, INFLATE sent, and a board that speaks only version 1."""
    telemetry = [codec.decode_line(r[2].encode()) for r in RECORDS
                 if r[1] == 'out' and r[2].startswith('$T ')]
    assert {t.target_pa is None for t in telemetry} == {True, False}
    assert any(t.target_pa and t.duty == 0 for t in telemetry)  # stopped at its target
    sent = [r[2] for r in RECORDS if r[1] == 'in']
    for version in range(codec.PROTO_VERSION_MIN, codec.PROTO_VERSION + 1):
        assert any(f' HELLO {version}*' in line for line in sent)
    assert any(' INFLATE ' in line for line in sent)
    assert any(r[1] == 'session' and r[2].split()[2:] == [str(codec.PROTO_VERSION_MIN)]
               for r in RECORDS)


def test_version_2_telemetry_is_version_1_telemetry_and_a_target():
    old = codec.decode_body('T 20 4 500 0 1 00 4')
    new = codec.decode_body('T 20 4 500 0 1 00 4 3000')
    assert old.target_pa is None and new.target_pa == 3000
    assert dataclasses.replace(new, target_pa=None) == old
    assert codec.decode_body('T 20 4 500 0 1 00 4 3000 77').target_pa == 3000  # a later field
    with pytest.raises(codec.ProtocolError):
        codec.decode_body('T 20 4 500 0 1 00 4 x')


@pytest.mark.parametrize('record', of_kind('crc'))
def test_crc(record):
    _, _, text, expect = record
    assert f'{codec.crc16(text.encode()):04X}' == expect


@pytest.mark.parametrize('record', of_kind('frame'))
def test_assembler_events(record):
    _, _, stream, expect = record
    events = [ev.value for ev, _ in codec.FrameAssembler().push(unescape(stream))]
    assert ' '.join(events) == expect


def test_assembler_is_indifferent_to_how_bytes_are_split():
    stream = b'xx$1 PI$1 PING*8C6F\n$2 PING*428F\r\n'
    whole = list(codec.FrameAssembler().push(stream))
    assembler = codec.FrameAssembler()
    bytewise = [ev for i in range(len(stream)) for ev in assembler.push(stream[i:i + 1])]
    assert bytewise == whole
    assert [line for ev, line in whole if ev is codec.FrameEvent.LINE] == [
        b'$1 PING*8C6F', b'$2 PING*428F']


@pytest.mark.parametrize('record', of_kind('check'))
def test_check_frame(record):
    _, _, line, expect = record
    try:
        codec.check_frame(line.encode())
        verdict = 'OK'
    except codec.ProtocolError as error:
        verdict = error.code
    assert verdict == expect


@pytest.mark.parametrize('record', of_kind('in'))
def test_host_encoder_produces_the_vector_lines(record):
    _, _, line, _ = record
    body = line[1:line.index('*')]
    assert codec.encode_frame(body) == line.encode() + b'\n'
    seq, verb, *args = body.split(' ')
    if (body.count('  ') == 0 and seq.isdigit() and 0 < int(seq) <= codec.SEQ_MAX
            and all(a.isdigit() for a in args)):
        assert codec.encode_command(int(seq), verb, *map(int, args)) == line.encode() + b'\n'


@pytest.mark.parametrize('record', of_kind('out'))
def test_host_decoder_reads_the_board_lines(record):
    _, _, line, expect = record
    assert describe(codec.decode_line(line.encode())) == expect


def test_decoder_refuses_corruption_of_every_single_bit():
    line = b'$T 20 4 500 0 1 00 4*' + b'%04X' % codec.crc16(b'T 20 4 500 0 1 00 4')
    assert isinstance(codec.decode_line(line), codec.Telemetry)
    for i in range(1, len(line)):
        for bit in range(8):
            bad = bytearray(line)
            bad[i] ^= 1 << bit
            with pytest.raises(codec.ProtocolError):
                codec.decode_line(bytes(bad))


def test_encoder_refuses_out_of_range_seq_and_long_frames():
    with pytest.raises(ValueError):
        codec.encode_command(0, 'PING')
    with pytest.raises(ValueError):
        codec.encode_frame('1 ' + 'X' * 80)
    assert codec.next_seq(65535) == 1


def bitwise_crc16_ccitt_false(data: bytes) -> int:
    """The CRC the protocol defines, bit by bit (poly 0x1021, init 0xFFFF, MSB first)."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


def test_library_crc_equals_the_defined_crc_on_every_vector_frame_and_random_bodies():
    import random
    bodies = [line[1:line.index('*')].encode() for _, kind, line, _ in RECORDS
              if kind in ('in', 'out', 'check') and '*' in line]
    rng = random.Random(15)
    bodies += [bytes(rng.randrange(0x20, 0x7F) for _ in range(rng.randrange(0, 75)))
               for _ in range(300)]
    assert len(bodies) > 300
    for body in bodies:
        assert codec.crc16(body) == bitwise_crc16_ccitt_false(body), body
