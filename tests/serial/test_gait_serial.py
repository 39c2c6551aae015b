"""The full gait, 5 cycles, over the serial backend against the emulated board, with the twin
running beside it as a shadow (fed by the same /worm/actuator commands)."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.serial.board import ROOT

pytestmark = pytest.mark.ros


def test_five_cycles_over_the_serial_backend(ros_domain, make_board, tmp_path):
    board = make_board('emu')
    result = subprocess.run(
        [sys.executable, '-m', 'worm_ros.bringup', '--cycles', '5', '--backend', 'serial',
         '--node-arg', f'worm_valve_controller:serial_port:={board.link}',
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
