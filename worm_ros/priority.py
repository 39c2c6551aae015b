"""The scheduling priority of a node that must answer hardware on time (Linux).

A Python node's threads share one GIL. When the machine is busy, the thread holding it is
preempted like any other, and a thread that waits for it (the pump link's I/O thread, just woken
by the board's bytes) waits as long as the holder is descheduled: beside two busy loops on two
cores the host fell silent for 0.6 s and the board's 0.5 s link watchdog vented. A lower nice
value for every thread of the process gives the holder, and so the waiter, the CPU first. Only a
process with CAP_SYS_NICE (or root) may lower its nice value; without it the node keeps its
priority and says so.
"""
from __future__ import annotations

import os

__all__ = ['raise_priority']

TASKS_DIR = '/proc/self/task'


def raise_priority(niceness: int) -> str | None:
    """Set every thread of this process, and so the threads it starts later, to nice
    ``niceness`` (-20 highest .. 19) if that is higher than its own; None if done, else why
    not (a missing capability, a platform without per-thread priorities)."""
    if not -20 <= niceness <= 19:
        raise ValueError(f'niceness: must be an integer from -20 to 19, got {niceness!r}')
    try:
        tasks = [int(tid) for tid in os.listdir(TASKS_DIR)]
    except OSError as error:
        return f'cannot list this process\'s threads ({error})'
    for tid in tasks:
        try:
            if os.getpriority(os.PRIO_PROCESS, tid) > niceness:
                os.setpriority(os.PRIO_PROCESS, tid, niceness)
        except ProcessLookupError:
            continue  # a thread that ended meanwhile
        except PermissionError:
            return (f'nice {niceness} needs CAP_SYS_NICE or root (kept nice '
                    f'{os.getpriority(os.PRIO_PROCESS, tid)})')
    return None
