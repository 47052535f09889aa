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
3. the root is tracked with a secant predictor and a minimum-norm corrector on the
   compiled Jacobian restricted to positions 1..k, by chord steps (that Jacobian
   factored once per path point, then steps with new residuals only): the step along
   its arrowhead (:mod:`.arrowhead`), or MUMPS on the KKT system
   (:func:`~treesynth_cas.solver.sparse.min_norm_solver`) where the rows do not split.

While the system is underdetermined the path is generically free of singular
points (a wide matrix loses row rank in codimension excess + 1), which is what
plain continuation from a random mechanism's task lacks: on the hand its paths fold
near t = 1e-3.

The last stage is square, and a path of a square real system folds.  So the last
stage leaves one rotational row out: it reaches a point of the curve C on which
every other row vanishes, and C is swept both ways by pseudo-arclength (bordered
systems of :func:`~treesynth_cas.solver.sparse.bordered_solver`) while the left-out row's
value is watched.  Each change of its sign brackets a solution of the whole
system, which Newton finishes; one start can give several distinct solutions.
(Leaving a translational row out lets a line escape to infinity along C.)  Where
the sweep finds nothing, Levenberg-Marquardt takes over from the point of C where
the left-out row is smallest, or from the fitted point where C was not reached,
and then from fresh fits of the last position, each made after a walk of length
WALK_LENGTH along the solution set of positions 1..m-1 (attempts from one point
tend to end at one near-miss).

Measured (benchmarks/bench_hand.py, docs/hand.md): on the hand most starts
reach position 26; there the path onto C meets a pinch of C, and LM mostly
stops at near-misses but now and then reaches a root; on the Table 5 task every
start converges, far more slowly than the default ``oriented``.
"""

from __future__ import annotations

import time
import zlib

import numpy as np

from .. import dualquat as dq
from .. import interrupt
from .arrowhead import MinNormStep
from .positions import Positions
from .sparse import bordered_solver, square_solver
from .tracking import blend, follow

FIT_TRIES = 4          # initial values for the fit of a new position (the best is kept)
STAGE_TRIES = 3        # fits and paths per stage before the start is given up
SWEEP_STEPS = 300      # pseudo-arclength steps along the last stage's curve, each way
SWEEP_STEP = 0.2       # largest step along it (unknowns are angles and O(1) lines)
# Levenberg-Marquardt attempts where the last stage's sweep finds nothing, all made whether
# or not one reaches a root.  Chosen on bench_hand's tasks 0-4 (an experiment,
# benchmarks/results/hand_attempts.json, 2026-12-17, docs/hand.md): of 6 starts x 30 attempts 12 reached a root, all distinct
# (one in 15; a seventh start's sweep gave 8); an attempt costs 3.3 CPU-s against 35-40
# for the stages before it, so a start's cost a root falls from about 100 CPU-s at 10
# attempts to about 70 at 30 (and stays above 50 with any number)
FINAL_TRIES = 30
FINAL_ITERATIONS = 200  # accepted steps per attempt (the hand's roots, where traced: 130-140)
WALK_LENGTH = 6.0      # how far each further attempt first moves along the solution set
# the corrector's chord steps (one Jacobian factored per point, then steps on it): at most
# this many, each shrinking max |r| at least this much.  On one hand start's stages (task
# seed 40, the same start) Newton's corrector (5 steps, 0.3) made 885 corrections with 94
# failures, this one 883 with 109, in 5.5 chord steps where Newton took 3 (prototype,
# 2026-12-17).  As a user waits for the first hand solution on 10 new tasks (bench_hand_first
# .py, docs/hand.md): a median of 18.0 s against 21.7 s with Newton's corrector
CHORD_STEPS = 10
CHORD_CONTRACTION = 0.6


class Stages(Positions):
    """The stages of one system and task, built once per process."""

    def __init__(self, system, task: np.ndarray, final=None, report=None):
        super().__init__(system, task)
        self.final = final
        self.report = report     # (x, r) of each root as it is found (Problem.report)
        self._solvers = {}       # per stage: its rows, columns and linear solver
        self.last_run = {}       # the last start: positions reached, seconds, roots found
        self.last_point = None   # the last start's root of positions 1..m-1

    def solver(self, k: int, omit: int = None):
        """(rows, cols, (J, r) -> the minimum-norm step) of stage k: along the arrowhead
        (:mod:`.arrowhead`) where the rows split so, else, and where that step fails,
        MUMPS on the KKT system."""
        if (k, omit) not in self._solvers:
            rows, cols = self.active(k, omit)
            L = self.system.layout
            solve = MinNormStep(self.sparsity, rows, cols, L.x_position, L.r_position)
            self._solvers[k, omit] = (rows, cols, solve)
        return self._solvers[k, omit]

    def rotation_rows(self) -> list:
        """The rotational design rows of the last position, the last end-effector's
        first: the candidates to leave out of the last stage."""
        L, out, start = self.system.layout, [], 0
        for i, nrow in enumerate(L.rows_per_position):
            base = start + (self.m - 2) * nrow
            out = [base + k for k, rot in enumerate(L.rotational(i)) if rot][::-1] + out
            start += nrow * (self.m - 1)
        return out

    def fit(self, x, k: int, rng):
        """x with the values at position k fitted to the target's poses of position k
        (Levenberg-Marquardt over those values alone, from the current values and from
        random ones); returns (x, squared residual)."""
        rows, cols = self.block(k)[:2]
        best = None
        for trial in range(FIT_TRIES):
            y = x.copy()
            if trial:
                y[cols] = rng.uniform(-np.pi, np.pi, len(cols))
            r, J = self.block_rj(y, k)
            lam = 1e-3
            for _ in range(60):
                interrupt.check()
                A, g = J.T @ J, J.T @ r
                try:
                    d = -np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-12), g)
                except np.linalg.LinAlgError:
                    break
                z = y.copy()
                z[cols] += d
                rn = self.residual(z)[rows]
                if float(rn @ rn) < float(r @ r):
                    y, lam = z, lam / 3
                    r, J = self.block_rj(y, k)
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
        T = self.target.copy()
        T[:, k - 1] = blend(start, self.target[:, k - 1], t)
        return T.ravel()

    def track(self, x, k: int, max_steps: int = 2000, omit=None):
        """Move position k's poses from the mechanism's own to the target's (row
        ``omit`` left out); the mechanism at the end, or None where the path is lost
        (a fold, a singular point, ``max_steps`` steps)."""
        rows, cols, solve = self.solver(k, omit)
        Q = np.asarray(self.system.fk(x)).reshape(8, self.n_ee, self.m - 1)
        start = np.array([dq.dqmul(Q[:, i, k - 2], self.target[i, 0]) for i in range(self.n_ee)])

        def correct(xp, t):
            task = self._task_at(k, start, t)
            r, J = self.jacobian(xp, task, solve.nonzeros)
            return self._chord(xp, r, solve.factor(J), rows, cols, task)

        x, t = follow(x, correct, step=0.05, max_step=0.25, min_step=1e-7, grow=1.6, fast=2,
                      max_steps=max_steps)
        return x if t >= 1.0 else None

    def _chord(self, x, r, step, rows, cols, task):
        """The corrector of the paths and walks: (root, iterations) from ``x`` (residual
        ``r``) by chord steps, each the minimum-norm step of one Jacobian (``step``, its
        factorisation) -- each new residual costs 0.07 ms on the hand, a step of a factored
        Jacobian 0.6 ms, a new factorisation 5.7 ms and its Jacobian 0.7 ms, so Newton's
        three or four factorisations per point were most of a start's stages; or (None,
        iterations) where a step fails to shrink max |r| by CHORD_CONTRACTION.  The
        iterations are counted in Newton's: two chord steps as one (the step control of
        :func:`~.tracking.follow` grows the step after at most two)."""
        last, it = np.inf, 0
        for it in range(CHORD_STEPS):
            e = float(np.max(np.abs(r[rows])))
            if e < 1e-10:
                return x, (it + 1) // 2
            if not np.isfinite(e) or (it > 0 and e > CHORD_CONTRACTION * last):
                break
            last = e
            try:
                d = step(r)
            except RuntimeError:
                break
            x = x.copy()
            x[cols] += d
            r = self.residual_at(x, task)
        return None, it

    def walk(self, x, k: int, rng, length: float = WALK_LENGTH, step: float = 0.1):
        """A root of positions 1..k about ``length`` away from ``x`` along their solution
        set, in a random direction kept straight: each step is the previous direction
        projected onto the tangent space (``v - A^+ A v``), then the corrector by chord
        steps of the Jacobian at ``x`` (factored once for both)."""
        rows, cols, solve = self.solver(k)
        v = rng.normal(size=len(cols))
        v /= np.linalg.norm(v)
        walked, h = 0.0, step
        Jx = self.jacobian(x, self.task, solve.nonzeros)[1]
        at_x = solve.factor(Jx)
        while walked < length and h > 1e-4:
            interrupt.check()
            full = np.zeros(len(x))
            full[cols] = v
            Av = np.zeros(self.sparsity.size1())
            Av[rows] = self.times(Jx, full)[rows]
            t = v + np.asarray(at_x(Av)).ravel()
            if not np.linalg.norm(t) > 1e-12:
                break
            t /= np.linalg.norm(t)
            y = x.copy()
            y[cols] += h * t
            y, _ = self._chord(y, self.residual_at(y, self.task), at_x, rows, cols, self.task)
            if y is not None:
                x, v, walked, h = y, t, walked + h, min(step, 1.5 * h)
                Jx = self.jacobian(x, self.task, solve.nonzeros)[1]
                at_x = solve.factor(Jx)
            else:
                h *= 0.5
        return x

    def newton(self, x, iterations: int = 12):
        """Newton on the whole square system (sparse); (x, residual)."""
        if getattr(self, "_square", None) is None:
            self._square = square_solver(self.sparsity)
        r = self.residual(x)
        for _ in range(iterations):
            if not np.all(np.isfinite(r)) or np.max(np.abs(r)) <= 1e-13:
                break
            try:
                xn = x - np.asarray(self._square(self.system.jacobian(x, self.task)[1], r)).ravel()
            except RuntimeError:
                break
            rn = self.residual(xn)
            if not np.max(np.abs(rn)) < np.max(np.abs(r)):
                break
            x, r = xn, rn
        return x, r

    def sweep(self, x, omit: int, direction: int, max_steps: int = SWEEP_STEPS):
        """Follow the curve on which every active row but ``omit`` vanishes; returns
        the points where row ``omit`` changes sign (interpolated between the two
        sides) and the point where it is smallest."""
        rows, cols = self.active(self.m, omit)
        key = ("bordered", omit)
        if key not in self._solvers:
            self._solvers[key] = bordered_solver(self.sparsity, rows, cols)
        bordered = self._solvers[key]
        zeros = np.zeros(len(rows))
        r, J = self.system.jacobian(x, self.task)
        rho = float(np.asarray(r).ravel()[omit])
        seed = np.random.default_rng(omit).normal(size=len(cols))
        tau = np.asarray(bordered(J, zeros, seed / np.linalg.norm(seed), 1.0)).ravel()
        tau *= direction / np.linalg.norm(tau)
        brackets, best, h = [], (abs(rho), x), SWEEP_STEP / 4
        origin = x
        for step in range(max_steps):
            interrupt.check()
            ok = False
            while h > 1e-6 and not ok:
                y = x + h * tau
                for it in range(6):
                    ry, Jy = self.system.jacobian(y, self.task)
                    ry = np.asarray(ry).ravel()
                    e = float(np.max(np.abs(ry[rows])))
                    if e < 1e-10:
                        ok = True
                        break
                    if not np.isfinite(e):
                        break
                    try:
                        y = y + np.asarray(bordered(Jy, -ry[rows], tau, 0.0)).ravel()
                    except RuntimeError:
                        break
                if not ok:
                    h *= 0.5
            if not ok:
                break
            try:
                tn = np.asarray(bordered(Jy, zeros, tau, 1.0)).ravel()
            except RuntimeError:
                break
            tn /= np.linalg.norm(tn)
            rn = float(ry[omit])
            if np.sign(rn) != np.sign(rho):
                brackets.append(x + (y - x) * (rho / (rho - rn)))
            if abs(rn) < best[0]:
                best = (abs(rn), y)
            x, tau, rho = y, (tn if tn @ tau >= 0 else -tn), rn
            if step > 4 and np.linalg.norm(x - origin) < h:
                break       # a closed curve, swept whole
            h = min(h * (1.5 if it <= 2 else 1.0), SWEEP_STEP)
        return brackets, best

    def run(self, x0) -> list:
        """One start, stage by stage: a list of (x, residual of all rows), empty if the
        start failed.  Every bound is a count (tries, steps, attempts), none a time, so
        that a start gives the same roots on any machine and under any load; the run's
        deadline ends it through :func:`~treesynth_cas.interrupt.check`."""
        rng = np.random.default_rng(zlib.crc32(np.ascontiguousarray(x0).tobytes()))
        x, t0 = np.array(x0, dtype=float), time.perf_counter()

        attempts = []

        def done(k, out):
            self.last_run = {"positions_reached": k, "seconds": time.perf_counter() - t0,
                             "roots": sum(np.max(np.abs(r)) <= 1e-9 for _, r in out),
                             "final_attempts": len(attempts), "attempt_residuals": list(attempts)}
            return out

        for k in range(2, self.m):
            z = None
            for _ in range(STAGE_TRIES):
                y, _ = self.fit(x, k, rng)
                z = self.track(y, k)
                if z is not None:
                    break
            if z is None:
                return done(k - 1, [])
            x = z
        self.last_point = x
        # the last, square stage: onto the curve without one rotational row, then along it
        fallback, reached = None, self.m - 1
        for omit in (self.rotation_rows() or [None])[:STAGE_TRIES]:
            y, _ = self.fit(x, self.m, rng)
            fallback = y if fallback is None else fallback
            z = self.track(y, self.m, omit=omit)
            if z is None:
                continue
            if omit is None:
                return done(self.m, [(z, self.residual(z))])
            reached = self.m
            found, best = [], (np.inf, z)
            for direction in (1, -1):
                brackets, b = self.sweep(z, omit, direction)
                best = min(best, b, key=lambda p: p[0])
                for w in brackets:
                    xs, r = self.newton(w)
                    if np.max(np.abs(r)) <= 1e-10:
                        found.append((xs, r))
                        self._report(xs, r)
            if found:
                return done(self.m, found)
            fallback = best[1]
            break
        if self.final is None:
            return done(reached, [])
        # Levenberg-Marquardt from the best point so far, then from fresh fits of the last
        # position after a walk along the solution set of positions 1..m-1: on the hand
        # most attempts stop at near-misses (local minima of |r|, where J is singular) and
        # attempts from one point tend to stop at the same one.  A root found does not end
        # the attempts: they cost far less than the stages before them, and the walks
        # take later ones to other roots (docs/hand.md)
        best, found = None, []
        for attempt in range(FINAL_TRIES):
            xs, r = self.final_attempt(x, rng, fallback if attempt == 0 else None)
            e = float(np.max(np.abs(r))) if np.all(np.isfinite(r)) else np.inf
            attempts.append(e)
            if e <= 1e-9:       # the tolerance of the attempt: verification polishes it
                found.append((xs, r))
                self._report(xs, r)
            elif best is None or e < best[0]:
                best = (e, xs, r)
        return done(reached, found or [best[1:]])

    def _report(self, x, r) -> None:
        if self.report is not None:
            self.report(x, r)

    def final_attempt(self, x, rng, y=None):
        """One Levenberg-Marquardt attempt at the whole system from ``y``, or from a fresh
        fit of the last position at a walk away from the root ``x`` of positions
        1..m-1: (x, r)."""
        if y is None:
            y = self.fit(self.walk(x, self.m - 1, rng), self.m, rng)[0]
        return self.final(y, max_iter=FINAL_ITERATIONS)


def staged(problem, x0) -> list:
    """The ``staged`` local method: every (x, r) the stages of one start give (the sweep
    of the last stage can give several), Levenberg-Marquardt where it gives none; on a
    system with more rows than unknowns, Levenberg-Marquardt alone."""
    from .lm import levenberg_marquardt
    if problem.system.shape[0] > problem.system.shape[1]:
        return [levenberg_marquardt(problem, x0)]
    stages = problem.memo("stages", lambda: Stages(
        problem.system, problem.task,
        final=lambda y, **kw: levenberg_marquardt(problem, y, **kw), report=problem.report))
    return stages.run(x0)
