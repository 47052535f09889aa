"""A compiled design system read position by position, for the staged method.

The rows of position k read the structural unknowns and position k's joint values alone
(Eq. 35 at one position), so a stage is a set of rows and columns, and a new position's
fit a small dense block.  Where the system has a generated library they are read from its
Jacobian's nonzeros directly: a CasADi DM of the hand's Jacobian costs 7 ms to read, the
arrowhead step that uses it 12 ms (benchmarks/bench_arrowhead.py).
"""

from __future__ import annotations

import numpy as np

from .native import NativeSystem
from .sparse import matvec, submatrix_entries


class Positions:
    """Rows, columns, blocks and products of one system at one task."""

    def __init__(self, system, task: np.ndarray):
        L = system.layout
        self.system, self.task = system, task
        self.m = system.m
        self.n_ee = len(L.end_effectors)
        self.target = task.reshape(self.n_ee, self.m, 8)
        self.x_position = np.asarray(L.x_position)
        self.r_position = np.asarray(L.r_position)
        self.sparsity = system.jacobian.sparsity_out(1)
        self._triplet = tuple(np.asarray(v, dtype=np.intp) for v in self.sparsity.get_triplet())
        self._blocks = {}        # per position: its rows, columns and block's entries
        self.native = NativeSystem(system, task) if getattr(system, "library", None) else None

    def active(self, k: int, omit: int = None):
        """Rows and columns of positions 1..k (and every structural one), without row
        ``omit``."""
        rows = np.flatnonzero(self.r_position <= k)
        return (rows[rows != omit], np.flatnonzero(self.x_position <= k))

    def jacobian(self, x, task, nonzeros: bool = True):
        """(r, J) at ``task``: J as its nonzeros from the generated library where there
        is one and ``nonzeros`` (a CasADi DM costs 7 ms to read on the hand, the step
        along the arrowhead 12 ms), else a DM."""
        if nonzeros and self.native is not None:
            return self.native.r_nonzeros(x, task)
        r, J = self.system.jacobian(x, task)
        return np.asarray(r).ravel(), J

    def times(self, J, v) -> np.ndarray:
        """J v, for J a DM or its nonzeros."""
        if hasattr(J, "nonzeros"):
            return matvec(J, v)
        return np.bincount(self._triplet[0], weights=J * v[self._triplet[1]],
                           minlength=self.sparsity.size1())

    def block(self, k: int):
        """(rows, cols, where, dest): position k's rows and values, and where its block's
        entries are among the Jacobian's nonzeros and in the dense block (row-major)."""
        if k not in self._blocks:
            rows = np.flatnonzero(self.r_position == k)
            cols = np.flatnonzero(self.x_position == k)
            where, ri, ci = submatrix_entries(self.sparsity, rows, cols)
            self._blocks[k] = (rows, cols, where, ri * len(cols) + ci)
        return self._blocks[k]

    def block_rj(self, x, k: int):
        """The residual of position k's rows and its dense block on position k's values."""
        rows, cols, where, dest = self.block(k)
        if self.native is None:
            r, J = self.system.jacobian(x, self.task)
            return (np.asarray(r).ravel()[rows], np.asarray(J[list(rows), list(cols)].full()))
        r, nz = self.native.r_nonzeros(x, self.task)
        B = np.zeros(len(rows) * len(cols))
        B[dest] = nz[where]
        return r[rows], B.reshape(len(rows), len(cols))

    def residual_at(self, x, task) -> np.ndarray:
        """The residual of every row at ``task`` (which stays the task of later calls)."""
        if self.native is None:
            return np.asarray(self.system.residual(x, task)).ravel()
        return self.native.r(x, task)

    def residual(self, x) -> np.ndarray:
        """The residual of every row at the task."""
        return self.residual_at(x, self.task)

