"""Silence judged by a process that may itself have been descheduled."""
from __future__ import annotations


#: s without a call after which a periodic callback's process counts as stalled
STALL_S = 0.1


class StallGuard:
    """For a periodic callback that judges silence: whether its own process was not running
    since its last call (descheduled on a loaded machine for more than ``stall_s``). The
    messages sent meanwhile are still queued, and rclpy's executor runs ready timers before
    ready subscriptions, so the first call after a stall would read them as silence. Only a stall
    after a call on time counts: a process that is late at every call (starved for good) gets no
    exemption, so its watchdogs still trip."""

    def __init__(self, stall_s: float = STALL_S) -> None:
        self._stall_s = stall_s
        self._last_s: float | None = None
        self._late = False  # the last call followed a stall
        self.resumed_s = -float('inf')  # steady clock of the first call after the last stall

    def tick(self, now_s: float) -> bool:
        """Record a call at ``now_s`` (steady clock, s); True if it follows a stall."""
        stalled = self._last_s is not None and now_s - self._last_s > self._stall_s
        if stalled and not self._late:
            self.resumed_s = now_s
        self._last_s, self._late = now_s, stalled
        return stalled
