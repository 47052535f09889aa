"""Approximate synthesis: more positions than the topology's m (issue 30).

The design rows (Eq. 35) cannot all vanish; the rows after them -- every joint's
``|s|^2 = 1`` and ``s.s0 = 0``, the design constraints, the gauge rows -- must: a fit
that trades them against the poses writes axes that are no lines (the least squares of
every row alike had shrunk every direction to s = 0 on a 33-frame grasp).  So they are
constraints here, not rows to minimise:

* the local methods run with those rows weighted by :data:`HARD_WEIGHT` (a penalty: their
  end point is near the lines' manifold);
* :func:`constrained_polish` then solves ``min |r_design|^2`` subject to ``r_hard = 0``
  by Gauss-Newton steps on the KKT system (damped, with the constraints met to rounding),
  and a point counts only where the hard rows vanish (:func:`~.verify.verified`).

:func:`pose_errors` says how far a design is from each pose: position (task units and %
of the task's size) and orientation (degrees), per end-effector.
"""

from __future__ import annotations

import math

import numpy as np

HARD_WEIGHT = 1e3       # the lines' and constraints' rows, against the design rows' 1
HARD_TOL = 1e-10        # a line is a line, a constraint holds: those rows at most this


def least_squares(problem) -> bool:
    return problem.least_squares


def design_weights(problem) -> np.ndarray:
    """Each row's weight in the least-squares objective: 1 on the design rows (a mixed
    task's rate rows in its own time unit, :attr:`~.problem.Problem.rate_weights`), 0 on the
    rows that must hold (the lines', the constraints')."""
    def build():
        soft = problem.system.layout.design_rows()
        w = np.ones(len(soft)) if problem.rate_weights is None else \
            np.array(problem.rate_weights, dtype=float)
        w[~soft] = 0.0
        return w
    return problem.memo("design_weights", build)


def hard_weights(problem) -> np.ndarray:
    """Row weights for a least-squares problem's local methods: the design rows' own
    (:func:`design_weights`), HARD_WEIGHT on the rest."""
    def build():
        w = design_weights(problem)
        return np.where(w > 0, w, HARD_WEIGHT)
    return problem.memo("hard_weights", build)


def _split(problem, r, J=None):
    """(the design rows weighted, the hard rows) of r, and of J where given."""
    w = design_weights(problem)
    soft = w > 0
    rd, rh = r[soft] * w[soft], r[~soft]
    if J is None:
        return rd, rh
    return rd, rh, J[soft] * w[soft][:, None], J[~soft]


def design_cost(problem, r) -> float:
    """The least-squares objective at residual r: the design rows' weighted squares."""
    rd, _ = _split(problem, r)
    return float(rd @ rd)


def _dense_rj(problem, x):
    if problem.dense:
        return problem.rj(x)
    r, J = problem.sparse_jacobian(x)
    return np.asarray(r).ravel(), np.asarray(J.full())


def constrained_polish(problem, x, iterations: int = 40):
    """(x, r, J): ``min |r_design|^2`` subject to ``r_hard = 0`` from ``x``, by damped
    Gauss-Newton steps on the KKT system.  A step is taken when it lowers the hard rows'
    largest value, or keeps them at rounding and lowers the design rows' sum of squares."""
    r, J = _dense_rj(problem, x)
    n = len(x)
    mu = 1e-9

    def merit(r):
        rd, rh = _split(problem, r)
        return float(rd @ rd), float(np.max(np.abs(rh), initial=0.0))

    cost, hard = merit(r)
    for _ in range(iterations):
        rd, rh, Jd, Jh = _split(problem, r, J)
        A = Jd.T @ Jd
        K = np.block([[A + mu * (1.0 + np.max(np.diag(A), initial=0.0)) * np.eye(n), Jh.T],
                      [Jh, np.zeros((len(Jh), len(Jh)))]])
        rhs = -np.concatenate((Jd.T @ rd, rh))
        try:
            step = np.linalg.lstsq(K, rhs, rcond=None)[0][:n]
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(step)):
            break
        y = x + step
        ry, Jy = _dense_rj(problem, y)
        c2, h2 = merit(ry)
        # off the lines' manifold: towards it; on it: down the design rows, staying on it
        better = (hard > HARD_TOL and h2 < hard) or (h2 <= HARD_TOL and c2 < cost)
        if np.all(np.isfinite(ry)) and better:
            done = cost - c2 <= 1e-15 * max(cost, 1e-30) and h2 <= HARD_TOL
            x, r, J, cost, hard, mu = y, ry, Jy, c2, h2, max(mu / 10, 1e-15)
            if done or np.max(np.abs(step)) <= 1e-15 * (1 + np.max(np.abs(x))):
                break
        else:
            mu *= 100
            if mu > 1e6:
                break
    # the last bits onto the manifold
    return onto_hard_rows(problem, x, r, J, 3)


def onto_hard_rows(problem, x, r=None, J=None, iterations: int = 4):
    """(x, r, J): minimum-norm Newton steps on the hard rows alone, each taken while it
    lowers their largest value, until they are at rounding (1e-14)."""
    if r is None:
        r, J = _dense_rj(problem, x)
    hard = hard_residual(problem, r)
    for _ in range(iterations):
        if not hard > 1e-14:
            break
        _, rh, _, Jh = _split(problem, r, J)
        step = np.linalg.lstsq(Jh, -rh, rcond=None)[0]
        ry, Jy = _dense_rj(problem, x + step)
        h2 = hard_residual(problem, ry)
        if not (np.all(np.isfinite(ry)) and h2 < hard):
            break
        x, r, J, hard = x + step, ry, Jy, h2
    return x, r, J


def hard_residual(problem, r) -> float:
    """The largest of the rows that must hold (the lines', the constraints')."""
    return float(np.max(np.abs(_split(problem, r)[1]), initial=0.0))


def pose_errors(system, x, poses: dict) -> dict:
    """Per end-effector and over all: the RMS and worst position error (task units, and %
    of the task's size) and orientation error (degrees) of the poses the design reaches,
    ``Q_k P_1`` (Eq. 27: its relative displacements from position 1, where the fit is
    exact by construction), against the task's poses 2..m."""
    from .. import dualquat as dq
    from ..task import task_size
    Q = np.asarray(system.fk(x))
    m, size = system.m, task_size(poses)
    out, allpos, allrot = {}, [], []
    for i, ee in enumerate(system.layout.end_effectors):
        P1 = poses[ee][0]
        pos, rot = [], []
        for k in range(m - 1):
            got = np.array(dq.dqmul(Q[:, i * (m - 1) + k], P1))
            want = np.asarray(poses[ee][k + 1], dtype=float)
            pos.append(float(np.linalg.norm(np.asarray(dq.translation(got)) -
                                            np.asarray(dq.translation(want)))))
            e = dq.qmul(got[:4], (want[0], -want[1], -want[2], -want[3]))   # their difference
            rot.append(math.degrees(2 * math.atan2(math.sqrt(e[1] ** 2 + e[2] ** 2 + e[3] ** 2),
                                                   abs(e[0]))))
        allpos += pos
        allrot += rot
        out[ee] = _stats(pos, rot, size)
    out["all"] = _stats(allpos, allrot, size)
    return out


def rate_errors(system, x, poses: dict, rates) -> dict:
    """A mixed task's design in the least-squares sense: how far each tip's frame velocity
    (and classical acceleration) is from the task's, at each position that gives one, the
    design's own tip there (the pose it reaches): the worst angular and linear differences,
    per end-effector and over all (per the task's time unit, and its square)."""
    from .. import dualquat as dq
    from ..equations.rates import path_rate_functions
    from ..twists import frame_acceleration, frame_velocity
    L, m = system.layout, system.m
    x = np.asarray(x, dtype=float)
    Q = np.asarray(system.fk(x))
    qd, qdd = system.rate_columns(x)
    u = x[:L.n_structural]
    out, worst = {}, {}
    for i, (ee, (u_index, q_rows, fns)) in enumerate(zip(L.end_effectors,
                                                         path_rate_functions(system))):
        mine = {}
        for k in L.velocity_positions:
            q = L.values_at(x, k)
            tip = poses[ee][0] if k == 1 else dq.dqmul(Q[:, i * (m - 1) + k - 2], poses[ee][0])
            p = np.asarray(dq.translation(tip), dtype=float)
            args = (u[u_index], q[q_rows], qd[k][q_rows])
            xi = np.asarray(fns.twist(*args)).ravel()
            w, v = frame_velocity(xi, p)
            want = np.asarray(rates.velocities[ee][k], dtype=float)
            got = {"angular_velocity_worst": float(np.linalg.norm(w - want[:3])),
                   "linear_velocity_worst": float(np.linalg.norm(v - want[3:]))}
            if k in qdd:
                dxi = np.asarray(fns.dtwist(*args, qdd[k][q_rows])).ravel()
                al, a = frame_acceleration(xi, dxi, p)
                want = np.asarray(rates.accelerations[ee][k], dtype=float)
                got.update({"angular_acceleration_worst": float(np.linalg.norm(al - want[:3])),
                            "linear_acceleration_worst": float(np.linalg.norm(a - want[3:]))})
            for key, val in got.items():
                mine[key] = max(mine.get(key, 0.0), val)
                worst[key] = max(worst.get(key, 0.0), val)
        out[ee] = mine
    out["all"] = worst
    return out


def _stats(pos, rot, size) -> dict:
    rms = math.sqrt(sum(p * p for p in pos) / len(pos)) if pos else 0.0
    return {"position_rms": rms, "position_worst": max(pos, default=0.0),
            "position_rms_percent": 100 * rms / size,
            "orientation_rms_degrees": math.sqrt(sum(r * r for r in rot) / len(rot)) if rot else 0.0,
            "orientation_worst_degrees": max(rot, default=0.0)}


# -- starts from exact solutions of m-position subsets -------------------------------------

def spread_frames(M: int, m: int) -> list:
    """m of M frames (0-based) spread over the motion, the first among them: position 1 is
    the reference every joint value is counted from."""
    return sorted({int(round(v)) for v in np.linspace(0, M - 1, m)})


def lift(sub_system, x_sub, system, frames: list) -> np.ndarray:
    """x of ``system`` (all M frames) from a root of ``sub_system`` (the ``frames``): the
    same structure, each joint's values at the frames its own, in between interpolated
    by the frame's index -- angles on the shortest turn from one of those frames to the
    next, slides linearly."""
    from ..joints import JOINTS
    from ..motion import shortest_turn
    S, L = sub_system.layout, system.layout
    x = np.zeros(L.n_x)
    x[:L.n_structural] = x_sub[:S.n_structural]
    M = system.m
    for b in L.blocks:
        angles = set(JOINTS[b.type].model.angles)
        for i in range(b.per_position):
            at = [0.0] + list(np.asarray(x_sub)[S.value_track(b.joint, i)])
            if i in angles:
                for k in range(1, len(at)):
                    at[k] = at[k - 1] + shortest_turn(at[k] - at[k - 1])
            track = np.interp(np.arange(M), frames, at)
            x[L.value_track(b.joint, i)] = track[1:]
    return x


def from_subsets(system, sub_system, poses: dict, starts: int = 64, jobs: int = 1,
                 seed: int = 0, known=()) -> tuple:
    """(designs, note, signal): the exact roots of ``sub_system`` (the topology at its m) for
    m frames spread over the motion (:func:`spread_frames`), each lifted to every frame
    (:func:`lift`), its joint values fitted with the structure held, then everything
    fitted with every line kept a line (:func:`constrained_polish`); each a
    :class:`~.solutions.Solution` (approximate) not already among ``known`` (canonical
    keys).  A consistent dense task's mechanism is found so wherever its subset's exact
    synthesis finds it, as random starts in the full least squares did not
    (benchmarks/results/approximate.json).  A signal stops it with what it has fitted
    (``signal``: the signal's number, else None)."""
    from .. import interrupt
    from ..task import task_scale
    from .identity import canonical
    from .multistart import solve
    from .problem import Problem, prepare
    frames = spread_frames(system.m, sub_system.m)
    sub_poses = {ee: [ps[f] for f in frames] for ee, ps in poses.items()}
    roots = solve(sub_system, sub_poses, starts=starts, jobs=jobs, seed=seed, combine=True)
    full, graph = prepare(system)
    problem = Problem(full, full.task_vector(poses), graph)
    free = np.array([p > 0 for p in full.layout.x_position], dtype=float)
    scale = task_scale(poses)
    keys = [canonical(full, s.x) for s in known]
    out, signum = [], roots.signal if roots.stopped == "interrupted" else None
    with interrupt.watching():
        try:
            for n, root in enumerate([] if signum else roots.solutions):
                interrupt.check()
                _fit_root(roots, root, n, full, frames, problem, free, scale, keys, out)
        except KeyboardInterrupt as err:        # what was fitted is kept
            signum = getattr(err, "signum", None) or 2
    note = (f"{len(out)} design(s) from the {len(roots)} exact solution(s) of the frames "
            f"{', '.join(str(f + 1) for f in frames)} (each lifted to every frame and fitted)"
            + ("; interrupted" if signum else ""))
    return out, note, signum


def _fit_root(roots, root, n, full, frames, problem, free, scale, keys, out) -> None:
    """Root ``n`` of the subset lifted and fitted; appended to ``out`` where it is a design
    not yet among ``keys``."""
    from .identity import canonical, same_mechanism
    from .lm import MAX_ITER
    from .solutions import Solution
    from .verify import verified
    x = lift(roots.system, root.x, full, frames)
    if problem.clm is not None:
        _, x, _ = problem.clm(problem.task, x, MAX_ITER, 1e-12, hard_weights(problem), 0.0, free)
    got = verified(problem, x, problem.r(x))
    if got is None:
        return
    y, res, _ = got
    key = canonical(full, y)
    if any(same_mechanism(key, k, scale) for k in keys):
        return
    keys.append(key)
    out.append(Solution(y, res, None, hits=0, first_start=n, approximate=True))
