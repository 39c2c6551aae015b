"""The twin at scale: many designs through one compiled kernel (numba), tiers L0, L1 and L2.

``run_batch(design_batch(scene, {"incline.angle_deg": [0, 5, 10]}), cycles=10)`` runs the
gait on every design and returns the per-cycle records and per-design status arrays, as
``runner.run(scene, tier, cycles)`` would for each; the readable Python tiers
(:mod:`worm_sim.tiers`, :mod:`worm_sim.runner`) stay the reference the kernel is tested
against. Designs run in parallel threads (numba ``prange``)
over ``threads`` cores (default: all).
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass

import numpy as np

from ..tiers import tier_class
from .designs import DesignBatch, design_batch
from .kernel import RECORD, STATUS, TIERS, run_designs, run_designs_serial

__all__ = ["BatchResult", "DesignBatch", "design_batch", "run_batch", "run_rows", "warm_up"]


@dataclass(frozen=True)
class BatchResult:
    """``records``: designs x cycles x :data:`~worm_sim.batch.kernel.RECORD` (SI; rows past
    the design's ``cycles_done`` are unused); ``status``: designs x
    :data:`~worm_sim.batch.kernel.STATUS`; ``wall_time_s`` of the kernel alone."""

    records: np.ndarray
    status: np.ndarray
    wall_time_s: float


def _check_settings(tier, cycles, control_dt_s, max_step_s, increments) -> None:
    if tier not in TIERS:
        raise ValueError(f"tier: the batch kernel runs {', '.join(TIERS)}, got {tier!r}")
    for name, value in (("cycles", cycles), ("increments", increments)):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
            raise ValueError(f"{name}: must be a whole number >= 1, got {value!r}")
    for name, value in (("control_dt_s", control_dt_s), ("max_step_s", max_step_s)):
        if not (isinstance(value, numbers.Real) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name}: must be a finite number of seconds > 0, got {value!r}")


def run_rows(rows: np.ndarray, cycles: int, control_dt_s: float = 0.01,
             max_step_s: float | None = None, threads: int | None = None, tier: str = "L2",
             increments: int = 2) -> BatchResult:
    """Run the kernel on parameter ``rows`` (from a :class:`DesignBatch`, or a slice of one) on
    ``threads`` cores (default all; 1: the serial kernel, in the calling thread, which is what
    a Dask worker thread uses: numba's default thread pool takes one parallel caller at a time).
    ``max_step_s`` defaults to the tier's step, ``increments`` is L1's steps per ramp."""
    import numba

    if max_step_s is None and tier in TIERS:
        max_step_s = tier_class(tier).default_step_s
    _check_settings(tier, cycles, control_dt_s, max_step_s, increments)
    rows = np.ascontiguousarray(rows, dtype=np.float64)
    records = np.zeros((rows.shape[0], int(cycles), len(RECORD)))
    status = np.zeros((rows.shape[0], len(STATUS)))
    args = (rows, TIERS.index(tier), int(cycles), float(control_dt_s), float(max_step_s),
            int(increments), records, status)
    start = time.perf_counter()
    if threads == 1 or rows.shape[0] == 1:             # one design: no thread pool to wake
        run_designs_serial(*args)
    else:
        previous = numba.get_num_threads()
        if threads is not None:
            numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
        try:
            run_designs(*args)
        finally:
            numba.set_num_threads(previous)
    return BatchResult(records, status, time.perf_counter() - start)


def run_batch(batch: DesignBatch, cycles: int, control_dt_s: float = 0.01,
              max_step_s: float | None = None, threads: int | None = None, tier: str = "L2",
              increments: int = 2) -> BatchResult:
    """Run every design of ``batch`` for ``cycles`` gait cycles on ``tier`` (``control_dt_s``,
    ``max_step_s``, ``increments`` as for :func:`worm_sim.runner.run`)."""
    return run_rows(batch.rows, cycles, control_dt_s, max_step_s, threads, tier, increments)


def warm_up() -> float:
    """Compile the kernel (or load it from numba's on-disk cache) by running one tiny design;
    returns the seconds it took (the JIT cost, paid once per machine, then a cache load)."""
    from ..scene import load_scene

    start = time.perf_counter()
    batch = design_batch(load_scene("flat"))
    run_batch(batch, 1, 0.05, 0.05)
    run_batch(batch, 1, 0.05, 0.05, threads=1)
    return time.perf_counter() - start
