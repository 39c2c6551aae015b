"""The host link against the firmware on a pty: the host-built emulator and the .hex in simavr.

Both run in real time; every wait is on a condition with a timeout. Timing properties are
asserted on the board's clock (telemetry uptime, the emulator's EXEC stamps), never on the
host's, which a loaded machine stretches. The protocol logic itself is tested without a pty in
test_session.py.
"""
from __future__ import annotations

import logging
import os
import random
import signal
import subprocess
import sys
import threading
import time

from tests.serial.board import ROOT, WAIT_S
from tests.serial.noise import NoisyProxy
from worm_sim.vocabulary import Valve
from worm_ros.pump_link import BoardFault, LinkConfig, State, codec

CLOSED, VENT = Valve.CLOSED, Valve.VENT
#: s: the board's own watchdogs must have vented within this (4x its 500 ms link watchdog); a
#: deadline of the wait, on a machine that may be loaded, not a measurement.
VENT_DEADLINE_S = 3.0


def tlm(link):
    return link.latest()[0]


def wait_tlm(link, predicate, timeout_s=WAIT_S):
    """Wait for telemetry that satisfies predicate; fail with the last one seen."""
    ok = link.wait_for(lambda: tlm(link) is not None and predicate(tlm(link)), timeout_s)
    assert ok, f'telemetry never matched; last {tlm(link)}'
    return tlm(link)


class TelemetryLog:
    """Every telemetry line the link hands on, in order (an ``on_telemetry`` callback)."""

    def __init__(self) -> None:
        self.lines: list[codec.Telemetry] = []
        self._cond = threading.Condition()

    def __call__(self, line: codec.Telemetry) -> None:
        with self._cond:
            self.lines.append(line)
            self._cond.notify_all()

    def first(self, predicate, timeout_s=WAIT_S) -> int:
        """The index of the first line that satisfies predicate, waiting for it."""
        def found():
            return next((i for i, line in enumerate(self.lines) if predicate(line)), None)
        with self._cond:
            assert self._cond.wait_for(lambda: found() is not None, timeout_s), \
                f'telemetry never matched; last {self.lines[-1:]}'
            return found()


def armed_with(link, duty_permille, valve):
    return lambda t: (t.state == State.ARMED and t.duty == duty_permille and t.valve == valve
                      and link.ready)


def safe(st) -> bool:
    return st['duty'] == 0 and st['vent'] == 1


def running(make_board, make_link, duty_permille: int, kind: str = 'emu', **config):
    """A board and a link to it, armed, with the pump at duty_permille and the valve closed."""
    board = make_board(kind)
    link = make_link(board.link, **config)
    link.arm()
    link.set_output(duty_permille / 1000, CLOSED)
    wait_tlm(link, armed_with(link, duty_permille, CLOSED))
    return board, link


def test_arming_and_setpoints_reach_the_pins(board_kind, make_board, make_link):
    board = make_board(board_kind)
    link = make_link(board.link)
    link.set_output(1.0, CLOSED)  # not armed: nothing may move
    wait_tlm(link, lambda t: t.state == State.DISARMED and link.ready)
    assert safe(board.status())
    link.arm()
    wait_tlm(link, armed_with(link, 1000, CLOSED))
    board.wait_status(lambda s: s['duty'] == 1.0 and s['vent'] == 0)
    wait_tlm(link, lambda t: t.pressure_pa > 1500)              # inflate
    link.set_output(0.0, CLOSED)                                       # hold
    wait_tlm(link, armed_with(link, 0, CLOSED))
    held = board.wait_status(lambda s: s['duty'] == 0 and s['vent'] == 0)['pressure']
    assert held > 1500
    link.set_output(0.0, VENT)                                         # deflate
    wait_tlm(link, lambda t: t.valve == VENT and t.pressure_pa < 300)
    assert safe(board.wait_status(safe))
    assert link.stats()['telemetry_hz_board'] > 40  # none of the 50 Hz lost


def test_watchdog_vents_when_the_host_is_killed(board_kind, make_board):
    board = make_board(board_kind)
    host = subprocess.Popen([sys.executable, '-m', 'tests.serial.link_proc', str(board.link),
                             '1.0'], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert host.stdout.readline().strip() == 'ARMED'
        board.wait_status(lambda s: s['duty'] == 1.0 and s['vent'] == 0)
        os.kill(host.pid, signal.SIGKILL)
        host.wait()
        vented = board.wait_status(safe, VENT_DEADLINE_S)
    finally:
        host.kill()
        host.wait()
        host.stdout.close()
    if board_kind == 'emu':
        # By its link watchdog: LINK latched, and not before the ARM timeout had run out
        # since the last command it executed (both on the board's clock).
        assert board.status()['faults'] == BoardFault.LINK
        last_heard_ms = int(board.exec_lines()[-1].split(' ')[1])
        assert vented['t'] - last_heard_ms > LinkConfig(port='').arm_timeout_ms


def test_watchdog_vents_when_the_port_is_closed(board_kind, make_board, make_link):
    board, link = running(make_board, make_link, 1000, board_kind)
    link.close()  # no DISARM: only the board's watchdog can stop the pump now
    board.wait_status(lambda s: safe(s) and s['connected'] == 0, 2.0)


def test_overpressure_vents_and_latches_until_cleared(board_kind, make_board, make_link):
    board = make_board(board_kind)
    limit_pa, log = 3000, TelemetryLog()
    link = make_link(board.link, on_telemetry=log, max_pressure_pa=limit_pa, telemetry_hz=200)
    link.arm()
    link.set_output(1.0, CLOSED)  # the host would inflate forever
    fault_at = log.first(lambda t: t.state == State.FAULT)
    t = log.lines[fault_at]
    assert t.faults == BoardFault.OVERPRESSURE and t.duty == 0 and t.valve == VENT
    assert safe(board.status())
    # It tripped at the limit: not above it (no pumping line above the limit) and not early
    # (the last pumping line within two telemetry steps of the rise below the limit).
    pumping = [line.pressure_pa for line in log.lines[:fault_at]
               if line.state == State.ARMED and line.duty == 1000]
    steps = [b - a for a, b in zip(pumping, pumping[1:])]
    assert len(pumping) > 3 and max(pumping) <= limit_pa, pumping
    assert pumping[-1] >= limit_pa - 2 * max(steps), pumping
    wait_tlm(link, lambda t: t.pressure_pa < 1000)
    assert link.board_state == (State.FAULT, BoardFault.OVERPRESSURE)  # not cleared by the link
    link.set_output(0.0, VENT)
    link.clear()
    wait_tlm(link, armed_with(link, 0, VENT))


def test_noise_is_survived_and_no_wrong_command_runs(board_kind, make_board, make_link,
                                                     tmp_path):
    board = make_board(board_kind)
    proxy = NoisyProxy(board.link, tmp_path / 'noisy', seed=4)
    try:
        link = make_link(proxy.link)
        link.arm()
        duties = [0, 370, 520, 810, 640]
        rng = random.Random(7)
        seen = set()
        deadline = time.monotonic() + 6.0
        step = 0
        while time.monotonic() < deadline:
            duty = rng.choice(duties)
            link.set_output(duty / 1000, CLOSED if duty else VENT)
            time.sleep(0.05)  # pacing the command stream, not waiting for anything
            step += 1
            if board_kind == 'simavr' and step % 5 == 0:
                seen.add(round(board.status()['duty'] * 1000))
        link.set_output(0.52, CLOSED)
        wait_tlm(link, armed_with(link, 520, CLOSED))
        board.wait_status(lambda s: round(s['duty'] * 1000) == 520 and s['vent'] == 0)
    finally:
        proxy.close()
    stats = link.stats()
    sent = set()
    for line in proxy.host_lines:
        sent.add(codec.check_frame(line))
    if board_kind == 'emu':
        executed = board.executed()
        assert executed and set(executed) <= sent, set(executed) - sent
        # HELLO is idempotent and, by the protocol, always executed (it starts a new session);
        # every other command runs at most once per seq.
        seqs = [e.split(' ')[0] for e in executed if e.split(' ')[1] != 'HELLO']
        assert len(seqs) == len(set(seqs)), 'a retransmission was executed twice'
    else:
        assert seen <= set(duties), seen
    for name in ('crc_errors', 'garbage_bytes', 'resyncs', 'overlong', 'retransmits'):
        assert stats[name] > 0, (name, stats, proxy.injected)
    # The board refused corrupted frames (as CRC or, for a joined or cut line, other errors).
    assert stats['board_crc_errors'] + stats['board_errors'] > 0, (stats, proxy.injected)


def test_unplug_and_replug_recover_with_rate_limited_logs(make_board, make_link, caplog):
    board, link = running(make_board, make_link, 700)
    resets = link.stats()['board_resets']
    with caplog.at_level(logging.INFO, logger='pump_link'):
        board.control('unplug')
        assert link.wait_for(lambda: not link.ready, WAIT_S)
        # two reconnect attempts fail (about one per second)...
        assert link.wait_for(lambda: link.stats()['connect_failures'] >= 2, WAIT_S)
        board.control('replug')
        wait_tlm(link, armed_with(link, 700, CLOSED))
    board.wait_status(lambda s: s['duty'] == 0.7 and s['vent'] == 0)
    stats = link.stats()
    assert stats['reconnects'] >= 1 and stats['board_resets'] > resets
    complaints = [r for r in caplog.records if 'cannot open' in r.getMessage()]
    assert len(complaints) == 1, [r.getMessage() for r in complaints]


def test_board_reset_is_detected_and_the_link_rearms(make_board, make_link):
    board, link = running(make_board, make_link, 400)
    board.control('reset')
    assert link.wait_for(lambda: link.stats()['board_resets'] >= 2, 3.0)  # DTR on open + this
    wait_tlm(link, armed_with(link, 400, CLOSED))
    assert link.boot.reset_cause == 'EXT'


def test_hardware_watchdog_resets_a_hung_firmware(board_kind, make_board, make_link):
    board, link = running(make_board, make_link, 1000, board_kind)
    board.control('hang')
    assert link.wait_for(lambda: link.boot is not None and link.boot.reset_cause == 'WDT', 3.0)
    wait_tlm(link, armed_with(link, 1000, CLOSED))


def test_implausible_sensor_latches_until_cleared(board_kind, make_board, make_link):
    board, link = running(make_board, make_link, 1000, board_kind)
    board.control('sensor 0')  # a broken wire
    t = wait_tlm(link, lambda t: t.state == State.FAULT)
    assert t.faults == BoardFault.SENSOR and safe(board.status())
    link.clear()
    assert link.wait_for(lambda: link.stats()['board_errors'] >= 1, 2.0)  # CLEAR refused
    assert link.wait_for(lambda: link.board_state == (State.FAULT, BoardFault.SENSOR), 1.0)
    board.control('sensor auto')

    def clear_once() -> bool:  # refused until the board has read a plausible value again
        link.clear()
        return link.wait_for(lambda: link.board_state is not None and not link.board_state[1],
                             0.2)
    assert any(clear_once() for _ in range(10)), 'CLEAR refused with the sensor back'
    wait_tlm(link, armed_with(link, 1000, CLOSED))


def test_estop_is_forwarded_and_latched(board_kind, make_board, make_link):
    board, link = running(make_board, make_link, 1000, board_kind)
    link.estop()
    t = wait_tlm(link, lambda t: t.state == State.FAULT)
    assert t.faults == BoardFault.ESTOP and safe(board.status())
    link.clear()
    wait_tlm(link, armed_with(link, 1000, CLOSED))


def test_pump_on_time_limit(make_board, make_link):
    board = make_board('emu', '--leak-tau', '0.5')
    limit_ms, log = 400, TelemetryLog()
    link = make_link(board.link, on_telemetry=log, max_on_ms=limit_ms)
    link.arm()
    wait_tlm(link, armed_with(link, 0, VENT))
    link.set_output(0.3, CLOSED)
    fault_at = log.first(lambda t: t.state == State.FAULT)
    lines, t = log.lines, log.lines[fault_at]
    assert t.faults == BoardFault.ONTIME
    assert safe(board.status())
    # On the board's clock: the pump went on after the last line showing it off, and ran at
    # most the limit (+1 ms tick) from the first line showing it on to the last.
    on = [i for i, line in enumerate(lines[:fault_at]) if line.duty > 0]
    assert on and on == list(range(on[0], fault_at)), 'the pump stopped before the fault'
    off_ms = lines[on[0] - 1].uptime_ms
    first_on_ms, last_on_ms = lines[on[0]].uptime_ms, lines[on[-1]].uptime_ms
    assert t.uptime_ms - off_ms > limit_ms  # not early
    assert last_on_ms - first_on_ms <= limit_ms + 1  # not late
