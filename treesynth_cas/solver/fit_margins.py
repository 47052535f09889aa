"""The singularity margin as rows of the fit (issue 30: ``--min-sigma`` and ``--optimize
sigma`` inside the synthesis above m, not a filter after it).

The measure is the one :func:`~treesynth_cas.criteria.jacobian_singular_values` judges
designs by: per end-effector, the smallest singular value of its screw Jacobian, the
columns its joints' twists taken at the end-effector's origin (as pinocchio's
LOCAL_WORLD_ALIGNED Jacobian), moments over the task's size.  Here the columns are the
derivatives of the end-effector's frame ``E = Q_k P_1`` with respect to the joint values
at a sample of the motion -- the angular part ``w = 2 (dr/dtheta) r*``, the linear part
the velocity of E's origin ``dt/dtheta`` over the size -- which are those twists.

A singular value is not smooth in the design, but the condition ``sigma_min(J) >= t`` is:
it holds exactly when ``J^T J - t^2 I`` is positive semidefinite, that is when it is
``L L^T`` for some lower-triangular L.  Each constrained point of the motion adds L's
entries as unknowns and the lower triangle of ``J^T J - t^2 I - L L^T = 0`` as rows, with
t one more unknown: bounded below by ``--min-sigma``, or maximised under the error budget
of ``--tolerance`` (``--optimize sigma``).

Not every point of the motion is a row: each end-effector has ``SLOTS`` points, each
anywhere on the motion (its joint values a combination of the positions' values, the
coefficients parameters of the program, so that it is built once).  The fit puts them
where the motion's margin is smallest -- the motion sampled 16 times a step, the lowest
local minima -- solves, samples again, and moves them, a few rounds (an active set over
the motion).  Written as rows at every position and every step's middle instead, the
program took 13 s to build and 12-25 s a solve on RR-(RR,R,R) at 12 positions (42-95 s a
solve with each Jacobian a called Function in MX), against under a second for the
plain fit.
"""

from __future__ import annotations

import math

import numpy as np

SIGMA_MARGIN = 1e-2  # the rows ask this much more than --min-sigma (relative)
SLOTS = 4            # constrained points of the motion an end-effector (the module's docstring)
SAMPLES = 16         # a step, where the points are looked for (as the judge samples)


def task_pose(task, m: int, i: int, k: int = 1) -> list:
    """End-effector ``i``'s pose at position ``k`` (1..m) in the task vector (SX or
    numbers; the layout's order: each end-effector's m poses, 8 numbers each)."""
    at = 8 * (m * i + k - 1)
    return [task[at + c] for c in range(8)]


def path_tracks(system, tracks: list) -> list:
    """Per end-effector, the numbers (into :func:`~.fit.value_tracks`' list) of the joint
    values on its path, root first."""
    by_joint = {}
    for n, (joint, _, _, _) in enumerate(tracks):
        by_joint.setdefault(joint, []).append(n)
    return [[n for j in ee.joints for n in by_joint.get(j.name, [])]
            for ee in system.topology.end_effectors]


def slot_values(tracks: list, z, C):
    """The joint values (a column, one entry a track, unit frame) at a point of the
    motion whose values are ``C`` (m - 1 coefficients) times the values at positions
    2..m (position 1's are 0)."""
    import casadi as ca
    return ca.vertcat(*[ca.dot(C, z[[int(i) for i in idx]]) for _, _, _, idx in tracks])


def coefficients(point: float, m: int) -> np.ndarray:
    """The coefficients (:func:`slot_values`) of the motion at ``point`` (1..m; between
    two positions, their values interpolated linearly, as the motion is)."""
    C = np.zeros(m - 1)
    k = min(int(math.floor(point)), m - 1)
    a = point - k
    if k >= 2:
        C[k - 2] += 1 - a
    if a > 0:
        C[k - 1] += a
    return C


def motion_margins(funcs: list, tracks: list, z: np.ndarray, task, size: float,
                   m: int) -> tuple:
    """(points, per end-effector the smallest singular value at each): the motion from
    position 1 to m sampled ``SAMPLES`` times a step, in the unit frame."""
    points = np.linspace(1.0, m, SAMPLES * (m - 1) + 1)
    V = np.array([np.concatenate(([0.0], z[idx])) for _, _, _, idx in tracks])  # 1..m
    values = np.array([np.interp(points, np.arange(1, m + 1), v) for v in V]).T
    out = []
    for F in funcs:
        Fm = F.map(len(points))
        J = np.asarray(Fm(np.tile(z[:, None], (1, len(points))), values.T,
                          np.tile(np.asarray(task)[:, None], (1, len(points))),
                          np.full((1, len(points)), size)))
        k = J.shape[1] // len(points)
        J = J.reshape(J.shape[0], len(points), k).transpose(1, 0, 2)
        out.append(np.linalg.svd(J, compute_uv=False)[:, -1])
    return points, out


def lowest_points(points: np.ndarray, sigma: np.ndarray, count: int) -> list:
    """The ``count`` points of the lowest local minima of ``sigma`` (the lowest samples
    where it has fewer), lowest first."""
    interior = np.r_[True, sigma[1:] <= sigma[:-1]] & np.r_[sigma[:-1] <= sigma[1:], True]
    by = np.argsort(sigma, kind="stable")
    order = np.concatenate((by[interior[by]], by[~interior[by]]))
    return [float(points[i]) for i in order[:count]]


def tip_jacobians(sx, tracks: list, lengths: np.ndarray) -> list:
    """Per end-effector, a Function ``(z, w, task, size) -> J``: its screw Jacobian
    (6 x its path's values) in the unit frame with the structure of ``z`` and the
    joint values ``w`` (one a track, unit frame)."""
    import casadi as ca
    from .. import dualquat as dq
    L = sx.layout
    m = L.m
    z = ca.SX.sym("z", L.n_x)
    task = ca.SX.sym("task", L.n_task)
    size = ca.SX.sym("size")
    w = ca.SX.sym("w", len(tracks))
    D = ca.DM(lengths.astype(float))
    x = z * (1 + (size - 1) * D)
    # the structure of z, position 2 at w and every other position at rest: the motion's
    # Jacobian at a sample is the derivative in w there
    xw = ca.SX.zeros(L.n_x)
    xw[:L.n_structural] = x[:L.n_structural]
    for n, (_, _, angle, idx) in enumerate(tracks):
        xw[int(idx[0])] = w[n] * (1 if angle else size)
    Q = sx.fk(xw)
    out = []
    for i, on_path in enumerate(path_tracks(sx, tracks)):
        P1 = task_pose(task, m, i)
        E = dq.dqmul([Q[c, i * (m - 1)] for c in range(8)], P1)
        r = ca.vertcat(*E[:4])
        t = ca.vertcat(*dq.translation(E))
        wsel = ca.vertcat(*[w[n] for n in on_path])
        dr, dt = ca.jacobian(r, wsel), ca.jacobian(t, wsel)
        cols = []
        for c in range(len(on_path)):
            om = dq.qmul([2 * dr[a, c] for a in range(4)], dq.qconj([r[a] for a in range(4)]))
            # a slide's value is over the task's size in the unit frame: its column is
            # then its direction, as the judge has it
            cols.append(ca.vertcat(om[1], om[2], om[3], dt[:, c] / size))
        out.append(ca.Function(f"tip_jacobian_{i}", [z, w, task, size], [ca.horzcat(*cols)]))
    return out


def _lower(k: int) -> list:
    """The entries of a k x k lower triangle, in CasADi's order (column by column)."""
    return [(a, b) for b in range(k) for a in range(b, k)]


def psd_rows(Js: list, t) -> tuple:
    """(the unknowns of every sample's L, the rows of ``J^T J - t^2 I - L L^T`` (lower
    triangles), SX) for the Jacobians ``Js`` (a flat list)."""
    import casadi as ca
    unknowns, rows = [], []
    for n, J in enumerate(Js):
        k = J.shape[1]
        lower = _lower(k)
        Lv = ca.SX.sym(f"L{n}", len(lower))
        Lm = ca.SX(ca.Sparsity.lower(k), Lv)
        M = ca.mtimes(J.T, J) - t ** 2 * ca.SX.eye(k) - ca.mtimes(Lm, Lm.T)
        unknowns.append(Lv)
        rows += [M[a, b] for a, b in lower]
    return ca.vertcat(*unknowns), ca.vertcat(*rows)


def psd_start(JtJ: list, t: float) -> np.ndarray:
    """L's entries for each ``J^T J`` at margin ``t``: the Cholesky factor of
    ``J^T J - t^2 I`` with its eigenvalues below 1e-8 raised there (where the start
    does not yet keep the margin, the nearest factor)."""
    out = []
    for A in JtJ:
        k = A.shape[0]
        lam, V = np.linalg.eigh(A - t * t * np.eye(k))
        C = np.linalg.cholesky((V * np.maximum(lam, 1e-8)) @ V.T)
        out.append(np.array([C[a, b] for a, b in _lower(k)]))
    return np.concatenate(out) if out else np.zeros(0)


class MarginRows:
    """The fit program's singularity margin (:class:`~.fit.FitProgram` with ``sigma``):
    its rows, its unknowns past the design's, and the motion's margin sampled."""

    def _margin_rows(self, sx, z, p, f, g, task, size, c) -> tuple:
        """``--min-sigma`` / ``--optimize sigma``: the margin t and the factor L of each
        end-effector's ``SLOTS`` points of the motion as unknowns after z, the rows
        ``J^T J - t^2 I - L L^T = 0`` after the error, the points' coefficients as
        parameters after the others (:mod:`.fit_margins`)."""
        import casadi as ca
        m = self.layout.m
        self.margin_funcs = funcs = tip_jacobians(sx, self.tracks, self.lengths)
        C = ca.SX.sym("C", len(funcs) * SLOTS * (m - 1))
        Js = []
        for i, F in enumerate(funcs):
            for n in range(SLOTS):
                at = (i * SLOTS + n) * (m - 1)
                Js.append(F(z, slot_values(self.tracks, z, C[at:at + m - 1]), task, size))
        t = ca.SX.sym("t")
        factors, rows = psd_rows(Js, t)
        self.n_factors, self.n_psd = factors.numel(), rows.numel()
        self.jtj = ca.Function("jtj", [z, task, size, C], [ca.mtimes(J.T, J) for J in Js])
        return ca.vertcat(z, factors, t), ca.vertcat(p, C), f - c * t, ca.vertcat(g, rows)

    def _margin_start(self, z0, lbx, ubx, lbg, ubg, task, size, p, conditions, points) -> tuple:
        """The sigma program's unknowns, rows and parameters past the design's: each
        point's factor started at the Cholesky factor where the start is
        (:func:`.fit_margins.psd_start`), the margin at ``--min-sigma`` (or half the
        start's smallest), bounded below by ``--min-sigma`` (or 0)."""
        if points is None:
            points = self.lowest_points(z0, task, size)
        C = self.slot_coefficients(points)
        JtJ = [np.asarray(A) for A in self.jtj(z0, task, size, C)]
        least = math.sqrt(max(min(np.linalg.eigvalsh(A)[0] for A in JtJ), 0.0))
        # a hair above --min-sigma: the rows hold sampled points, the judge refines between
        # them (on 8 grasps, 3 of the misses were short by 1e-6 to 5e-3 of the margin)
        lo = conditions.min_sigma * (1 + SIGMA_MARGIN) if conditions is not None and \
            conditions.min_sigma else 0.0
        # a round asks what its trust region can reach: at most twice the start's margin
        # at its points (a quarter of the target at least); held at the whole target, 8x
        # the error fit's margin was met on 1 of 8 grasps, every round infeasible
        lo = min(lo, max(2 * least, 0.25 * lo))
        t0 = max(lo, 0.5 * least)
        z0 = np.concatenate((z0, psd_start(JtJ, t0), [t0]))
        lbx = np.concatenate((lbx, np.full(self.n_factors, -np.inf), [lo]))
        ubx = np.concatenate((ubx, np.full(self.n_factors + 1, np.inf)))
        lbg = np.concatenate((lbg, np.zeros(self.n_psd)))
        ubg = np.concatenate((ubg, np.zeros(self.n_psd)))
        return z0, lbx, ubx, lbg, ubg, np.concatenate((p, C))

    def slot_coefficients(self, points: list) -> np.ndarray:
        """The program's parameters for ``points`` (per end-effector, ``SLOTS`` of them)."""
        m = self.layout.m
        return np.concatenate([coefficients(k, m) for per in points for k in per])

    def motion_margins(self, z, task, size: float) -> tuple:
        """(points, per end-effector its smallest singular value at each) along the
        motion of ``z`` (unit frame): :func:`.fit_margins.motion_margins`."""
        return motion_margins(self.margin_funcs, self.tracks, np.asarray(z, dtype=float),
                              task, size, self.layout.m)

    def lowest_points(self, z, task, size: float) -> list:
        """Per end-effector, the ``SLOTS`` points of the motion where its margin is lowest."""
        points, sig = self.motion_margins(z, task, size)
        return [lowest_points(points, v, SLOTS) for v in sig]

    def margin(self, x, task, size: float) -> float:
        """The smallest singular value along the motion of ``x`` (task units), sampled
        as the points are looked for."""
        z = np.asarray(x, dtype=float) / np.where(self.lengths, size, 1.0)
        return float(min(v.min() for v in self.motion_margins(z, task, size)[1]))
