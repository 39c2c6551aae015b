"""Boundary conditions as a map from full degrees of freedom to unknowns.

A full DOF is either fixed (zero), prescribed (a value scaled by the load factor),
or an unknown; ``ties`` make several full DOFs share one unknown (a rigid,
uniformly displaced edge).  Units are those of the DOFs (m, rad).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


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
        self._flat = (self.idx[:, None] * self.n + self.idx[None, :]).ravel()

    def reduce_vec(self, v: np.ndarray) -> np.ndarray:
        """Sum a full vector onto the unknowns (tied DOFs add up)."""
        out = np.zeros(self.n)
        np.add.at(out, self.idx, v[self.active])
        return out

    def reduce_mat(self, k: np.ndarray) -> np.ndarray:
        """Congruent reduction T^T K T of a full matrix onto the unknowns."""
        sub = k[np.ix_(self.active, self.active)].ravel()
        return np.bincount(self._flat, weights=sub, minlength=self.n * self.n).reshape(self.n, self.n)

    def expand(self, q: np.ndarray, lam: float = 1.0) -> np.ndarray:
        """Full vector from unknowns ``q`` and the prescribed values times ``lam``."""
        u = lam * self.prescribed
        u[self.active] = q[self.idx]
        return u


def solve_linear(k: np.ndarray, f: np.ndarray, cons: Constraints) -> tuple[np.ndarray, np.ndarray]:
    """Solve K u = f under ``cons``; returns (u, reactions K u - f) as full vectors."""
    m = cons.build()
    rhs = m.reduce_vec(f - k @ m.prescribed)
    q = np.linalg.solve(m.reduce_mat(k), rhs)
    u = m.expand(q)
    return u, k @ u - f
