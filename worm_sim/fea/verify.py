"""Verification cases with analytic (or independently computed) reference solutions.

Each ``*_error`` function returns the relative error of one mesh against its reference,
so that tests and the bench can measure observed convergence orders.  SI units.

Cases and expected orders (h = element size):
    cantilever / guided beam, linear, tip load   exact (Hermite beam is nodally exact)
    cantilever under end moment                  closes exactly at one full turn (the
                                                 elements form a regular polygon); O(h^2)
                                                 for part of a turn
    cantilever elastica, tip load                O(h^2)
    pressurised thin sphere (membrane)           O(h^2) (faceted meridian)
    clamped circular plate under pressure        O(h^4) (cubic w, energy-consistent)
    honeycomb cell vs Masters-Evans flexure      O((t/l)^2) in the strut slenderness
    thick cylinder (Lame), Q9 axisymmetric solid O(h^4) at the bore; locking-free at
                                                 nu = 0.49 only with selective integration
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .axisolid import grid_mesh
from .beam import Section, cantilever, solve
from .cells import CellDesign, masters_evans_flexure, poisson_linear
from .constraints import Constraints, solve_linear
from .shell import Meridian, arc_nodes

BEAM = Section(youngs_modulus_pa=1e7, poisson_ratio=0.3, width_m=0.01, depth_m=0.01)
LENGTH_M = 1.0


def _clamped(n: int, section: Section = BEAM):
    frame = cantilever(LENGTH_M, section, n)
    return frame, Constraints(frame.ndof, fixed=[0, 1, 2])


def linear_tip_error(n: int, guided: bool = False, section: Section = BEAM) -> float:
    """Linear tip deflection under a tip load P, cantilever (PL^3/3EI + PL/kGA) or
    guided (tip rotation held: PL^3/12EI + PL/kGA)."""
    frame, cons = _clamped(n, section)
    p = 1.0
    f = np.zeros(frame.ndof)
    f[3 * n + 1] = p
    if guided:
        cons.fixed.append(3 * n + 2)
    u, _ = solve_linear(frame.internal(np.zeros(frame.ndof))[1], f, cons)
    bend = LENGTH_M**3 / ((12.0 if guided else 3.0) * section.ei_nm2)
    exact = p * (bend + LENGTH_M / section.kga_n)
    return abs(u[3 * n + 1] / exact - 1.0)


def end_moment_error(n: int, turns: float = 1.0) -> float:
    """Tip position error / L of a cantilever bent by M = 2 pi turns EI / L.

    Exact: the beam rolls into an arc of radius EI / M; one turn closes a circle.
    """
    frame, cons = _clamped(n)
    m = 2.0 * math.pi * turns * BEAM.ei_nm2 / LENGTH_M
    f = np.zeros(frame.ndof)
    f[3 * n + 2] = m
    res = solve(frame, cons, f, steps=max(4, int(8 * turns)))
    if not res.converged:
        raise RuntimeError(res.reason)
    phi = m * LENGTH_M / BEAM.ei_nm2
    exact = BEAM.ei_nm2 / m * np.array([math.sin(phi), 1.0 - math.cos(phi)])
    tip = np.array([LENGTH_M + res.u[3 * n], res.u[3 * n + 1]])
    return float(np.hypot(*(tip - exact)) / LENGTH_M)


@functools.lru_cache(maxsize=8)
def elastica_tip(load_param: float, steps: int = 1000) -> tuple[float, float]:
    """Reference tip displacement (dx, dy) / L of a cantilever under a dead transverse
    tip load with P L^2 / EI = ``load_param`` (shooting on theta'' = -k cos theta, RK4)."""
    k = load_param

    def shoot(kappa0: float) -> tuple[float, float, float]:
        h = 1.0 / steps
        y = np.array([0.0, kappa0, 0.0, 0.0])  # theta, theta', x, y

        def rhs(v: np.ndarray) -> np.ndarray:
            return np.array([v[1], -k * math.cos(v[0]), math.cos(v[0]), math.sin(v[0])])

        for _ in range(steps):
            k1 = rhs(y)
            k2 = rhs(y + 0.5 * h * k1)
            k3 = rhs(y + 0.5 * h * k2)
            k4 = rhs(y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return y[1], y[2], y[3]

    # secant iteration on the free-end condition theta'(1) = 0, from the linear guess
    a, b = k, 0.9 * k
    fa, fb = shoot(a)[0], shoot(b)[0]
    for _ in range(30):
        if abs(fb) < 1e-13 or fb == fa:
            break
        a, b, fa = b, b - fb * (b - a) / (fb - fa), fb
        fb = shoot(b)[0]
    _, x, y = shoot(b)
    return x - 1.0, y


def elastica_error(n: int, load_param: float = 2.0) -> float:
    """Tip position error / L of the co-rotational cantilever against :func:`elastica_tip`."""
    frame, cons = _clamped(n)
    f = np.zeros(frame.ndof)
    f[3 * n + 1] = load_param * BEAM.ei_nm2 / LENGTH_M**2
    res = solve(frame, cons, f, steps=4)
    if not res.converged:
        raise RuntimeError(res.reason)
    dx, dy = elastica_tip(load_param)
    return float(math.hypot(res.u[3 * n] - dx * LENGTH_M, res.u[3 * n + 1] - dy * LENGTH_M) / LENGTH_M)


SPHERE = {"radius_m": 0.1, "thickness_m": 1e-3, "youngs_modulus_pa": 1e9, "poisson_ratio": 0.3,
          "pressure_pa": 1e4}


def sphere_error(n: int) -> float:
    """Radial equator displacement of a pressurised hemisphere (pole to equator, equator
    symmetric) against the membrane solution w = p R^2 (1 - nu) / (2 E t)."""
    s = SPHERE
    nodes = arc_nodes((0.0, 0.0), s["radius_m"], math.pi / 2, 0.0, n)
    m = Meridian(nodes, s["thickness_m"], s["youngs_modulus_pa"], s["poisson_ratio"])
    cons = Constraints(m.ndof, fixed=[0, 2, 3 * n + 1, 3 * n + 2])
    u, _ = solve_linear(m.stiffness(), m.pressure_load(s["pressure_pa"]), cons)
    exact = (s["pressure_pa"] * s["radius_m"] ** 2 * (1 - s["poisson_ratio"])
             / (2 * s["youngs_modulus_pa"] * s["thickness_m"]))
    return abs(u[3 * n] / exact - 1.0)


def plate_error(n: int, poisson_ratio: float = 0.3) -> float:
    """Centre deflection of a clamped circular plate (radius R) under pressure against
    w0 = p R^4 / (64 D)."""
    s = SPHERE
    a = s["radius_m"]
    nodes = np.stack([np.linspace(0.0, a, n + 1), np.zeros(n + 1)], axis=1)
    m = Meridian(nodes, s["thickness_m"], s["youngs_modulus_pa"], poisson_ratio)
    cons = Constraints(m.ndof, fixed=[0, 2, 3 * n, 3 * n + 1, 3 * n + 2])
    u, _ = solve_linear(m.stiffness(), m.pressure_load(s["pressure_pa"]), cons)
    d = s["youngs_modulus_pa"] * s["thickness_m"] ** 3 / (12 * (1 - poisson_ratio**2))
    return abs(u[1] / (s["pressure_pa"] * a**4 / (64 * d)) - 1.0)


def honeycomb_error(thickness_m: float, angle_deg: float = 150.0) -> float:
    """|nu_FE - nu_flexure| / |nu_flexure| of the linear unit cell (Euler-Bernoulli struts)
    against the Masters-Evans flexure formula; the FE adds strut stretching, O((t/l)^2)."""
    d = CellDesign(angle_deg, strut_thickness_m=thickness_m, shear=False)
    ref = masters_evans_flexure(d)
    return abs(poisson_linear(d) / ref - 1.0)


def observed_order(h: list[float], err: list[float]) -> float:
    """Least-squares slope of log(err) against log(h)."""
    return float(np.polyfit(np.log(h), np.log(err), 1)[0])


LAME = {"inner_m": 0.01, "outer_m": 0.02, "height_m": 0.005, "youngs_modulus_pa": 1e7, "pressure_pa": 1e5}


def lame_error(n: int, poisson_ratio: float = 0.3, selective: bool = True) -> float:
    """Inner-radius displacement of a thick cylinder under internal pressure (plane strain,
    axisymmetric Q9 solid, n elements across the wall) against Lame's solution
    u(a) = (1 + nu) p a^2 / (E (b^2 - a^2)) ((1 - 2 nu) a + b^2 / a)."""
    s = LAME
    a, b, h, e, p = s["inner_m"], s["outer_m"], s["height_m"], s["youngs_modulus_pa"], s["pressure_pa"]
    r = np.linspace(a, b, 2 * n + 1)
    mid = np.stack([r, np.full_like(r, h / 2)], axis=1)
    mesh = grid_mesh(mid, np.tile([0.0, 1.0], (len(r), 1)), h, 1, e, poisson_ratio)
    f = mesh.edge_pressure(np.arange(3), -p)  # inner face, walking +z: left normal is -r
    cons = Constraints(mesh.ndof, fixed=list(range(1, mesh.ndof, 2)))  # plane strain
    u, _ = solve_linear(mesh.stiffness(selective), f, cons)
    nu = poisson_ratio
    exact = (1 + nu) / e * p * a**2 / (b**2 - a**2) * ((1 - 2 * nu) * a + b**2 / a)
    return abs(u[0] / exact - 1.0)
