"""Polishing and verification: when a root counts as a solution.

A root counts when, after Newton on the square system (Gauss-Newton otherwise) to
machine precision, its largest residual (design equations and joint constraints) is
at most SOLUTION_TOL and the square Jacobian is nonsingular (condition number at most
CONDITION_LIMIT, reported with the solution: the root is isolated).
"""

from __future__ import annotations

import math

import numpy as np

SOLUTION_TOL = 1e-10
CONDITION_LIMIT = 1e12
NEAR = 1e-6         # a local method's end point is polished only if this close


def polish(problem, x, iterations: int = 6):
    """Newton on the square system (Gauss-Newton otherwise) to machine precision:
    (x, r, J), J dense or, above DENSE_LIMIT, sparse."""
    r, J = problem.rj(x) if problem.dense else _sparse_rj(problem, x)
    for _ in range(iterations):
        if np.max(np.abs(r)) <= 1e-14:
            break
        try:
            if not problem.dense and problem.square:
                dx = -np.asarray(problem.square_solver()(J, r)).ravel()
            elif not problem.dense:
                dx = np.linalg.lstsq(np.asarray(J.full()), -r, rcond=None)[0]
            else:
                dx = (np.linalg.solve(J, -r) if problem.square
                      else np.linalg.lstsq(J, -r, rcond=None)[0])
        except np.linalg.LinAlgError:
            break
        xn = x + dx
        rn, Jn = problem.rj(xn) if problem.dense else _sparse_rj(problem, xn)
        if not np.max(np.abs(rn)) < np.max(np.abs(r)):
            break
        x, r, J = xn, rn, Jn
    return x, r, J


def _sparse_rj(problem, x):
    r, J = problem.sparse_jacobian(x)
    return np.asarray(r).ravel(), J


def verified(problem, x, r):
    """(x, largest residual, Jacobian condition or None) once polished, or None: not a
    solution (of a square system: not a root, or not isolated).  Only a system with
    more positions than its topology's m is solved in the least-squares sense; at its
    own m a point above SOLUTION_TOL is never a solution, whatever the system's shape
    (a gauge the normalization could not remove leaves it wide)."""
    least_squares = problem.least_squares
    try:
        if not np.all(np.isfinite(r)) or np.max(np.abs(r)) > NEAR:
            if not least_squares or np.max(np.abs(r)) > 1e3:
                return None
        if least_squares:           # every line a line: the lines' rows are constraints
            from .approximate import HARD_TOL, constrained_polish, hard_residual
            # the fit's end point is on its bounds' side (fit.py): polishing it without
            # them could leave the joint ranges and steps
            if not (getattr(problem, "conditioned", False) and
                    hard_residual(problem, r) <= HARD_TOL):
                x, r, J = constrained_polish(problem, x)
            if not hard_residual(problem, r) <= HARD_TOL:
                return None
        else:
            x, r, J = polish(problem, x)
    except (RuntimeError, np.linalg.LinAlgError, ValueError):
        return None
    res = float(np.max(np.abs(r)))
    if not np.isfinite(res):
        return None
    if least_squares:
        return x, res, None
    if res > SOLUTION_TOL:
        return None
    if not problem.square:
        return x, res, None         # a root, but not isolated: a gauge is left
    cond = float(np.linalg.cond(J if problem.dense else np.asarray(J.full())))
    if not np.isfinite(cond) or cond > CONDITION_LIMIT:
        return None
    return x, res, cond


def verify(system, poses: dict, x, rates=None) -> dict:
    """Residual per end-effector and position, constraints (and a mixed task's rate rows,
    ``rates``), and isolation of one x."""
    L = system.layout
    task = system.task_vector(poses, rates)
    r, J = system.jacobian(x, task)
    r = np.asarray(r).ravel()
    per = {}
    row = 0
    for ee, nrow in zip(L.end_effectors, L.rows_per_position):
        for k in range(2, system.m + 1):
            per[(ee, k)] = float(np.max(np.abs(r[row:row + nrow])))
            row += nrow
    on_rates = np.asarray(L.r_position) < 0          # a mixed task's rows (equations/mixed.py)
    rest = r[row:][~on_rates[row:]]
    constraints = float(np.max(np.abs(rest))) if rest.size else 0.0
    cond = float(np.linalg.cond(np.asarray(J.full()))) if system.square else None
    return {"per_position": per, "constraints": constraints, "residual": float(np.max(np.abs(r))),
            "rates": float(np.max(np.abs(r[on_rates]))) if on_rates.any() else None,
            "jacobian_condition": cond,
            "verified": bool(np.max(np.abs(r)) <= SOLUTION_TOL and
                             (cond is None or (math.isfinite(cond) and cond <= CONDITION_LIMIT)))}


def null_space_dimension(system, x, task) -> int:
    """Below m: how many parameters the family of designs through ``x`` has there -- the
    null space of the design equations' Jacobian (SVD, relative 1e-9, as
    :func:`~treesynth_cas.equations.undetermined`), less the freedoms that change no
    motion (:attr:`~treesynth_cas.equations.DesignSystem.gauge`)."""
    J = np.asarray(system.jacobian(x, task)[1].full())
    sv = np.linalg.svd(J, compute_uv=False)
    rank = int(np.sum(sv > 1e-9 * sv[0])) if sv.size else 0
    return J.shape[1] - rank - (system.gauge or 0)
