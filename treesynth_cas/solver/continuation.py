"""The ``continuation`` local method: from a random mechanism's own task to the target.

The mechanism x_A reaches its own poses exactly.  Its task is deformed into the
target: every pose k >= 2 moves from ``Q_A,k P_1`` to the target's ``P_k`` along
the normalised blend of the two unit dual quaternions, the first pose being the
target's throughout.  The root is tracked (:func:`~.tracking.follow`) with a secant
predictor and a Newton corrector on the sparse Jacobian; the step grows when the
corrector converges fast and halves when it fails.  Every start converges on the
Table 5 task, 1.5 per CPU-second (benchmarks/results/solve.json).
"""

from __future__ import annotations

import numpy as np

from .. import dualquat as dq
from .tracking import blend, follow

MAX_STEPS = 4000


def continuation(problem, xA) -> list:
    if not problem.square:
        return [(xA, np.full(1, np.inf))]
    system = problem.system
    L, m = system.layout, system.m
    target = problem.task.reshape(len(L.end_effectors), m, 8)
    Q = np.asarray(system.fk(xA)).reshape(8, len(L.end_effectors), m - 1)  # column i (m-1) + k
    start = target.copy()
    for i in range(len(L.end_effectors)):
        for k in range(1, m):
            start[i, k] = dq.dqmul(Q[:, i, k - 1], target[i, 0])
    solve_lin = problem.square_solver()

    def correct(xp, t):
        # Newton with the Jacobian of the predicted point (chord steps)
        task = blend(start, target, t).ravel()
        r, J = system.jacobian(xp, task)
        last, it = np.inf, 0
        for it in range(4):
            xp = xp - np.asarray(solve_lin(J, r)).ravel()
            r = np.asarray(system.residual(xp, task)).ravel()
            e = float(np.max(np.abs(r)))
            if not np.isfinite(e) or (it > 0 and e > 0.5 * last):
                break
            last = e
            if e < 1e-9:
                return xp, it
        return None, it

    x, t = follow(np.array(xA, dtype=float), correct, step=1e-3, max_step=0.05, min_step=1e-9,
                  grow=1.5, fast=1, slow_grow=1.1, max_steps=MAX_STEPS)
    if t < 1.0:
        return [(x, np.full(1, np.inf))]
    return [(x, problem.r(x))]
