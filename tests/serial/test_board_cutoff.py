"""Pressure targets cut off on the board (protocol version 2, docs/protocol.md) against the
firmware on a pty: the host-built emulator and the .hex in simavr, and the emulator standing in
for a board from before version 2 (``--protocol 1``).

The peak is the emulated chamber's own (``STATUS peak=``, the true pressure, not the board's
reading of it). Every wait is on a condition with a timeout.
"""
from __future__ import annotations

import pytest

from tests.serial.board import WAIT_S
from tests.serial.test_link import TelemetryLog, armed_with, wait_tlm
from worm_sim.vocabulary import Valve
from worm_ros.pump_link import State, codec

CLOSED = Valve.CLOSED
#: The issue's bound on the peak pressure's distance from the target.
PEAK_TOLERANCE = 0.01
#: The emulated pump (firmware/host/plant.c): Pa/s at full duty into the empty chamber.
PUMP_RATE_PA_S = 4000.0
#: Pa per count of the 10-bit ADC reading the sensor (Vout/Vs = 0.04 + 0.018 * P[kPa]).
ADC_COUNT_PA = 1.0 / (0.018e-3 * 1023)
#: Pa: the harness hands simavr's ADC whole millivolts of a 5 V reference, truncated.
SIMAVR_MV_PA = ADC_COUNT_PA * 1023 / 5000


def cutoff_window_pa(kind: str, duty: float) -> tuple[float, float]:
    """(below, above): how far the chamber's peak may lie below and above the target when the
    board cuts once its reading is within half a count of it (docs/protocol.md, "Version 2").

    The reading is off by the converter's quantisation: the emulator rounds (half a count
    either way), so a reading half a count below the target may be of a pressure a whole
    count below it; the AVR's converter truncates, as simavr models it (the reading up to a
    count and a millivolt low), so the pressure is at least the reading. Above: the filter's
    truncation (3 Pa), and four 1 ms ticks of the rise (the filter ``p += (P - p) / 4``
    trails a ramp by three, the pump runs out the tick of the cut); either way the board's
    integer conversion of a count (1 Pa)."""
    rise_pa = 3.0 + 4 * duty * PUMP_RATE_PA_S * 1e-3 + 1.0
    if kind == 'emu':
        return ADC_COUNT_PA + 1.0, rise_pa
    return ADC_COUNT_PA / 2 + 1.0, ADC_COUNT_PA / 2 + SIMAVR_MV_PA + rise_pa


def stopped_at(target_pa: int):
    """Telemetry of a board that stopped its pump at ``target_pa``: armed, valve closed."""
    return lambda t: (t.state == State.ARMED and t.duty == 0 and t.valve == CLOSED
                      and t.target_pa == target_pa)


@pytest.mark.parametrize('target_pa, duty', [(3000, 0.8), (8000, 1.0)])
def test_the_board_stops_the_pump_at_the_target(board_kind, make_board, make_link, target_pa,
                                                duty):
    """Within 1 % of it on the emulated board, the chamber and the board's reading; on the
    .hex in simavr within its converter's window."""
    # A leaky chamber: after the cut the pressure falls, and the board must not pump again.
    board = make_board(board_kind, '--leak-tau', '20')
    log = TelemetryLog()
    link = make_link(board.link, on_telemetry=log)
    assert link.wait_for(lambda: link.ready, WAIT_S)
    assert link.cuts_at_target and link.stats()['protocol'] == codec.PROTO_VERSION
    link.arm()
    wait_tlm(link, armed_with(link, 0, Valve.VENT))
    board.control('pressure 0')  # the peak counts from here
    link.set_output(duty, CLOSED, target_pa)
    cut = log.first(stopped_at(target_pa))
    assert link.wait_for(lambda: link.stopped_at_target, WAIT_S)
    peak_pa = board.status()['peak']
    below, above = cutoff_window_pa(board_kind, duty)
    assert target_pa - below <= peak_pa <= target_pa + above, peak_pa
    if board_kind == 'emu':
        assert abs(peak_pa - target_pa) <= PEAK_TOLERANCE * target_pa, peak_pa
        read_peak_pa = max(t.pressure_pa for t in log.lines)  # what the host (the gait) sees
        assert abs(read_peak_pa - target_pa) <= PEAK_TOLERANCE * target_pa, read_peak_pa
    # The line of the cut shows the reading within half a count of the target ...
    assert abs(log.lines[cut].pressure_pa - target_pa) <= ADC_COUNT_PA / 2
    # ... and the board pumped towards it before, at the duty asked for.
    assert any(t.duty == round(duty * codec.DUTY_FULL) and t.target_pa == target_pa
               for t in log.lines[:cut])
    # The pump stays off while the chamber leaks below the target: a hold, not a regulation.
    log.first(lambda t: t.pressure_pa < target_pa - 100 and t.uptime_ms > log.lines[cut].uptime_ms)
    assert all(stopped_at(target_pa)(t) for t in log.lines[cut:])
    assert board.status()['peak'] == peak_pa
    if board_kind == 'emu':
        assert f'INFLATE {round(duty * codec.DUTY_FULL)} {target_pa}' in [
            e.split(' ', 1)[1] for e in board.executed()]
    # HOLD from the host (its own cut-off, later) drops the target and keeps the valve closed.
    link.set_output(0.0, CLOSED)
    wait_tlm(link, lambda t: t.duty == 0 and t.valve == CLOSED and t.target_pa == 0)


def test_an_old_board_still_works_with_the_host_cutting_off(make_board, make_link):
    board = make_board('emu', '--protocol', '1')
    log = TelemetryLog()
    link = make_link(board.link, on_telemetry=log)
    assert link.wait_for(lambda: link.ready, WAIT_S)
    stats = link.stats()
    assert not link.cuts_at_target
    assert (stats['protocol'], stats['protocol_fallbacks']) == (1, 1)
    link.arm()
    wait_tlm(link, armed_with(link, 0, Valve.VENT))
    target_pa = 3000
    link.set_output(0.8, CLOSED, target_pa)
    # The board pumps as told; the host reads the target and stops the pump (HOLD) itself.
    wait_tlm(link, lambda t: t.pressure_pa >= target_pa)
    assert not link.stopped_at_target
    link.set_output(0.0, CLOSED)
    wait_tlm(link, armed_with(link, 0, CLOSED))
    assert board.status()['peak'] >= target_pa
    assert {t.target_pa for t in log.lines} == {None}  # version-1 telemetry throughout
    executed = [e.split(' ', 1)[1] for e in board.executed()]
    assert 'HELLO 1' in executed and 'SET 800 0' in executed and 'SET 0 0' in executed
    assert not any(e.startswith(('INFLATE', 'HELLO 2')) for e in executed)


def test_the_emulator_refuses_a_protocol_it_cannot_speak(tmp_path):
    import subprocess
    from tests.serial.board import BUILD, build
    build('emu')
    for bad in ('0', '3', 'x'):
        result = subprocess.run([str(BUILD / 'wormpump-emu'), '--link', str(tmp_path / 'tty'),
                                 '--protocol', bad], capture_output=True, text=True, timeout=10)
        assert result.returncode == 2 and '--protocol' in result.stderr, bad
