"""Linear axisymmetric solid: 9-node quadrilaterals in the (r, z) half plane.

Units: SI.  Each node carries (u_r, u_z) [m]; nodal forces are total ring forces [N].
Strains (eps_rr, eps_zz, eps_tt = u_r / r, gamma_rz); isotropic linear elasticity.

Element: the 9-node Lagrange quadrilateral (biquadratic, isoparametric).  With
``selective=True`` (the default) the deviatoric energy is integrated with 3x3 Gauss
points and the volumetric energy with 2x2, which removes volumetric locking as
nu -> 0.5 (Hughes, "The Finite Element Method", sec. 4.5); ``selective=False``
integrates both with 3x3 and locks at nu = 0.49, which the verification shows.
The system is sparse (scipy.sparse), so fine meshes stay cheap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


_L = (lambda x: 0.5 * x * (x - 1), lambda x: 1 - x * x, lambda x: 0.5 * x * (x + 1))
_DL = (lambda x: x - 0.5, lambda x: -2 * x, lambda x: x + 0.5)


def _shape(xi: float, eta: float) -> tuple[np.ndarray, np.ndarray]:
    """Q9 shape functions (9,) and derivatives (9, 2) at (xi, eta); node k = 3 i + j."""
    n = np.array([_L[i](xi) * _L[j](eta) for i in range(3) for j in range(3)])
    dn = np.array([[_DL[i](xi) * _L[j](eta), _L[i](xi) * _DL[j](eta)] for i in range(3) for j in range(3)])
    return n, dn


def _gauss(k: int) -> list[tuple[float, float, float]]:
    x, w = np.polynomial.legendre.leggauss(k)
    return [(x[i], x[j], w[i] * w[j]) for i in range(k) for j in range(k)]


@dataclass
class AxiMesh:
    """Structured Q9 mesh: ``nodes`` (N, 2) [m], ``elements`` (m, 9) node indices."""

    nodes: np.ndarray
    elements: np.ndarray
    youngs_modulus_pa: float
    poisson_ratio: float

    @property
    def ndof(self) -> int:
        """2 DOFs per node."""
        return 2 * len(self.nodes)

    def _dmats(self) -> tuple[np.ndarray, np.ndarray]:
        """(deviatoric, volumetric) 4x4 elasticity matrices [Pa]."""
        e, nu = self.youngs_modulus_pa, self.poisson_ratio
        lam, mu = e * nu / ((1 + nu) * (1 - 2 * nu)), e / (2 * (1 + nu))
        m = np.array([1.0, 1.0, 1.0, 0.0])
        d = lam * np.outer(m, m) + mu * np.diag([2.0, 2.0, 2.0, 1.0])
        kv = lam + 2 * mu / 3
        vol = kv * np.outer(m, m)
        return d - vol, vol

    def _b(self, xi: float, eta: float) -> tuple[np.ndarray, np.ndarray]:
        """(B (m, 4, 18), 2 pi r detJ (m,)) at one parametric point for all elements."""
        n, dn = _shape(xi, eta)
        x = self.nodes[self.elements]               # (m, 9, 2)
        jac = np.einsum("kp,mkq->mpq", dn, x)       # d(r,z)/d(xi,eta)
        det = jac[:, 0, 0] * jac[:, 1, 1] - jac[:, 0, 1] * jac[:, 1, 0]
        if np.any(det <= 0):
            raise ValueError("AxiMesh: inverted element")
        inv = np.linalg.inv(jac)
        dxy = np.einsum("mqp,kp->mkq", inv, dn)     # dN/d(r, z) = J^-1 dN/d(xi, eta)
        r = x[:, :, 0] @ n
        b = np.zeros((len(x), 4, 18))
        b[:, 0, 0::2] = dxy[:, :, 0]
        b[:, 1, 1::2] = dxy[:, :, 1]
        b[:, 2, 0::2] = n[None, :] / r[:, None]
        b[:, 3, 0::2] = dxy[:, :, 1]
        b[:, 3, 1::2] = dxy[:, :, 0]
        return b, 2 * np.pi * r * det

    def stiffness(self, selective: bool = True) -> sp.csc_matrix:
        """Sparse global stiffness [N/m]."""
        dev, vol = self._dmats()
        ke = np.zeros((len(self.elements), 18, 18))
        for xi, eta, w in _gauss(3):
            b, wr = self._b(xi, eta)
            dm = dev if selective else dev + vol
            ke += np.einsum("m,mki,kl,mlj->mij", w * wr, b, dm, b)
        if selective:
            for xi, eta, w in _gauss(2):
                b, wr = self._b(xi, eta)
                ke += np.einsum("m,mki,kl,mlj->mij", w * wr, b, vol, b)
        dofs = self._dofs()
        rows = np.repeat(dofs, 18, axis=1).ravel()
        cols = np.tile(dofs, (1, 18)).ravel()
        return sp.csc_matrix((ke.ravel(), (rows, cols)), shape=(self.ndof, self.ndof))

    def edge_pressure(self, edge_nodes: np.ndarray, pressure_pa: float,
                      u: np.ndarray | None = None) -> np.ndarray:
        """Ring loads [N] of a pressure on a boundary polyline of 3-node edges.

        ``edge_nodes`` lists the nodes along the edge (odd count); the load acts on the
        left normal of the walking direction, (-dz, dr) / |.|, times ``pressure_pa``.
        With displacements ``u`` the pressure follows the deformed edge.
        """
        f = np.zeros(self.ndof)
        x, w = np.polynomial.legendre.leggauss(3)
        coords = self.nodes if u is None else self.nodes + u.reshape(-1, 2)
        for k in range(0, len(edge_nodes) - 2, 2):
            ids = edge_nodes[k:k + 3]
            p = coords[ids]
            for xi, wi in zip(x, w):
                n = np.array([_L[i](xi) for i in range(3)])
                dn = np.array([_DL[i](xi) for i in range(3)])
                t = dn @ p
                r = n @ p[:, 0]
                load = pressure_pa * np.array([-t[1], t[0]]) * 2 * np.pi * r * wi
                for a in range(3):
                    f[2 * ids[a]:2 * ids[a] + 2] += n[a] * load
        return f


    def _dofs(self) -> np.ndarray:
        return (2 * self.elements[:, :, None] + np.arange(2)).reshape(-1, 18)

    def _internal_elements(self, ue: np.ndarray) -> np.ndarray:
        """(m, 18) element internal forces [N] of a total-Lagrangian St Venant-Kirchhoff
        solid at element displacements ``ue`` (m, 18) (large rotations, moderate strains)."""
        e, nu = self.youngs_modulus_pa, self.poisson_ratio
        lam, mu = e * nu / ((1 + nu) * (1 - 2 * nu)), e / (2 * (1 + nu))
        x = self.nodes[self.elements]
        u2 = ue.reshape(-1, 9, 2)
        fe = np.zeros((len(x), 9, 2))
        for xi, eta, w in _gauss(3):
            n, dn = _shape(xi, eta)
            jac = np.einsum("kp,mkq->mpq", dn, x)
            det = jac[:, 0, 0] * jac[:, 1, 1] - jac[:, 0, 1] * jac[:, 1, 0]
            dxy = np.einsum("mqp,kp->mkq", np.linalg.inv(jac), dn)
            r = x[:, :, 0] @ n
            f = np.zeros((len(x), 3, 3))
            f[:, :2, :2] = np.eye(2) + np.einsum("mki,mkj->mij", u2, dxy)
            f[:, 2, 2] = 1 + (u2[:, :, 0] @ n) / r
            green = 0.5 * (np.einsum("mki,mkj->mij", f, f) - np.eye(3))
            tr = np.trace(green, axis1=1, axis2=2)
            pk2 = lam * tr[:, None, None] * np.eye(3) + 2 * mu * green
            p1 = np.einsum("mij,mjk->mik", f, pk2)
            wv = (w * 2 * np.pi * r * det)[:, None]
            fe[:, :, 0] += wv * (p1[:, None, 0, 0] * dxy[:, :, 0] + p1[:, None, 0, 1] * dxy[:, :, 1]
                                 + p1[:, None, 2, 2] * n[None, :] / r[:, None])
            fe[:, :, 1] += wv * (p1[:, None, 1, 0] * dxy[:, :, 0] + p1[:, None, 1, 1] * dxy[:, :, 1])
        return fe.reshape(-1, 18)

    def internal_nonlinear(self, u: np.ndarray) -> tuple[np.ndarray, sp.csc_matrix]:
        """Internal forces [N] and tangent (element-wise central differences, sparse)."""
        dofs = self._dofs()
        ue = u[dofs]
        f = np.zeros(self.ndof)
        np.add.at(f, dofs, self._internal_elements(ue))
        h = 1e-9 * max(1.0, float(np.abs(self.nodes).max()))
        ke = np.zeros((len(dofs), 18, 18))
        for j in range(18):
            d = np.zeros(18)
            d[j] = h
            ke[:, :, j] = (self._internal_elements(ue + d) - self._internal_elements(ue - d)) / (2 * h)
        ke = 0.5 * (ke + ke.transpose(0, 2, 1))
        rows = np.repeat(dofs, 18, axis=1).ravel()
        cols = np.tile(dofs, (1, 18)).ravel()
        return f, sp.csc_matrix((ke.ravel(), (rows, cols)), shape=(self.ndof, self.ndof))


def grid_mesh(mid: np.ndarray, normal: np.ndarray, thickness_m: float, n_through: int,
              youngs_modulus_pa: float, poisson_ratio: float) -> AxiMesh:
    """Q9 mesh of a wall: ``mid`` (2 ns + 1, 2) mid-surface points, ``normal`` their unit
    normals; ``n_through`` elements across the thickness.  Node (i, j) = i (2 nt + 1) + j
    with j = 0 on the -normal face and j = 2 nt on the +normal face."""
    nt = 2 * n_through + 1
    zeta = np.linspace(-0.5, 0.5, nt) * thickness_m
    nodes = (mid[:, None, :] + zeta[None, :, None] * normal[:, None, :]).reshape(-1, 2)
    ns = (len(mid) - 1) // 2
    els = []
    for i in range(ns):
        for j in range(n_through):
            base = [(2 * i + a) * nt + 2 * j + b for a in range(3) for b in range(3)]
            els.append(base)
    return AxiMesh(nodes, np.array(els), youngs_modulus_pa, poisson_ratio)
