"""Hexagonal / re-entrant cellular structures as co-rotational frames.

Geometry (paper coordinates: X is the input direction, Y the output direction, SI
units, origin at the bottom-left corner).  One cell is one period of a hexagonal
honeycomb in a W x H box whose "side struts" (length h) run along X and whose
inclined struts (length l) make the angle alpha with the Y axis.  The design
variable is the interior angle theta at the apex where two inclined struts meet:

    alpha = (180 deg - theta) / 2,   l = (H / 2) / cos(alpha),   h = W / 2 - l sin(alpha)

so theta < 180 deg is a convex hexagon (positive Poisson's ratio), theta = 180 deg the
rectangular cell and theta > 180 deg the re-entrant (auxetic) bow-tie.  The struts
are centre lines meeting at pin-free rigid joints (no joint offsets or fillets).
In the flexure limit (Masters & Evans 1996) this cell has, whatever W and H,
Dis_out / Dis_in = tan(alpha); stretching, shear and geometric nonlinearity add
the rest.

Boundary conditions follow the paper: the left edge takes a uniform input
displacement in +X (compression), the right edge is fixed in X, the top edge in Y;
for the unit cell the bottom edge moves uniformly in Y; edge nodes do not rotate
(rigid loading faces).  The 2x2 structure has a free bottom edge whose two bottom
struts are the pads.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from .beam import Frame, Section, SolveResult, solve
from .constraints import Constraints


@dataclass(frozen=True)
class CellDesign:
    """Design inputs of a cellular structure (SI units).

    Attributes:
        angle_deg: interior apex angle theta [deg], 90 < theta < 270.
        width_m, height_m: cell box W, H [m] (paper: 20 mm x 20 mm).
        strut_thickness_m: in-plane strut thickness t [m] (not in the paper; chosen).
        depth_m: out-of-plane thickness b [m] (paper: 12 mm).
        youngs_modulus_pa, poisson_ratio: TPU NinjaFlex, E = 12 MPa, nu = 0.34.
        shear: Timoshenko shear flexibility in the struts.
    """

    angle_deg: float
    width_m: float = 0.020
    height_m: float = 0.020
    strut_thickness_m: float = 0.0015
    depth_m: float = 0.012
    youngs_modulus_pa: float = 12e6
    poisson_ratio: float = 0.34
    shear: bool = True

    @property
    def alpha_rad(self) -> float:
        """Inclined-strut angle from the Y axis [rad]."""
        return math.radians(180.0 - self.angle_deg) / 2.0

    def lengths_m(self) -> tuple[float, float]:
        """(h side-strut length, l inclined-strut length) [m]; ValueError if infeasible."""
        a = self.alpha_rad
        if abs(math.tan(a)) >= self.width_m / self.height_m:
            raise ValueError(f"angle_deg={self.angle_deg}: struts would cross (need |tan alpha| < W/H)")
        l = 0.5 * self.height_m / math.cos(a)
        return 0.5 * self.width_m - l * math.sin(a), l

    def section(self) -> Section:
        """Plane-strain strut section (depth 12 mm >> in-plane thickness)."""
        return Section(self.youngs_modulus_pa, self.poisson_ratio, self.strut_thickness_m,
                       self.depth_m, plane_strain=True, shear=self.shear)


def cell_struts(d: CellDesign) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The eight strut centre lines of one cell as ((x0, y0), (x1, y1)) [m]."""
    w, hgt = d.width_m, d.height_m
    h, l = d.lengths_m()
    xb = 0.5 * h + l * math.sin(d.alpha_rad)
    left, apex = (0.0, hgt / 2), (h / 2, hgt / 2)
    apex2, right = (w - h / 2, hgt / 2), (w, hgt / 2)
    bt, bb, ct, cb = (xb, hgt), (xb, 0.0), (w - xb, hgt), (w - xb, 0.0)
    return [(left, apex), (apex, bt), (apex, bb), (bt, ct), (bb, cb), (ct, apex2), (cb, apex2),
            (apex2, right)]


def build_frame(d: CellDesign, nx: int, ny: int, n_per_strut: int) -> Frame:
    """Tile ``nx`` x ``ny`` cells and mesh each strut with ``n_per_strut`` elements."""
    tol = 1e-9
    keys: dict[tuple[int, int], int] = {}
    pts: list[tuple[float, float]] = []

    def node(p: np.ndarray) -> int:
        k = (round(p[0] / tol), round(p[1] / tol))
        if k not in keys:
            keys[k] = len(pts)
            pts.append((float(p[0]), float(p[1])))
        return keys[k]

    struts, seen = [], set()
    for i in range(nx):
        for j in range(ny):
            off = np.array([i * d.width_m, j * d.height_m])
            for p0, p1 in cell_struts(d):
                a, b = np.asarray(p0) + off, np.asarray(p1) + off
                ka, kb = node(a), node(b)
                if (min(ka, kb), max(ka, kb)) in seen:
                    continue  # shared boundary strut of two stacked cells
                seen.add((min(ka, kb), max(ka, kb)))
                struts.append((a, b))
    elements = []
    for a, b in struts:
        ids = [node(a + (b - a) * k / n_per_strut) for k in range(n_per_strut + 1)]
        elements += list(zip(ids[:-1], ids[1:]))
    return Frame(np.array(pts), np.array(elements), d.section())


@dataclass
class CellResult:
    """Outcome of a cellular-structure solve.

    Attributes:
        converged, reason, stable, unstable_at: as in :class:`beam.SolveResult`;
            ``converged`` is also False (with the reason) if struts cross.
        input_m: input displacements of the converged increments [m].
        outputs_m: (increments, pads) upward displacement of each pad / of the
            bottom edge [m] (one column for the unit cell).
        poisson: -output / input at the final increment (unit cell); None unless
            converged (never NaN).
        self_contact: True if two non-adjacent struts cross (contact is not modelled).
        iterations: Newton iterations used.
        raw: the frame solve (full displacement history).
    """

    converged: bool
    reason: str
    stable: bool
    unstable_at: float | None
    input_m: np.ndarray
    outputs_m: np.ndarray
    poisson: float | None
    self_contact: bool
    iterations: int
    raw: SolveResult = field(repr=False)


def _crossing(frame: Frame, u: np.ndarray) -> bool:
    """True if any two elements that share no node intersect in the deformed state."""
    x = frame.nodes + u.reshape(-1, 3)[:, :2]
    e = frame.elements
    p, d = x[e[:, 0]], x[e[:, 1]] - x[e[:, 0]]
    r = p[None, :, :] - p[:, None, :]  # r[i, j] = p_j - p_i
    den = d[:, None, 0] * d[None, :, 1] - d[:, None, 1] * d[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (r[..., 0] * d[None, :, 1] - r[..., 1] * d[None, :, 0]) / den
        s = (r[..., 0] * d[:, None, 1] - r[..., 1] * d[:, None, 0]) / den
    hit = (np.abs(den) > 1e-30) & (t > 0) & (t < 1) & (s > 0) & (s < 1)
    shares = (e[:, None, :, None] == e[None, :, None, :]).any(axis=(2, 3))
    return bool(np.any(hit & ~shares))


def solve_cells(d: CellDesign, input_m: float, *, nx: int = 1, ny: int = 1, n_per_strut: int = 4,
                steps: int = 4, uniform_bottom: bool | None = None, tol: float = 1e-8) -> CellResult:
    """Apply the paper's boundary conditions and solve for the input ``input_m`` [m].

    Args:
        d: cell design.
        input_m: left-edge displacement in +X [m] (3 mm = strain 0.15 of a 20 mm cell).
        nx, ny: cells along X and Y (1x1 unit cell, 2x2 structure).
        n_per_strut: elements per strut (mesh refinement).
        steps: initial load increments (halved automatically on non-convergence).
        uniform_bottom: tie the bottom edge in Y (default: True for 1x1, False otherwise).
        tol: relative residual tolerance.
    """
    frame = build_frame(d, nx, ny, n_per_strut)
    if uniform_bottom is None:
        uniform_bottom = nx == 1 and ny == 1
    x, y = frame.nodes[:, 0], frame.nodes[:, 1]
    wt, ht = nx * d.width_m, ny * d.height_m
    eps = 1e-9
    left, right = np.flatnonzero(x < eps), np.flatnonzero(x > wt - eps)
    top, bottom = np.flatnonzero(y > ht - eps), np.flatnonzero(y < eps)
    cons = Constraints(frame.ndof)
    cons.prescribed.update({3 * i: input_m for i in left})
    cons.fixed += [3 * i for i in right] + [3 * i + 1 for i in top]
    cons.fixed += [3 * i + 2 for i in np.concatenate([left, right, top])]
    if uniform_bottom:
        cons.ties.append([3 * i + 1 for i in bottom])
        cons.fixed += [3 * i + 2 for i in bottom]
    # pads: the bottom struts, one per column (ordered by x)
    pads = [bottom[(x[bottom] > k * d.width_m) & (x[bottom] < (k + 1) * d.width_m)] for k in range(nx)]
    res = solve(frame, cons, steps=steps, tol=tol)
    hist = np.array(res.history)
    lam = np.array(res.load_factors)
    outs = np.stack([hist[:, 3 * p + 1].mean(axis=1) for p in pads], axis=1)
    converged, reason = res.converged, res.reason
    contact = next((k for k, u in enumerate(res.history) if _crossing(frame, u)), None)
    if contact is not None:
        converged = False
        reason = (f"struts cross from input {lam[contact] * input_m * 1e3:.3g} mm on: "
                  "self-contact is not modelled, the answer is not physical")
    nu = float(-outs[-1].mean() / input_m) if converged and input_m != 0 else None
    return CellResult(converged, reason, res.stable, res.unstable_at, lam * input_m, outs,
                      nu, contact is not None, res.iterations, res)


def poisson_linear(d: CellDesign, n_per_strut: int = 1) -> float:
    """Small-strain Poisson's ratio -Dis_out/Dis_in of the unit cell (strain 1e-6)."""
    r = solve_cells(d, 1e-6 * d.width_m, n_per_strut=n_per_strut, steps=1)
    return r.poisson


def masters_evans_flexure(d: CellDesign) -> float:
    """Flexure-only Poisson's ratio (Gibson-Ashby / Masters-Evans) for loading along h.

    nu_21 = (h/l + sin a) sin a / cos^2 a, converted to the paper's displacement ratio
    Dis_out/Dis_in = nu_21 * H / W (strain ratio times the box aspect).
    """
    h, l = d.lengths_m()
    a = d.alpha_rad
    nu21 = (h / l + math.sin(a)) * math.sin(a) / math.cos(a) ** 2
    return nu21 * d.height_m / d.width_m


@dataclass
class AngleStudy:
    """Poisson's ratio against interior angle and its least-squares line."""

    angles_deg: np.ndarray
    poisson: np.ndarray
    converged: np.ndarray
    slope_per_deg: float
    intercept: float
    seconds: float


def angle_study(base: CellDesign, angles_deg, strain: float = 0.15, n_per_strut: int = 4) -> AngleStudy:
    """Solve the unit cell at each angle at nominal ``strain`` and fit nu = a theta + b.

    Non-converged angles are reported (converged=False) and left out of the fit.
    """
    t0 = time.perf_counter()
    angles = np.asarray(list(angles_deg), dtype=float)
    nus, ok = np.zeros(len(angles)), np.zeros(len(angles), dtype=bool)
    for k, a in enumerate(angles):
        r = solve_cells(dataclasses.replace(base, angle_deg=float(a)), strain * base.width_m,
                        n_per_strut=n_per_strut)
        ok[k] = r.converged
        nus[k] = r.poisson if r.converged else 0.0
    slope, icpt = np.polyfit(angles[ok], nus[ok], 1) if ok.sum() >= 2 else (0.0, 0.0)
    return AngleStudy(angles, nus, ok, float(slope), float(icpt), time.perf_counter() - t0)
