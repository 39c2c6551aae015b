"""Linear axisymmetric thin shells of revolution (conical frustum elements).

Units: SI (m, N, Pa, rad).  The meridian is a polyline in the (r, z) half plane; each
node carries (u_r [m], u_z [m], beta [rad]) with beta = dw/ds, the rotation of the
meridian.  Nodal forces are *total ring forces* [N] (already integrated over 2 pi).

Element (Zienkiewicz & Taylor, "The Finite Element Method", vol. 2, axisymmetric
shells; Grafton & Strome 1963): a straight conical frustum with linear meridional
displacement u and cubic Hermite normal displacement w.  Kirchhoff-Love thin-shell
kinematics (no transverse shear), small strains and rotations:

    eps_s = du/ds, eps_theta = (u C - w S) / r,
    kappa_s = -d2w/ds2, kappa_theta = -(C / r) dw/ds,

with C = dr/ds, S = dz/ds, normal n = (-S, C).  Membrane and bending rigidities of
an isotropic wall of thickness t: A = E t / (1 - nu^2), D = E t^3 / (12 (1 - nu^2)).
Faceting a curved meridian with straight elements gives O(h^2) displacement error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(4)


@dataclass
class Meridian:
    """A shell of revolution: meridian nodes (r, z) [m], wall thickness [m], material.

    Attributes:
        nodes: (n, 2) node coordinates (r >= 0, z) [m], in meridian order.
        thickness_m: wall thickness t [m].
        youngs_modulus_pa: E [Pa].
        poisson_ratio: nu [-].
    """

    nodes: np.ndarray
    thickness_m: float
    youngs_modulus_pa: float
    poisson_ratio: float

    def __post_init__(self) -> None:
        self.nodes = np.asarray(self.nodes, dtype=float)
        d = np.diff(self.nodes, axis=0)
        self.lengths = np.hypot(d[:, 0], d[:, 1])
        if np.any(self.lengths <= 0) or np.any(self.nodes[:, 0] < 0):
            raise ValueError("Meridian: nodes must be distinct with r >= 0")
        self.cos, self.sin = d[:, 0] / self.lengths, d[:, 1] / self.lengths

    @property
    def ndof(self) -> int:
        """Number of degrees of freedom (3 per node)."""
        return 3 * len(self.nodes)

    def _elements(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Shape data at the Gauss points of every element at once (m elements, g points).

        Returns (B (m, g, 4, 6) strain matrices in local dofs, weights 2 pi r ds (m, g),
        Nw (g, 6) normal-displacement shape functions, T (m, 6, 6) global->local).
        """
        le, c, s = self.lengths[:, None], self.cos, self.sin
        xi = 0.5 * (_GAUSS_X + 1.0)
        r = (1 - xi) * self.nodes[:-1, :1] + xi * self.nodes[1:, :1]          # (m, g)
        one = np.ones_like(le)
        h = np.stack([one * (1 - 3 * xi**2 + 2 * xi**3), le * (xi - 2 * xi**2 + xi**3),
                      one * (3 * xi**2 - 2 * xi**3), le * (-xi**2 + xi**3)], axis=2)
        dh = np.stack([one * (-6 * xi + 6 * xi**2), le * (1 - 4 * xi + 3 * xi**2),
                       one * (6 * xi - 6 * xi**2), le * (-2 * xi + 3 * xi**2)], axis=2) / le[..., None]
        d2h = np.stack([one * (-6 + 12 * xi), le * (-4 + 6 * xi), one * (6 - 12 * xi),
                        le * (-2 + 6 * xi)], axis=2) / le[..., None] ** 2
        m, g = r.shape
        # local dofs: [u1, w1, chi1, u2, w2, chi2]
        nu_ = np.zeros((g, 6))
        nu_[:, 0], nu_[:, 3] = 1 - xi, xi
        nw = np.zeros((m, g, 6))
        nw[:, :, [1, 2, 4, 5]] = h
        b = np.zeros((m, g, 4, 6))
        b[:, :, 0, 0], b[:, :, 0, 3] = -1 / le, 1 / le
        b[:, :, 1, :] = (c[:, None, None] * nu_ - s[:, None, None] * nw) / r[..., None]
        b[:, :, 2, [1, 2, 4, 5]] = -d2h
        b[:, :, 3, [1, 2, 4, 5]] = -(c[:, None] / r)[..., None] * dh
        t = np.zeros((m, 6, 6))
        for k in (0, 3):
            t[:, k, k], t[:, k, k + 1] = c, s
            t[:, k + 1, k], t[:, k + 1, k + 1] = -s, c
            t[:, k + 2, k + 2] = 1.0
        w = 2 * np.pi * r * 0.5 * _GAUSS_W * le
        return b, w, nw, t

    def _scatter(self, element_values: np.ndarray) -> np.ndarray:
        """Sum per-element (m, 6) vectors or (m, 6, 6) matrices into the global dofs (element
        e's dofs are 3e .. 3e + 5)."""
        dofs = 3 * np.arange(len(self.lengths))[:, None] + np.arange(6)
        if element_values.ndim == 2:
            out = np.zeros(self.ndof)
            np.add.at(out, dofs, element_values)
            return out
        out = np.zeros((self.ndof, self.ndof))
        np.add.at(out, (dofs[:, :, None], dofs[:, None, :]), element_values)
        return out

    def stiffness(self) -> np.ndarray:
        """Dense global stiffness [N/m, N, N m] (banded, bandwidth 6)."""
        e_, nu, t = self.youngs_modulus_pa, self.poisson_ratio, self.thickness_m
        plane = np.array([[1.0, nu], [nu, 1.0]]) / (1 - nu**2)
        dmat = np.zeros((4, 4))
        dmat[:2, :2] = e_ * t * plane
        dmat[2:, 2:] = e_ * t**3 / 12 * plane
        b, w, _, tr = self._elements()
        kl = np.einsum("eg,egki,kl,eglj->eij", w, b, dmat, b, optimize=True)
        return self._scatter(np.einsum("eki,ekl,elj->eij", tr, kl, tr, optimize=True))

    def pressure_load(self, pressure_pa: float, side: np.ndarray | None = None) -> np.ndarray:
        """Consistent ring loads [N] of a uniform pressure acting along +n = (-S, C).

        Args:
            pressure_pa: gauge pressure [Pa]; positive pushes the wall along +n.
            side: optional (n_elements,) array of +1/-1 flipping n per element (so
                that the load always points out of the gas), or 0 to unload it.
        """
        sign = np.ones(len(self.lengths)) if side is None else np.asarray(side, float)
        _, w, nw, tr = self._elements()
        fl = pressure_pa * sign[:, None] * np.einsum("eg,egi->ei", w, nw)
        return self._scatter(np.einsum("eki,ek->ei", tr, fl))


def arc_nodes(center: tuple[float, float], radius_m: float, a0: float, a1: float, n: int) -> np.ndarray:
    """(n + 1, 2) points on a circular arc in (r, z) from angle a0 to a1 [rad]."""
    a = np.linspace(a0, a1, n + 1)
    return np.stack([center[0] + radius_m * np.cos(a), center[1] + radius_m * np.sin(a)], axis=1)
