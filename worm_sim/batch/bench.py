"""``python -m worm_sim bench --batch``: the per-design Python loop against the compiled batch.

Workload: designs of the ``flat`` scene drawn at random (seeded) over the slope, the front
payload and the target pressure, ``CYCLES`` gait cycles each at the runner's defaults. For
each batch size it measures, side by side in one run:

* ``python``: the per-design loop, a scene built for each design and ``runner.run`` on it
  (timed on at most ``PYTHON_DESIGNS`` designs: its cost is linear in the designs);
* ``kernel_1``: the compiled kernel in one thread; ``kernel_all``: on every core (``prange``);
* ``build_s``: building the parameter rows of the whole batch (validation included).

Rates are simulated design-seconds per wall second and designs x cycles per wall second;
ratios are against the Python loop. The compile time (or the load of numba's on-disk cache,
when the kernel was compiled before on this machine) is reported separately and excluded.
"""

from __future__ import annotations

import os
import time

import numpy as np

from ..runner import run
from ..scene import load_scene
from . import design_batch, run_batch, warm_up
from .kernel import STATUS

CYCLES = 10
SIZES = (1, 100, 1000)
QUICK_SIZES = (1, 20)
PYTHON_DESIGNS = 20


def _designs(n: int, seed: int = 12) -> dict:
    rng = np.random.default_rng(seed)
    return {"incline.angle_deg": [float(v) for v in rng.uniform(-5.0, 15.0, n)],
            "payload.front_kg": [float(v) for v in rng.uniform(0.0, 0.05, n)],
            "gait.target_pressure_pa": [float(v) for v in rng.uniform(2500.0, 6000.0, n)]}


def run_batch_bench(quick: bool = False, sizes: tuple[int, ...] | None = None,
                    cycles: int | None = None) -> dict:
    """Measure every size; returns the JSON-ready table."""
    import numba

    cycles = cycles or (2 if quick else CYCLES)
    compile_s = warm_up()
    cores = numba.config.NUMBA_NUM_THREADS
    scene = load_scene("flat")
    rows = []
    for n in sizes or (QUICK_SIZES if quick else SIZES):
        start = time.perf_counter()
        batch = design_batch(scene, _designs(n))
        build_s = time.perf_counter() - start
        m = min(n, PYTHON_DESIGNS)
        start, sim = time.perf_counter(), 0.0
        for i in range(m):
            sim += run(batch.scene_of(i), "L2", cycles)["sim_time_s"]
        py_wall = time.perf_counter() - start
        row = {"designs": n, "cycles": cycles, "build_s": build_s,
               "python": {"designs_timed": m, "wall_s": py_wall,
                          "design_s_per_s": sim / py_wall,
                          "design_cycles_per_s": m * cycles / py_wall}}
        for name, threads in (("kernel_1", 1), ("kernel_all", None)):
            result = run_batch(batch, cycles, threads=threads)
            sim_k = float(np.sum(result.status[:, STATUS.index("sim_time_s")]))
            done = float(np.sum(result.status[:, STATUS.index("cycles_done")]))
            row[name] = {"wall_s": result.wall_time_s,
                         "design_s_per_s": sim_k / result.wall_time_s,
                         "design_cycles_per_s": done / result.wall_time_s,
                         "ratio": (sim_k / result.wall_time_s) / row["python"]["design_s_per_s"]}
        rows.append(row)
    return {"workload": f"flat scene, random slope/payload/pressure, {cycles} cycles per design",
            "compile_or_cache_load_s": compile_s, "cores": cores, "load_average": os.getloadavg()[0],
            "rows": rows}


def format_batch_bench(res: dict) -> str:
    lines = [res["workload"],
             f"kernel compile (or cache load) {res['compile_or_cache_load_s']:.2f} s, excluded; "
             f"{res['cores']} cores; load average {res['load_average']:.2f}",
             f"{'designs':>8} {'python d-s/s':>13} {'kernel 1 core':>14} {'x':>6} "
             f"{'kernel all':>11} {'x':>6} {'rows built s':>12}"]
    for r in res["rows"]:
        lines.append(f"{r['designs']:8d} {r['python']['design_s_per_s']:13.0f} "
                     f"{r['kernel_1']['design_s_per_s']:14.0f} {r['kernel_1']['ratio']:6.0f} "
                     f"{r['kernel_all']['design_s_per_s']:11.0f} {r['kernel_all']['ratio']:6.0f} "
                     f"{r['build_s']:12.4f}")
    lines.append("rates: simulated design-seconds per wall second; x: against the Python loop")
    return "\n".join(lines)
