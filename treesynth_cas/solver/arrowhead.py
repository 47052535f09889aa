"""The minimum-norm step of a design system along its arrowhead.

The rows of position k read the structural unknowns h (the joints' lines) and position
k's own joint values q_k alone, and the rows on the structural unknowns read h alone, so
the minimum-norm solution of J dx = b,

    min |dh|^2 + sum_k |dq_k|^2   subject to   C0 dh = b0,  A_k dh + B_k dq_k = b_k,

splits.  With B_k = U S V^T (its singular value decomposition, range U1, left null space
U2), the rows of position k fix dq_k = V1 S^-1 U1^T (b_k - A_k dh) and ask U2^T A_k dh =
U2^T b_k; what is left is a dense problem on dh alone,

    min |dh|^2 + sum_k |W_k dh - c_k|^2  s.t.  C dh = d,   W_k = S^-1 U1^T A_k,  c_k = S^-1 U1^T b_k,

solved by the null-space method: the constraints by a QR factorisation of C^T, the rest
as a small least-squares problem (its size the stage's free dimensions).  The same step as the KKT system
``[[I, J^T], [J, 0]]`` of :func:`~treesynth_cas.solver.sparse.min_norm_solver` (MUMPS),
where J has full row rank; on the hand's last stage (802 x 806: 156 structural unknowns,
25 positions of 30 rows and 26 values) 6 ms against 32-38 ms (docs/hand.md).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .sparse import index_in, min_norm_solver, submatrix_entries

RANK_TOL = 1e-12         # singular values of B_k below this times its largest: left null space
# a position block whose QR diagonal falls below this times its largest is taken by its SVD:
# the diagonal's ratio can understate the condition, so it keeps four digits to RANK_TOL
QR_TOL = 1e-8


class ArrowheadSolver:
    """``(J, r) -> dx``: the minimum-norm solution of ``J[rows, cols] dx = -r[rows]`` for a
    Jacobian of ``sparsity`` (J a CasADi DM, or its nonzeros in the sparsity's order).
    :meth:`make` gives None where the rows do not split so (a row reading the values of
    two positions, or positions with unequal numbers of values); positions may have
    unequal numbers of rows (the last stage leaves one out)."""

    @classmethod
    def make(cls, sparsity, rows, cols, x_position, r_position):
        rows, cols = np.asarray(rows), np.asarray(cols)
        xk, rk = np.asarray(x_position)[cols], np.asarray(r_position)[rows]
        positions = sorted(set(xk.tolist()) - {0})
        if not positions or set(rk.tolist()) - {0} != set(positions):
            return None
        R = [np.flatnonzero(rk == k) for k in positions]
        Q = [np.flatnonzero(xk == k) for k in positions]
        if len({len(v) for v in Q}) != 1:
            return None
        return cls._build(sparsity, rows, cols, xk, rk, positions, R, Q)

    @classmethod
    def _build(cls, sparsity, rows, cols, xk, rk, positions, R, Q):
        self = cls()
        src, ri, ci = submatrix_entries(sparsity, rows, cols)
        H = np.flatnonzero(xk == 0)
        h_at = index_in(len(cols), H)
        K, nr, nq, nh = len(positions), max(len(v) for v in R), len(Q[0]), len(H)
        local_row = np.zeros(len(rows), dtype=np.intp)
        for v in R:
            local_row[v] = np.arange(len(v))
        local_col = np.zeros(len(cols), dtype=np.intp)
        for v in Q:
            local_col[v] = np.arange(nq)
        r0 = np.flatnonzero(rk == 0)
        r0_at = index_in(len(rows), r0)
        # destinations: C0 (r0 x nh), A (K x nr x nh), B (K x nr x nq), flat
        pos_index = np.zeros(max(positions) + 1, dtype=np.intp)
        pos_index[positions] = np.arange(K)
        on_h, structural_row = h_at[ci] >= 0, rk[ri] == 0
        own = xk[ci] == rk[ri]
        if np.any(structural_row & ~on_h) or np.any(~structural_row & ~on_h & ~own):
            return None         # a row on the structure reading values, or two positions'
        which = np.where(structural_row, 0, np.where(on_h, 1, 2)).astype(np.int8)
        block_row = pos_index[rk[ri]] * nr + local_row[ri]
        dest = np.where(structural_row, r0_at[ri] * nh + h_at[ci],
                        np.where(on_h, block_row * nh + h_at[ci], block_row * nq + local_col[ci]))
        self.src = [src[which == w] for w in range(3)]
        self.dest = [dest[which == w] for w in range(3)]
        self.shape = (len(r0), K, nr, nq, nh)
        # positions with fewer rows (a row left out of the last) are blocks padded with
        # zero rows, eliminated apart: {rows: the positions that have that many}
        counts = np.array([len(v) for v in R])
        self.groups = [(n, np.flatnonzero(counts == n)) for n in sorted(set(counts.tolist()))]
        self.b_dest = np.concatenate([k * nr + np.arange(len(v)) for k, v in enumerate(R)])
        self.r0, self.Q, self.H = rows[r0], Q, H
        self.b_src = np.concatenate([rows[v] for v in R])
        self.n = len(cols)
        return self

    def _eliminate(self, A, B):
        """Each position's rows without its values, as operators on the right-hand side:
        (W, Rinv, Qt, Cn, V, p, null) such that with Qt b = [u; w] (u its first p, w its
        rows ``null`` -- the rest, for the QR) and c = Rinv u, dq_k = V_k (c_k - W_k dh),
        |dq_k| = |c_k - W_k dh|, and Cn dh = w are the conditions its left null space puts
        on the structure.  By a QR factorisation of
        every B_k where all have full column rank (1.5 ms for the hand's 25 blocks against
        5.6 ms for their SVDs, measured 2026-12-17), by their SVDs, which drop singular
        values below RANK_TOL, where one nearly has not (V None: the QR's coordinates are
        dq's own; with the SVD, Rinv is the inverse singular values, a diagonal)."""
        K, nr, nq = B.shape
        if nr >= nq:
            Qb, Rb = np.linalg.qr(B, mode="complete")               # Qb: K x nr x nr
            diag = np.abs(np.diagonal(Rb, axis1=1, axis2=2))        # K x nq
            if np.all(diag.min(axis=1) > QR_TOL * np.maximum(diag.max(axis=1), 1e-300)):
                Qt = Qb.transpose(0, 2, 1)
                QA = Qt @ A
                Rinv = np.linalg.inv(Rb[:, :nq])
                return (Rinv @ QA[:, :nq], Rinv, Qt, QA[:, nq:].reshape(-1, A.shape[2]),
                        None, nq, None)
        U, S, Vt = np.linalg.svd(B, full_matrices=True)            # U: K x nr x nr
        p = S.shape[1]
        ok = S > RANK_TOL * np.maximum(S[:, :1], 1e-300)
        inv = np.where(ok, 1.0 / np.where(ok, S, 1.0), 0.0)        # K x p
        Ut = U.transpose(0, 2, 1)
        UA = Ut @ A                                                  # U^T A: K x nr x nh
        null = np.concatenate([~ok, np.ones((K, nr - p), dtype=bool)], axis=1)
        return (inv[:, :, None] * UA[:, :p], inv, Ut, UA[null],
                Vt[:, :p].transpose(0, 2, 1), p, null)

    def factor(self, J) -> "ArrowheadFactor":
        """Everything of the step that depends on J alone (the blocks' and the
        constraints' factorisations): the factor then takes right-hand sides at a few
        hundred microseconds each on the hand, where a whole step costs 6-7 ms, which a
        corrector that keeps J for several steps (the chord method) spends once."""
        nz = np.asarray(J.nonzeros() if hasattr(J, "nonzeros") else J, dtype=float)
        n0, K, nr, nq, nh = self.shape
        C0, A, B = np.zeros(n0 * nh), np.zeros(K * nr * nh), np.zeros(K * nr * nq)
        for buf, s, d in zip((C0, A, B), self.src, self.dest):
            buf[d] = nz[s]
        C0, A, B = C0.reshape(n0, nh), A.reshape(K, nr, nh), B.reshape(K, nr, nq)
        parts = [(n, idx, self._eliminate(A[idx, :n], B[idx, :n])) for n, idx in self.groups]
        C = np.concatenate([C0] + [e[3] for _, _, e in parts])
        # the constraints by the null-space method (never W^T W: that would square the
        # conditioning W has where a position's block is nearly singular)
        Wf = np.concatenate([e[0].reshape(-1, nh) for _, _, e in parts])
        nc = len(C)
        if nc > nh:
            raise np.linalg.LinAlgError("more structural conditions than unknowns")
        Qc, Rc = np.linalg.qr(C.T, mode="complete")             # C^T = [Y Z] [Rc; 0]
        Y, Z = Qc[:, :nc], Qc[:, nc:]
        # min |z|^2 + |W (Y y0 + Z z) - c|^2 over z: [I; W Z] has full column rank
        M = np.linalg.qr(np.vstack([np.eye(nh - nc), Wf @ Z])) if nh > nc else None
        return ArrowheadFactor(self, parts, Wf, Y, Z, Rc[:nc].T, M)

    def __call__(self, J, r) -> np.ndarray:
        return self.factor(J)(r)


class ArrowheadFactor:
    """:meth:`ArrowheadSolver.factor` of one J: ``r -> dx``, the minimum-norm solution
    of ``J[rows, cols] dx = -r[rows]``."""

    def __init__(self, solver, parts, Wf, Y, Z, RcT, M):
        self.solver, self.parts, self.Wf, self.Y, self.Z, self.RcT, self.M = \
            solver, parts, Wf, Y, Z, RcT, M

    def __call__(self, r) -> np.ndarray:
        S = self.solver
        r = np.asarray(r, dtype=float).ravel()
        n0, K, nr, nq, nh = S.shape
        b = np.zeros(K * nr)
        b[S.b_dest] = -r[S.b_src]
        b = b.reshape(K, nr)
        cs, dns = [], [-r[S.r0]]
        for n, idx, (W, Rinv, Qt, _, V, p, null) in self.parts:
            Qb = (Qt @ b[idx, :n, None])[:, :, 0]
            if V is None:
                cs.append((Rinv @ Qb[:, :p, None])[:, :, 0])
                dns.append(Qb[:, p:].ravel())
            else:
                cs.append(Rinv * Qb[:, :p])
                dns.append(Qb[null])
        d = np.concatenate(dns)
        cf = np.concatenate([c.ravel() for c in cs])
        dh = self.Y @ np.linalg.solve(self.RcT, d)              # C Y y0 = d
        if self.M is not None:
            Qm, Rm = self.M
            rhs = np.concatenate([np.zeros(Rm.shape[0]), cf - self.Wf @ dh])
            dh = dh + self.Z @ np.linalg.solve(Rm, Qm.T @ rhs)
        dq = np.zeros((K, nq))
        for (n, idx, (W, _, _, _, V, _, _)), c in zip(self.parts, cs):
            dk = c - (W @ dh[:, None])[:, :, 0]
            dq[idx] = dk if V is None else (V @ dk[:, :, None])[:, :, 0]    # V1 (c - W dh)
        dx = np.zeros(S.n)
        dx[S.H] = dh
        for k, q in enumerate(S.Q):
            dx[q] = dq[k]
        return dx


class MinNormStep:
    """``(J, r) -> dx``, the minimum-norm step of ``J[rows, cols] dx = -r[rows]``: along
    the arrowhead where the rows split so, else -- and where that step fails -- MUMPS on
    the KKT system (built on first use).  ``nonzeros``: whether J may come as its
    nonzeros (the arrowhead reads them; MUMPS wants a DM, 7 ms to make on the hand)."""

    def __init__(self, sparsity, rows, cols, x_position, r_position):
        self.sparsity, self.rows, self.cols = sparsity, rows, cols
        self.arrow = ArrowheadSolver.make(sparsity, rows, cols, x_position, r_position)
        self.nonzeros = self.arrow is not None
        self._kkt = None

    def __call__(self, J, r) -> np.ndarray:
        return self.factor(J)(r)

    def factor(self, J):
        """``r -> dx`` for this J: along the arrowhead, its factorisations made once
        (:meth:`ArrowheadSolver.factor`), a step that fails there (not finite, or a
        singular factorisation) taken on MUMPS's KKT system instead, as every step is where
        the rows do not split."""
        arrow = None
        if self.arrow is not None:
            try:
                arrow = self.arrow.factor(J)
            except np.linalg.LinAlgError:
                pass

        def step(r):
            if arrow is not None:
                try:
                    d = arrow(r)
                    if np.all(np.isfinite(d)):
                        return d
                except np.linalg.LinAlgError:
                    pass
            return self._on_kkt(J, r)
        return step

    def _on_kkt(self, J, r) -> np.ndarray:
        if self._kkt is None:
            self._kkt = min_norm_solver(self.sparsity, self.rows, self.cols)
        if not hasattr(J, "nonzeros"):
            J = ca.DM(self.sparsity, J)
        return np.asarray(self._kkt(J, r)).ravel()
