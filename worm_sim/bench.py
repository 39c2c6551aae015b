"""What accuracy costs: every tier at several step sizes against a reference, on this machine.

Workload: the ``flat`` scene (``flat3d`` for L3) driven open loop by a fixed schedule per
cycle: pump at duty 1 for 0.5 s, hold 0.15 s, vent 0.55 s, rest 0.2 s; two cycles, the
second one measured (the first starts from rest). An open-loop schedule makes the result a
function of the step size alone. Measured per (tier, step):

* ``disp_err``: |displacement of cycle 2 - reference| / reference;
* ``p_err``: RMS of the pressure trace (every 10 ms) minus the reference, over its peak;
* ``rtf``: simulated seconds per wall second (best of a few repeats), incl. the 10 ms
  control loop.

The reference is the finest L2 setting. Each tier's observed convergence order is the slope of
log(error against its own finest step) over log(step). A separate row checks the pneumatics
alone against its closed-form fill of a rigid chamber. The quasi-static tiers are also timed
per cycle (cycles/s), which is how ``run`` evaluates them.
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

from . import progress
from .runner import run
from .scene import load_scene
from .twin import Twin

SCHEDULE = ((0.5, 1.0, 0), (0.15, 0.0, 0), (0.55, 0.0, 1), (0.2, 0.0, 0))   # (s, duty, valve)
CYCLES = 2
SAMPLE_S = 0.01
STEPS = {
    "L0": (0.01, 0.005, 0.002, 0.001, 0.0005),
    "L1": (0.01, 0.005, 0.002, 0.001, 0.0005),
    "L2": (0.01, 0.005, 0.002, 0.001, 0.0005, 0.0002, 0.0001),
    "L3": (0.002, 0.001, 0.0005, 0.00025),
}
QUICK_STEPS = {"L0": (0.01, 0.005, 0.0025), "L1": (0.01, 0.005, 0.0025),
               "L2": (0.01, 0.005, 0.0025, 0.00125), "L3": (0.002, 0.001, 0.0005)}
REFERENCE_STEP_S = 2e-5
TARGETS = {"L0": ("cycles_per_s", 1e5), "L1": ("cycles_per_s", 1e4), "L2": ("rtf", 200.0),
           "L3": ("rtf", 20.0)}


def simulate(scene, tier: str, step_s: float) -> tuple[float, list[float], float, bool]:
    """(displacement of the last cycle [m], pressure samples [Pa], sim time [s], stable)."""
    twin = Twin(scene, tier, step_s)
    trace = []
    front0 = twin.state.front_position_m
    for cycle in range(CYCLES):
        front0 = twin.state.front_position_m
        for duration, duty, valve in SCHEDULE:
            for _ in range(round(duration / SAMPLE_S)):
                trace.append(twin.step(SAMPLE_S, duty, valve).pressure_pa)
    s = twin.state
    return s.front_position_m - front0, trace, s.time_s, s.stable


def _timed(fn, min_total_s: float = 0.3, max_repeats: int = 5):
    """fn() result and its best wall time over 2 to ``max_repeats`` repeats."""
    best, result, total, n = float("inf"), None, 0.0, 0
    while n < max_repeats and (n < 2 or total < min_total_s):
        t0 = time.perf_counter()
        result = fn()
        dt = time.perf_counter() - t0
        best, total, n = min(best, dt), total + dt, n + 1
    return result, best


def _rms_rel(trace: list[float], ref: list[float]) -> float:
    peak = max(ref)
    return math.sqrt(sum((a - b) ** 2 for a, b in zip(trace, ref)) / len(ref)) / peak


def order(steps: list[float], errors: list[float]) -> float | None:
    """Least-squares slope of log(error) on log(step); None if fewer than 2 usable points."""
    pts = [(math.log(h), math.log(e)) for h, e in zip(steps, errors) if e > 1e-12]
    if len(pts) < 2:
        return None
    mx = sum(p[0] for p in pts) / len(pts)
    my = sum(p[1] for p in pts) / len(pts)
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    return sum((p[0] - mx) * (p[1] - my) for p in pts) / sxx


def pneumatic_fill_check(steps) -> dict:
    """Pneumatics alone (rigid chamber, no leak) against the closed-form fill curve."""
    scene = load_scene("flat", {"pneumatics.leak_m3_per_s_pa": "0"})
    pneu = Twin(scene, "L2").plant.pneumatics
    horizon, errors = 0.5, []
    exact = pneu.fill_curve(horizon, 1.0, pneu.v0)
    for h in steps:
        p = 0.0
        for _ in range(round(horizon / h)):
            p = pneu.step(p, h, 1.0, 0, pneu.v0)
        errors.append(abs(p - exact) / exact)
    return {"steps_s": list(steps), "errors": errors, "order": order(list(steps), errors)}


#: The quasi-static tiers' per-cycle timing: cycles per run (full, quick).
QUASI_STATIC_TIMED = {"L0": (20000, 2000), "L1": (5000, 500)}


def run_bench(out_dir: str | Path = "results", quick: bool = False, quiet: bool = False) -> dict:
    """Run the whole bench; writes ``bench.csv`` and ``bench.png`` into ``out_dir``. A progress
    bar (one step per setting timed) shows unless ``quiet``."""
    steps = QUICK_STEPS if quick else STEPS
    with progress.bar(total=1 + sum(map(len, steps.values())) + len(QUASI_STATIC_TIMED),
                      desc="bench", unit="setting", quiet=quiet) as bar:
        return _run_bench(Path(out_dir), quick, steps, bar)


def _run_bench(out_dir: Path, quick: bool, steps: dict, bar) -> dict:
    flat, flat3d = load_scene("flat"), load_scene("flat3d")
    ref_disp, ref_trace, _, _ = simulate(flat, "L2", REFERENCE_STEP_S * (5 if quick else 1))
    bar.update()
    rows, tiers = [], {}
    for tier, tier_steps in steps.items():
        scene = flat3d if tier == "L3" else flat
        results = []
        for h in tier_steps:
            (disp, trace, sim_t, stable), wall = _timed(lambda: simulate(scene, tier, h))
            results.append((h, disp, trace, sim_t, stable, wall))
            bar.update()
        own_disp, own_trace = results[-1][1], results[-1][2]
        for h, disp, trace, sim_t, stable, wall in results:
            rows.append({"tier": tier, "step_s": h, "displacement_mm": disp * 1e3,
                         "disp_err": abs(disp - ref_disp) / ref_disp, "p_err": _rms_rel(trace, ref_trace),
                         "self_disp_err": abs(disp - own_disp) / abs(own_disp),
                         "self_p_err": _rms_rel(trace, own_trace),
                         "wall_per_sim_s": wall / sim_t, "rtf": sim_t / wall, "stable": stable})
        mine = [r for r in rows if r["tier"] == tier][:-1]
        tiers[tier] = {
            "order_displacement": order([r["step_s"] for r in mine], [r["self_disp_err"] for r in mine]),
            "order_pressure": order([r["step_s"] for r in mine], [r["self_p_err"] for r in mine]),
        }
    for tier, (full, fewer) in QUASI_STATIC_TIMED.items():
        runs = [run(flat, tier, fewer if quick else full) for _ in range(3)]
        bar.update()
        tiers[tier]["cycles_per_s"] = max(r["cycles_per_s"] for r in runs)      # best of 3
        tiers[tier]["quasi_static_displacement_mm"] = runs[0]["cycles"][-1]["displacement_mm"]
    for tier in ("L2", "L3"):
        ok = [r for r in rows if r["tier"] == tier and r["disp_err"] <= 0.01 and r["p_err"] <= 0.01]
        if tier == "L3":    # L3 is another model: its 1 % is against its own finest step
            ok = [r for r in rows if r["tier"] == tier and r["self_disp_err"] <= 0.01
                  and r["self_p_err"] <= 0.01]
        best = max(ok, key=lambda r: r["step_s"]) if ok else None
        tiers[tier]["step_for_1pct_s"] = best["step_s"] if best else None
        tiers[tier]["rtf"] = best["rtf"] if best else None
    for tier, (metric, target) in TARGETS.items():
        value = tiers[tier].get(metric)
        tiers[tier]["target"] = {"metric": metric, "target": target, "value": value,
                                 "met": value is not None and value >= target}
    result = {"reference": {"tier": "L2", "step_s": REFERENCE_STEP_S * (5 if quick else 1),
                            "displacement_mm": ref_disp * 1e3},
              "rows": rows, "tiers": tiers, "pneumatics_closed_form": pneumatic_fill_check(
                  (0.02, 0.01, 0.005, 0.0025, 0.00125)),
              "quick": quick}
    result["files"] = _write(result, out_dir)
    return result


def _write(result: dict, out: Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "bench.csv"
    with csv_path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(result["rows"][0]))
        writer.writeheader()
        writer.writerows(result["rows"])
    files = {"csv": str(csv_path)}
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        files["png"] = None
        return files
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, label in ((axes[0], "disp_err", "displacement error per cycle"),
                           (axes[1], "p_err", "pressure-trace error (RMS / peak)")):
        for tier in result["tiers"]:
            rows = [r for r in result["rows"] if r["tier"] == tier]
            ax.loglog([r["wall_per_sim_s"] for r in rows], [max(r[key], 1e-7) for r in rows], "o-",
                      label=tier)
        ax.set_xlabel("wall time per simulated second [s]")
        ax.set_ylabel(label + " vs L2 reference")
        ax.axhline(0.01, color="grey", lw=0.8, ls="--")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.tight_layout()
    png = out / "bench.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    files["png"] = str(png)
    return files


def format_table(result: dict) -> str:
    """The bench as a text table (the README carries it)."""
    lines = [f"reference: L2 at {result['reference']['step_s'] * 1e3:g} ms, "
             f"{result['reference']['displacement_mm']:.4f} mm per cycle",
             f"{'tier':4} {'step ms':>8} {'disp mm':>8} {'disp err':>9} {'p err':>9} "
             f"{'wall/sim s':>10} {'RTF':>8}"]
    for r in result["rows"]:
        lines.append(f"{r['tier']:4} {r['step_s'] * 1e3:8.2f} {r['displacement_mm']:8.4f} "
                     f"{r['disp_err'] * 100:8.3f}% {r['p_err'] * 100:8.3f}% "
                     f"{r['wall_per_sim_s']:10.4f} {r['rtf']:8.0f}" + ("" if r["stable"] else " UNSTABLE"))
    lines.append("")
    for tier, t in result["tiers"].items():
        od, op = t["order_displacement"], t["order_pressure"]
        fmt = lambda v: "exact" if v is None else f"{v:.2f}"
        tgt = t["target"]
        val = tgt["value"]
        extra = f", 1% step {t['step_for_1pct_s'] * 1e3:g} ms" if t.get("step_for_1pct_s") else ""
        lines.append(f"{tier}: order disp {fmt(od)}, pressure {fmt(op)}; {tgt['metric']} "
                     f"{'n/a' if val is None else f'{val:,.0f}'} (target {tgt['target']:,.0f}: "
                     f"{'met' if tgt['met'] else 'MISSED'}){extra}")
    pc = result["pneumatics_closed_form"]
    lines.append("pneumatics vs closed-form fill: errors "
                 + ", ".join(f"{e:.2e}" for e in pc["errors"]) + f"; order {pc['order']:.2f}")
    lines.append(f"files: {result['files']}")
    return "\n".join(lines)
