"""A recorded command trace replayed on many designs at once (the kernel's tiers, no gait).

``replay_rows(rows, trace)`` steps every design (a row of :data:`~worm_sim.batch.kernel.COLUMNS`)
through the same piecewise-constant commands: for each segment of the :class:`Trace` it does
what :meth:`worm_sim.twin.Twin.step` does with ``(dt_s, pump_duty, valve)`` (equal internal
steps no longer than ``max_step_s``, the tier's ``advance`` on each), and after the segments
marked ``sample`` it stores the pressure and the two end positions. The same floating-point
operations as the reference, so it agrees with :func:`replay_twin` (the Python tiers) to
round-off; ``tests/sim/test_calibration.py`` holds the two together. Calibration uses it to
evaluate a Jacobian's columns (one design per perturbed parameter) in one call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from ..sensor import lag_step as python_lag_step, lagged_step
from .kernel import (D_IDEAL_FR, P, STABLE, XF, XR, _advance, _advance_quasi_static, _jit,
                     _new_state, derive)

lag_step = _jit(python_lag_step)

#: what is stored per sample: gauge pressure [Pa], front and rear positions [m]
SAMPLED = ("pressure_pa", "front_position_m", "rear_position_m")


@dataclass(frozen=True)
class Trace:
    """Commands held over consecutive segments from rest at t = 0: segment ``i`` lasts
    ``dt_s[i]`` [s] (>= 0) under ``pump_duty[i]`` and ``valve[i]``; ``sample[i]`` stores the
    state at its end."""

    dt_s: np.ndarray
    pump_duty: np.ndarray
    valve: np.ndarray
    sample: np.ndarray

    @property
    def samples(self) -> int:
        return int(np.count_nonzero(self.sample))


@_jit
def replay_design(row, tier, dt_s, duty, valve, sample, max_step_s, lag_s, out):
    """Replay one design on ``tier`` (0 L0, 1 L1, 2 L2) from rest; fills ``out`` (samples x
    :data:`SAMPLED`, the pressure as read through a lag of ``lag_s`` [s]; rows after an
    instability keep the last stable state) and returns 1.0 if the run stayed stable, else
    0.0."""
    d = derive(row)
    if tier == 0:
        d[D_IDEAL_FR] = 1.0                             # L0: ideal anchoring
    s = _new_state(d)
    saved = np.zeros(9)                                 # the quasi-static tiers' state
    k = 0
    reading = s[P]
    for i in range(dt_s.shape[0]):
        h_total = dt_s[i]
        if h_total > 0.0 and s[STABLE] == 1.0:          # Twin.step
            n = max(1, math.ceil(h_total / max_step_s - 1e-9))
            h = h_total / n
            for _ in range(n):
                p0 = s[P]
                if tier == 2:
                    _advance(s, d, h, duty[i], valve[i])
                else:
                    _advance_quasi_static(s, d, h, duty[i], valve[i], saved)
                if s[STABLE] == 0.0:
                    break
                reading = lag_step(reading, p0, s[P], h, lag_s)
        if sample[i]:
            out[k, 0], out[k, 1], out[k, 2] = reading, s[XF], s[XR]
            k += 1
    return s[STABLE]


@njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def _replay_all(rows, tier, dt_s, duty, valve, sample, max_step_s, lag_s, out, stable):
    for j in prange(rows.shape[0]):
        stable[j] = replay_design(rows[j], tier, dt_s, duty, valve, sample, max_step_s, lag_s,
                                  out[j])


def replay_rows(rows: np.ndarray, trace: Trace, tier: str = "L2",
                max_step_s: float | None = None, reading_lag_s: float = 0.0
                ) -> tuple[np.ndarray, np.ndarray]:
    """(designs x samples x :data:`SAMPLED`, designs stable as bool) for ``rows`` replaying
    ``trace`` on ``tier`` (L0, L1, L2) with internal step bound ``max_step_s`` (default the
    tier's, as :class:`~worm_sim.twin.Twin`), the pressure as a sensor lagging it by
    ``reading_lag_s`` [s] reads it (:func:`worm_sim.sensor.lag_step`; 0: the true pressure)."""
    from ..tiers import tier_class
    from .kernel import TIERS

    if tier not in TIERS:
        raise ValueError(f"tier: the batch kernel replays {', '.join(TIERS)}, got {tier!r}")
    step = tier_class(tier).default_step_s if max_step_s is None else float(max_step_s)
    rows = np.ascontiguousarray(np.atleast_2d(rows), dtype=np.float64)
    out = np.zeros((rows.shape[0], trace.samples, len(SAMPLED)))
    stable = np.zeros(rows.shape[0])
    _replay_all(rows, TIERS.index(tier), np.ascontiguousarray(trace.dt_s, dtype=np.float64),
                np.ascontiguousarray(trace.pump_duty, dtype=np.float64),
                np.ascontiguousarray(trace.valve, dtype=np.int64),
                np.ascontiguousarray(trace.sample, dtype=np.bool_), step, float(reading_lag_s),
                out, stable)
    return out, stable == 1.0


def replay_twin(scene, trace: Trace, tier: str = "L2", max_step_s: float | None = None,
                reading_lag_s: float = 0.0) -> tuple[np.ndarray, bool]:
    """The reference: ``trace`` replayed on :class:`~worm_sim.twin.Twin` (any tier, any scene);
    (samples x :data:`SAMPLED`, stable), the pressure read as :func:`replay_rows` reads it."""
    from ..twin import Twin

    twin = Twin(scene, tier=tier, max_step_s=max_step_s)
    out = np.zeros((trace.samples, len(SAMPLED)))
    k = 0
    reading = twin.state.pressure_pa
    for dt, duty, valve, sample in zip(trace.dt_s, trace.pump_duty, trace.valve, trace.sample):
        reading = lagged_step(twin, float(dt), float(duty), int(valve), reading, reading_lag_s)
        state = twin.state
        if sample:
            out[k] = reading, state.front_position_m, state.rear_position_m
            k += 1
    return out, twin.state.stable
