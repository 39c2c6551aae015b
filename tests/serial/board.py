"""The pump-driver board under test: the host-built emulator or the .hex in simavr, on a pty.

Both speak the protocol on a pty reached through a symlink, take test controls on stdin
(unplug, replug, reset, hang, status, sensor, pressure, leak) and report on stdout
(READY, RESET, EXEC, STATUS, ...); see firmware/host/hostctl.h.
"""
from __future__ import annotations

import contextlib
import os
import pathlib
import subprocess
import threading
import time
from collections.abc import Callable

ROOT = pathlib.Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / 'firmware'
BUILD = FIRMWARE / 'build'
KINDS = ('emu', 'simavr')
#: How long a wait on a condition may take: met normally within milliseconds, generous for a
#: loaded machine. Safety deadlines (the board vents within N s) are asserted separately.
WAIT_S = 30.0
#: SCHED_FIFO priority of the host-built emulator, above the link process's: it stands for a
#: microcontroller, which no load on the host delays. It sleeps between its 1 ms ticks. On the
#: normal scheduler, beside two busy loops, its telemetry once stopped for 0.5 s and the host
#: took the link for lost. (Not simavr's harness, which runs the AVR flat out.)
EMULATOR_RT_PRIORITY = 20
_built: set[str] = set()


def build(kind: str) -> None:
    """Build what a board kind needs (a no-op when up to date; installs deps if missing)."""
    if kind in _built:
        return
    targets = ['emulator'] if kind == 'emu' else ['hex', 'simavr-harness']
    subprocess.run(['make', '-s', '-C', str(FIRMWARE), *targets], check=True)
    _built.add(kind)


class Board:
    def __init__(self, kind: str, link: pathlib.Path, *args: str) -> None:
        build(kind)
        if kind == 'emu':
            cmd = [str(BUILD / 'wormpump-emu')]
        else:
            cmd = [str(BUILD / 'wormpump-simavr'), '--hex', str(BUILD / 'wormpump.hex')]
        self.kind, self.link = kind, link
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self.proc = subprocess.Popen([*cmd, '--link', str(link), *args], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, bufsize=1)
        if kind == 'emu':
            with contextlib.suppress(PermissionError):  # without CAP_SYS_NICE: as it is
                os.sched_setscheduler(self.proc.pid, os.SCHED_FIFO,
                                      os.sched_param(EMULATOR_RT_PRIORITY))
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        try:
            self.wait_line(lambda l: l.startswith('READY'), WAIT_S)
        except BaseException:
            self.close()  # a board that never became ready must not outlive the test
            raise

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self._cond:
                self.lines.append(line.rstrip('\n'))
                self._cond.notify_all()

    def wait_line(self, match: Callable[[str], bool], timeout_s: float, start: int = 0) -> str:
        """The first stdout line from index ``start`` on that matches, waiting for it."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for line in self.lines[start:]:
                    if match(line):
                        return line
                start = len(self.lines)
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    raise TimeoutError(f'{self.kind}: no matching line in {timeout_s} s; '
                                       f'last lines {self.lines[-5:]}')
                self._cond.wait(left)

    def control(self, command: str) -> None:
        self.proc.stdin.write(command + '\n')
        self.proc.stdin.flush()

    def status(self) -> dict[str, float]:
        """The board's pins and the chamber, as the emulator or harness sees them now."""
        with self._cond:
            start = len(self.lines)
        self.control('status')
        line = self.wait_line(lambda l: l.startswith('STATUS'), WAIT_S, start)
        return {k: float(v) if k != 'faults' else int(v, 16)
                for k, v in (f.split('=') for f in line.split()[1:])}

    def wait_status(self, predicate: Callable[[dict], bool], timeout_s: float = WAIT_S) -> dict:
        """Poll the status until predicate holds (the board runs in real time)."""
        deadline = time.monotonic() + timeout_s
        while True:
            st = self.status()
            if predicate(st):
                return st
            if time.monotonic() > deadline:
                raise TimeoutError(f'{self.kind}: status never matched; last {st}')
            time.sleep(0.02)  # polling interval of an external process, not a wait for it

    def exec_lines(self) -> list[str]:
        """``EXEC <board ms> <body>`` for every command the firmware executed (emulator only)."""
        with self._cond:
            return [l for l in self.lines if l.startswith('EXEC ')]

    def executed(self) -> list[str]:
        """Bodies of the commands the firmware executed (emulator only)."""
        return [l.split(' ', 2)[2] for l in self.exec_lines()]

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=3)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.proc.stdin.close()
        self._reader.join(timeout=2)
