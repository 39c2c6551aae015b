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

from .constraints import Constraints, solve_linear
from .shell import Meridian, arc_nodes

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


def half_meridian(d: BellowDesign, h_m: float) -> Meridian:
    """Mesh the half convolution (root to crest) with elements of length about ``h_m`` [m]."""
    rmin, rmax, rho, g = d.radii()
    flank = rmax - rmin - 2 * rho

    def n_of(length: float) -> int:
        return max(1, math.ceil(length / h_m))

    def line(p0: list[float], p1: list[float], length: float) -> np.ndarray:
        return np.linspace(p0, p1, n_of(length) + 1)

    quarter = math.pi * rho / 2
    parts = [line([rmin, 0.0], [rmin, g], g) if g > 1e-9 else None,
             arc_nodes((rmin + rho, g), rho, math.pi, math.pi / 2, n_of(quarter)),
             line([rmin + rho, g + rho], [rmax - rho, g + rho], flank) if flank > 1e-9 else None,
             arc_nodes((rmax - rho, g + 2 * rho), rho, -math.pi / 2, 0.0, n_of(quarter)),
             line([rmax, g + 2 * rho], [rmax, 2 * g + 2 * rho], g) if g > 1e-9 else None]
    parts = [q for q in parts if q is not None]
    pts = np.vstack([parts[0]] + [q[1:] for q in parts[1:]])
    return Meridian(pts, d.wall_m, d.youngs_modulus_pa, d.poisson_ratio)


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
