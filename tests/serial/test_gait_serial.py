"""The full gait, 5 cycles, over the serial backend against the emulated board, with the twin
running beside it as a shadow (fed by the same /worm/actuator commands)."""
from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest
from worm_msgs.msg import GaitStatus

from tests.ros.test_bringup import read_bag
from tests.serial.board import ROOT
from worm_sim import load_scene
from worm_sim.runner import learned_settle_time_s

pytestmark = pytest.mark.ros
#: s each ELONGATED and CONTRACTED phase lasts: four times the twin's own settling (0.15 s)
SETTLE_S = 0.6


def test_five_cycles_over_the_serial_backend(ros_domain, make_board, tmp_path):
    board = make_board('emu')
    result = subprocess.run(
        [sys.executable, '-m', 'worm_ros.bringup', '--cycles', '5', '--backend', 'serial',
         '--node-arg', f'worm_valve_controller:serial_port:={board.link}',
         '--node-arg', f'worm_gait_manager:sensorless_settle_time_s:={SETTLE_S}',
         '--runs-dir', str(tmp_path / 'runs'), '--run-name', 'serial'],
        cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, (result.stdout[-2000:] + result.stderr[-2000:]
                                    + '\nthe board executed (ms of its clock, command):\n'
                                    + '\n'.join(board.lines[-25:]))
    summary = json.loads((tmp_path / 'runs' / 'serial' / 'summary.json').read_text())
    assert summary['settings']['backend'] == 'serial'
    cycles = summary['cycles']
    assert [c['cycle'] for c in cycles] == [1, 2, 3, 4, 5]
    # The gait decides on the board's pressure (3 kPa target); the twin shadows the commands.
    assert all(2.8 < c['peak_pressure_kpa'] < 4.0 for c in cycles), cycles
    assert all(c['displacement_mm'] > 1.0 for c in cycles), cycles
    executed = [e.split(' ', 1)[1] for e in board.executed()]
    duties = [int(e.split(' ')[1]) for e in executed if e.startswith('SET ')]
    inflations = sum(1 for a, b in zip([0, *duties], duties) if a == 0 and b > 0)
    assert inflations == 5, duties
    assert 'ARM 500' in executed and executed.count('HELLO 1') >= 1

    # Real hardware runs on wall time, and its gait waits on measured pressure and a settle
    # time (learned from the twin unless given), not on the twin's elongation, which settles
    # four times sooner.
    assert summary['settings']['clock'] == 'wall'
    bag = read_bag(tmp_path / 'runs' / 'serial' / 'bag')
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in bag['/worm/gait']]
    assert abs(stamps[-1] - time.time()) < 600.0, 'the gait status is not on wall time'
    assert learned_settle_time_s(load_scene('flat')) < SETTLE_S / 2
    changes = [(t, m.phase) for t, m, before in zip(stamps[1:], bag['/worm/gait'][1:],
                                                   bag['/worm/gait']) if m.phase != before.phase]
    held = [b[0] - a[0] for a, b in zip(changes, changes[1:])
            if a[1] in (GaitStatus.ELONGATED, GaitStatus.CONTRACTED)]
    # (the phase changes are stamped when published, a few ms after the samples they follow)
    assert len(held) >= 9 and all(SETTLE_S - 0.02 <= h < SETTLE_S + 0.5 for h in held), held
