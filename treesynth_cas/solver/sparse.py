"""Sparse linear algebra on the compiled Jacobian (issue 6: no dense factorisation of
the hand's 832 x 832 Jacobian in an inner loop).

The solvers are CasADi Functions of the Jacobian in its compiled sparsity, so one
symbolic analysis serves every factorisation.  They use CasADi's interface to
MUMPS (which the casadi wheel carries for Ipopt) and fall back to CasADi's
sparse QR where that plugin is missing.  Measured on the hand at m = 27 while
choosing (docs/hand.md): the minimum-norm system of position 26
(802 x 806) takes 12-17 ms with MUMPS against 270 ms with CasADi's QR.

MUMPS announces its termination on standard output ("Entering DMUMPS ... JOB = -2")
when a solver is freed, so the solvers are kept for the life of the process and
freed at exit with standard output closed: ``treesynth ... --json`` stays JSON.
"""

from __future__ import annotations

import atexit
import os
import sys
from contextlib import contextmanager

import casadi as ca
import numpy as np

_ALIVE: list = []
_PLUGIN = None


@contextmanager
def quiet_stdout():
    """File descriptor 1 to /dev/null for the duration (C and Fortran output too)."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):
        yield
        return
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.close(null)
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


@atexit.register
def _release():
    with quiet_stdout():
        _ALIVE.clear()
        import gc
        gc.collect()


def plugin() -> str:
    """The linear solver plugin: ``mumps`` if this casadi has it, else ``qr``."""
    global _PLUGIN
    if _PLUGIN is None:
        try:
            with quiet_stdout():
                probe = ca.Linsol("probe", "mumps", ca.Sparsity.dense(1, 1))
                probe.solve(ca.DM(1.0), ca.DM(1.0))
                del probe
            _PLUGIN = "mumps"
        except RuntimeError:
            _PLUGIN = "qr"
    return _PLUGIN


class _Kept:
    """Calls a Function owned by this module, which alone frees it (quietly)."""

    def __init__(self, f: ca.Function):
        self.index = len(_ALIVE)
        _ALIVE.append(f)

    def __call__(self, *args):
        return _ALIVE[self.index](*args)


def _keep(f: ca.Function) -> _Kept:
    return _Kept(f) if plugin() == "mumps" else f


def min_norm_solver(sparsity: ca.Sparsity, rows, cols) -> _Kept:
    """(J, r) -> dx: the minimum-norm solution of ``J[rows, cols] dx = -r[rows]``,
    from the KKT system ``[[I, A^T], [A, 0]] [dx; y] = [0; -r]`` (A of full row rank)."""
    J = ca.MX.sym("J", sparsity)
    r = ca.MX.sym("r", sparsity.size1())
    A = J[list(rows), list(cols)]
    n, m = len(cols), len(rows)
    K = ca.blockcat([[ca.MX.eye(n), A.T], [A, ca.MX(m, m)]])
    sol = ca.solve(K, ca.vertcat(ca.MX(n, 1), -r[list(rows)]), plugin())
    return _keep(ca.Function("min_norm", [J, r], [sol[:n]]))


def bordered_solver(sparsity: ca.Sparsity, rows, cols) -> _Kept:
    """(J, b, tau, c) -> z solving ``[J[rows, cols]; tau^T] z = [b; c]``: with one row
    fewer than columns, the tangent of the solution curve (b = 0, c = 1) and the
    corrector orthogonal to it (pseudo-arclength)."""
    J = ca.MX.sym("J", sparsity)
    b = ca.MX.sym("b", len(rows))
    tau = ca.MX.sym("tau", len(cols))
    c = ca.MX.sym("c")
    K = ca.vertcat(J[list(rows), list(cols)], tau.T)
    return _keep(ca.Function("bordered", [J, b, tau, c], [ca.solve(K, ca.vertcat(b, c), plugin())]))


def square_solver(sparsity: ca.Sparsity, linsol: str = None) -> _Kept:
    """(J, r) -> J^-1 r for the square Jacobian, with ``linsol`` (default: :func:`plugin`)."""
    linsol = linsol or plugin()
    J = ca.MX.sym("J", sparsity)
    r = ca.MX.sym("r", sparsity.size1())
    f = ca.Function("square", [J, r], [ca.solve(J, r, linsol)])
    return _keep(f) if linsol == "mumps" else f


def damped_solver(sparsity: ca.Sparsity) -> _Kept:
    """(J, r, d) -> dx minimising ``|J dx + r|^2 + dx^T diag(d) dx`` (a
    Levenberg-Marquardt step), from ``[[I, J], [J^T, -diag(d)]] [y; dx] = [-r; 0]``
    without forming J^T J."""
    J = ca.MX.sym("J", sparsity)
    m, n = sparsity.size1(), sparsity.size2()
    r = ca.MX.sym("r", m)
    d = ca.MX.sym("d", n)
    K = ca.blockcat([[ca.MX.eye(m), J], [J.T, -ca.diag(d)]])
    sol = ca.solve(K, ca.vertcat(-r, ca.MX(n, 1)), plugin())
    return _keep(ca.Function("damped", [J, r, d], [sol[m:]]))


def column_sumsq(J) -> np.ndarray:
    """diag(J^T J) of a sparse DM."""
    return np.asarray(ca.sum1(J * J)).ravel()


def index_in(n: int, idx) -> np.ndarray:
    """For each of 0..n-1 its place in ``idx``, -1 where it is not there."""
    at = np.full(n, -1, dtype=np.intp)
    at[np.asarray(idx, dtype=np.intp)] = np.arange(len(idx))
    return at


def submatrix_entries(sparsity: ca.Sparsity, rows, cols):
    """The entries of ``J[rows, cols]`` for a J of ``sparsity``: (where they are among J's
    nonzeros, their row and their column in the submatrix)."""
    tr, tc = (np.asarray(v, dtype=np.intp) for v in sparsity.get_triplet())
    row_at, col_at = index_in(sparsity.size1(), rows), index_in(sparsity.size2(), cols)
    src = np.flatnonzero((row_at[tr] >= 0) & (col_at[tc] >= 0))
    return src, row_at[tr[src]], col_at[tc[src]]


def matvec(J, v) -> np.ndarray:
    return np.asarray(ca.mtimes(J, ca.DM(v))).ravel()
