"""Position by position: reach the square design equations through underdetermined ones.

At its count m a tree's design equations (Eq. 35) are square, and a root has to be
found in an 832-dimensional space for the hand.  With the first k < m positions
only, the same equations are underdetermined: for the hand positions 1..k leave
104 - 4 (k - 1) dimensions free.  Stage k adds position k to a mechanism that
already reaches positions 1..k-1:

1. the joint values at position k are fitted to the target poses of position k
   (a least-squares problem over those values alone: 26 unknowns for the hand);
2. position k's poses move from where the fitted mechanism puts them to the
   target's, along the normalised blend of the two unit dual quaternions;
3. the root is tracked with a secant predictor and minimum-norm Gauss-Newton
   corrector (the KKT system of :func:`~treesynth_cas.sparse.min_norm_solver`),
   on the sparse compiled Jacobian restricted to positions 1..k.

While the system is underdetermined the path is generically free of singular
points (a wide matrix loses row rank in codimension excess + 1), which is what
plain continuation from a random mechanism's task lacks: on the hand its paths fold
near t = 1e-3.  The last stage is square; where its path folds, the local solver
(Levenberg-Marquardt) takes over from the fitted point.

What this achieves is measured in benchmarks/bench_hand.py and told in the README.
"""

from __future__ import annotations

import time
import zlib

import numpy as np

from . import dualquat as dq
from .sparse import min_norm_solver

FIT_TRIES = 4          # initial values for the fit of a new position (the best is kept)
STAGE_TRIES = 3        # fits and paths per stage before the start is given up


class Stages:
    """The stages of one system and task, built once per process."""

    def __init__(self, system, task: np.ndarray, final=None):
        L = system.layout
        self.system, self.task, self.final = system, task, final
        self.m = system.m
        self.n_ee = len(L.end_effectors)
        self.target = task.reshape(self.n_ee, self.m, 8)
        self.x_position = np.asarray(L.x_position)
        self.r_position = np.asarray(L.r_position)
        self.sparsity = system.jacobian.sparsity_out(1)
        self._solvers = {}
        self.last_run = {}       # stages completed and seconds of the last start

    def active(self, k: int):
        """Rows and columns of positions 1..k (and every structural one)."""
        return (np.flatnonzero(self.r_position <= k), np.flatnonzero(self.x_position <= k))

    def solver(self, k: int):
        if k not in self._solvers:
            rows, cols = self.active(k)
            self._solvers[k] = (rows, cols, min_norm_solver(self.sparsity, rows, cols))
        return self._solvers[k]

    def _rj(self, x, task, rows, cols):
        r, J = self.system.jacobian(x, task)
        return (np.asarray(r).ravel()[rows], np.asarray(J[list(rows), list(cols)].full()))

    def fit(self, x, k: int, rng):
        """x with the values at position k fitted to the target's poses of position k
        (Levenberg-Marquardt over those values alone, from the current values and from
        random ones); returns (x, squared residual)."""
        rows = np.flatnonzero(self.r_position == k)
        cols = np.flatnonzero(self.x_position == k)
        best = None
        for trial in range(FIT_TRIES):
            y = x.copy()
            if trial:
                y[cols] = rng.uniform(-np.pi, np.pi, len(cols))
            r, J = self._rj(y, self.task, rows, cols)
            lam = 1e-3
            for _ in range(60):
                A, g = J.T @ J, J.T @ r
                try:
                    d = -np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-12), g)
                except np.linalg.LinAlgError:
                    break
                z = y.copy()
                z[cols] += d
                rn = np.asarray(self.system.residual(z, self.task)).ravel()[rows]
                if float(rn @ rn) < float(r @ r):
                    y, lam = z, lam / 3
                    r, J = self._rj(y, self.task, rows, cols)
                    if float(r @ r) < 1e-24:
                        break
                else:
                    lam *= 4
                    if lam > 1e8:
                        break
            e = float(r @ r)
            if np.isfinite(e) and (best is None or e < best[1]):
                best = (y, e)
        return best if best is not None else (x, np.inf)

    def _task_at(self, k: int, start: np.ndarray, t: float) -> np.ndarray:
        goal = self.target[:, k - 1]
        goal = np.where((np.sum(start[:, :4] * goal[:, :4], axis=-1) < 0)[:, None], -goal, goal)
        P = (1 - t) * start + t * goal
        n = np.linalg.norm(P[:, :4], axis=-1, keepdims=True)
        rot, dual = P[:, :4] / n, P[:, 4:] / n
        dual = dual - np.sum(rot * dual, axis=-1, keepdims=True) * rot
        T = self.target.copy()
        T[:, k - 1] = np.concatenate([rot, dual], axis=-1)
        return T.ravel()

    def track(self, x, k: int, time_limit: float = 60.0, max_steps: int = 2000):
        """Move position k's poses from the mechanism's own to the target's; the
        mechanism at the end, or None where the path is lost (a fold, a singular
        point, the time limit)."""
        rows, cols, solve = self.solver(k)
        Q = np.asarray(self.system.fk(x)).reshape(8, self.n_ee, self.m - 1)
        start = np.array([dq.dqmul(Q[:, i, k - 2], self.target[i, 0]) for i in range(self.n_ee)])
        t, dt, x_prev, dt_prev = 0.0, 0.05, None, None
        t0 = time.perf_counter()
        for _ in range(max_steps):
            if t >= 1.0 or time.perf_counter() - t0 > time_limit:
                break
            t1 = min(1.0, t + dt)
            T1 = self._task_at(k, start, t1)
            xp = x + (x - x_prev) * (dt / dt_prev) if x_prev is not None else x.copy()
            ok, last, it = False, np.inf, 0
            for it in range(5):
                r, J = self.system.jacobian(xp, T1)
                r = np.asarray(r).ravel()
                e = float(np.max(np.abs(r[rows])))
                if e < 1e-10:
                    ok = True
                    break
                if not np.isfinite(e) or (it > 0 and e > 0.3 * last):
                    break
                last = e
                try:
                    d = np.asarray(solve(J, r)).ravel()
                except RuntimeError:
                    break
                xp = xp.copy()
                xp[cols] += d
            if ok:
                x_prev, dt_prev, x, t = x, dt, xp, t1
                dt = min(0.25, dt * (1.6 if it <= 2 else 1.0))
            else:
                dt *= 0.5
                if dt < 1e-7:
                    break
        return x if t >= 1.0 else None

    def run(self, x0, time_limit: float = 300.0):
        """One start, stage by stage: (x, residual of all rows) or (x, inf)."""
        rng = np.random.default_rng(zlib.crc32(np.ascontiguousarray(x0).tobytes()))
        x, t0 = np.array(x0, dtype=float), time.perf_counter()
        for k in range(2, self.m + 1):
            fitted = None
            for _ in range(STAGE_TRIES):
                y, e = self.fit(x, k, rng)
                fitted = y if fitted is None else fitted
                z = self.track(y, k, time_limit=max(1.0, time_limit - (time.perf_counter() - t0)))
                if z is not None:
                    break
                if time.perf_counter() - t0 > time_limit:
                    break
            if z is None:
                self.last_run = {"positions_reached": k - 1,
                                 "seconds": time.perf_counter() - t0}
                if k == self.m and self.final is not None:
                    return self.final(fitted)
                return x, np.full(1, np.inf)
            x = z
        self.last_run = {"positions_reached": self.m, "seconds": time.perf_counter() - t0}
        return x, np.asarray(self.system.residual(x, self.task)).ravel()
