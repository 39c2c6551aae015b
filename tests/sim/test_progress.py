"""Progress bars of the long commands: on a terminal's stderr only, never with ``--json``.

End to end, the sweep runs in a subprocess whose stderr is a pseudo-terminal (a bar) or a pipe
(none). The other long commands are checked for how they ask for their bar: each creates it
before any work, quiet exactly when ``--json`` is given (the bar's creation is intercepted,
so no bench or FE solve runs here).
"""
import fcntl
import io
import json
import os
import pty
import struct
import subprocess
import sys
import termios
from pathlib import Path

import pytest

from worm_sim import cli, progress

ROOT = Path(__file__).resolve().parents[2]
GRID = """scene: flat
tier: L0
cycles: 1
parameters:
  gait.target_pressure_pa: [3000, 4000, 5000]
"""


def sweep(tmp_path: Path, *options: str, stderr_on_terminal: bool) -> tuple[str, str]:
    """(stdout, stderr) of ``python -m worm_sim sweep`` over a 3-design grid."""
    grid = tmp_path / 'grid.yaml'
    grid.write_text(GRID)
    out = tmp_path / f'out{len(list(tmp_path.iterdir()))}'
    command = [sys.executable, '-m', 'worm_sim', 'sweep', '--grid', str(grid), '--out', str(out),
               *options]
    env = {**os.environ, 'PYTHONPATH': str(ROOT)}
    if not stderr_on_terminal:
        done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stderr
        return done.stdout, done.stderr
    terminal, child_side = pty.openpty()
    fcntl.ioctl(child_side, termios.TIOCSWINSZ, struct.pack('HHHH', 24, 100, 0, 0))  # rows, cols
    try:
        process = subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                   stderr=child_side, text=True)
    finally:
        os.close(child_side)
    stdout, _ = process.communicate(timeout=300)
    shown = b''
    while True:
        try:
            chunk = os.read(terminal, 4096)
        except OSError:  # EIO: the child's side is closed and everything was read
            break
        if not chunk:
            break
        shown += chunk
    os.close(terminal)
    assert process.returncode == 0, shown
    return stdout, shown.decode(errors='replace')


def test_the_sweep_shows_its_bar_on_a_terminal_and_none_with_json_or_off_a_terminal(tmp_path):
    _, shown = sweep(tmp_path, stderr_on_terminal=True)
    assert 'sweep' in shown and '3/3' in shown and 'design/s' in shown
    stdout, shown = sweep(tmp_path, '--json', stderr_on_terminal=True)
    assert shown == ''
    assert json.loads(stdout)['designs'] == 3
    _, logged = sweep(tmp_path, stderr_on_terminal=False)
    assert logged == ''


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_the_bar_is_drawn_on_a_terminal_unless_quiet(monkeypatch):
    terminal = _Terminal()
    monkeypatch.setattr(sys, 'stderr', terminal)
    assert sum(progress.bar(range(4), desc='work')) == 6
    assert 'work' in terminal.getvalue() and '4/4' in terminal.getvalue()
    quiet = _Terminal()
    monkeypatch.setattr(sys, 'stderr', quiet)
    assert list(progress.bar(range(4), quiet=True)) == [0, 1, 2, 3]
    assert quiet.getvalue() == ''
    piped = io.StringIO()
    monkeypatch.setattr(sys, 'stderr', piped)
    assert list(progress.bar(range(4))) == [0, 1, 2, 3]
    assert piped.getvalue() == ''


class _Asked(Exception):
    """Raised by the intercepted bar, so the command stops before any work."""


@pytest.mark.parametrize('argv, desc', [
    (['bench', '--quick', '--out', '{tmp}'], 'bench'),
    (['bench', '--batch', '--quick'], 'bench --batch'),
    (['fea', 'study', '--quick'], 'fea study'),
    (['fea', 'bench', '--quick', '--out-dir', '{tmp}'], 'fea bench'),
])
@pytest.mark.parametrize('json_output', [False, True])
def test_each_long_command_asks_for_a_bar_first_quiet_with_json(monkeypatch, tmp_path, argv,
                                                                 desc, json_output):
    asked = []

    def intercepted(iterable=None, total=None, desc='', unit='it', quiet=False):
        asked.append({'desc': desc, 'total': total, 'quiet': quiet})
        raise _Asked

    monkeypatch.setattr(progress, 'bar', intercepted)
    argv = [a.replace('{tmp}', str(tmp_path)) for a in argv] + (['--json'] if json_output else [])
    with pytest.raises(_Asked):
        cli.main(argv)
    [request] = asked
    assert request['desc'] == desc
    assert request['quiet'] is json_output
    assert request['total'] > 1
