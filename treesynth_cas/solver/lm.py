"""Levenberg-Marquardt, and the two local methods built on it: ``lm`` and ``oriented``.

The loop runs in C (``c/lm.c``, through :class:`~.native.CompiledLM`) when the
problem has the generated library and at most C_LM_LIMIT unknowns; otherwise its
numpy twin here, with sparse steps above DENSE_LIMIT.  Both: Marquardt's scaling
(the running maximum of diag JᵀJ), Nielsen's damping update, geodesic acceleration
on dense systems (Transtrum and Sethna 2012), the same stall rule.
"""

from __future__ import annotations

import numpy as np

from .. import interrupt
from .native import STALL_DROP, STALL_STEPS

MAX_ITER = 500          # accepted steps of one solve
# MINPACK's gradient test for the multistart solves: a start whose cosine between r and
# every column of J has fallen to GTOL sits at a stationary point with r != 0 (their
# final cosines: 1e-11 to 1e-6).  Along 640 converging starts of 6 tasks on 4 topologies
# the smallest cosine seen was 3.2e-5 (a Table 5 task; the others 1.3e-4 and up), so
# 1e-6 keeps a margin of 30: it cut 0-16 % of the iterations there and stopped no
# converging start (2026-12-17, docs/speed.md; benchmarks/results/gtol.json on other tasks).
# Not used in the staged method's last stage, whose roots have conditions to 1e7,
# nor in least squares (more positions than m), whose answer is that stationary point.
GTOL = 1e-6
GEO_H, GEO_ALPHA = 0.1, 0.75     # as c/lm.c: finite-difference step, largest 2|a|/|v|


def _dense_steps(J, r, D, rr=None, x=None):
    """LM steps from the dense normal equations, Marquardt's scaling by the running
    maximum ``D`` of diag J^T J: (D, lam -> (step, predicted decrease)).  With the
    residual ``rr`` and the point ``x``: geodesic acceleration, as ``c/lm.c``."""
    A, g = J.T @ J, J.T @ r
    D = np.maximum(D, np.diag(A))
    cost = float(r @ r)

    def step(lam):
        M = A + lam * np.diag(np.maximum(D, 1e-12))
        v = -np.linalg.solve(M, g)
        dx = v
        if rr is not None:
            rpp = 2 / GEO_H * ((rr(x + GEO_H * v) - r) / GEO_H - J @ v)
            a = -np.linalg.solve(M, J.T @ rpp)
            if 2 * np.sqrt(D @ a ** 2) <= GEO_ALPHA * np.sqrt(D @ v ** 2):
                dx = v + 0.5 * a
        lin = r + J @ dx
        return dx, cost - float(lin @ lin)
    return D, step


def _sparse_steps(problem, J, r, D):
    """LM steps on the sparse Jacobian: each solves the augmented system of
    :func:`~treesynth_cas.solver.sparse.damped_solver` (no J^T J formed)."""
    from .sparse import column_sumsq, damped_solver, matvec
    damped = problem.memo("damped_solver",
                          lambda: damped_solver(problem.system.jacobian.sparsity_out(1)))
    D = np.maximum(D, column_sumsq(J))
    cost = float(r @ r)

    def step(lam):
        dx = np.asarray(damped(J, r, lam * np.maximum(D, 1e-12))).ravel()
        lin = r + matvec(J, dx)
        return dx, cost - float(lin @ lin)
    return D, step


def _nielsen(lam: float, cost: float, new_cost: float, predicted: float, geodesic=False):
    """The damping after a step that lowered the cost (Nielsen's update from the gain
    ratio, capped at 1), or None: the step is refused.  A plain LM step must also be
    predicted to lower it; an accelerated one (``geodesic``, as c/lm.c) need not."""
    if np.isfinite(new_cost) and new_cost < cost and (geodesic or predicted > 0):
        rho = min((cost - new_cost) / predicted, 1.0) if predicted > 0 else 1.0
        return max(lam * max(1 / 3, 1 - (2 * rho - 1) ** 3), 1e-15)
    return None


def gradient_cosine(J, r) -> float:
    """MINPACK's stationarity measure: the largest cosine between r and a column of J,
    max_j |J_j . r| / (|J_j| |r|) (c/lm.c computes the same inside its loop)."""
    if hasattr(J, "nnz"):                              # a CasADi sparse matrix
        import casadi as ca
        g = np.abs(np.asarray(ca.mtimes(J.T, ca.DM(r))).ravel())
        norms = np.sqrt(np.asarray(ca.sum1(J * J)).ravel())
    else:
        g, norms = np.abs(J.T @ r), np.linalg.norm(J, axis=0)
    scale = norms * np.sqrt(float(r @ r))
    ok = norms > 0
    return float(np.max(g[ok] / scale[ok])) if np.any(ok) else 0.0


def levenberg_marquardt(problem, x, tol: float = 1e-9, weights=None, max_iter: int = MAX_ITER,
                        gtol: float = 0.0, free=None):
    """(x, r) after at most ``max_iter`` accepted steps from ``x``, stopping at
    max |r| <= ``tol``, or where the gradient cosine is at most ``gtol`` (a stationary
    point with r != 0; 0: never).  ``weights`` scale the rows (0 leaves one out); the
    returned residual is weighted too.  A failed evaluation gives r = [inf].  ``free``: a
    mask of the unknowns the rows kept by ``weights`` read at all (the others held; the C
    loop then factorises the smaller system, the same steps)."""
    if problem.clm is not None:
        status, x, info = problem.clm(problem.task, x, max_iter, tol, weights, gtol, free)
        if status == 3:
            return x, np.full(1, np.inf)
        r = problem.r(x)
        return x, r if weights is None else r * weights
    rr = problem.r if weights is None else (lambda y: problem.r(y) * weights)
    geodesic = problem.dense
    if not geodesic:
        w = None if weights is None else _dm(weights)

        def rj(y):
            r, J = problem.sparse_jacobian(y)
            if w is not None:
                r, J = r * w, _diag(w) @ J
            return np.asarray(r).ravel(), J
        steps = lambda J, r, D, x: _sparse_steps(problem, J, r, D)   # noqa: E731
    else:
        rj = problem.rj if weights is None else (lambda y: tuple(v * w for v, w in zip(
            problem.rj(y), (weights, weights[:, None]))))
        steps = lambda J, r, D, x: _dense_steps(J, r, D, rr, x)   # noqa: E731
    r, J = rj(x)
    cost, lam, nu = float(r @ r), 1e-3, 2.0
    D = np.zeros(len(x))
    past = []
    for _ in range(max_iter):
        if np.max(np.abs(r)) <= tol:
            break
        if len(past) == STALL_STEPS and cost > (1 - STALL_DROP) * past[0]:
            break
        past = past[-(STALL_STEPS - 1):] + [cost]
        if gtol > 0 and cost > 0 and gradient_cosine(J, r) <= gtol:
            break
        interrupt.check()
        D, step = steps(J, r, D, x)
        while True:
            try:
                dx, pred = step(lam)
            except (np.linalg.LinAlgError, RuntimeError):
                dx = None
            if dx is not None and np.all(np.isfinite(dx)):
                xn = x + dx
                rn = rr(xn)
                cn = float(rn @ rn)
                accepted = _nielsen(lam, cost, cn, pred, geodesic)
                if accepted is not None:
                    lam, nu, x, cost = accepted, 2.0, xn, cn
                    r, J = rj(x)
                    break
            lam, nu = lam * nu, nu * 2
            if lam > 1e16:
                return x, r
    return x, r


def _dm(v):
    import casadi as ca
    return ca.DM(v)


def _diag(w):
    import casadi as ca
    return ca.diag(w)


def _gtol(problem) -> float:
    """GTOL for exact synthesis; none where the least-squares minimum is the answer (more
    positions than m), so that it is reached in full."""
    return GTOL if problem.system.square else 0.0


def _weights(problem):
    """None (every row alike) for exact synthesis, a mixed task's rate rows in its own
    time unit (:attr:`~.problem.Problem.rate_weights`); for a least-squares problem the
    lines' and constraints' rows weighted up (:mod:`.approximate`), so that the fit keeps
    lines."""
    from .approximate import hard_weights, least_squares
    return hard_weights(problem) if least_squares(problem) else problem.rate_weights


def lm(problem, x0) -> list:
    """Levenberg-Marquardt on every row from the start."""
    return [levenberg_marquardt(problem, x0, gtol=_gtol(problem), weights=_weights(problem))]


def oriented(problem, x0) -> list:
    """Orientation first: match every rotation (and the joint constraints) alone --
    underdetermined for long chains, and free of the flat region of the residual
    near 180-degree rotation errors -- then solve everything from there (a mixed task:
    its poses before its rates).  In the least-
    squares sense the rotations cannot all be matched: the first stage is a warm start."""
    from .approximate import least_squares
    ls = least_squares(problem)
    rows = _weights(problem)
    w = problem.rotation_weights if rows is None else problem.rotation_weights * rows
    x, r = levenberg_marquardt(problem, x0, weights=w)
    if not np.all(np.isfinite(r)) or (np.max(np.abs(r)) > 1e-8 and not ls):
        return [(x, np.full(1, np.inf))]
    poses = problem.pose_weights
    if poses is not None and not ls:
        # a mixed task: the poses next, the rates left out (fewer positions than m: a
        # family, reached from nearly every start), then every row.  3R-(3R,3R,3R) 3+3+3,
        # 8 tasks x 64 starts in one process: 3.97 distinct solutions a CPU-s against 3.07
        # without this stage; RR-(RR,R,R) 2+1, 10 tasks: 12.9 against 13.5 (docs/mixed.md)
        x, r = levenberg_marquardt(problem, x, weights=poses, free=problem.pose_columns)
        if not np.all(np.isfinite(r)) or np.max(np.abs(r)) > 1e-8:
            return [(x, np.full(1, np.inf))]
    return [levenberg_marquardt(problem, x, gtol=_gtol(problem), weights=rows)]
