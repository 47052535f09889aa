"""Path tracking shared by the continuation methods: the task path and the
predictor-corrector loop.

Every continuation here moves poses from where a mechanism puts them to the
target's and follows a root: ``continuation`` (the whole task, real),
:mod:`~treesynth_cas.solver.staged` (one position at a time, minimum-norm) and
:mod:`~treesynth_cas.solver.homotopy` (complex parameter).  They differ only in their
corrector.
"""

from __future__ import annotations

import numpy as np

from .. import interrupt


def blend(start: np.ndarray, goal: np.ndarray, t) -> np.ndarray:
    """Unit dual quaternions (last axis, 8) blended at ``t`` and normalised: the rotation
    part divided by ``sqrt(r.r)``, the dual part made orthogonal to it.  Written without
    conjugation, so it is holomorphic in ``t`` and serves complex paths too; each goal
    takes the sign nearer its start (``+-P`` are one pose)."""
    goal = np.where((np.sum(start[..., :4] * goal[..., :4], axis=-1) < 0)[..., None], -goal, goal)
    P = (1 - t) * start + t * goal
    n = np.sqrt(np.sum(P[..., :4] * P[..., :4], axis=-1, keepdims=True))
    rot, dual = P[..., :4] / n, P[..., 4:] / n
    dual = dual - np.sum(rot * dual, axis=-1, keepdims=True) * rot
    return np.concatenate([rot, dual], axis=-1)


def follow(x0, correct, step: float, max_step: float, min_step: float = 1e-8,
           grow: float = 1.5, fast: int = 2, slow_grow: float = 1.0,
           max_steps: int = 3000):
    """Follow a root from ``x0`` at s = 0 to s = 1.

    ``correct(x_predicted, s) -> (x, iterations)`` returns the corrected root, or
    ``(None, iterations)`` where the corrector fails.  The predictor is the secant
    through the last two roots; the step grows by ``grow`` after a corrector of at most
    ``fast`` iterations (``slow_grow`` otherwise) and halves after a failure.
    Returns ``(x, s)``: the root at s = 1, or the last one with the s it reached.

    Bounded by a count of steps, never by the clock, so that a path ends where it ends
    on any machine (a start's result depends only on (seed, start)); the run's own
    deadline stops it through :func:`~treesynth_cas.interrupt.check`.
    """
    x, s, ds, x_prev, ds_prev = x0, 0.0, step, None, None
    for _ in range(max_steps):
        if s >= 1.0:
            break
        interrupt.check()
        s1 = min(1.0, s + ds)
        xp = x + (x - x_prev) * (ds / ds_prev) if x_prev is not None else x.copy()
        y, iterations = correct(xp, s1)
        if y is not None:
            x_prev, ds_prev, x, s = x, ds, y, s1
            ds = min(max_step, ds * (grow if iterations <= fast else slow_grow))
        else:
            ds *= 0.5
            if ds < min_step:
                break
    return x, s
