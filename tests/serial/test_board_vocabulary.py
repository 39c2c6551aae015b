"""The board's numbers are the same on both sides: the C firmware's headers against the host's
Python constants (worm_ros/pump_link/codec.py, worm_ros/safety.py). A value changed on one side
only fails here."""
from __future__ import annotations

import dataclasses
import re

import pytest

from tests.serial.board import FIRMWARE
from worm_sim.vocabulary import REARM_FRACTION, Valve
from worm_ros import safety
from worm_ros.pump_link import codec

SRC = FIRMWARE / 'src'


def c_source(name: str) -> str:
    """A firmware source without its comments."""
    text = (SRC / name).read_text()
    return re.sub(r'/\*.*?\*/|//[^\n]*', '', text, flags=re.S)


def c_defines(name: str) -> dict[str, int]:
    """Integer ``#define``s of a header (a trailing ``u`` allowed)."""
    return {m[1]: int(m[2], 0) for m in
            re.finditer(r'^#define\s+(\w+)\s+(0x[0-9A-Fa-f]+|\d+)u?\s*$', c_source(name), re.M)}


def c_enum(name: str, enum: str) -> dict[str, int]:
    """The members of ``enum <enum> {...}`` with their values (implicit ones counted on)."""
    body = re.search(r'enum\s+' + enum + r'\s*\{(.*?)\}', c_source(name), re.S)
    assert body, f'enum {enum} not found in {name}'
    members, value = {}, -1
    for item in filter(None, (part.strip() for part in body[1].split(','))):
        member, _, explicit = item.partition('=')
        value = int(explicit.strip().rstrip('u'), 0) if explicit else value + 1
        members[member.strip()] = value
    return members


def c_strings(name: str, array: str) -> list[str]:
    """The string literals of ``... <array>[...] = {"A", "B"}``."""
    body = re.search(re.escape(array) + r'\[[^\]]*\]\s*=\s*\{(.*?)\}', c_source(name), re.S)
    assert body, f'{array} not found in {name}'
    return re.findall(r'"([^"]*)"', body[1])


def test_parsers_read_what_the_headers_say():
    """The parsers themselves: a header with a known content reads back as written."""
    assert c_enum('control.h', 'ctl_state') == {'CS_DISARMED': 0, 'CS_ARMED': 1, 'CS_FAULT': 2}
    assert set(c_defines('control.h')) >= {'DUTY_FULL', 'CLEAR_REARM_PERMILLE'}


def test_fault_bits_and_their_names_agree():
    c_bits = c_enum('control.h', 'ctl_fault')
    assert {name.removeprefix('F_'): bit for name, bit in c_bits.items()} == {
        f.name: int(f) for f in codec.BoardFault}
    # "$E FAULT" names a bit by its position in app.c's table
    names = c_strings('app.c', 'fault_names')
    assert len(names) == c_defines('control.h')['FAULT_BIT_COUNT'] == len(codec.BoardFault)
    assert {1 << i: name for i, name in enumerate(names)} == {int(f): f.name for f in codec.BoardFault}


def test_states_valves_and_duty_agree():
    states = c_enum('control.h', 'ctl_state')
    assert {name.removeprefix('CS_'): v for name, v in states.items()} == {
        s.name: int(s) for s in codec.State}
    valves = c_enum('control.h', 'ctl_valve')
    assert valves == {'VALVE_CLOSED': Valve.CLOSED, 'VALVE_VENT': Valve.VENT}
    assert c_defines('control.h')['DUTY_FULL'] == codec.DUTY_FULL


def test_the_rearm_level_after_overpressure_agrees():
    """The board refuses CLEAR above it; the host's policy re-arms below the same fraction."""
    board = c_defines('control.h')['CLEAR_REARM_PERMILLE'] / 1000
    assert board == pytest.approx(REARM_FRACTION, abs=1e-12)
    policy_default = {f.name: f.default for f in dataclasses.fields(safety.SafetyLimits)}
    assert policy_default['rearm_fraction'] == pytest.approx(REARM_FRACTION, abs=1e-12)
    # and the C code uses the named level, not a literal of its own
    assert 'CLEAR_REARM_PERMILLE' in c_source('control.c')
    assert not re.search(r'\*\s*9\s*/\s*10', c_source('control.c'))


def test_argument_ranges_agree():
    control, app = c_defines('control.h'), c_defines('app.h')
    assert (control['ARM_TIMEOUT_MIN'], control['ARM_TIMEOUT_MAX']) == codec.ARM_TIMEOUT_MS_RANGE
    assert (control['LIM_PRESSURE_MIN'], control['LIM_PRESSURE_MAX']) == codec.LIM_PRESSURE_PA_RANGE
    assert (control['LIM_ONTIME_MIN'], control['LIM_ONTIME_MAX']) == codec.LIM_ON_MS_RANGE
    assert app['TLM_MAX_HZ'] == codec.TELEMETRY_HZ_MAX


def test_protocol_version_line_length_error_codes_and_verbs_agree():
    proto = c_defines('proto.h')
    assert proto['PROTO_VERSION'] == codec.PROTO_VERSION
    assert proto['PROTO_MAX_LINE'] == codec.MAX_LINE
    errors = c_enum('proto.h', 'proto_err')
    by_value = sorted(errors.items(), key=lambda kv: kv[1])
    assert [name.removeprefix('PROTO_E_') for name, v in by_value if v] == list(codec.ERROR_CODES)
    assert c_strings('proto.c', 'err_names')[1:] == list(codec.ERROR_CODES)
    assert (proto['PROTO_VERSION_MIN'], proto['PROTO_TARGETS']) == (codec.PROTO_VERSION_MIN,
                                                                     codec.PROTO_TARGETS)
    # {"NAME", nargs, since}: the version that added it, a number or a proto.h name
    verbs = re.findall(r'\{"([A-Z]+)",\s*\d+,\s*(\w+)\}', c_source('app.c'))
    assert [name for name, _ in verbs] == [v.value for v in codec.Verb]
    since = {name: int(v) if v.isdigit() else proto[v] for name, v in verbs}
    assert since == {v.value: v.since for v in codec.Verb}
