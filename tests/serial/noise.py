"""A noisy cable: a pty proxy between a host and a board that corrupts lines both ways.

It opens the board's pty as a host would and offers a pty of its own (through a symlink) to
the real host. Each forwarded line may get a bit flip, a burst of random bytes before it, its
LF dropped (so it joins the next line), a split with a pause in the middle, or an over-long
junk line after it. Everything the host sent is kept, uncorrupted, in ``host_lines``.
"""
from __future__ import annotations

import os
import pathlib
import pty
import random
import select
import threading
import time
import tty
from dataclasses import dataclass


@dataclass
class NoiseRates:
    bit_flip: float = 0.06
    garbage: float = 0.05
    join: float = 0.03
    split: float = 0.10
    overlong: float = 0.02

    @classmethod
    def none(cls) -> NoiseRates:
        """A clean cable (one that can still be cut with ``close``)."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0)


class NoisyProxy:
    def __init__(self, board_port: pathlib.Path, link: pathlib.Path, seed: int,
                 rates: NoiseRates | None = None) -> None:
        self.rates = rates or NoiseRates()
        self.injected = dict.fromkeys(('bit_flip', 'garbage', 'join', 'split', 'overlong'), 0)
        self.host_lines: list[bytes] = []
        self._board = os.open(board_port, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self._board)
        self._master, self._slave = pty.openpty()
        tty.setraw(self._slave)
        self.link = link
        os.symlink(os.ttyname(self._slave), link)
        self._pending: list[tuple[float, int, bytes]] = []  # (due, fd, bytes)
        self._partial = {self._board: b'', self._master: b''}
        # One generator per direction: what the host's n-th line suffers does not depend on
        # how the board's telemetry happened to interleave with it.
        self._rngs = {self._board: random.Random(seed), self._master: random.Random(seed + 1)}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _corrupt(self, line: bytes, out_fd: int) -> None:
        r, rng = self.rates, self._rngs[out_fd]
        if rng.random() < r.garbage:
            self.injected['garbage'] += 1
            self._emit(out_fd, bytes(rng.randrange(256) for _ in range(rng.randint(1, 12))))
        if rng.random() < r.bit_flip:
            self.injected['bit_flip'] += 1
            data = bytearray(line)
            i = rng.randrange(len(data))
            data[i] ^= 1 << rng.randrange(8)
            line = bytes(data)
        if rng.random() < r.join and line.endswith(b'\n'):
            self.injected['join'] += 1
            line = line[:-1]
        if rng.random() < r.split and len(line) > 2:
            self.injected['split'] += 1
            cut = rng.randrange(1, len(line) - 1)
            self._emit(out_fd, line[:cut])
            self._pending.append((time.monotonic() + rng.uniform(0.001, 0.02), out_fd, line[cut:]))
        else:
            self._emit(out_fd, line)
        if rng.random() < r.overlong:
            self.injected['overlong'] += 1
            self._emit(out_fd, b'$' + bytes(rng.randrange(0x30, 0x7A) for _ in range(120)) + b'\n')

    def _emit(self, fd: int, data: bytes) -> None:
        if any(p[1] == fd for p in self._pending):  # keep order behind a split in progress
            self._pending.append((0.0, fd, data))
            return
        try:
            os.write(fd, data)
        except OSError:
            pass

    def _flush_pending(self) -> None:
        now = time.monotonic()
        while self._pending:
            due, fd, data = self._pending[0]
            if due > now:
                break
            self._pending.pop(0)
            try:
                os.write(fd, data)
            except OSError:
                pass

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._board, self._master], [], [], 0.005)
            for fd in ready:
                try:
                    data = os.read(fd, 4096)
                except OSError:
                    continue
                out = self._master if fd == self._board else self._board
                buf = self._partial[fd] + data
                *lines, self._partial[fd] = buf.split(b'\n')
                for line in lines:
                    if fd == self._master:
                        self.host_lines.append(line)
                    self._corrupt(line + b'\n', out)
            self._flush_pending()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        os.unlink(self.link)
        for fd in (self._board, self._master, self._slave):
            os.close(fd)
