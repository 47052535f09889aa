"""The ``fit`` method's Ipopt program (issue 30): one per system, its parameters the task.

Each start is a constrained nonlinear least squares solved by Ipopt (the casadi wheel
carries it) on the expanded SX graph, with its exact Hessian:

    minimise    1/2 |W r_design(D z)|^2                          (Eq. 35's rows)
    subject to  r_hard(D z) = 0                 every line a line, every constraint held
                lo_j <= theta_kj <= hi_j        ``--joint-range`` (from position 1)
                |theta_kj - theta_(k-1)j| <= s  ``--max-step`` (theta_1j = 0)

in a frame where the task has unit size: ``x = D z`` with D the task's size on every
length (moments, pitches, spherical centres, the constraints' points, slides), W
``1/size`` on the translational design rows, so that a degree and a millimetre weigh
alike whatever the task's units (on a 33-frame human grasp in cm, 6 of 6 random starts
reached 0.023-0.027 cm RMS within 300 iterations in this frame against 3 of 4 at
0.04-0.08 cm after 500 in the task's own; docs/approximate.md).  A start begins with
every joint at rest (its values at position 1, where they are counted from): a motion
that is continuous from the first frame, on one assembly branch, which the step bound
keeps.

The end point is moved onto the hard rows to rounding (minimum-norm Newton steps, a
move of order Ipopt's constraint tolerance), then polished by the constrained
Gauss-Newton where that keeps the bounds, and verified as every least-squares design is
(:func:`~.verify.verified`).  ``--min-sigma`` and ``--optimize sigma`` add the
singularity margin's rows (:mod:`.fit_margins`), ``--link-radius`` the capsules'
clearance rows (:mod:`.fit_clearance`, revolute trees), in a second program from the
error fit's end, in rounds (:mod:`.fit_rounds`), as ``--link-length`` and ``--optimize
size`` add rows and an objective on the bodies' normals; each design is then judged
(:func:`~treesynth_cas.conditions.judge`), which reports the margin reached on every
condition.
"""

from __future__ import annotations

import math

import numpy as np

from ..joints import JOINTS
from .fit_clearance import ClearanceRows
from .fit_margins import MarginRows, task_pose

ITERATIONS = 300            # Ipopt iterations a start (see the module's docstring)
MARGIN = 1e-7               # rad (or task size): the bounds given to Ipopt are this inside
# below m: every line within this many times the task's reach (its farthest point from the
# base) of the base -- a family's objective can run off to lines at infinity (--optimize
# travel on a 2-position RR-(RR,R,R) task wrote links of 4e5 task sizes without it)
REACH = 3.0
MOMENTS = {"s0", "s0_2", "p"}    # the structural unknowns bounded by it (moments, points)
LENGTHS = {"s0", "s0_2", "pitch", "p"}      # structural unknowns measured in length


def length_columns(layout) -> np.ndarray:
    """True for each unknown of x measured in length: the scale D of the unit frame."""
    out = np.zeros(layout.n_x, dtype=bool)
    for b in layout.blocks:
        for name, start, size in b.structural:
            if name in LENGTHS:
                out[start:start + size] = True
        angles = set(JOINTS[b.type].model.angles)
        for i in range(b.per_position):
            if i not in angles:
                out[layout.value_track(b.joint, i)] = True
    for _, start, size in layout.aux:
        out[start:start + size] = True
    return out


def moment_columns(layout) -> np.ndarray:
    """True for each structural unknown of x that places a line or a point (``MOMENTS``):
    what the fit bounds by ``REACH`` below m."""
    out = np.zeros(layout.n_x, dtype=bool)
    for b in layout.blocks:
        for name, start, size in b.structural:
            out[start:start + size] = name in MOMENTS
    return out


def value_tracks(layout) -> list:
    """(joint, value index, is an angle, indices in x at k = 2..m) of every joint value."""
    out = []
    for b in layout.blocks:
        angles = set(JOINTS[b.type].model.angles)
        for i in range(b.per_position):
            out.append((b.joint, i, i in angles,
                        np.arange(layout.n_x)[layout.value_track(b.joint, i)]))
    return out


def translational_rows(layout) -> np.ndarray:
    """True for each design row that reads a translation (weighted 1/size)."""
    out = []
    for i in range(len(layout.rows_per_position)):
        out += [not rot for rot in layout.rotational(i)] * (layout.m - 1)
    return np.array(out, dtype=bool)


def position_error(sx, x, task, size):
    """The mean over the end-effectors' positions 2..m of the squared distance between
    ``Q_k P_1``'s origin and ``P_k``'s, over the size squared (SX; the positions' RMS
    error as :func:`~.approximate.pose_errors` gives it, squared, over the size's)."""
    import casadi as ca
    from .. import dualquat as dq
    L = sx.layout
    m, Q = L.m, sx.fk(x)
    total, count = 0, 0
    for i in range(len(L.end_effectors)):
        P1 = task_pose(task, m, i)
        for k in range(2, m + 1):
            E = dq.dqmul([Q[c, i * (m - 1) + k - 2] for c in range(8)], P1)
            Pk = task_pose(task, m, i, k)
            d = ca.vertcat(*dq.translation(E)) - ca.vertcat(*dq.translation(Pk))
            total, count = total + ca.sumsqr(d), count + 1
    return total / (count * size ** 2)


class NoGraph(Exception):
    """The fit was asked of a system without its CasADi graph (a library loaded from the
    cache): a fault of the caller, not a start that failed."""


class FitProgram(MarginRows, ClearanceRows):
    """The Ipopt program of one system, built once per problem (5-6 s of CasADi's SX
    Hessian for 3R-(3R,3R,3R) at 33 positions); its parameters are the task and its size,
    so that every start and every task of that system reuse it.  ``sigma`` adds the
    rows of :mod:`.fit_margins`; ``clearance``, ``link_lengths`` and ``least_size`` (the
    ``--optimize size`` objective) the bodies' feet and their rows of
    :mod:`.fit_clearance`."""

    def __init__(self, system, sigma: bool = False, budget: bool = False,
                 clearance: bool = False, link_lengths: bool = False,
                 least_size: bool = False, exact: bool = False):
        import casadi as ca
        if not hasattr(system.residual, "expand"):
            raise NoGraph(f"the fit of {system.topology} needs its CasADi graph (compile it; "
                          "a system loaded from the cache has none)")
        sx = system.expand()
        L = sx.layout
        self.layout, self.n, self.topology = L, L.n_x, system.topology
        self.lengths = length_columns(L)
        self.moments = moment_columns(L)
        self.reach = None       # below m: REACH x the task's (set by the caller, per task)
        self.tracks = value_tracks(L)
        nd = L.n_design
        z = ca.SX.sym("z", L.n_x)
        task = ca.SX.sym("task", L.n_task)
        size = ca.SX.sym("size")
        weight = ca.SX.sym("weight", nd)        # each design row's (the continuation's frames)
        D = ca.DM(self.lengths.astype(float))
        x = z * (1 + (size - 1) * D)
        r = sx.residual(x, task)
        self.translational = translational_rows(L)
        self.row_position = np.asarray(L.r_position[:nd])
        rd = r[:nd] * weight
        steps = []
        for _, _, _, idx in self.tracks:
            steps.append(z[int(idx[0])])
            steps += [z[int(b)] - z[int(a)] for a, b in zip(idx[:-1], idx[1:])]
        # below m (``exact``): the design rows are constraints too, every design of the
        # family reaching the task, and the objective (travel, sigma, size) chooses
        self.exact = exact
        self.n_hard, self.n_steps = r.numel() - (0 if exact else nd), len(steps)
        # the objective: a * the error + b * the travel; the error also a row (<= its budget)
        a, b, c, d = (ca.SX.sym(v) for v in "abcd")
        moving = ca.DM(self.translational.astype(float))
        error = 0.5 * ca.sumsqr(rd)
        # the budget of --optimize travel|sigma: the positions' squared errors (over the
        # size) and the orientations' rows, each a row of its own (the translational
        # design rows are not the position error: they lever the orientation error by
        # where the task's origin is -- an RMS 1.3x the tolerance on a grasp).  Only in
        # a program that needs them: their kinematics more than doubled the build of
        # 3R-(3R,3R,3R) at 33 positions (7.0 s to 16.7 s)
        error_r = 0.5 * ca.sumsqr(rd * (1 - moving))
        error_t = position_error(sx, x, task, size) if budget or sigma else ca.SX(0)
        travel = 0.5 * ca.sumsqr(ca.vertcat(*steps)) if steps else ca.SX(0)
        g = ca.vertcat(rd if exact else ca.SX(0, 1), r[nd:], *steps, error_t, error_r)
        self.sigma, self.clearance, self.link_lengths = sigma, clearance, link_lengths
        self.bodies = clearance or link_lengths or least_size
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.max_iter": ITERATIONS, "ipopt.tol": 1e-10,
                # a fit whose objective has stopped moving is done: its error is not zero
                "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_obj_change_tol": 1e-5,
                "ipopt.acceptable_iter": 10, "show_eval_warnings": False,
                # the lines' rows met by Ipopt itself, even where it stops early (the
                # default 1e-2 there let a start end off them); the bounds not relaxed
                "ipopt.constr_viol_tol": 1e-10, "ipopt.acceptable_constr_viol_tol": 1e-8,
                "ipopt.bound_relax_factor": 0.0}
        p = ca.vertcat(task, size, weight, a, b, c, d)
        f = a * error + b * travel
        if sigma:
            unknowns, p, f, g = self._margin_rows(sx, z, p, f, g, task, size, c)
        else:
            unknowns = z
        if self.bodies:
            T, p, f, g = self._body_rows(x, p, f, g, task, size, d)
            unknowns = ca.vertcat(unknowns, T)
        if clearance:           # its rows last: the held pairs' distances are read there
            W, p, f, g = self._clearance_rows(sx, z, x, p, f, g, task, size)
            unknowns = ca.vertcat(unknowns, W)
        # a signal or the time limit ends a start inside Ipopt too (it is seconds long)
        self.watch = _Watch(unknowns.numel(), g.numel(), p.numel())
        opts["iteration_callback"] = self.watch
        self.solver = ca.nlpsol("fit", "ipopt", {"x": unknowns, "p": p, "f": f, "g": g}, opts)

    def error_budget(self, conditions, size: float, upto: int = None) -> np.ndarray:
        """``--optimize travel|sigma``: the largest (mean squared position error over the
        size squared, orientations' error) that an RMS position error of ``tolerance``
        allows, the orientations as much, a radian weighing as the task's size (a
        rotational row is half the angle)."""
        if conditions is None or conditions.optimize not in ("travel", "sigma", "size") or \
                self.exact:
            return np.array([np.inf, np.inf])
        rows = (self.translational if upto is None else
                self.translational & (self.row_position <= upto))
        poses = rows.sum() / 3
        # a hair inside, so that the design judged on its RMS error meets it after the
        # end point's move onto the lines (conditions.margins)
        rel = conditions.tolerance / size * (1 - 1e-6)
        return np.array([rel ** 2, 0.5 * poses * (rel / 2) ** 2])

    def bounds(self, conditions, size: float) -> tuple:
        """(lbx, ubx, lbg, ubg) in the unit frame for ``conditions`` (a
        :class:`~treesynth_cas.conditions.Conditions` or None)."""
        lbx, ubx = np.full(self.n, -np.inf), np.full(self.n, np.inf)
        step = np.inf
        if conditions is not None:
            for joint, i, angle, idx in self.tracks:
                for name, lo, hi in conditions.joint_ranges:
                    if name in ("all", joint):
                        lo, hi = (math.radians(lo), math.radians(hi)) if angle else \
                            (lo / size, hi / size)
                        lbx[idx] = np.maximum(lbx[idx], lo)
                        ubx[idx] = np.minimum(ubx[idx], hi)
            if conditions.max_step is not None:
                step = conditions.max_step      # slides' steps are over the task's size
            # a hair inside, so that the end point, moved onto the lines by about Ipopt's
            # constraint tolerance, still keeps them
            lbx, ubx, step = lbx + MARGIN, ubx - MARGIN, step - MARGIN
        if self.exact and self.reach is not None:
            far = self.reach / size
            lbx[self.moments], ubx[self.moments] = -far, far
        lbg = np.concatenate((np.zeros(self.n_hard), np.full(self.n_steps, -step), [-np.inf] * 2))
        ubg = np.concatenate((np.zeros(self.n_hard), np.full(self.n_steps, step), [np.inf] * 2))
        return lbx, ubx, lbg, ubg

    def within(self, x, conditions, size: float, tol: float = 1e-9) -> bool:
        """Does ``x`` (task units) keep the bounds of ``conditions``?"""
        if conditions is None:
            return True
        z = np.asarray(x, dtype=float) / np.where(self.lengths, size, 1.0)
        lbx, ubx, lbg, ubg = self.bounds(conditions, size)
        steps = np.concatenate([np.concatenate(([z[i[0]]], np.diff(z[i])))
                                for _, _, _, i in self.tracks]) if self.tracks else np.zeros(0)
        return bool(np.all(z >= lbx - tol) and np.all(z <= ubx + tol) and
                    np.all(steps >= lbg[self.n_hard:-2] - tol) and
                    np.all(steps <= ubg[self.n_hard:-2] + tol))

    def __call__(self, task, size: float, x0, conditions=None, upto: int = None,
                 objective: str = "error", hold_structure: bool = False,
                 points: list = None, clear: tuple = None, box: float = None,
                 bodies: tuple = None) -> tuple:
        """(x, Ipopt's status) from ``x0`` (in task units); ``upto``: only the design
        rows of positions 2..upto weigh (the continuation's stage); ``objective``: error,
        or travel or sigma within :meth:`error_budget`; ``hold_structure``: the joint
        axes of ``x0`` kept, only the joint values fitted (how a design does at other
        frames).  A program built with ``sigma`` keeps every sample's margin at least
        ``conditions.min_sigma`` (or 0) at ``points`` (per end-effector, ``SLOTS`` points
        of the motion, 1..m; where its margin is lowest at ``x0`` if not given), and its
        objective ``sigma`` maximises it.  A program with the bodies' feet starts them
        where ``bodies`` (:meth:`~.fit_clearance.ClearanceRows.body_layout` of ``x0``)
        has them and keeps each normal within ``--link-length``; one built with
        ``clearance`` holds the pairs of links of ``clear`` (the slots, the radius:
        :meth:`~.fit_clearance.ClearanceRows.worst_pairs`) at least twice the radius
        apart; ``box``: every unknown within that of ``x0`` (unit frame, the rounds'
        trust region)."""
        scale = np.where(self.lengths, size, 1.0)
        lbx, ubx, lbg, ubg = self.bounds(conditions, size)
        if hold_structure:
            n = self.layout.n_structural
            lbx[:n] = ubx[:n] = np.asarray(x0, dtype=float)[:n] / scale[:n]
            lbg[:self.n_hard] = -np.inf         # the held axes' own rows: as they are
            ubg[:self.n_hard] = np.inf
        if objective in ("travel", "sigma", "size"):
            ubg[-2:] = self.error_budget(conditions, size, upto)
        weight = np.where(self.translational, 1.0 / size, 1.0)
        if upto is not None:
            weight = weight * (self.row_position <= upto)
        z0 = np.clip(np.asarray(x0, dtype=float) / scale, lbx, ubx)
        if box is not None:
            lbx, ubx = np.maximum(lbx, z0 - box), np.minimum(ubx, z0 + box)
        mix = {"error": [0.0 if self.exact else 1.0, 0.0, 0.0, 0.0],
               "travel": [0.0, 1.0, 0.0, 0.0],
               "sigma": [0.0, 0.0, 1.0, 0.0], "size": [0.0, 0.0, 0.0, 1.0]}[objective]
        p = np.concatenate((task, [size], weight, mix))
        if self.sigma:
            z0, lbx, ubx, lbg, ubg, p = self._margin_start(z0, lbx, ubx, lbg, ubg, task, size,
                                                          p, conditions, points)
        if self.bodies:
            z0, lbx, ubx, lbg, ubg, p = self._body_start(z0, lbx, ubx, lbg, ubg, p, bodies,
                                                        conditions, size)
        if self.clearance:
            z0, lbx, ubx, lbg, ubg, p = self._clearance_start(
                z0, lbx, ubx, lbg, ubg, p, *clear, size)
        self.watch.stopped = None
        sol = self.solver(x0=z0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        if self.watch.stopped is not None:
            raise self.watch.stopped
        if self.clearance:      # each held pair's squared distance (unit frame) at the end
            self.gaps = np.asarray(sol["g"]).ravel()[-self.n_gap:][:min(len(clear[0]),
                                                                       self.n_gap)]
        out = np.asarray(sol["x"]).ravel()[:self.n] * scale
        return out, self.solver.stats()["return_status"]

    def travel(self, x, size: float) -> float:
        """Half the sum of the squared steps of ``x`` (task units) in the unit frame: the
        objective of ``--optimize travel``."""
        z = np.asarray(x, dtype=float) / np.where(self.lengths, size, 1.0)
        return 0.5 * sum(float(z[i[0]] ** 2 + np.sum(np.diff(z[i]) ** 2))
                         for _, _, _, i in self.tracks)


def _Watch(n_x: int, n_g: int, n_p: int):
    """Ipopt's iteration callback: asks :func:`~treesynth_cas.interrupt.check` each
    iteration and stops Ipopt (User_Requested_Stop) where it raises, keeping what it
    raised in ``stopped`` for the caller to raise once Ipopt has returned."""
    import casadi as ca
    from .. import interrupt

    class Watch(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.stopped = None
            self.construct("treesynth_fit_watch", {})

        def get_n_in(self):
            return ca.nlpsol_n_out()

        def get_n_out(self):
            return 1

        def get_name_in(self, i):
            return ca.nlpsol_out(i)

        def get_name_out(self, i):
            return "stop"

        def get_sparsity_in(self, i):
            n = {"f": 1, "x": n_x, "lam_x": n_x, "g": n_g, "lam_g": n_g, "lam_p": n_p}
            return ca.Sparsity.dense(n.get(ca.nlpsol_out(i), 0), 1)

        def eval(self, arg):
            try:
                interrupt.check()
            except (KeyboardInterrupt, interrupt.TimeUp, interrupt.Cancelled) as err:
                self.stopped = err
                return [1]
            return [0]
    return Watch()
