"""What accuracy costs in time: mesh-refinement sweeps of every FEA model.

For each model and mesh level the bench records the degrees of freedom, the wall time
of one solve (best of a few repeats; seconds on this machine) and the relative error
against the finest mesh of the sweep and, where one exists, against the analytic
solution.  It writes ``bench.csv``, ``bench.json`` and ``bench.png`` (error against
solve time) to the output directory and returns the same numbers.
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path
from typing import Callable

import numpy as np

from .. import progress
from . import verify
from .bellow import BellowDesign, elongation_m, elongation_solid_m, half_meridian, solid_mesh
from .cells import CellDesign, angle_study, build_frame, solve_cells

STUDY_ANGLES = list(range(120, 241, 10))


def _timed(fn: Callable[[], float], budget_s: float = 0.3) -> tuple[float, float, float]:
    """(value, best wall time [s], best CPU time [s]) of ``fn``, repeated within ``budget_s``.

    Wall time is what a user waits; CPU time of this process is the cost without the
    other jobs sharing the cores.
    """
    best, best_cpu, value, spent = np.inf, np.inf, 0.0, 0.0
    for _ in range(5):
        t0, c0 = time.perf_counter(), time.process_time()
        value = fn()
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
        best, best_cpu, spent = min(best, dt), min(best_cpu, dc), spent + dt
        if spent > budget_s:
            break
    return value, best, best_cpu


def _sweep(name: str, levels: list, value: Callable, dofs: Callable, analytic: float | None = None,
           error: Callable | None = None, bar=None) -> list[dict]:
    """Run ``value(level)`` on each level; errors relative to the last level / analytic. Each
    level done advances ``bar`` (a progress bar), if given."""
    rows = []
    for lv in levels:
        v, t, c = _timed(lambda: value(lv))
        rows.append({"model": name, "mesh": lv, "dofs": int(dofs(lv)), "seconds": t, "cpu_seconds": c,
                     "value": v})
        if bar is not None:
            bar.update()
    finest = rows[-1]["value"]
    rel = error or (lambda a, b: abs(a - b) / abs(b))
    for r in rows:
        r["err_vs_finest"] = rel(r["value"], finest) if r is not rows[-1] else None
        r["err_vs_analytic"] = rel(r["value"], analytic) if analytic is not None else None
    return rows


def _study_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b)))


def _sweeps(quick: bool) -> list[tuple[tuple, dict]]:
    """The (arguments, keywords) of every model's ``_sweep``."""
    cell = CellDesign(149.0)
    bel = BellowDesign()
    k = 3 if quick else 0
    return [
        (("beam_elastica_tip", [2, 4, 8, 16, 32, 64][: 6 - k],
          lambda n: verify.elastica_error(n) + 1.0, lambda n: 3 * (n + 1)), {"analytic": 1.0}),
        (("shell_sphere_pressure", [4, 8, 16, 32, 64, 128][: 6 - k],
          lambda n: verify.sphere_error(n) + 1.0, lambda n: 3 * (n + 1)), {"analytic": 1.0}),
        (("shell_clamped_plate", [2, 4, 8, 16, 32][: 5 - k],
          lambda n: verify.plate_error(n) + 1.0, lambda n: 3 * (n + 1)), {"analytic": 1.0}),
        (("unit_cell_149deg_poisson", [1, 2, 4, 8, 16, 32][: 6 - k],
          lambda n: solve_cells(cell, 0.15 * cell.width_m, n_per_strut=n).poisson,
          lambda n: build_frame(cell, 1, 1, n).ndof), {}),
        (("angle_study_13", [1, 2, 4, 8, 16][: 5 - k],
          lambda n: angle_study(cell, STUDY_ANGLES, 0.15, n).poisson,
          lambda n: 13 * build_frame(cell, 1, 1, n).ndof), {"error": _study_error}),
        (("bellow_thin_shell_3kpa", [0.8e-3, 0.4e-3, 0.2e-3, 0.1e-3, 0.05e-3, 0.025e-3][: 6 - k],
          lambda h: elongation_m(bel, 3000.0, h), lambda h: half_meridian(bel, h).ndof), {}),
        (("bellow_q9_solid_3kpa", [0.8e-3, 0.4e-3, 0.2e-3, 0.1e-3, 0.05e-3][: 5 - k],
          lambda h: elongation_solid_m(bel, 3000.0, h, 2), lambda h: solid_mesh(bel, h, 2).ndof), {}),
        (("solid_lame_nu0.49_selective", [1, 2, 4, 8, 16][: 5 - k],
          lambda n: verify.lame_error(n, 0.49) + 1.0, lambda n: 2 * 5 * (2 * n + 1)),
         {"analytic": 1.0}),
        (("solid_lame_nu0.49_full_locking", [1, 2, 4, 8, 16][: 5 - k],
          lambda n: verify.lame_error(n, 0.49, selective=False) + 1.0,
          lambda n: 2 * 5 * (2 * n + 1)), {"analytic": 1.0}),
    ]


def run(out_dir: str | Path = "results/fea", quick: bool = False, quiet: bool = False) -> dict:
    """Run every sweep, write CSV/JSON/PNG into ``out_dir`` and return the report. A progress
    bar (one step per mesh level solved) shows unless ``quiet``."""
    sweeps = _sweeps(quick)
    rows: list[dict] = []
    with progress.bar(total=sum(len(args[1]) for args, _ in sweeps), desc="fea bench",
                      unit="mesh", quiet=quiet) as bar:
        for args, keywords in sweeps:
            rows += _sweep(*args, **keywords, bar=bar)
    for r in rows:  # JSON-friendly values
        r["value"] = r["value"].tolist() if isinstance(r["value"], np.ndarray) else float(r["value"])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = [str(_write_csv(rows, out / "bench.csv"))]
    png = _plot(rows, out / "bench.png")
    if png:
        files.append(str(png))
    report = {"rows": rows, "targets": targets(rows), "table": table(rows), "files": files}
    (out / "bench.json").write_text(json.dumps(report, indent=1) + "\n")
    files.append(str(out / "bench.json"))
    return report


def targets(rows: list[dict]) -> dict:
    """The issue's timing targets, as measured: cheapest mesh within 1 % and its time."""
    def first_within(model: str, tol: float = 0.01) -> dict | None:
        for r in rows:
            if r["model"] == model and r["err_vs_finest"] is not None and r["err_vs_finest"] < tol:
                return {"mesh": r["mesh"], "seconds": r["seconds"], "cpu_seconds": r["cpu_seconds"],
                        "err_vs_finest": r["err_vs_finest"]}
        return None

    cell, study = first_within("unit_cell_149deg_poisson"), first_within("angle_study_13")
    return {"unit_cell_within_1pct": cell, "unit_cell_target_s": 0.5,
            "unit_cell_met": bool(cell and cell["seconds"] < 0.5),
            "angle_study_within_1pct": study, "angle_study_target_s": 10.0,
            "angle_study_met": bool(study and study["seconds"] < 10.0)}


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.2e}"


def table(rows: list[dict]) -> str:
    """Markdown table of the sweep."""
    lines = ["| model | mesh | dofs | wall s | cpu s | err vs finest | err vs analytic |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        mesh = f"{r['mesh'] * 1e3:g} mm" if isinstance(r["mesh"], float) else str(r["mesh"])
        lines.append(f"| {r['model']} | {mesh} | {r['dofs']} | {r['seconds']:.4f} | {r['cpu_seconds']:.4f} | "
                     f"{_fmt(r['err_vs_finest'])} | {_fmt(r['err_vs_analytic'])} |")
    return "\n".join(lines)


def _write_csv(rows: list[dict], path: Path) -> Path:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["model", "mesh", "dofs", "seconds", "cpu_seconds", "err_vs_finest", "err_vs_analytic"])
        for r in rows:
            w.writerow([r["model"], r["mesh"], r["dofs"], f"{r['seconds']:.6g}", f"{r['cpu_seconds']:.6g}",
                        "" if r["err_vs_finest"] is None else f"{r['err_vs_finest']:.6g}",
                        "" if r["err_vs_analytic"] is None else f"{r['err_vs_analytic']:.6g}"])
    return path


def _plot(rows: list[dict], path: Path) -> Path | None:
    """Log-log error against solve time; None if matplotlib is not installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, ax = plt.subplots(figsize=(8, 5.5))
    for i, model in enumerate(dict.fromkeys(r["model"] for r in rows)):
        rs = [r for r in rows if r["model"] == model]
        color = f"C{i}"
        fin = [(r["seconds"], r["err_vs_finest"]) for r in rs if r["err_vs_finest"]]
        if fin:
            ax.loglog(*zip(*fin), "o-", color=color, label=f"{model} (vs finest)")
        ana = [(r["seconds"], r["err_vs_analytic"]) for r in rs if r["err_vs_analytic"]]
        if ana:
            ax.loglog(*zip(*ana), "s--", color=color, mfc="none", label=f"{model} (vs analytic)")
    ax.axhline(0.01, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("solve time [s]")
    ax.set_ylabel("relative error [-]")
    ax.set_title("FEA: error against solve time under mesh refinement")
    ax.legend(fontsize=7)
    ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
