"""The pump link in a process of its own (``LinkProcess``) against the emulated board: it serves
its owner as the in-process link does, and every way the owner or the link process ends leaves
the board vented.

Every wait is on a condition with a timeout; the deadlines are the wait's bound on a machine
that may be loaded, not measurements.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.serial.board import ROOT, WAIT_S
from tests.serial.test_link import CLOSED, VENT, VENT_DEADLINE_S, armed_with, safe, wait_tlm
from worm_ros.pump_link import BoardFault, LinkConfig, State
from worm_ros.pump_link.process import RT_PRIORITY_MAX, LinkProcess, take_real_time_priority

HOST_TIMEOUT_S = 0.4


@pytest.fixture
def make_process_link():
    links = []

    def make(port, **kwargs) -> LinkProcess:
        link = LinkProcess(LinkConfig(port=str(port)), **kwargs).start()
        links.append(link)
        return link
    yield make
    for link in links:
        link.safe_stop()
        link.close()


def gone_within(pid: int, timeout_s: float) -> bool:
    """Whether ``pid`` stops running within ``timeout_s`` (polled: it is not our child)."""
    deadline = time.monotonic() + timeout_s
    while alive(pid):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)  # polling interval of another process's state, not a wait for it
    return True


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped, does not)."""
    try:
        return Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


def test_the_owner_arms_inflates_and_vents_through_the_link_process(make_board,
                                                                   make_process_link):
    board = make_board('emu')
    frames = []
    link = make_process_link(board.link, on_telemetry=frames.append)
    assert link.wait_for(lambda: link.ready, WAIT_S)
    link.arm()
    link.set_output(1.0, CLOSED)
    wait_tlm(link, armed_with(link, 1000, CLOSED))
    board.wait_status(lambda s: s['duty'] == 1.0 and s['vent'] == 0)
    wait_tlm(link, lambda t: t.pressure_pa > 1500)
    link.set_output(0.0, VENT)
    wait_tlm(link, lambda t: t.valve == VENT and t.pressure_pa < 300)
    assert safe(board.wait_status(safe))
    assert link.link_ok() and link.why_not_ok() == ''
    assert link.wait_for(lambda: link.stats().get('telemetry_hz_board', 0) > 40, WAIT_S), \
        link.stats()  # statistics come once a second
    assert frames and frames[-1].uptime_ms >= frames[0].uptime_ms  # handed on, in order
    assert link.safe_stop() and link.board_state[0] == State.DISARMED


def test_a_killed_owner_has_its_link_process_vent_disarm_and_exit(make_board):
    board = make_board('emu')
    owner = subprocess.Popen([sys.executable, '-m', 'tests.serial.link_proc', str(board.link),
                              '1.0', '--process'], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        word, child_pid = owner.stdout.readline().split()
        assert word == 'ARMED'
        board.wait_status(lambda s: s['duty'] == 1.0 and s['vent'] == 0)
        os.kill(owner.pid, signal.SIGKILL)
        owner.wait()
        board.wait_status(safe, VENT_DEADLINE_S)
    finally:
        owner.kill()
        owner.wait()
        owner.stdout.close()
    # The link process disarmed the board itself: no watchdog fault was needed.
    assert board.status()['faults'] == 0
    assert any(body.endswith(' DISARM') for body in board.executed())
    assert gone_within(int(child_pid), VENT_DEADLINE_S), \
        f'the link process {child_pid} outlived its owner'


def test_an_owner_alive_but_silent_has_the_pump_stopped_and_is_told(make_board,
                                                                   make_process_link):
    board = make_board('emu')
    link = make_process_link(board.link, host_timeout_s=HOST_TIMEOUT_S)
    link.arm()
    link.set_output(1.0, CLOSED)
    wait_tlm(link, armed_with(link, 1000, CLOSED))
    # The owner now says nothing, as a node whose executor hangs.
    vented = board.wait_status(safe, VENT_DEADLINE_S)
    assert vented['faults'] == 0  # the link process, not the board's watchdog
    assert link.wait_for(lambda: not link.link_ok(), WAIT_S)
    assert 'no word from this node' in link.why_not_ok()
    link.set_output(0.0, VENT)  # the owner speaks again: the link is its own again
    assert link.wait_for(link.link_ok, WAIT_S)


def test_a_killed_link_process_is_reported_and_the_board_watchdog_vents(make_board,
                                                                        make_process_link):
    board = make_board('emu')
    link = make_process_link(board.link)
    link.arm()
    link.set_output(1.0, CLOSED)
    wait_tlm(link, armed_with(link, 1000, CLOSED))
    os.kill(link.pid, signal.SIGKILL)
    assert link.wait_for(lambda: not link.link_ok(), WAIT_S)
    assert 'link process ended' in link.why_not_ok()
    vented = board.wait_status(safe, VENT_DEADLINE_S)
    assert vented['faults'] == BoardFault.LINK
    link.set_output(1.0, CLOSED)  # an owner still commanding does not fail


def test_the_link_process_runs_on_the_real_time_scheduler_when_asked(make_board,
                                                                   make_process_link):
    """Beside busy loops a process on the normal scheduler can oversleep past the board's
    watchdog; one on SCHED_FIFO preempts them. Asked for none, it stays on the normal one."""
    real_time = make_process_link(make_board('emu').link, rt_priority=10)
    normal = make_process_link(make_board('emu').link, rt_priority=0)
    for link in (real_time, normal):  # each has taken its scheduler before it opens its port
        assert link.wait_for(lambda: link.ready, WAIT_S)
    assert os.sched_getscheduler(real_time.pid) == os.SCHED_FIFO
    assert os.sched_getparam(real_time.pid).sched_priority == 10
    assert os.sched_getscheduler(normal.pid) == os.SCHED_OTHER


def test_a_refused_real_time_priority_is_reported_not_fatal():
    assert take_real_time_priority(0) is None
    why = take_real_time_priority(RT_PRIORITY_MAX + 1)  # refused as a user without rtprio is
    assert why.startswith(f'real-time priority {RT_PRIORITY_MAX + 1} (SCHED_FIFO) refused: '), why
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
    with pytest.raises(ValueError, match='rt_priority: must be an integer in 0..99'):
        LinkProcess(LinkConfig(port='/dev/null'), rt_priority=RT_PRIORITY_MAX + 1)
