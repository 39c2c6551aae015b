"""The processes this test session started, found from ``/proc`` rather than from a list the
tests keep, so a process that a test forgot, or that a killed parent orphaned, is still seen.

The session makes itself a child subreaper (``prctl(PR_SET_CHILD_SUBREAPER)``, Linux): a process
whose parent dies is re-parented to the session instead of to init, so it stays a descendant.
"""
from __future__ import annotations

import ctypes
import os
import signal
import time
from pathlib import Path

PR_SET_CHILD_SUBREAPER = 36


def become_subreaper() -> None:
    """Adopt the orphans of this process's descendants (Linux); OSError if refused."""
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), 'prctl(PR_SET_CHILD_SUBREAPER) failed')


def _stat(pid: int) -> tuple[str, int] | None:
    """(state letter, parent pid) of ``pid``, None if it is gone."""
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    fields = text[text.rindex(')') + 2:].split()  # the command name may hold spaces
    return fields[0], int(fields[1])


def command_line(pid: int) -> str:
    try:
        raw = Path(f'/proc/{pid}/cmdline').read_bytes()
    except OSError:
        return '?'
    return raw.replace(b'\0', b' ').decode(errors='replace').strip()[:160]


def live_descendants(root: int | None = None) -> set[int]:
    """PIDs of every living (not zombie) descendant of ``root`` (default: this process)."""
    root = os.getpid() if root is None else root
    children: dict[int, list[int]] = {}
    for entry in os.listdir('/proc'):
        if entry.isdigit() and (stat := _stat(int(entry))) is not None:
            children.setdefault(stat[1], []).append(int(entry))
    found, todo = set(), [root]
    while todo:
        for child in children.get(todo.pop(), []):
            stat = _stat(child)
            if stat is not None and stat[0] != 'Z':
                found.add(child)
            todo.append(child)
    return found


def alive(pids: set[int]) -> set[int]:
    return {pid for pid in pids if (stat := _stat(pid)) is not None and stat[0] != 'Z'}


def wait_gone(pids: set[int], timeout_s: float) -> set[int]:
    """Wait until every pid has exited or ``timeout_s`` passed; return those still alive."""
    deadline = time.monotonic() + timeout_s
    while (left := alive(pids)) and time.monotonic() < deadline:
        time.sleep(0.05)  # polling /proc: no process offers an event for another's exit
    return left


def kill_descendants(spare: set[int], timeout_s: float) -> dict[int, str]:
    """SIGKILL every living descendant not in ``spare``, again for the orphans each kill
    re-parents to us, until none is left; return the pid and command line of each."""
    killed: dict[int, str] = {}
    deadline = time.monotonic() + timeout_s
    while (targets := live_descendants() - spare) and time.monotonic() < deadline:
        for pid in targets:
            killed.setdefault(pid, command_line(pid))
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        wait_gone(targets, timeout_s)
    return killed


def reap_zombies() -> None:
    """Collect the exit status of every finished child (at the session's end only: before that,
    a zombie may be a ``Popen`` that a test will still ``wait()`` for)."""
    while True:
        try:
            pid, _ = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
