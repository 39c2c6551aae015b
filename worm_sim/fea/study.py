"""The comparison with the paper and the sensitivity to the inputs the paper omits.

``run()`` returns (and the CLI prints) the paper's numbers beside ours: the 13-angle
Poisson's ratio study and its line fit, the 2x2 outputs at 3 mm input, the bellow's
elongation at 3 kPa, and how each moves with strut thickness, cell aspect, hoop
reading, torus radius, wall thickness and Poisson's ratio; and a large-displacement check of
the linear bellow at the stated and at the calibrated modulus.  SI units in the data;
the printed text uses mm and kPa.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .. import progress
from .bellow import (PAPER_ELONGATION_M_AT_3KPA, BellowDesign, effective_modulus_pa, elongation_m,
                     elongation_nonlinear, elongation_solid_m)
from .cells import CellDesign, angle_study, solve_cells

PAPER = {"slope_per_deg": -0.028, "intercept": 5.16538, "cs2_output_m": 5.236e-3,
         "cs1_outputs_m": (3.498e-3, 6.05e-3), "bellow_elongation_m": PAPER_ELONGATION_M_AT_3KPA}
ANGLES = list(range(120, 241, 10))


def cellular(base: CellDesign, n_per_strut: int = 8) -> dict[str, Any]:
    """Angle study, fit and 2x2 outputs (3 mm input) of one cell design."""
    s = angle_study(base, ANGLES, 0.15, n_per_strut)
    out = {"angles_deg": ANGLES, "poisson": s.poisson.tolist(), "slope_per_deg": s.slope_per_deg,
           "intercept": s.intercept, "seconds": s.seconds,
           "poisson_paper_fit": [PAPER["slope_per_deg"] * a + PAPER["intercept"] for a in ANGLES]}
    for name, angle in (("cs2", 149.0), ("cs1", 220.0)):
        r = solve_cells(dataclasses.replace(base, angle_deg=angle), 3e-3, nx=2, ny=2,
                        n_per_strut=n_per_strut)
        out[f"{name}_pad_up_m"] = r.outputs_m[-1].tolist() if r.converged else None
        out[f"{name}_poisson"] = float(np.interp(angle, ANGLES, s.poisson))
    return out


#: Cell designs of the sensitivity study: (label, fields changed from the baseline).
CELL_CASES = (("t=1.0mm", {"strut_thickness_m": 1.0e-3}), ("t=2.0mm", {"strut_thickness_m": 2.0e-3}),
              ("t=3.0mm", {"strut_thickness_m": 3.0e-3}), ("H=16mm", {"height_m": 16e-3}),
              ("H=24mm", {"height_m": 24e-3}), ("no shear", {"shear": False}))
#: Bellow designs of the sensitivity study: (label, fields changed from the baseline).
BELLOW_CASES = (("baseline (mid-surface 33/27 mm)", {}),
                ("hoops as envelope (mid 32/28 mm)", {"large_diameter_m": 0.032, "small_diameter_m": 0.028}),
                ("torus radius 1.0 mm", {"torus_radius_m": 1.0e-3}), ("wall 0.8 mm", {"wall_m": 0.8e-3}),
                ("wall 0.5 mm", {"wall_m": 0.5e-3}),
                ("nu 0.49 (paper: incompressible)", {"poisson_ratio": 0.49}))
#: The large-displacement check of the bellow: at the stated modulus and at the calibrated one.
NONLINEAR_MODULI = ("stated", "calibrated")


def run(quick: bool = False, quiet: bool = False) -> dict[str, Any]:
    """Baseline comparison plus the sensitivity sweeps; a progress bar (one step per design
    solved) shows unless ``quiet``."""
    total = 1 + len(CELL_CASES) + len(BELLOW_CASES) + len(NONLINEAR_MODULI)
    with progress.bar(total=total, desc="fea study", unit="design", quiet=quiet) as bar:
        return _run(quick, bar)


def _run(quick: bool, bar) -> dict[str, Any]:
    n = 4 if quick else 8
    base = CellDesign(180.0)
    result: dict[str, Any] = {"paper": PAPER, "cellular": cellular(base, n)}
    bar.update()
    result["cell_sensitivity"] = []
    for label, changes in CELL_CASES:
        c = cellular(dataclasses.replace(base, **changes), n)
        result["cell_sensitivity"].append({"case": label, **{k: c[k] for k in (
            "slope_per_deg", "intercept", "cs2_poisson", "cs1_poisson", "cs2_pad_up_m", "cs1_pad_up_m")}})
        bar.update()
    bel = BellowDesign()
    rows = []
    for label, changes in BELLOW_CASES:
        d = dataclasses.replace(bel, **changes)
        shell = elongation_m(d, 3000.0)
        solid = elongation_solid_m(d, 3000.0, 0.1e-3, 2)
        rows.append({"case": label, "shell_m": shell, "solid_m": solid,
                     "paper_over_shell": PAPER_ELONGATION_M_AT_3KPA / shell,
                     "paper_over_solid": PAPER_ELONGATION_M_AT_3KPA / solid})
        bar.update()
    result["bellow"] = rows
    e_eff = effective_modulus_pa(bel, PAPER_ELONGATION_M_AT_3KPA / 3000.0)
    h, nt = (0.4e-3, 1) if quick else (0.2e-3, 2)
    result["bellow_nonlinear"] = []
    for modulus in NONLINEAR_MODULI:
        if modulus == "stated":
            d, label = bel, f"E = {bel.youngs_modulus_pa / 1e6:g} MPa"
        else:
            d, label = dataclasses.replace(bel, youngs_modulus_pa=e_eff), f"E_eff = {e_eff / 1e6:.3f} MPa"
        nl = elongation_nonlinear(d, [3000.0, 6000.0, 9000.0, 12000.0], h, nt)
        lin = elongation_solid_m(d, 1.0, h, nt, selective=False)
        result["bellow_nonlinear"].append({"case": label, "pressure_pa": nl.pressure_pa,
                                           "nonlinear_m": nl.elongation_m, "converged": nl.converged,
                                           "linear_m": [lin * p for p in nl.pressure_pa]})
        bar.update()
    return result


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    """Markdown table lines."""
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + [
        "| " + " | ".join(r) + " |" for r in rows]


def _mm(values: list[float] | None, digits: int = 3) -> str:
    return ", ".join(f"{1e3 * v:+.{digits}f}" for v in values) if values else "no convergence"


def text(r: dict[str, Any]) -> str:
    """Human-readable report (mm, kPa)."""
    c, p = r["cellular"], r["paper"]
    lines = ["## Unit cell, nominal strain 0.15 (Poisson's ratio -Dis_out/Dis_in)"]
    lines += _table(["angle deg", "ours", "paper fit"],
                    [[str(a), f"{v:+.3f}", f"{f:+.3f}"]
                     for a, v, f in zip(c["angles_deg"], c["poisson"], c["poisson_paper_fit"])])
    lines += [f"fit: ours {c['slope_per_deg']:.5f} theta + {c['intercept']:.4f}; paper "
              f"{p['slope_per_deg']} theta + {p['intercept']}  (13 angles in {c['seconds']:.2f} s)",
              "", "## 2x2 structures at 3 mm input (pad displacement, mm, + = up)",
              f"cs2: {_mm(c['cs2_pad_up_m'])}", f"cs1: {_mm(c['cs1_pad_up_m'])}",
              "paper: CS2 -5.236 (down), CS1 +3.498 / +6.05 (lift)", "", "## Cell sensitivity"]
    lines += _table(["case", "slope/deg", "intercept", "nu(149)", "nu(220)", "CS2 pads mm", "CS1 pads mm"],
                    [[s["case"], f"{s['slope_per_deg']:.5f}", f"{s['intercept']:.3f}",
                      f"{s['cs2_poisson']:+.3f}", f"{s['cs1_poisson']:+.3f}",
                      _mm(s["cs2_pad_up_m"], 2), _mm(s["cs1_pad_up_m"], 2)] for s in r["cell_sensitivity"]])
    lines += ["", "## One bellow at 3 kPa (paper: 1.19 mm)"]
    lines += _table(["case", "thin shell mm", "Q9 solid mm", "paper / shell", "paper / solid"],
                    [[b["case"], f"{1e3 * b['shell_m']:.4f}", f"{1e3 * b['solid_m']:.4f}",
                      f"{b['paper_over_shell']:.1f}", f"{b['paper_over_solid']:.1f}"] for b in r["bellow"]])
    lines += ["", "## One bellow, large displacements (Q9 solid, follower pressure), mm"]
    lines += _table(["case", "kPa", "nonlinear", "linear"],
                    [[b["case"], f"{p / 1e3:g}", f"{1e3 * n:.4f}", f"{1e3 * li:.4f}"]
                     for b in r["bellow_nonlinear"]
                     for p, n, li in zip(b["pressure_pa"][1:], b["nonlinear_m"][1:], b["linear_m"][1:])])
    return "\n".join(lines)
