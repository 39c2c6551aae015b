"""One normal bellow (a convolution of the central actuator) as a shell of revolution.

Geometry (SI units): mid-surface hoop radii R_max = D_large / 2 and R_min = D_small / 2,
convolution pitch p (the paper's 72.32 mm / 12 units), wall t.  The half convolution
modelled runs from the root symmetry plane (z = 0, r = R_min) to the crest symmetry
plane (z = p / 2, r = R_max): an axial straight run g, a quarter torus of radius rho,
a radial flank of length (R_max - R_min - 2 rho), a quarter torus and an axial run g,
with rho = min(R_max - R_min, p / 2) / 2 by default and g = (p / 2 - 2 rho) / 2.

Loads and symmetry (the paper's half-bellow model): uniform gauge pressure on the
inner face (out of the gas), the end-cap thrust p pi R_max^2 carried through the
crest plane as an axial ring force, the root plane held axially; both symmetry planes
keep the meridian rotation zero.  One bellow (a full convolution = two mirrored
halves) elongates by twice the crest displacement.  The wall is a linear Kirchhoff
thin shell (see :mod:`shell`): small strains and rotations, no transverse shear, no
change of the pressure direction with deformation, gravity neglected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

from .axisolid import AxiMesh, grid_mesh
from .constraints import Constraints, solve_linear
from .shell import Meridian

PAPER_ELONGATION_M_AT_3KPA = 1.19e-3


@dataclass(frozen=True)
class BellowDesign:
    """Design inputs of one normal bellow (SI units).

    Attributes:
        large_diameter_m, small_diameter_m: mid-surface hoop diameters [m] (33 / 27 mm).
        pitch_m: axial length of one convolution [m] (72.32 mm / 12).
        wall_m: wall thickness [m] (1 mm).
        youngs_modulus_pa, poisson_ratio: TPU (BCN3D) E = 40 MPa, nu = 0.34.
        torus_radius_m: crest/root torus radius rho [m]; None for the default.
    """

    large_diameter_m: float = 0.033
    small_diameter_m: float = 0.027
    pitch_m: float = 0.07232 / 12
    wall_m: float = 0.001
    youngs_modulus_pa: float = 40e6
    poisson_ratio: float = 0.34
    torus_radius_m: float | None = None

    def radii(self) -> tuple[float, float, float, float]:
        """(R_min, R_max, rho, g) [m]; ValueError if the profile does not fit."""
        rmin, rmax = self.small_diameter_m / 2, self.large_diameter_m / 2
        depth, half = rmax - rmin, self.pitch_m / 2
        rho = min(depth, half) / 2 if self.torus_radius_m is None else self.torus_radius_m
        g = (half - 2 * rho) / 2
        if depth <= 0 or rho <= 0 or g < -1e-12 or depth - 2 * rho < -1e-12:
            raise ValueError("BellowDesign: hoops, pitch and torus radius do not form a convolution")
        return rmin, rmax, rho, max(g, 0.0)


@dataclass(frozen=True)
class Segment:
    """A straight or circular piece of the meridian: ``at(u)`` for u in [0, 1]."""

    start: tuple[float, float]
    end: tuple[float, float] | None = None          # straight segment
    center: tuple[float, float] | None = None       # arc
    radius_m: float = 0.0
    angles_rad: tuple[float, float] = (0.0, 0.0)

    @property
    def length_m(self) -> float:
        """Arc length [m]."""
        if self.end is not None:
            return math.dist(self.start, self.end)
        return self.radius_m * abs(self.angles_rad[1] - self.angles_rad[0])

    def at(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(points (k, 2), unit tangents (k, 2)) at parameters ``u``."""
        u = np.asarray(u, dtype=float)[:, None]
        if self.end is not None:
            p0, p1 = np.asarray(self.start), np.asarray(self.end)
            return p0 + u * (p1 - p0), np.broadcast_to((p1 - p0) / self.length_m, (len(u), 2))
        a0, a1 = self.angles_rad
        a = (a0 + u * (a1 - a0))[:, 0]
        pts = np.asarray(self.center) + self.radius_m * np.stack([np.cos(a), np.sin(a)], axis=1)
        tan = np.sign(a1 - a0) * np.stack([-np.sin(a), np.cos(a)], axis=1)
        return pts, tan


def profile(d: BellowDesign) -> list[Segment]:
    """Mid-surface meridian of the half convolution, root (z = 0) to crest (z = p / 2)."""
    rmin, rmax, rho, g = d.radii()
    flank = rmax - rmin - 2 * rho
    segs = [Segment((rmin, 0.0), end=(rmin, g)) if g > 1e-9 else None,
            Segment((rmin, g), center=(rmin + rho, g), radius_m=rho, angles_rad=(math.pi, math.pi / 2)),
            Segment((rmin + rho, g + rho), end=(rmax - rho, g + rho)) if flank > 1e-9 else None,
            Segment((rmax - rho, g + rho), center=(rmax - rho, g + 2 * rho), radius_m=rho,
                    angles_rad=(-math.pi / 2, 0.0)),
            Segment((rmax, g + 2 * rho), end=(rmax, 2 * g + 2 * rho)) if g > 1e-9 else None]
    return [sg for sg in segs if sg is not None]


def sample(d: BellowDesign, h_m: float, per_element: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Mid-surface points and tangents, ``per_element`` intervals per element of about ``h_m``."""
    pts, tans = [], []
    for k, sg in enumerate(profile(d)):
        n = max(1, math.ceil(sg.length_m / h_m)) * per_element
        p, t = sg.at(np.linspace(0.0, 1.0, n + 1)[(1 if k else 0):])
        pts.append(p)
        tans.append(t)
    return np.vstack(pts), np.vstack(tans)


def half_meridian(d: BellowDesign, h_m: float) -> Meridian:
    """Thin-shell mesh of the half convolution with elements of length about ``h_m`` [m]."""
    return Meridian(sample(d, h_m)[0], d.wall_m, d.youngs_modulus_pa, d.poisson_ratio)


def elongation_m(d: BellowDesign, pressure_pa: float, h_m: float = 0.05e-3) -> float:
    """Elongation of ONE bellow [m] at gauge ``pressure_pa`` [Pa] (linear, so exact in p)."""
    m = half_meridian(d, h_m)
    _, rmax, _, _ = d.radii()
    n = len(m.nodes) - 1
    f = m.pressure_load(-pressure_pa)  # +n points into the gas for this meridian order
    f[3 * n + 1] += pressure_pa * math.pi * rmax**2
    cons = Constraints(m.ndof, fixed=[1, 2, 3 * n + 2])
    u, _ = solve_linear(m.stiffness(), f, cons)
    return 2.0 * u[3 * n + 1]


def compliance_m_per_pa(d: BellowDesign, h_m: float = 0.05e-3) -> float:
    """Per-bellow compliance d(elongation)/d(pressure) [m/Pa] of the thin-shell model."""
    return elongation_m(d, 1.0, h_m)


def effective_modulus_pa(d: BellowDesign, target_m_per_pa: float, h_m: float = 0.05e-3) -> float:
    """Modulus [Pa] at which this geometry has compliance ``target_m_per_pa``.

    The linear model's compliance scales exactly as 1 / E, so this is a closed form.
    """
    return d.youngs_modulus_pa * compliance_m_per_pa(d, h_m) / target_m_per_pa


def solid_mesh(d: BellowDesign, h_m: float, n_through: int) -> AxiMesh:
    """Axisymmetric-solid (Q9) mesh of the half convolution's wall."""
    mid, tan = sample(d, h_m, per_element=2)
    normal = np.stack([-tan[:, 1], tan[:, 0]], axis=1)  # points into the gas
    return grid_mesh(mid, normal, d.wall_m, n_through, d.youngs_modulus_pa, d.poisson_ratio)


def elongation_solid_m(d: BellowDesign, pressure_pa: float, h_m: float = 0.1e-3, n_through: int = 2,
                       selective: bool = True) -> float:
    """Elongation of ONE bellow [m] from the axisymmetric-solid model (a cross-check of the
    thin shell that keeps the wall's thickness: t / rho = 0.67 here)."""
    m = solid_mesh(d, h_m, n_through)
    nt = 2 * n_through + 1
    ns = len(m.nodes) // nt
    gas_face = np.arange(ns) * nt + nt - 1
    f = m.edge_pressure(gas_face, -pressure_pa)
    root, crest = np.arange(nt), (ns - 1) * nt + np.arange(nt)
    r_gas = m.nodes[crest[-1], 0]
    f[2 * crest[0] + 1] += pressure_pa * math.pi * r_gas**2  # cap thrust on the tied crest
    cons = Constraints(m.ndof, fixed=[2 * i + 1 for i in root], ties=[[2 * i + 1 for i in crest]])
    u, _ = solve_linear(m.stiffness(selective), f, cons)
    return 2.0 * u[2 * crest[0] + 1]


@dataclass
class NonlinearCurve:
    """Elongation of ONE bellow against pressure from the geometrically nonlinear solid.

    Attributes:
        pressure_pa, elongation_m: the converged points (starting at 0).
        converged: True if every requested pressure was reached.
        reason: why not, otherwise empty.
    """

    pressure_pa: list[float]
    elongation_m: list[float]
    converged: bool
    reason: str


def elongation_nonlinear(d: BellowDesign, pressures_pa: list[float], h_m: float = 0.2e-3,
                         n_through: int = 2, tol: float = 1e-8, max_iter: int = 40) -> NonlinearCurve:
    """Large-displacement check of the linear bellow: total-Lagrangian St Venant-Kirchhoff
    Q9 solid (full integration; nu < 0.45 assumed), pressure following the deformed gas
    face, cap thrust p pi r^2 on the deformed crest radius.  Newton on the structural
    tangent (the follower-load tangent is left out, so convergence is linear near the end).
    """
    m = solid_mesh(d, h_m, n_through)
    nt = 2 * n_through + 1
    ns = len(m.nodes) // nt
    gas_face = np.arange(ns) * nt + nt - 1
    root, crest = np.arange(nt), (ns - 1) * nt + np.arange(nt)
    cons = Constraints(m.ndof, fixed=[2 * i + 1 for i in root], ties=[[2 * i + 1 for i in crest]])
    dm = cons.build()
    q = np.zeros(dm.n)
    out_p, out_e = [0.0], [0.0]
    for p in pressures_pa:
        if p == 0.0:
            continue
        for _ in range(max_iter):
            u = dm.expand(q)
            f_ext = m.edge_pressure(gas_face, -p, u)
            r_gas = m.nodes[crest[-1], 0] + u[2 * crest[-1]]
            f_ext[2 * crest[0] + 1] += p * math.pi * r_gas**2
            f_int, k = m.internal_nonlinear(u)
            res = dm.reduce_vec(f_ext - f_int)
            if not np.all(np.isfinite(res)):
                return NonlinearCurve(out_p, out_e, False, f"non-finite residual at {p} Pa")
            if np.linalg.norm(res) <= tol * np.linalg.norm(dm.reduce_vec(f_ext)):
                break
            q = q + spla.spsolve(dm.reduce_mat(k), res)
        else:
            return NonlinearCurve(out_p, out_e, False, f"no convergence at {p} Pa in {max_iter} iterations")
        out_p.append(float(p))
        out_e.append(2.0 * float(dm.expand(q)[2 * crest[0] + 1]))
    return NonlinearCurve(out_p, out_e, True, "")
