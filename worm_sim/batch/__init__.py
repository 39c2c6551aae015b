"""The L2 twin at scale: many designs through one compiled kernel (numba).

``run_batch(design_batch(scene, {"incline.angle_deg": [0, 5, 10]}), cycles=10)`` runs the
gait on every design and returns the per-cycle records and per-design status arrays; the
readable Python L2 (:mod:`worm_sim.tiers.dynamic`, :mod:`worm_sim.runner`) stays the
reference the kernel is tested against. Designs run in parallel threads (numba ``prange``)
over ``threads`` cores (default: all).
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass

import numpy as np

from ..tiers.dynamic import DynamicTier
from .designs import DesignBatch, design_batch
from .kernel import RECORD, STATUS, run_designs, run_designs_serial

__all__ = ["BatchResult", "DesignBatch", "design_batch", "run_batch", "run_rows", "warm_up"]


@dataclass(frozen=True)
class BatchResult:
    """``records``: designs x cycles x :data:`~worm_sim.batch.kernel.RECORD` (SI; rows past
    ``status[:, 0]`` cycles are unused); ``status``: designs x
    :data:`~worm_sim.batch.kernel.STATUS`; ``wall_time_s`` of the kernel alone."""

    records: np.ndarray
    status: np.ndarray
    wall_time_s: float


def _check_settings(cycles, control_dt_s, max_step_s) -> None:
    if isinstance(cycles, bool) or not isinstance(cycles, numbers.Integral) or cycles < 1:
        raise ValueError(f"cycles: must be a whole number >= 1, got {cycles!r}")
    for name, value in (("control_dt_s", control_dt_s), ("max_step_s", max_step_s)):
        if not (isinstance(value, numbers.Real) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name}: must be a finite number of seconds > 0, got {value!r}")


def run_rows(rows: np.ndarray, cycles: int, control_dt_s: float = 0.01,
             max_step_s: float = DynamicTier.default_step_s,
             threads: int | None = None) -> BatchResult:
    """Run the kernel on parameter ``rows`` (from a :class:`DesignBatch`, or a slice of one) on
    ``threads`` cores (default all; 1: the serial kernel, in the calling thread, which is what
    a Dask worker thread uses: numba's default thread pool takes one parallel caller at a time)."""
    import numba

    _check_settings(cycles, control_dt_s, max_step_s)
    rows = np.ascontiguousarray(rows, dtype=np.float64)
    records = np.zeros((rows.shape[0], int(cycles), len(RECORD)))
    status = np.zeros((rows.shape[0], len(STATUS)))
    args = (rows, int(cycles), float(control_dt_s), float(max_step_s), records, status)
    start = time.perf_counter()
    if threads == 1:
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
              max_step_s: float = DynamicTier.default_step_s,
              threads: int | None = None) -> BatchResult:
    """Run every design of ``batch`` for ``cycles`` gait cycles (``control_dt_s``, ``max_step_s``
    as for :func:`worm_sim.runner.run`)."""
    return run_rows(batch.rows, cycles, control_dt_s, max_step_s, threads)


def warm_up() -> float:
    """Compile the kernel (or load it from numba's on-disk cache) by running one tiny design;
    returns the seconds it took (the JIT cost, paid once per machine, then a cache load)."""
    from ..scene import load_scene

    start = time.perf_counter()
    batch = design_batch(load_scene("flat"))
    run_batch(batch, 1, 0.05, 0.05)
    run_batch(batch, 1, 0.05, 0.05, threads=1)
    return time.perf_counter() - start
