"""Multistart solution of the design equations: find, verify, tell apart.

Each start ``i`` draws its initial point from ``default_rng([tag, seed, i])`` (unit
directions uniform on the sphere, moments from points in a box sized to the
task, angles uniform), so the set of solutions found by a given list of starts
does not depend on how many processes ran them.  A local method takes it to a
root, and Newton polishes it to machine precision:

* ``oriented`` (the default): Levenberg-Marquardt on the rotation rows and joint
  constraints first, then on all rows -- 108 converged solves per CPU-second on
  the Table 5 task (benchmarks/results/solve.json);
* ``lm``: Levenberg-Marquardt with Marquardt's diagonal scaling on the compiled
  residual and Jacobian, looping in C (``c/lm.c``) -- 57 per CPU-second;
* ``ipopt``: Ipopt through CasADi ``nlpsol`` -- 0.9 per CPU-second;
* ``continuation``: parameter continuation from the random mechanism's own task
  to the target -- every start converges, 1.3 per CPU-second;
* ``staged``: position by position, through underdetermined systems
  (:mod:`~treesynth_cas.staged`), Levenberg-Marquardt where the last, square
  stage folds.

A root counts as a solution when its largest residual (design equations and
joint constraints) is at most ``1e-10`` and the square Jacobian is nonsingular
(its condition number is reported: the solution is isolated).  Descriptions of
the same mechanism merge: each joint is compared through its lines with the
sign fixed and its motion at every position as a dual quaternion with the sign
fixed, which absorbs ``(s, s0, theta) -> (-s, -s0, -theta)``, angles modulo 2 pi
and ``Q -> -Q``.  Solutions are ordered by their largest link offset
``max |s0|`` (the most compact mechanism first).
"""

from __future__ import annotations

import math
import os
import time
import warnings
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from . import dualquat as dq
from . import executors, interrupt
from .files import TreesynthWarning
from .joints import JOINTS
from .native import STALL_DROP, STALL_STEPS, CompiledLM, NativeSystem
from .task import random_mechanism
from .tracking import blend, follow

SOLUTION_TOL = 1e-10
DENSE_LIMIT = 400       # unknowns: above, LM solves sparse systems instead of dense normal equations
# unknowns up to which LM runs the C loop of the generated library: its factorisation
# follows the arrowhead's runs (c/lm.c), so on the hand (832 unknowns) an LM solve from
# near a root takes 0.33-0.38 s against 3.5-8.3 s on the sparse Python path (docs/speed.md);
# its two n x n matrices cost 2 n^2 doubles (64 MB at this limit)
C_LM_LIMIT = 2000
CONDITION_LIMIT = 1e12
METHODS = ("lm", "oriented", "ipopt", "continuation", "staged")


@dataclass
class Solution:
    x: np.ndarray
    residual: float
    jacobian_condition: float
    hits: int = 1
    first_start: int = 0
    approximate: bool = False

    def offset(self, system) -> float:
        return _largest_offset(system, self.x)


@dataclass
class Solutions:
    """What a multistart run found, with its statistics."""

    system: object
    solutions: list = field(default_factory=list)
    starts: int = 0
    converged: int = 0
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    method: str = "oriented"
    stopped: str = "starts"   # starts | time limit | distinct | interrupted | workers died | running
    approximate: bool = False
    first_found_after: list = field(default_factory=list)   # starts done when each appeared
    notes: list = field(default_factory=list)     # what happened on the way (a worker died ...)
    signal: int = None                            # the signal that stopped it, if any
    poses: dict = None                            # the task it solved (written with it)

    def __len__(self):
        return len(self.solutions)

    def to_dict(self) -> dict:
        from .task import solutions_dict, task_dict
        s = self.system
        out = solutions_dict(str(s.topology), s.m, [{
            "residual": sol.residual, "jacobian_condition": sol.jacobian_condition,
            "hits": sol.hits, "approximate": sol.approximate,
            "joints": s.mechanism(sol.x)} for sol in self.solutions])
        out["search"] = {"method": self.method, "starts": self.starts, "converged": self.converged,
                         "seconds": round(self.seconds, 3), "cpu_seconds": round(self.cpu_seconds, 3),
                         "stopped": self.stopped, "approximate": self.approximate,
                         "notes": self.notes}
        if self.poses is not None:      # what was solved: the file is enough to use the results
            out["task"] = task_dict(str(s.topology), self.poses)
        return out


# -- building blocks ------------------------------------------------------------------

def task_scale(poses: dict) -> float:
    """The size of a task: its largest translation."""
    t = [np.linalg.norm(dq.translation(p)) for ps in poses.values() for p in ps]
    return max(1.0, float(max(t)))


# Half-width of the box the initial points on the joint axes are drawn in, as a
# fraction of the task's largest translation; measured on the Table 5 task
# (benchmarks/bench_solve.py, 256 starts): 0.1, 0.25, 0.5, 1.0 converge from
# 42 %, 54 %, 52 %, 40 % of starts.
BOX_FRACTION = 0.25


START_STREAM = 0x54535354   # tags the start streams: default_rng([s, 0]) is default_rng(s)


def initial_point(system, seed: int, index: int, scale: float) -> np.ndarray:
    """Start ``index`` of a run: its own random stream, independent of the number of
    processes, and never the stream ``default_rng(seed)`` that made a random task."""
    return random_mechanism(system, np.random.default_rng([START_STREAM, seed, index]), scale)


def _largest_offset(system, x) -> float:
    best = 0.0
    for b in system.layout.blocks:
        for name, start, size in b.structural:
            if name.startswith("s0") or name == "p":
                best = max(best, float(np.linalg.norm(x[start:start + size])))
    return best


def _sign_fixed(v: np.ndarray) -> np.ndarray:
    i = int(np.argmax(np.abs(v)))
    return v if v[i] >= 0 else -v


def canonical(system, x) -> np.ndarray:
    """A description of the mechanism that is the same for every x describing it."""
    parts = []
    for name, (u, values) in system.joints_of(x).items():
        model = JOINTS[system.layout.block(name).type].model
        on_a_line = set()
        for key, partner, _ in model.lines:
            sign = 1.0 if u[key][int(np.argmax(np.abs(u[key])))] >= 0 else -1.0
            parts += [sign * u[key]] + ([sign * u[partner]] if partner else [])
            on_a_line |= {key, partner}
        parts += [np.asarray(v, dtype=float) for k, v in u.items() if k not in on_a_line]
        for vals in values:
            parts.append(_sign_fixed(np.array(model.motion(u, vals, np.cos, np.sin), dtype=float)))
    return np.concatenate([np.ravel(p) for p in parts])


def normal_form(system, x) -> np.ndarray:
    """The same mechanism written with each line's largest direction component
    positive (``(s, s0, theta) -> (-s, -s0, -theta)``) and revolute angles in
    (-pi, pi] (not the helical angle: it drives the slide)."""
    x = np.array(x, dtype=float)
    L = system.layout
    for b in L.blocks:
        model = JOINTS[b.type].model
        where = {name: (start, size) for name, start, size in b.structural}
        for key, partner, flips in model.lines:
            start, size = where[key]
            s = x[start:start + size]
            if s[int(np.argmax(np.abs(s)))] >= 0:
                continue
            x[start:start + size] *= -1
            if partner:
                p0, n0 = where[partner]
                x[p0:p0 + n0] *= -1
            for k in range(2, system.m + 1):
                for i in flips:
                    x[L.q_index(b.joint, k, i)] *= -1
        for k in range(2, system.m + 1):
            for i in model.angles:
                j = L.q_index(b.joint, k, i)
                x[j] = math.remainder(x[j], 2 * math.pi)
    return x


def same_mechanism(a: np.ndarray, b: np.ndarray, scale: float) -> bool:
    return float(np.max(np.abs(a - b))) <= 1e-6 * max(1.0, scale)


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


def _nielsen(lam: float, cost: float, new_cost: float, predicted: float, geodesic=False):
    """The damping after a step that lowered the cost (Nielsen's update from the gain
    ratio, capped at 1), or None: the step is refused.  A plain LM step must also be
    predicted to lower it; an accelerated one (``geodesic``, as c/lm.c) need not."""
    if np.isfinite(new_cost) and new_cost < cost and (geodesic or predicted > 0):
        rho = min((cost - new_cost) / predicted, 1.0) if predicted > 0 else 1.0
        return max(lam * max(1 / 3, 1 - (2 * rho - 1) ** 3), 1e-15)
    return None


class LocalSolver:
    """The local methods, built once per system (and once per worker process).

    Levenberg-Marquardt runs the C loop of the generated library when the system was
    loaded from one (``system.library``) and has at most C_LM_LIMIT unknowns (the
    staged method's last-stage attempts on the hand included); otherwise the same
    algorithm in numpy (with sparse steps above DENSE_LIMIT).
    """

    def __init__(self, system, task: np.ndarray, method: str = "lm", max_iter: int = 500,
                 graph=None):
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
        self.system, self.task, self.method, self.max_iter = system, task, method, max_iter
        self.square = system.square
        self.clm = self.native = None
        library = getattr(system, "library", None)
        if library and system.layout.n_x <= DENSE_LIMIT:
            self.native = NativeSystem(system, task)
        if library and system.layout.n_x <= C_LM_LIMIT and method in ("lm", "oriented", "staged"):
            self.clm = CompiledLM(library, system.name)
        # every row but the translational ones: the rotation part of the design
        # equations and the joint constraints, which involve no position of a line
        L = system.layout
        w = []
        for nrow in L.rows_per_position:
            w += ([1.0, 1.0, 1.0, 0.0, 0.0, 0.0] if nrow == 6 else [0.0] * nrow) * (system.m - 1)
        self.rotation_weights = np.array(w + [1.0] * (system.shape[0] - len(w)))
        if method == "ipopt":
            # Ipopt needs derivatives: the CasADi graph, expanded to SX (20x faster here)
            sx = (graph or system).expand()
            X = ca.SX.sym("x", sx.layout.n_x)
            P = ca.SX.sym("p", sx.layout.n_task)
            r = sx.residual(X, P)
            opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                    "ipopt.tol": 1e-12, "ipopt.max_iter": min(max_iter, 300),
                    "show_eval_warnings": False}
            if self.square:
                nlp = {"x": X, "p": P, "f": 0, "g": r}
            else:
                nlp = {"x": X, "p": P, "f": 0.5 * ca.sumsqr(r)}
            self.nlp = ca.nlpsol("local", "ipopt", nlp, opts)

    def rj(self, x):
        if self.native is not None:
            return self.native.rj(x)
        r, J = self.system.jacobian(x, self.task)
        return np.asarray(r).ravel(), np.asarray(J.full()) if hasattr(J, "full") else np.asarray(J)

    def r(self, x):
        if self.native is not None:
            return self.native.r(x)
        return np.asarray(self.system.residual(x, self.task)).ravel()

    def levenberg_marquardt(self, x, tol: float = 1e-9, weights=None, max_iter: int = None):
        """Marquardt's scaling (running max of diag J^T J), Nielsen's damping update,
        geodesic acceleration on dense systems, the same stall rule: the numpy twin of
        ``c/lm.c``.
        ``weights`` scale the rows (0 leaves one out); the returned residual is
        weighted too.  ``max_iter``: accepted steps (default:
        the solver's)."""
        max_iter = max_iter or self.max_iter
        if self.clm is not None:
            status, x, info = self.clm(self.task, x, max_iter, tol, weights)
            if status == 3:
                return x, np.full(1, np.inf)
            r = self.r(x)
            return x, r if weights is None else r * weights
        rr = self.r if weights is None else (lambda y: self.r(y) * weights)
        geodesic = self.system.layout.n_x <= DENSE_LIMIT
        if not geodesic:
            rj = self._sparse_rj(weights)
            steps = lambda J, r, D, x: self._sparse_steps(J, r, D)   # noqa: E731
        else:
            rj = self.rj if weights is None else (lambda y: tuple(v * w for v, w in zip(
                self.rj(y), (weights, weights[:, None]))))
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

    def _sparse_rj(self, weights):
        w = None if weights is None else ca.DM(weights)

        def rj(y):
            r, J = self.system.jacobian(y, self.task)
            if w is not None:
                r, J = r * w, ca.diag(w) @ J
            return np.asarray(r).ravel(), J
        return rj

    def _sparse_steps(self, J, r, D):
        """LM steps on the sparse Jacobian: each solves the augmented system of
        :func:`~treesynth_cas.sparse.damped_solver` (no J^T J formed)."""
        from .sparse import column_sumsq, damped_solver, matvec
        if getattr(self, "_damped", None) is None:
            self._damped = damped_solver(self.system.jacobian.sparsity_out(1))
        D = np.maximum(D, column_sumsq(J))
        cost = float(r @ r)

        def step(lam):
            dx = np.asarray(self._damped(J, r, lam * np.maximum(D, 1e-12))).ravel()
            lin = r + matvec(J, dx)
            return dx, cost - float(lin @ lin)
        return D, step

    def staged(self, x0) -> list:
        """Position by position (:mod:`~treesynth_cas.staged`): a list of (x, r), as the
        sweep of the last stage can give several solutions; Levenberg-Marquardt where
        it gives none."""
        if self.system.shape[0] > self.system.shape[1]:
            return [self.levenberg_marquardt(x0)]
        if getattr(self, "_stages", None) is None:
            from .staged import Stages
            self._stages = Stages(self.system, self.task, final=self.levenberg_marquardt)
        return self._stages.run(x0)

    def _sparse_solver(self):
        """J, b -> J^-1 b with CasADi's sparse QR (1.2 ms for the hand's 832 x 832
        Jacobian, against 52 ms dense), built once."""
        if getattr(self, "_linsolve", None) is None:
            from .sparse import square_solver
            self._linsolve = square_solver(self.system.jacobian.sparsity_out(1), "qr")
        return self._linsolve

    def continuation(self, xA, max_steps: int = 4000, time_limit: float = 120.0):
        """Parameter continuation from a random mechanism to the target task.

        The mechanism x_A reaches its own poses exactly.  Its task is deformed into
        the target: every pose k >= 2 moves from ``Q_A,k P_1`` to the target's
        ``P_k`` along the normalised blend of the two unit dual quaternions, the
        first pose being the target's throughout.  The root is tracked with a
        secant predictor and a Newton corrector on the sparse Jacobian; the step
        grows when the corrector converges fast and halves when it fails.
        """
        if not self.square:
            return xA, np.full(1, np.inf)
        L, m = self.system.layout, self.system.m
        target = self.task.reshape(len(L.end_effectors), m, 8)
        Q = np.asarray(self.system.fk(xA)).reshape(8, len(L.end_effectors), m - 1)  # column i (m-1) + k
        start = target.copy()
        for i in range(len(L.end_effectors)):
            for k in range(1, m):
                start[i, k] = dq.dqmul(Q[:, i, k - 1], target[i, 0])
        solve_lin = self._sparse_solver()

        def correct(xp, t):
            # Newton with the Jacobian of the predicted point (chord steps)
            task = blend(start, target, t).ravel()
            r, J = self.system.jacobian(xp, task)
            last, it = np.inf, 0
            for it in range(4):
                xp = xp - np.asarray(solve_lin(J, r)).ravel()
                r = np.asarray(self.system.residual(xp, task)).ravel()
                e = float(np.max(np.abs(r)))
                if not np.isfinite(e) or (it > 0 and e > 0.5 * last):
                    break
                last = e
                if e < 1e-9:
                    return xp, it
            return None, it

        x, t = follow(np.array(xA, dtype=float), correct, step=1e-3, max_step=0.05, min_step=1e-9,
                      grow=1.5, fast=1, slow_grow=1.1, time_limit=time_limit, max_steps=max_steps)
        if t < 1.0:
            return x, np.full(1, np.inf)
        return x, self.r(x)

    def oriented(self, x0):
        """Orientation first: match every rotation (and the joint constraints) alone --
        underdetermined for long chains, and free of the flat region of the residual
        near 180-degree rotation errors -- then solve everything from there."""
        x, r = self.levenberg_marquardt(x0, weights=self.rotation_weights)
        if not np.all(np.isfinite(r)) or np.max(np.abs(r)) > 1e-8:
            return x, np.full(1, np.inf)
        return self.levenberg_marquardt(x)

    def ipopt(self, x):
        sol = self.nlp(x0=x, p=self.task, lbg=0, ubg=0) if self.square else self.nlp(x0=x, p=self.task)
        x = np.asarray(sol["x"]).ravel()
        return x, self.r(x)

    def polish(self, x, iterations: int = 6):
        """Newton on the square system (Gauss-Newton otherwise) to machine precision."""
        r, J = self.rj(x)
        sparse = self.square and len(x) > DENSE_LIMIT
        for _ in range(iterations):
            if np.max(np.abs(r)) <= 1e-14:
                break
            try:
                if sparse:
                    dx = -np.asarray(self._sparse_solver()(
                        self.system.jacobian(x, self.task)[1], r)).ravel()
                else:
                    dx = (np.linalg.solve(J, -r) if self.square
                          else np.linalg.lstsq(J, -r, rcond=None)[0])
            except np.linalg.LinAlgError:
                break
            xn = x + dx
            rn, Jn = self.rj(xn)
            if not np.max(np.abs(rn)) < np.max(np.abs(r)):
                break
            x, r, J = xn, rn, Jn
        return x, r, J

    def run(self, x0):
        """One start: (x, largest residual, Jacobian condition) or None if it failed."""
        found = self.run_all(x0)
        return found[0] if found else None

    def run_all(self, x0) -> list:
        """Every verified solution one start gives (several for ``staged``)."""
        with np.errstate(all="ignore"):
            try:
                if self.method == "staged":
                    candidates = self.staged(x0)
                else:
                    local = {"lm": self.levenberg_marquardt, "oriented": self.oriented,
                             "ipopt": self.ipopt, "continuation": self.continuation}[self.method]
                    candidates = [local(x0)]
            except (RuntimeError, np.linalg.LinAlgError, ValueError):
                return []
            out = [v for v in (self._verified(x, r) for x, r in candidates) if v is not None]
        return out

    def _verified(self, x, r):
        try:
            if not np.all(np.isfinite(r)) or np.max(np.abs(r)) > 1e-6:
                if self.square or np.max(np.abs(r)) > 1e3:
                    return None
            x, r, J = self.polish(x)
        except (RuntimeError, np.linalg.LinAlgError, ValueError):
            return None
        res = float(np.max(np.abs(r)))
        if not np.isfinite(res):
            return None
        if self.square:
            if res > SOLUTION_TOL:
                return None
            cond = float(np.linalg.cond(J))
            if not np.isfinite(cond) or cond > CONDITION_LIMIT:
                return None
        else:
            cond = None
        return x, res, cond


# -- the multistart ---------------------------------------------------------------------

_WORKER = {}


def _init_worker(system, task, method, seed, scale, graph=None):
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _WORKER.update(solver=LocalSolver(system, task, method, graph=graph), system=system,
                   seed=seed, scale=scale)


def _run_start(i):
    """Start ``i``: its solutions in normal form with their canonical keys, so the
    parent only compares keys (it shares the cores with the workers)."""
    w = _WORKER
    found = []
    for x, res, cond in w["solver"].run_all(initial_point(w["system"], w["seed"], i, w["scale"])):
        x = normal_form(w["system"], x)
        found.append((x, res, cond, canonical(w["system"], x)))
    return i, found


class _Collector:
    def __init__(self, system, scale, approximate):
        self.system, self.scale, self.approximate = system, scale, approximate
        self.found, self.keys = [], []
        self.done = self.converged = 0
        self.first_found_after = []

    def add(self, index, results):
        """The solutions of start ``index`` (none if it failed)."""
        self.done += 1
        if not results:
            return
        self.converged += 1
        for x, res, cond, key in results:
            self._merge(index, x, res, cond, key)

    def _merge(self, index, x, res, cond, key):
        for sol, k in zip(self.found, self.keys):
            if same_mechanism(k, key, self.scale):
                sol.hits += 1
                if index < sol.first_start:     # keep the description of the earliest start
                    sol.x, sol.residual, sol.jacobian_condition, sol.first_start = x, res, cond, index
                return
        self.found.append(Solution(x, res, cond, 1, index, self.approximate))
        self.keys.append(key)
        self.first_found_after.append(self.done)


def default_method(system) -> str:
    """``oriented`` up to DENSE_LIMIT unknowns, ``staged`` above, by measurement: on the
    Table 5 task (48 unknowns) ``oriented`` finds all 8 solutions about 240x faster; on
    the hand (832) it solves none of 5 tasks, ``staged`` 5 (benchmarks/results/hand.json)."""
    return "oriented" if system.layout.n_x <= DENSE_LIMIT else "staged"


def _warn(text: str) -> None:
    warnings.warn(TreesynthWarning(text), stacklevel=3)


def prepare(system, method: str = "oriented"):
    """(system to evaluate, CasADi graph) for a method: ``lm`` runs on the generated
    library, compiled once into :func:`~treesynth_cas.codegen.cache_dir` (and reused
    while its content hashes match; a damaged entry is rebuilt); without a usable C
    compiler or cache it falls back to the expanded SX graph, with a
    :class:`~treesynth_cas.files.TreesynthWarning`."""
    from .codegen import BuildError, cache_dir, generate, load
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    graph = system if hasattr(system.residual, "expand") and system.counts is not None else None
    if method == "ipopt" or getattr(system, "library", None) is not None:
        return system, graph
    where = cache_dir(system)
    why = None
    for force in (False, True):       # a cache entry that does not load is built again
        try:
            compiled = load(generate(system, where, force=force).directory)
            compiled.counts = system.counts
            return compiled, graph
        except (BuildError, OSError, ValueError) as err:
            why = str(err).strip().splitlines()[0][:300]
    _warn(f"cannot use compiled C in {where} ({why}); solving on CasADi's SX virtual machine "
          "instead, which evaluates residual and Jacobian about 19x slower on the Table 5 "
          "system (benchmarks/results/equations.json)")
    return system.expand(), graph


# a new distinct solution is written out (``checkpoint``) at most this often, so that a
# process killed outright loses at most this much of what it found
CHECKPOINT_SECONDS = 1.0


def solve(system, poses, starts: int = 256, time_limit: float = None,
          until_distinct: int = None, jobs: int = None, seed: int = 0, method: str = "auto",
          chunk: int = None, progress=None, checkpoint=None) -> Solutions:
    """Multistart solution of ``system`` for a task (a :class:`~treesynth_cas.task.Task`
    or poses per end-effector).

    Stops after ``starts`` starts, at ``time_limit`` seconds (also inside a start), once
    ``until_distinct`` distinct solutions are known, on SIGINT (KeyboardInterrupt) or
    SIGTERM, or when worker processes keep dying -- whichever comes first -- and returns
    what was found so far (``stopped`` says why; a start cut short does not count).
    ``converged`` counts the starts that gave at least one solution (``staged`` can give
    several).  ``progress(collector)`` is called as results arrive; ``checkpoint(
    solutions)`` with what is known whenever a new distinct solution appears (at most
    every CHECKPOINT_SECONDS).  With ``jobs`` = 1 the starts run in this process, one at
    a time; otherwise in chunks on worker processes, sized to take about
    :data:`~treesynth_cas.executors.CHUNK_SECONDS` each and of at most ``chunk`` starts
    (default 32, or 8 when waiting for ``until_distinct``).  Which starts run, and so
    what is found, depends only on (seed, start).
    """
    poses = getattr(poses, "poses", poses)
    method = default_method(system) if method == "auto" else method
    # at most 8 starts a chunk when waiting for ``until_distinct``: few run past the moment
    # enough are known (chunks are sized by time below that bound: executors.CHUNK_SECONDS)
    chunk = chunk or (8 if until_distinct else 32)
    system, graph = prepare(system, method)
    task = system.task_vector(poses)
    scale = BOX_FRACTION * task_scale(poses)
    jobs = jobs or os.cpu_count() or 1
    approximate = not system.square
    col = _Collector(system, scale, approximate)
    t0, c0 = time.perf_counter(), time.process_time()
    deadline = None if time_limit is None else time.monotonic() + time_limit
    state = {"stopped": "starts", "signal": None, "notes": [], "written": 0, "at": -np.inf}
    pool_cpu = []

    def result():
        return Solutions(system, sorted(col.found, key=lambda s: (s.offset(system), s.first_start)),
                         col.done, col.converged, time.perf_counter() - t0,
                         time.process_time() - c0 + sum(pool_cpu), method, state["stopped"],
                         approximate, list(col.first_found_after), list(state["notes"]),
                         state["signal"], poses)

    def event(text):
        state["notes"].append(text)
        _warn(text)

    init = (system, task, method, seed, scale, graph)
    if jobs == 1:
        runner = executors.Serial(_run_start, range(starts), _init_worker, init)
    else:
        runner = executors.ProcessPool(_run_start, range(starts), jobs, deadline, _init_worker,
                                       init, event, max_chunk=chunk)

    def take(results):
        for i, res in results:
            col.add(i, res)
        if progress:
            progress(col)

    with interrupt.watching(deadline):
        try:
            for results in runner:
                take(results)
                if checkpoint and len(col.found) > state["written"] and \
                        time.perf_counter() - state["at"] >= CHECKPOINT_SECONDS:
                    state["written"], state["at"] = len(col.found), time.perf_counter()
                    state["stopped"] = "running"
                    checkpoint(result())
                    state["stopped"] = "starts"
                if until_distinct is not None and len(col.found) >= until_distinct:
                    state["stopped"] = "distinct"
                    break
        except KeyboardInterrupt as err:
            state["stopped"], state["signal"] = "interrupted", getattr(err, "signum", None)
            try:
                with interrupt.deferred():      # what the running starts finished
                    for results in runner.drain():
                        take(results)
            except KeyboardInterrupt:
                pass
        except interrupt.TimeUp:
            state["stopped"] = "time limit"
        except executors.WorkersDied as err:
            state["stopped"] = "workers died"
            state["notes"].append(str(err))
        except Exception:
            # the KeyboardInterrupt may surface as another error where it struck inside
            # a C extension (numpy's __array__ on a CasADi DM gives SystemError)
            if interrupt.requested() is None:
                raise
            state["stopped"], state["signal"] = "interrupted", interrupt.requested()
        finally:
            try:
                runner.close()
            except KeyboardInterrupt:
                pass
            pool_cpu.append(runner.cpu)
        if state["stopped"] == "starts" and deadline is not None and time.monotonic() >= deadline:
            state["stopped"] = "time limit"      # the pool stops itself at the deadline
    return result()


def verify(system, poses: dict, x) -> dict:
    """Residual per end-effector and position, constraints, and isolation of one x."""
    task = system.task_vector(poses)
    r, J = system.jacobian(x, task)
    r = np.asarray(r).ravel()
    L = system.layout
    per = {}
    row = 0
    for ee, nrow in zip(L.end_effectors, L.rows_per_position):
        for k in range(2, system.m + 1):
            per[(ee, k)] = float(np.max(np.abs(r[row:row + nrow])))
            row += nrow
    constraints = float(np.max(np.abs(r[row:]))) if row < len(r) else 0.0
    cond = float(np.linalg.cond(np.asarray(J.full()))) if system.square else None
    return {"per_position": per, "constraints": constraints, "residual": float(np.max(np.abs(r))),
            "jacobian_condition": cond,
            "verified": bool(np.max(np.abs(r)) <= SOLUTION_TOL and
                             (cond is None or (math.isfinite(cond) and cond <= CONDITION_LIMIT)))}
