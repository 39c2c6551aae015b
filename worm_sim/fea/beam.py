"""Co-rotational 2D frame elements and an incremental Newton solver.

Units: SI throughout (m, N, Pa, rad).  Each node carries three degrees of freedom
(u_x [m], u_y [m], theta [rad]), stored node-major: dof = 3 * node + k.

Element formulation (Crisfield, "Non-linear FE analysis of solids and structures",
vol. 1, ch. 7; Battini & Pacoste 2002): the element's rigid motion is followed
exactly by a frame attached to its chord, and in that frame the deformation is
small and linear.  The local element is the two-node beam with cubic Hermite
bending (Euler-Bernoulli) or its interdependent-interpolation Timoshenko variant
(shear flexibility through Phi = 12 E I / (kappa G A L^2)); both are nodally exact
for end-loaded straight beams in the linear range.  Under large rotation the
co-rotational error is O(h^2) in the element length h.

Assumptions: small strains, elastic isotropic material, straight prismatic
elements, loads at nodes, no distributed follower loads.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .constraints import Constraints, factorize


@dataclass(frozen=True)
class Section:
    """Rectangular cross-section and material of a frame element.

    Attributes:
        youngs_modulus_pa: E [Pa].
        poisson_ratio: nu [-]; enters G = E / (2 (1 + nu)) and, if ``plane_strain``,
            the bending/axial modulus E / (1 - nu^2).
        width_m: in-plane strut thickness t [m] (the bending direction).
        depth_m: out-of-plane depth b [m].
        plane_strain: use E / (1 - nu^2) (depth >> width, as for a 12 mm deep strut).
        shear: include Timoshenko shear flexibility (kappa = 5/6).
    """

    youngs_modulus_pa: float
    poisson_ratio: float
    width_m: float
    depth_m: float
    plane_strain: bool = False
    shear: bool = False

    def __post_init__(self) -> None:
        if not (self.youngs_modulus_pa > 0 and self.width_m > 0 and self.depth_m > 0):
            raise ValueError("Section: youngs_modulus_pa, width_m and depth_m must be > 0")
        if not (-1.0 < self.poisson_ratio < 0.5):
            raise ValueError("Section: poisson_ratio must lie in (-1, 0.5)")

    @property
    def modulus_pa(self) -> float:
        """Effective axial/bending modulus [Pa]."""
        nu = self.poisson_ratio
        return self.youngs_modulus_pa / (1.0 - nu * nu) if self.plane_strain else self.youngs_modulus_pa

    @property
    def ea_n(self) -> float:
        """Axial rigidity E A [N]."""
        return self.modulus_pa * self.width_m * self.depth_m

    @property
    def ei_nm2(self) -> float:
        """Bending rigidity E I [N m^2], I = b t^3 / 12."""
        return self.modulus_pa * self.depth_m * self.width_m**3 / 12.0

    @property
    def kga_n(self) -> float:
        """Shear rigidity kappa G A [N] (infinite when shear is off)."""
        if not self.shear:
            return np.inf
        g = self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))
        return 5.0 / 6.0 * g * self.width_m * self.depth_m


@dataclass
class Frame:
    """A 2D frame: node coordinates [m] and two-node elements sharing one section.

    Attributes:
        nodes: (n, 2) reference coordinates [m].
        elements: (m, 2) node indices.
        section: the section of every element.
    """

    nodes: np.ndarray
    elements: np.ndarray
    section: Section
    _l0: np.ndarray = field(init=False, repr=False)
    _beta0: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.nodes = np.asarray(self.nodes, dtype=float)
        self.elements = np.asarray(self.elements, dtype=int)
        d = self.nodes[self.elements[:, 1]] - self.nodes[self.elements[:, 0]]
        self._l0 = np.hypot(d[:, 0], d[:, 1])
        if np.any(self._l0 <= 0.0):
            raise ValueError("Frame: zero-length element")
        self._beta0 = np.arctan2(d[:, 1], d[:, 0])
        dofs = 3 * self.elements[:, :, None] + np.arange(3)[None, None, :]
        self._edofs = dofs.reshape(-1, 6)
        self._krows = np.repeat(self._edofs, 6, axis=1).ravel()
        self._kcols = np.tile(self._edofs, (1, 6)).ravel()

    @property
    def ndof(self) -> int:
        """Number of degrees of freedom (3 per node)."""
        return 3 * len(self.nodes)

    def local_stiffness(self) -> np.ndarray:
        """(m, 3, 3) local stiffness in (axial, theta1, theta2) [N/m, N m/rad]."""
        s = self.section
        l0 = self._l0
        phi = 12.0 * s.ei_nm2 / (s.kga_n * l0**2)
        k = np.zeros((len(l0), 3, 3))
        k[:, 0, 0] = s.ea_n / l0
        c = s.ei_nm2 / (l0 * (1.0 + phi))
        k[:, 1, 1] = k[:, 2, 2] = c * (4.0 + phi)
        k[:, 1, 2] = k[:, 2, 1] = c * (2.0 - phi)
        return k

    def internal(self, u: np.ndarray, tangent: bool = True) -> tuple[np.ndarray, sp.csc_matrix | None]:
        """Internal force vector [N, N m] and tangent stiffness at displacement ``u``.

        Args:
            u: (ndof,) total displacements [m, rad].
            tangent: also return the sparse (ndof, ndof) tangent.

        Returns:
            (f_int, K_t or None).
        """
        ue = u[self._edofs]
        x = self.nodes[self.elements]
        dx = x[:, 1, 0] + ue[:, 3] - x[:, 0, 0] - ue[:, 0]
        dy = x[:, 1, 1] + ue[:, 4] - x[:, 0, 1] - ue[:, 1]
        ln = np.hypot(dx, dy)
        c, s = dx / ln, dy / ln
        c0, s0 = np.cos(self._beta0), np.sin(self._beta0)
        # chord rotation, unwrapped about the mean nodal rotation so that local
        # rotations stay small even after several turns (closing circles)
        raw = np.arctan2(c0 * s - s0 * c, c0 * c + s0 * s)
        mean = 0.5 * (ue[:, 2] + ue[:, 5])
        rot = mean + np.arctan2(np.sin(raw - mean), np.cos(raw - mean))
        l0 = self._l0
        ql = np.stack([(ln**2 - l0**2) / (ln + l0), ue[:, 2] - rot, ue[:, 5] - rot], axis=1)
        kl = self.local_stiffness()
        fl = np.einsum("eij,ej->ei", kl, ql)
        zero = np.zeros_like(c)
        r = np.stack([-c, -s, zero, c, s, zero], axis=1)
        z = np.stack([s, -c, zero, -s, c, zero], axis=1)
        b = np.empty((len(l0), 3, 6))
        b[:, 0, :] = r
        b[:, 1, :] = -z / ln[:, None]
        b[:, 2, :] = -z / ln[:, None]
        b[:, 1, 2] += 1.0
        b[:, 2, 5] += 1.0
        fe = np.einsum("eki,ek->ei", b, fl)
        f = np.zeros(self.ndof)
        np.add.at(f, self._edofs, fe)
        if not tangent:
            return f, None
        ke = np.einsum("eki,ekl,elj->eij", b, kl, b)
        ke += (fl[:, 0] / ln)[:, None, None] * np.einsum("ei,ej->eij", z, z)
        m = ((fl[:, 1] + fl[:, 2]) / ln**2)[:, None, None]
        ke += m * (np.einsum("ei,ej->eij", r, z) + np.einsum("ei,ej->eij", z, r))
        kt = sp.csc_matrix((ke.ravel(), (self._krows, self._kcols)), shape=(self.ndof, self.ndof))
        return f, kt


@dataclass
class SolveResult:
    """Outcome of a nonlinear solve.

    Attributes:
        converged: True if every increment met the tolerance.
        reason: empty when converged, else why it stopped (no NaN is ever returned
            as an answer: ``u`` holds the last converged state).
        u: (ndof,) displacements of the last converged state [m, rad].
        load_factors: load factors of the converged increments (0..1).
        history: displacements at each converged increment.
        iterations: total Newton iterations.
        stable: False if the tangent lost positive definiteness (bifurcation,
            buckling or snap-through) on the path; ``unstable_at`` is the load factor.
    """

    converged: bool
    reason: str
    u: np.ndarray
    load_factors: list[float]
    history: list[np.ndarray]
    iterations: int
    stable: bool = True
    unstable_at: float | None = None


def solve(frame: Frame, cons: Constraints, force: np.ndarray | None = None, *,
          steps: int = 4, tol: float = 1e-9, max_iter: int = 25, max_cuts: int = 8,
          check_stability: bool = True) -> SolveResult:
    """Incremental Newton-Raphson under proportional loading (load factor 0 -> 1).

    Args:
        frame: the structure.
        cons: supports, prescribed displacements (full-load values) and ties.
        force: (ndof,) full-load nodal forces [N, N m]; dead loads.
        steps: initial number of equal increments.
        tol: convergence on the residual norm relative to the reaction/load scale
            (or a Newton correction below 1e-3 tol of the displacement norm).
        max_iter: Newton iterations per increment before the increment is halved.
        max_cuts: halvings allowed per increment before giving up.
        check_stability: count negative pivots of the reduced tangent (its inertia)
            at each converged increment.

    Returns:
        SolveResult; ``converged=False`` with a reason on divergence, NaN or
        exhausted step cuts.
    """
    m = cons.build()
    fext = np.zeros(frame.ndof) if force is None else np.asarray(force, dtype=float)
    q = np.zeros(m.n)
    lam, dlam = 0.0, 1.0 / steps
    hist, lams, total_it = [m.expand(q, 0.0)], [0.0], 0
    stable, unstable_at = True, None
    scale = max(np.linalg.norm(fext), 1e-30)
    # scale of internal forces from the prescribed motion (linear estimate)
    if np.any(m.prescribed):
        _, k0 = frame.internal(np.zeros(frame.ndof))
        scale = max(scale, np.linalg.norm(k0 @ m.prescribed))
    cuts = 0
    while lam < 1.0 - 1e-12:
        dlam = min(dlam, 1.0 - lam)
        target = lam + dlam
        qt = q.copy()
        dq = None                     # Newton correction of the previous iteration
        ok, reason = False, ""
        for it in range(max_iter):
            u = m.expand(qt, target)
            f, k = frame.internal(u)
            res = m.reduce_vec(target * fext - f)
            total_it += 1
            if not np.all(np.isfinite(res)):
                reason = "non-finite residual"
                break
            if dq is not None and (np.linalg.norm(res) <= tol * scale
                                   or np.linalg.norm(dq) <= 1e-3 * tol * np.linalg.norm(qt)):
                ok = True  # residual small, or Newton has stalled at round-off
                break
            lu, _ = factorize(m.reduce_mat(k))
            if lu is None:
                reason = "singular tangent"
                break
            dq = lu.solve(res)
            if not np.all(np.isfinite(dq)):
                reason = "non-finite increment"
                break
            qt = qt + dq
        else:
            reason = f"no convergence in {max_iter} iterations"
        if ok:
            q, lam = qt, target
            hist.append(m.expand(q, lam))
            lams.append(lam)
            if check_stability and stable and factorize(m.reduce_mat(k))[1] != 0:
                stable, unstable_at = False, lam
            cuts = 0
            dlam = min(2.0 * dlam, 1.0 / steps)  # grow back after a cut
            continue
        cuts += 1
        if cuts > max_cuts:
            hint = "" if stable else f" (tangent indefinite since load factor {unstable_at:.4g}: limit point?)"
            return SolveResult(False, f"{reason} at load factor {target:.4g} after {max_cuts} step cuts{hint}",
                               hist[-1], lams, hist, total_it, stable, unstable_at)
        dlam *= 0.5
    return SolveResult(True, "", hist[-1], lams, hist, total_it, stable, unstable_at)


def line_mesh(p0: np.ndarray, p1: np.ndarray, n: int) -> np.ndarray:
    """(n + 1, 2) equally spaced points from p0 to p1 [m]."""
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    return (1.0 - t) * np.asarray(p0, float) + t * np.asarray(p1, float)


def cantilever(length_m: float, section: Section, n: int) -> Frame:
    """Straight cantilever along +x from the origin with ``n`` elements (node 0 clamped)."""
    nodes = line_mesh([0.0, 0.0], [length_m, 0.0], n)
    elements = np.stack([np.arange(n), np.arange(1, n + 1)], axis=1)
    return Frame(nodes, elements, section)
