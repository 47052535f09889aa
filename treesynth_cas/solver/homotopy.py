"""Complex parameter homotopy: paths that go round the folds of real ones.

A real path of a square real system ends where two real roots meet (a fold); on
the hand at m = 27 every real path of the last stage folds within a short
distance.  The same design equations, extended to complex unknowns, are
holomorphic, and along a path of complex parameter ``t(s) = s + i gamma s (1 - s)``
the roots move without meeting (the gamma trick): the path runs round the folds,
which lie on the real axis, and returns to real ``t = 1``.  Its end is a root of
the real target; where its imaginary part vanishes it is a real mechanism.

The complex system is compiled from the same kernels as the real one (the
dual-quaternion algebra of :mod:`~treesynth_cas.dualquat` runs on :class:`Cx`, a
complex number over CasADi SX), split into real and imaginary parts: unknowns
``[x; y]`` for ``x + i y``, rows ``[Re F; Im F]`` and, by the Cauchy-Riemann
equations, Jacobian ``[[A, -B], [B, A]]`` with ``A + i B = dF/dz``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .. import dualquat as dq
from ..equations.kernels import _chain_motion, constraint_rows, path_blocks, project
from .sparse import square_solver
from .tracking import follow


class Cx:
    """A complex number over any real scalar type (floats, CasADi SX)."""

    __slots__ = ("re", "im")

    def __init__(self, re, im=0):
        self.re, self.im = re, im

    @staticmethod
    def of(v):
        return v if isinstance(v, Cx) else Cx(v, 0)

    def __add__(self, o):
        o = Cx.of(o)
        return Cx(self.re + o.re, self.im + o.im)

    __radd__ = __add__

    def __sub__(self, o):
        o = Cx.of(o)
        return Cx(self.re - o.re, self.im - o.im)

    def __rsub__(self, o):
        return Cx.of(o) - self

    def __mul__(self, o):
        if not isinstance(o, Cx):
            return Cx(self.re * o, self.im * o)
        return Cx(self.re * o.re - self.im * o.im, self.re * o.im + self.im * o.re)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if not isinstance(o, Cx):
            return Cx(self.re / o, self.im / o)
        n = o.re * o.re + o.im * o.im
        return Cx((self.re * o.re + self.im * o.im) / n, (self.im * o.re - self.re * o.im) / n)

    def __neg__(self):
        return Cx(-self.re, -self.im)


def ccos(z: Cx) -> Cx:
    return Cx(ca.cos(z.re) * ca.cosh(z.im), -ca.sin(z.re) * ca.sinh(z.im))


def csin(z: Cx) -> Cx:
    return Cx(ca.sin(z.re) * ca.cosh(z.im), ca.cos(z.re) * ca.sinh(z.im))


def _split(values: list) -> ca.SX:
    return ca.vertcat(*[Cx.of(v).re for v in values], *[Cx.of(v).im for v in values])


def _cx(re: ca.SX, im: ca.SX) -> list:
    return [Cx(re[i], im[i]) for i in range(re.numel())]


def _path_function(local: list, nrow: int, signature: str, proj=None) -> ca.Function:
    """(u, v, q, w, Pk, Pki, P1, P1i) -> ([Re r; Im r], d[Re r; Im r]/d(u, q) transposed)
    for unknowns u + i v, q + i w and poses Pk + i Pki, P1 + i P1i."""
    n_u = sum(size for b in local for _, _, size in b.structural)
    n_q = sum(b.per_position for b in local)
    u, v = ca.SX.sym("u", n_u), ca.SX.sym("v", n_u)
    q, w = ca.SX.sym("q", n_q), ca.SX.sym("w", n_q)
    P = [ca.SX.sym(n, 8) for n in ("Pk", "Pki", "P1", "P1i")]
    Q = _chain_motion(local, _cx(u, v), _cx(q, w), ccos, csin)
    target = dq.dqmul(_cx(P[0], P[1]), dq.dqconj(_cx(P[2], P[3])))
    r = list(dq.vector_residual(Q, target))
    out = _split(project(r, proj) if proj is not None else r if nrow == 6 else r[3:])
    JT = ca.densify(ca.vertcat(ca.jacobian(out, u).T, ca.jacobian(out, q).T))
    return ca.Function(f"cx_{signature}", [u, v, q, w, *P], [out, JT])


def _constraint_functions(L):
    u, v = ca.SX.sym("u", L.n_structural), ca.SX.sym("v", L.n_structural)
    q, w = ca.SX.sym("q", L.n_q), ca.SX.sym("w", L.n_q)
    c, cq = constraint_rows(L, _cx(u, v), _cx(q, w), ccos, csin)
    c, cq = _split(c), _split(cq)
    return (ca.Function("cx_constraints", [u, v], [c, ca.densify(ca.jacobian(c, u).T)]),
            ca.Function("cx_position_constraints", [u, v, q, w],
                        [cq, ca.densify(ca.vertcat(ca.jacobian(cq, u).T, ca.jacobian(cq, q).T))]),
            c.numel() // 2, cq.numel() // 2)


class ComplexSystem:
    """The design equations of ``system`` over complex unknowns and poses:
    ``split(x, y, task_re, task_im) -> ([Re F; Im F], [[A, -B], [B, A]])``."""

    def __init__(self, system):
        L, m, t = system.layout, system.m, system.topology
        self.system, self.n = system, L.n_x
        x, y = ca.MX.sym("x", L.n_x), ca.MX.sym("y", L.n_x)
        tr, ti = ca.MX.sym("tr", L.n_task), ca.MX.sym("ti", L.n_task)
        Qr = ca.reshape(x[L.n_structural:], L.n_q, m - 1)
        Qi = ca.reshape(y[L.n_structural:], L.n_q, m - 1)
        blocks, cols, re_rows, im_rows, shared = [], [], [], [], {}
        count = [0]

        def add(values, JT, columns, nrow, times):
            # values hold, per call, nrow real parts then nrow imaginary parts
            blocks.append((ca.vec(values), ca.vec(JT)))
            for c in range(times):
                base = count[0] + 2 * nrow * c
                re_rows.extend(range(base, base + nrow))
                im_rows.extend(range(base + nrow, base + 2 * nrow))
                cols.extend([columns(c)] * (2 * nrow))
            count[0] += 2 * nrow * times

        for i, ee in enumerate(t.end_effectors):
            nrow = L.rows_per_position[i]
            u_index, q_rows, local = path_blocks(L, ee)
            proj = L.projections[i] if L.projections else None
            sig = "".join(b.type for b in local) + f"_{nrow}" + ("" if proj is None else f"_L{i}")
            if sig not in shared:
                shared[sig] = _path_function(local, nrow, sig, proj)
            P = ca.reshape(tr[8 * m * i:8 * m * (i + 1)], 8, m)
            Pi = ca.reshape(ti[8 * m * i:8 * m * (i + 1)], 8, m)
            out, JT = shared[sig].map(m - 1)(x[u_index.tolist()], y[u_index.tolist()],
                                             Qr[q_rows.tolist(), :], Qi[q_rows.tolist(), :],
                                             P[:, 1:], Pi[:, 1:], P[:, 0], Pi[:, 0])
            add(out, JT, lambda pos, u_index=u_index, q_rows=q_rows: np.concatenate(
                [u_index, L.n_structural + pos * L.n_q + q_rows]), nrow, m - 1)
        cons, pcons, nc, ncq = _constraint_functions(L)
        c, dcT = cons(x[:L.n_structural], y[:L.n_structural])
        # structural constraints: dense rows over the structural unknowns
        blocks.append((c, ca.vec(dcT)))
        for j in range(nc):
            re_rows.append(count[0] + j)
            im_rows.append(count[0] + nc + j)
        cols.extend([np.arange(L.n_structural)] * (2 * nc))
        count[0] += 2 * nc
        if ncq:
            cq, JTq = pcons.map(m - 1)(x[:L.n_structural], y[:L.n_structural], Qr, Qi)
            add(cq, JTq, lambda pos: np.concatenate(
                [np.arange(L.n_structural), L.n_structural + pos * L.n_q + np.arange(L.n_q)]),
                ncq, m - 1)
        values = ca.vertcat(*[b[0] for b in blocks])
        colind = np.concatenate([[0], np.cumsum([len(c) for c in cols])]).astype(int)
        spT = ca.Sparsity(L.n_x, count[0], colind.tolist(), np.concatenate(cols).astype(int).tolist())
        Jtop = ca.MX(spT, ca.vertcat(*[b[1] for b in blocks])).T
        re_rows, im_rows = np.array(re_rows), np.array(im_rows)
        # the structural constraint block's JT is dense over (structural x 2 nc): one column
        # per split row, in the order of ``c`` -- matches cols above
        A, B = Jtop[re_rows.tolist(), :], Jtop[im_rows.tolist(), :]
        F = ca.vertcat(values[re_rows.tolist()], values[im_rows.tolist()])
        J = ca.blockcat([[A, -B], [B, A]])
        self.split = ca.Function("split", [x, y, tr, ti], [F, J]).expand()
        self._solve = None

    def evaluate(self, z: np.ndarray, task: np.ndarray):
        """(F(z), J) for complex unknowns z and a complex task."""
        F, J = self.split(z.real, z.imag, task.real, task.imag)
        F = np.asarray(F).ravel()
        return F[:len(F) // 2] + 1j * F[len(F) // 2:], J

    def newton_step(self, z, task):
        """Newton's step for the square system (built on first use)."""
        if self._solve is None:
            self._solve = square_solver(self.split.sparsity_out(1))
        F, J = self.evaluate(z, task)
        d = -np.asarray(self._solve(J, np.concatenate([F.real, F.imag]))).ravel()
        return F, d[:self.n] + 1j * d[self.n:]


def track(cs: ComplexSystem, x0: np.ndarray, task_at, gamma: float,
          max_steps: int = 3000, tol: float = 1e-10):
    """Follow the root from real x0 at t = 0 to t = 1 along t(s) = s + i gamma s (1 - s);
    ``task_at(t)`` gives the (complex) task vector.  Returns the complex root at t = 1
    or None."""

    def correct(zp, s):
        task = task_at(s + 1j * gamma * s * (1 - s))
        last, it = np.inf, 0
        for it in range(6):
            try:
                F, d = cs.newton_step(zp, task)
            except RuntimeError:
                break
            e = float(np.max(np.abs(F)))
            if not np.isfinite(e) or (it > 0 and e > 0.5 * last):
                break
            if e < tol:
                return zp, it
            last = e
            zp = zp + d
        return None, it

    z, s = follow(np.asarray(x0, dtype=complex), correct, step=0.02, max_step=0.1, min_step=1e-8,
                  grow=1.5, fast=2, max_steps=max_steps)
    return z if s >= 1.0 else None
