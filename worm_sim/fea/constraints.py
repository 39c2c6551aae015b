"""Boundary conditions as a map from full degrees of freedom to unknowns.

A full DOF is either fixed (zero), prescribed (a value scaled by the load factor),
or an unknown; ``ties`` make several full DOFs share one unknown (a rigid,
uniformly displaced edge).  Units are those of the DOFs (m, rad).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


@dataclass
class Constraints:
    """Supports, prescribed values (full-load) and ties of a model with ``ndof`` DOFs."""

    ndof: int
    fixed: list[int] = field(default_factory=list)
    prescribed: dict[int, float] = field(default_factory=dict)
    ties: list[list[int]] = field(default_factory=list)

    def build(self) -> "DofMap":
        """Number the unknowns (tie groups first) and return the map."""
        index = np.full(self.ndof, -2, dtype=int)
        index[list(self.fixed)] = -1
        up = np.zeros(self.ndof)
        for d, v in self.prescribed.items():
            index[d] = -1
            up[d] = v
        n = 0
        for group in self.ties:
            free = [d for d in group if index[d] == -2]
            if free:
                index[free] = n
                n += 1
        rest = np.flatnonzero(index == -2)
        index[rest] = n + np.arange(len(rest))
        return DofMap(index, up, n + len(rest))


@dataclass
class DofMap:
    """Index map full DOF -> unknown (-1 when fixed or prescribed) and prescribed values."""

    index: np.ndarray
    prescribed: np.ndarray
    n: int

    def __post_init__(self) -> None:
        self.active = self.index >= 0
        self.idx = self.index[self.active]
        self.t = sp.csc_matrix((np.ones(len(self.idx)), (np.flatnonzero(self.active), self.idx)),
                               shape=(len(self.index), self.n))

    def reduce_vec(self, v: np.ndarray) -> np.ndarray:
        """Sum a full vector onto the unknowns (tied DOFs add up)."""
        return self.t.T @ v

    def reduce_mat(self, k: sp.spmatrix | np.ndarray) -> sp.csc_matrix:
        """Congruent reduction T^T K T of a full (sparse or dense) matrix onto the unknowns."""
        return (self.t.T @ sp.csc_matrix(k) @ self.t).tocsc()

    def expand(self, q: np.ndarray, lam: float = 1.0) -> np.ndarray:
        """Full vector from unknowns ``q`` and the prescribed values times ``lam``."""
        u = lam * self.prescribed
        u[self.active] = q[self.idx]
        return u


def factorize(k: sp.spmatrix) -> tuple[spla.SuperLU | None, int]:
    """Sparse LU with symmetric ordering and diagonal pivots: (factor, negative pivots).

    For a symmetric K the signs of U's diagonal then give its inertia (Sylvester), so
    the count is the number of negative eigenvalues; (None, -1) if K is singular.
    """
    try:
        lu = spla.splu(sp.csc_matrix(k), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except RuntimeError:
        return None, -1
    d = lu.U.diagonal()
    if not np.all(np.isfinite(d)) or np.any(d == 0.0):
        return None, -1
    return lu, int(np.sum(d < 0))


def solve_linear(k: sp.spmatrix | np.ndarray, f: np.ndarray,
                 cons: Constraints) -> tuple[np.ndarray, np.ndarray]:
    """Solve K u = f under ``cons``; returns (u, reactions K u - f) as full vectors."""
    m = cons.build()
    k = sp.csc_matrix(k)
    rhs = m.reduce_vec(f - k @ m.prescribed)
    q = spla.spsolve(m.reduce_mat(k), rhs)
    u = m.expand(np.atleast_1d(q))
    return u, k @ u - f
