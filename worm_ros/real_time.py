"""The real-time factor a run actually reaches: sim seconds advanced per wall second."""
from __future__ import annotations


class RealTimeFactorMeter:
    """Measures sim seconds per wall second from ``(wall_s, sim_s)`` samples.

    ``achieved`` is the factor from the first sample to the last; ``sample`` also returns the
    factor of each ``window_s`` of wall time it closes, so a caller can tell a sustained shortfall
    from a single late tick. Wall time is a monotonic clock (s); sim time is any clock (s).
    """

    def __init__(self, window_s: float = 1.0) -> None:
        if not window_s > 0:
            raise ValueError(f'window_s: must be > 0 s, got {window_s!r}')
        self.window_s = window_s
        self._first: tuple[float, float] | None = None
        self._last: tuple[float, float] | None = None
        self._window_start: tuple[float, float] | None = None

    def sample(self, wall_s: float, sim_s: float) -> float | None:
        """Record a sample; return the factor over the window it closes, else None."""
        point = (wall_s, sim_s)
        if self._first is None:
            self._first = self._window_start = point
        self._last = point
        wall_start, sim_start = self._window_start
        if wall_s - wall_start < self.window_s:
            return None
        self._window_start = point
        return (sim_s - sim_start) / (wall_s - wall_start)

    @property
    def achieved(self) -> float | None:
        """The factor from the first sample to the last; None before two distinct wall times."""
        if self._first is None or self._last[0] <= self._first[0]:
            return None
        return (self._last[1] - self._first[1]) / (self._last[0] - self._first[0])
