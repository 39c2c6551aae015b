"""``python -m worm_sim bench --batch``: the per-design Python loop against the compiled batch.

Workload: designs of the ``flat`` scene drawn at random (seeded) over the slope, the front
payload and the target pressure, ``CYCLES`` gait cycles each at the runner's defaults. For
each batch size it measures, side by side in one run:

* ``python``: the per-design loop, a scene built for each design and ``runner.run`` on it
  (timed on at most ``PYTHON_DESIGNS`` designs: its cost is linear in the designs);
  ``python_all``: the same loop spread over every core, one worker process per core
  (started, its imports paid, before the clock starts);
* ``kernel_1``: the compiled kernel in one thread; ``kernel_all``: on every core (``prange``);
* ``build_s``: building the parameter rows of the whole batch (validation included);
* ``local_sweep``: how a local sweep (``run_sweep`` without ``--scheduler``) should use the
  cores, :data:`BACKEND_DESIGNS` designs in the sweep's chunks through the kernel's own
  threads against a ``dask.distributed.LocalCluster`` of one single-threaded worker per core,
  as threads of this process and as worker processes (the cluster's start reported apart,
  the kernel loaded in its workers before the clock starts), the best of
  :data:`LOCAL_REPEATS` taken in turn. The sweep uses the kernel's threads (see the README).

Rates are simulated design-seconds per wall second and designs x cycles per wall second;
``ratio`` is against the one-core Python loop, ``ratio_same_cores`` (``kernel_all``) against
the loop on every core. The one-core paths are also timed by the CPU time of the thread that
runs them (``cpu_s``, ``ratio_cpu``): on a shared machine the wall clock also counts the time
other processes took the core, the thread's CPU time does not. The compile time (or the load of numba's on-disk cache, when the
kernel was compiled before on this machine) is reported separately and excluded. Each size
is timed once: the largest run takes seconds, and repeating it would only lengthen the bench.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from .. import progress
from ..runner import run
from ..scene import load_scene
from ..tiers import tier_class
from . import design_batch, run_batch, warm_up
from .kernel import STATUS

CYCLES = 10
SIZES = (1, 100, 1000, 10000)
QUICK_SIZES = (1, 20)
PYTHON_DESIGNS = 20
BACKEND_DESIGNS = 1000
LOCAL_REPEATS = 2


def _designs(n: int, seed: int = 12) -> dict:
    rng = np.random.default_rng(seed)
    return {"incline.angle_deg": [float(v) for v in rng.uniform(-5.0, 15.0, n)],
            "payload.front_kg": [float(v) for v in rng.uniform(0.0, 0.05, n)],
            "gait.target_pressure_pa": [float(v) for v in rng.uniform(2500.0, 6000.0, n)]}


def _python_designs(scene_name: str, designs: list[dict], cycles: int) -> float:
    """The per-design loop on ``designs`` (overrides of ``scene_name``); its simulated seconds."""
    return sum(run(load_scene(scene_name, d), "L2", cycles)["sim_time_s"] for d in designs)


def worker() -> None:
    """A Python-loop worker: one JSON task per stdin line (``scene``, ``designs``, ``cycles``),
    one line with the simulated seconds back; ends at the end of its input."""
    for line in sys.stdin:
        task = json.loads(line)
        print(json.dumps(_python_designs(task["scene"], task["designs"], task["cycles"])), flush=True)


class _Workers:
    """``n`` worker processes (plain subprocesses: no fork of this process, whose kernel
    threads may be running, and nothing left behind once closed)."""

    def __init__(self, n: int) -> None:
        root = str(Path(__file__).resolve().parents[2])
        path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)
        command = [sys.executable, "-c", "from worm_sim.batch.bench import worker; worker()"]
        self.procs = [subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                       text=True, env=dict(os.environ, PYTHONPATH=path))
                      for _ in range(n)]
        self.run([{}] * n, 1)                           # imports paid before any timing

    def run(self, designs: list[dict], cycles: int) -> tuple[float, float]:
        """(wall seconds, simulated seconds) of ``designs`` split over the workers."""
        start = time.perf_counter()
        busy = []
        for w, proc in enumerate(self.procs):
            part = designs[w::len(self.procs)]
            if part:
                proc.stdin.write(json.dumps({"scene": "flat", "designs": part, "cycles": cycles}) + "\n")
                proc.stdin.flush()
                busy.append(proc)
        sim = 0.0
        for proc in busy:
            line = proc.stdout.readline()
            if not line:
                raise RuntimeError(f"bench: a Python-loop worker (pid {proc.pid}) died")
            sim += float(line)
        return time.perf_counter() - start, sim

    def close(self) -> None:
        for proc in self.procs:
            proc.stdin.close()
        for proc in self.procs:
            proc.wait()
            proc.stdout.close()


def run_batch_bench(quick: bool = False, sizes: tuple[int, ...] | None = None,
                    cycles: int | None = None, quiet: bool = False) -> dict:
    """Measure every size; returns the JSON-ready table. A progress bar (the warm-up, then one
    step per size) shows unless ``quiet``."""
    import numba

    cycles = cycles or (2 if quick else CYCLES)
    cores = numba.config.NUMBA_NUM_THREADS
    sizes = sizes or (QUICK_SIZES if quick else SIZES)
    with progress.bar(total=1 + len(sizes), desc="bench --batch", unit="step", quiet=quiet) as bar:
        compile_s = warm_up()
        workers = _Workers(cores)
        bar.update()
        try:
            rows = []
            for n in sizes:
                rows.append(_measure(workers, n, cycles))
                bar.update()
        finally:
            workers.close()
    return {"workload": f"flat scene, random slope/payload/pressure, {cycles} cycles per design",
            "compile_or_cache_load_s": compile_s, "cores": cores, "load_average": os.getloadavg()[0],
            "rows": rows,
            "local_sweep": _local_backends(QUICK_SIZES[-1] if quick else BACKEND_DESIGNS, cycles,
                                           cores, worker_processes=not quick,
                                           repeats=1 if quick else LOCAL_REPEATS)}


def _local_backends(n: int, cycles: int, cores: int, worker_processes: bool = True,
                    repeats: int = LOCAL_REPEATS) -> dict:
    """Wall seconds of one sweep of ``n`` designs through each local backend, the best of
    ``repeats`` taken in turn (see the module doc; the cluster of worker processes only if
    ``worker_processes``: it takes seconds to start); ``choice`` is the fastest, cluster start
    included."""
    from contextlib import ExitStack

    from dask.distributed import LocalCluster

    from ..sweep import Sweep, run_sweep

    batch = design_batch(load_scene("flat"), _designs(n, seed=3))
    sweep = Sweep(batch, "L2", cycles, 0.01, tier_class("L2").default_step_s, 2, "bench", {})
    warm = Sweep(design_batch(load_scene("flat")), "L2", 1, 0.05, 0.05, 2, "warm-up", {})
    out = {"designs": n, "kernel_threads": {"wall_s": math.inf, "start_s": 0.0}}
    schedulers = {"kernel_threads": None}
    with ExitStack() as clusters:
        for name, processes in (("local_cluster_threads", False),
                                ("local_cluster_processes", True))[:2 if worker_processes else 1]:
            start = time.perf_counter()
            cluster = clusters.enter_context(LocalCluster(
                n_workers=cores, threads_per_worker=1, processes=processes, dashboard_address=None))
            out[name] = {"wall_s": math.inf, "start_s": time.perf_counter() - start}
            schedulers[name] = cluster.scheduler_address
            run_sweep(warm, scheduler=cluster.scheduler_address, quiet=True)
        for _ in range(repeats):
            for name, scheduler in schedulers.items():
                _, timing = run_sweep(sweep, scheduler=scheduler, quiet=True)
                out[name]["wall_s"] = min(out[name]["wall_s"], timing["wall_time_s"])
    out["choice"] = min(schedulers, key=lambda k: out[k]["wall_s"] + out[k]["start_s"])
    return out


def _measure(workers: _Workers, n: int, cycles: int) -> dict:
    """One row of the table: ``n`` designs through every path."""
    start = time.perf_counter()
    batch = design_batch(load_scene("flat"), _designs(n))
    build_s = time.perf_counter() - start
    m = min(n, PYTHON_DESIGNS)
    start, cpu, sim = time.perf_counter(), time.thread_time(), 0.0
    for i in range(m):
        sim += run(batch.scene_of(i), "L2", cycles)["sim_time_s"]
    py_wall, py_cpu = time.perf_counter() - start, time.thread_time() - cpu
    row = {"designs": n, "cycles": cycles, "build_s": build_s,
           "python": {"designs_timed": m, "wall_s": py_wall, "design_s_per_s": sim / py_wall,
                      "design_cycles_per_s": m * cycles / py_wall, "cpu_s": py_cpu,
                      "design_s_per_cpu_s": sim / py_cpu}}
    all_wall, all_sim = workers.run([batch.overrides(i) for i in range(m)], cycles)
    row["python_all"] = {"designs_timed": m, "wall_s": all_wall, "design_s_per_s": all_sim / all_wall,
                         "design_cycles_per_s": m * cycles / all_wall}
    for name, threads in (("kernel_1", 1), ("kernel_all", None)):
        cpu = time.thread_time()
        result = run_batch(batch, cycles, threads=threads)
        cpu = time.thread_time() - cpu
        sim_k = float(np.sum(result.status[:, STATUS.index("sim_time_s")]))
        done = float(np.sum(result.status[:, STATUS.index("cycles_done")]))
        row[name] = {"wall_s": result.wall_time_s,
                     "design_s_per_s": sim_k / result.wall_time_s,
                     "design_cycles_per_s": done / result.wall_time_s,
                     "ratio": (sim_k / result.wall_time_s) / row["python"]["design_s_per_s"]}
        if threads == 1:                    # the serial kernel runs in this thread
            row[name]["cpu_s"] = cpu
            row[name]["ratio_cpu"] = (sim_k / cpu) / row["python"]["design_s_per_cpu_s"]
    row["kernel_all"]["ratio_same_cores"] = (row["kernel_all"]["design_s_per_s"]
                                             / row["python_all"]["design_s_per_s"])
    return row


def format_batch_bench(res: dict) -> str:
    lines = [res["workload"],
             f"kernel compile (or cache load) {res['compile_or_cache_load_s']:.2f} s, excluded; "
             f"{res['cores']} cores; load average {res['load_average']:.2f}",
             f"{'designs':>8} {'python 1 core':>13} {'python all':>11} {'kernel 1 core':>14} {'x':>6} "
             f"{'x cpu':>6} {'kernel all':>11} {'x':>6} {'x all':>6} {'kernel s':>9} {'rows built s':>12}"]
    for r in res["rows"]:
        lines.append(f"{r['designs']:8d} {r['python']['design_s_per_s']:13.0f} "
                     f"{r['python_all']['design_s_per_s']:11.0f} "
                     f"{r['kernel_1']['design_s_per_s']:14.0f} {r['kernel_1']['ratio']:6.0f} "
                     f"{r['kernel_1']['ratio_cpu']:6.0f} "
                     f"{r['kernel_all']['design_s_per_s']:11.0f} {r['kernel_all']['ratio']:6.0f} "
                     f"{r['kernel_all']['ratio_same_cores']:6.0f} {r['kernel_all']['wall_s']:9.3f} "
                     f"{r['build_s']:12.4f}")
    local = res["local_sweep"]
    lines.append(f"local sweep of {local['designs']} designs, wall s (+ cluster start): "
                 + ", ".join(f"{k.replace('_', ' ')} {local[k]['wall_s']:.2f}"
                             + (f" (+{local[k]['start_s']:.2f})" if local[k]["start_s"] else "")
                             for k in local if k not in ("designs", "choice"))
                 + f"; fastest: {local['choice'].replace('_', ' ')}")
    lines.append("rates: simulated design-seconds per wall second; x: against the Python loop on "
                 "1 core (x cpu: by the CPU time of each one-core run); x all: kernel on all cores against the Python loop on all cores; "
                 "kernel s: wall time of the kernel on all cores")
    return "\n".join(lines)
