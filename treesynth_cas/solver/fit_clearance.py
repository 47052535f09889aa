"""The capsules' clearance as rows of the fit (issue 30: ``--link-radius`` inside the
synthesis above m, not a filter after it).

The measure is the one :func:`~treesynth_cas.criteria.criteria` judges designs by: the
links laid out as the pictures draw them (:class:`~treesynth_cas.motion.PosedPaths`:
along each axis between the feet of its normals, along the normals, the tip lines),
and the smallest distance along the motion between two of them not joined by a joint.
Capsules of radius r stay apart where that distance is at least 2 r.

That distance is not smooth in the design (which pair is closest, and where along the
two links, jump), but one pair at one point of the motion, with its closest points held
stationary along the links, is.  Each link end is a foot of a normal between
consecutive axes of a path, ``F = p_j + tau s_j`` (``p_j = s_j x s0_j``, the axis' foot
from the origin), the foot of the tip's origin on the last axis, or the tip's origin.
The feet's tau are unknowns, held on the design's axes by rows without a division
(:func:`feet_rows`): ``(F_a - F_b) . s_b = 0`` and ``(F_a - F_b) . s_a = 0`` for a
common normal, ``(F_a - F_prev) . s_a = 0`` where the bodies' layout takes a nearly
parallel pair as parallel (:mod:`~treesynth_cas.geometry`; a parameter of the program),
which stays well conditioned where the normal is not.  Each body is moved by the joints
before it, one pass down the tree at the row's point of the motion, whose joint values
are unknowns of their own tied to the positions' by linear rows (``w - C z``; written
inside each row, every row's Hessian would join every position's values).  A row is

    (A - B) . n + short >= 2 r        (over the task's size; short >= 0, paid ELASTIC)

with A, B the closest points of the pair (stationary along their links by rows of their
own, or held at a link's end), n the direction they were apart in when the pair was
chosen (their common normal where they met): at most their distance, so a met row keeps
them apart, and with a gradient where they touch, which ``|A - B|^2`` has not.  Every
choice (the pair, its ends, the point of the motion, the bodies' frames) is a parameter,
so the program is built once.

The rows go where the motion is worst (:meth:`ClearanceRows.worst_pairs`): the closest
pairs sampled ``SAMPLES`` times a step and refined between samples as the judge refines
(a link sweeping past another crosses it between two samples), ``NEW`` of them added
each round to those held, up to ``SLOTS`` (:mod:`.fit_rounds`).  Tried first and
dropped: points held at fixed places along the axes (Ipopt met every row by sliding the
axes under them: the rows said 0.78 cm, the links were 0.39 apart on a 10-frame
RR-(RR,R,R) grasp); closest points at fixed fractions along the links (the contact slid
along them, round after round); ``|A - B|^2 >= 4 r^2`` (a design that starts crossed
stays so).

Revolute joints only: a slide's link changes length along the motion and a prismatic
axis has no place of its own (:mod:`~treesynth_cas.geometry`); on other trees the
capsules are judged after the fit, not held inside it.
"""

from __future__ import annotations

import numpy as np

from .fit_margins import SAMPLES, coefficients, task_pose

SLOTS = 48         # pairs of links held apart at once (the module's docstring)
NEW = 8            # of them, the closest pairs of the latest round's design
CLEARANCE_SLACK = 1e-3  # the rows ask this much more than 2 r (the judge refines between samples)
INSIDE = 1e-9      # a closest point this far from a link's end is inside it
ELASTIC = 50.0     # the objective's price of a row's shortfall (unit frame; under 100,
                   # Ipopt's largest gradient before it scales the objective down)


def revolute_only(layout) -> bool:
    """Every joint a revolute: the capsules can be rows (the module's docstring)."""
    return all(b.type == "R" for b in layout.blocks)


def feet_table(topology) -> tuple:
    """(feet, normals): the link ends of every path that lie on an axis, as
    (end-effector, i, "a" | "b") for the feet of its normal i and (end-effector, "tip
    foot"), each with the joint it lies on; the normals as (end-effector, i)."""
    feet, normals = [], []
    for ee in topology.end_effectors:
        path = [j.name for j in ee.joints]
        for i in range(len(path) - 1):
            normals.append((ee.name, i))
            feet += [((ee.name, i, "a"), path[i]), ((ee.name, i, "b"), path[i + 1])]
        if path:
            feet.append(((ee.name, "tip foot"), path[-1]))
    return feet, normals


def feet_rows(topology, s: dict, p: dict, tips: dict, T, lam) -> list:
    """The rows that put the feet ``T`` (SX, one a foot of :func:`feet_table`, along its
    axis from ``p``) where the bodies' layout has them; ``lam`` per normal: 1 a common
    normal, 0 taken as between parallel axes."""
    import casadi as ca
    feet, normals = feet_table(topology)
    index = {key: n for n, (key, _) in enumerate(feet)}

    def F(key):
        joint = feet[index[key]][1]
        return ca.vertcat(*p[joint]) + T[index[key]] * ca.vertcat(*s[joint])

    rows = []
    for n, (ee, i) in enumerate(normals):
        path = [j.name for j in topology.end_effector(ee).joints]
        a, b = F((ee, i, "a")), F((ee, i, "b"))
        sa, sb = ca.vertcat(*s[path[i]]), ca.vertcat(*s[path[i + 1]])
        prev = F((ee, i - 1, "b")) if i else ca.vertcat(*p[path[0]])
        rows.append(lam[n] * ca.dot(a - b, sa) + (1 - lam[n]) * ca.dot(a - prev, sa))
        rows.append(ca.dot(a - b, sb))
    for ee in topology.end_effectors:
        if ee.joints:
            last = ee.joints[-1].name
            rows.append(ca.dot(F((ee.name, "tip foot")) - ca.vertcat(*tips[ee.name]),
                               ca.vertcat(*s[last])))
    return rows


def body_frames(topology) -> list:
    """Every body's frame: the joints it rides on, root first (the paths' prefixes, each
    once, parents before children)."""
    out = []
    for ee in topology.end_effectors:
        path = tuple(j.name for j in ee.joints)
        for i in range(1, len(path) + 1):
            if path[:i] not in out:
                out.append(path[:i])
    return out


def apart_along(posed, T: np.ndarray, pair, t: float, u: float) -> np.ndarray:
    """The unit direction from the second link's closest point to the first's, at the
    motion's frames ``T``; where they meet, the links' common normal (either way)."""
    moved = posed.points(None, T)
    p, q, r, s = (moved[int(i)] for i in pair)
    gap = (p + t * (q - p)) - (r + u * (s - r))
    n = np.linalg.norm(gap)
    if n > 1e-9 * max(1.0, float(np.abs(moved).max())):
        return gap / n
    normal = np.cross(q - p, s - r)
    k = np.linalg.norm(normal)
    if k > 1e-12:
        return normal / k
    from ..geometry import perpendicular
    return perpendicular((q - p) / max(np.linalg.norm(q - p), 1e-300))


class ClearanceRows:
    """The fit program's clearance rows (:class:`~.fit.FitProgram` with ``clearance``)."""

    def _body_rows(self, x, p, f, g, task, size, d) -> tuple:
        """The bodies' feet (their tau, unknowns after the others) on the design's axes by
        rows after the others, each normal's layout a parameter after the others; with
        ``--link-length`` a row for each normal's squared length (over the size's), with
        ``--optimize size`` their sum in the objective, times ``d``."""
        import casadi as ca
        from .. import dualquat as dq
        L, topology = self.layout, self.topology
        m = L.m
        cols = {b.joint: {name: start for name, start, _ in b.structural} for b in L.blocks}
        s = {j: [x[c["s"] + k] for k in range(3)] for j, c in cols.items()}
        foot = {j: dq.cross(s[j], [x[c["s0"] + k] for k in range(3)]) for j, c in cols.items()}
        self.tips = tips = {ee: dq.translation(task_pose(task, m, i))
                            for i, ee in enumerate(L.end_effectors)}
        self.feet, self.normals = feet_table(topology)
        self._feet_index = index = {key: n for n, (key, _) in enumerate(self.feet)}
        T = ca.SX.sym("feet", len(self.feet))
        lam = ca.SX.sym("lam", len(self.normals))
        # tau over the task's size, as every length of the unit frame
        self.F = F = [ca.vertcat(*foot[j]) + size * T[n] * ca.vertcat(*s[j])
                      for n, (_, j) in enumerate(self.feet)]
        rows = [r / size for r in feet_rows(topology, s, foot, tips, size * T, lam)]
        lengths = [ca.sumsqr(F[index[(ee, i, "a")]] - F[index[(ee, i, "b")]]) / size ** 2
                   for ee, i in self.normals]
        self.n_feet, self.n_lengths = len(rows), len(lengths) if self.link_lengths else 0
        if self.link_lengths:
            rows += lengths
        f = f + d * sum(lengths, ca.SX(0))
        return T, ca.vertcat(p, lam), f, ca.vertcat(g, *rows)

    def _clearance_rows(self, sx, z, x, p, f, g, task, size) -> tuple:
        """The motion points' values, their closest points and the rows' shortfalls as
        unknowns after the others, the rows ``w - C z``, the closest points' and
        ``(A - B) . n`` after the others, each slot's choices as parameters after the
        others (the module's docstring)."""
        import casadi as ca
        from .. import dualquat as dq
        from ..joints import JOINTS
        L = self.layout
        m, ne, nt = L.m, len(L.end_effectors), len(self.tracks)
        self.frames = frames = body_frames(self.topology)
        nf, nb = len(self.feet), len(frames)
        F, tips = self.F, self.tips
        ends_w = nf + ne                       # an end: weights of the feet, the tips
        side = nb + 2 * ends_w                 # the body's frame, its link's two ends
        self.clear_side, self.clear_width = side, m - 1 + 2 * side + 7
        self.n_clear_params = SLOTS * self.clear_width
        P = ca.SX.sym("clear", SLOTS * self.clear_width)
        W = ca.SX.sym("w", SLOTS * nt)
        TU = ca.SX.sym("tu", 2 * SLOTS)        # where along each link its closest point is
        track_of = {joint: k for k, (joint, _, _, _) in enumerate(self.tracks)}
        points = F + [ca.vertcat(*tips[ee]) for ee in L.end_effectors]
        lift, where, rows = [], [], []
        for n in range(SLOTS):
            at = n * self.clear_width
            C = P[at:at + m - 1]
            w = W[n * nt:(n + 1) * nt]
            lift += [w[k] - ca.dot(C, z[[int(i) for i in idx]])
                     for k, (_, _, _, idx) in enumerate(self.tracks)]
            # every body's motion at this point of the motion, one pass down the tree
            D = {(): (1, 0, 0, 0, 0, 0, 0, 0)}
            for body in frames:
                b = L.block(body[-1])
                u = {name: [x[start + k] for k in range(size_)] if size_ > 1 else x[start]
                     for name, start, size_ in b.structural}
                D[body] = dq.dqmul(D[body[:-1]], JOINTS[b.type].model.motion(
                    u, [w[track_of[body[-1]]]], ca.cos, ca.sin))
            segments = []
            for h in range(2):
                q = P[at + m - 1 + h * side:at + m - 1 + (h + 1) * side]
                E = [sum(q[k] * D[body][r] for k, body in enumerate(frames)) for r in range(8)]
                ends = []
                for e in range(2):
                    wt = q[nb + e * ends_w:nb + (e + 1) * ends_w]
                    c = sum((wt[k] * points[k] for k in range(ends_w)), ca.SX.zeros(3))
                    ends.append(ca.vertcat(*dq.translation(dq.dqmul(
                        E, dq.from_rotation_translation((1, 0, 0, 0), [c[0], c[1], c[2]])))))
                segments.append(ends)
            flags = P[at + m - 1 + 2 * side:at + m - 1 + 2 * side + 7]
            t, u = TU[2 * n], TU[2 * n + 1]
            d1 = segments[0][1] - segments[0][0]
            d2 = segments[1][1] - segments[1][0]
            gap = (segments[0][0] + t * d1) - (segments[1][0] + u * d2)
            # the closest points: stationary along a link where they are inside it (the
            # flag 1), held at its end where they are there
            where += [(flags[0] * ca.dot(gap, d1) + (1 - flags[0]) * (t - flags[2])) / size,
                      (flags[1] * ca.dot(gap, d2) + (1 - flags[1]) * (u - flags[3])) / size]
            # along the direction the links were apart in (their normal where they met):
            # at most their distance, and a gradient where they cross, which |gap|^2 has not
            rows.append(ca.dot(gap, flags[4:7]) / size)
        self.n_lift, self.n_gap = len(lift) + len(where), len(rows)
        # each row elastic: its shortfall an unknown >= 0, paid ELASTIC a unit in the
        # objective, so that a round asked more than it can reach still ends with the
        # pairs as far apart as it could take them
        short = ca.SX.sym("short", SLOTS)
        rows = [r + short[n] for n, r in enumerate(rows)]
        return (ca.vertcat(W, TU, short), ca.vertcat(p, P), f + ELASTIC * ca.sum1(short),
                ca.vertcat(g, *lift, *where, *rows))

    def posed(self, system, x, task, size: float) -> tuple:
        """(the design ``x``'s bodies laid out as the judge lays them out, its joints)."""
        from ..motion import PosedPaths
        m = self.layout.m
        joints = system.mechanism(x)
        t = np.asarray(task, dtype=float)
        tips = {ee: np.array(task_pose(t, m, i)) for i, ee in enumerate(self.layout.end_effectors)}
        return PosedPaths(system.topology, joints, tips, reach=size), joints

    def worst_pairs(self, posed, joints: list) -> tuple:
        """(blocks, the clearance) of a design (:meth:`posed`): for each of the ``NEW``
        pairs of links closest along its motion, at its closest point of the motion, the
        parameters of one slot (:meth:`clearance_params`)."""
        from ..criteria import _refined, apart, pair_distances
        from ..motion import values_at
        m = self.layout.m
        links = posed.links()
        pairs = apart(links)
        if not len(pairs):
            return [], np.inf
        ks = np.linspace(1.0, m, SAMPLES * (m - 1) + 1)
        Ts = np.array([posed.transforms(values_at(joints, k)) for k in ks])
        d, tt, uu = pair_distances(posed, pairs, Ts)
        lowest = d.min(axis=0)
        # the closest pairs' minima refined between samples as the judge refines them
        # (a link sweeping past another crosses it between two samples)
        refined = {}
        for n in [n for n in np.argsort(lowest, kind="stable") if np.isfinite(lowest[n])][
                :2 * NEW]:
            one = pairs[[n]]
            refined[n] = _refined(lambda grid, one=one: pair_distances(posed, one, np.array(
                [posed.transforms(values_at(joints, k)) for k in grid]))[0][:, 0],
                list(ks), d[:, n], int(np.argmin(d[:, n])))
        order = sorted(refined, key=lambda n: refined[n][0])[:NEW]
        body_of = {}
        for a, b, body in links:
            body_of[a] = body_of[b] = body
        blocks = []
        for n in order:
            k = refined[n][1]
            T = posed.transforms(values_at(joints, k))
            _, tt, uu = pair_distances(posed, pairs[[n]], T[None])
            sides = [self._side(posed, body_of[int(e0)], (int(e0), int(e1)))
                     for e0, e1 in ((pairs[n, 0], pairs[n, 1]), (pairs[n, 2], pairs[n, 3]))]
            t, u = float(tt[0, 0]), float(uu[0, 0])
            inside = [float(INSIDE < v < 1 - INSIDE) for v in (t, u)]
            blocks.append(np.concatenate([coefficients(float(k), m)] + sides +
                                         [inside, [t, u], apart_along(posed, T, pairs[n],
                                                                      t, u)]))
        return blocks, float(refined[order[0]][0]) if order else np.inf

    def body_layout(self, posed, joints: list) -> tuple:
        """(each foot's tau, each normal's layout: 1 a common normal, 0 as parallel, each
        normal's length) of a design (:meth:`posed`)."""
        by_joint = {j["name"]: j["screws"][0] for j in joints}
        geos = {g.end_effector: g for g in posed.geos}
        tau = np.zeros(len(self.feet))
        for n, (key, joint) in enumerate(self.feet):
            g = geos[key[0]]
            point = g.tip_foot if key[1] == "tip foot" else \
                (g.normals[key[1]].foot_a if key[2] == "a" else g.normals[key[1]].foot_b)
            sv = np.asarray(by_joint[joint]["s"], dtype=float)
            tau[n] = float(sv @ (point - np.cross(sv, np.asarray(by_joint[joint]["s0"]))))
        lam = np.array([0.0 if geos[ee].normals[i].parallel else 1.0 for ee, i in self.normals])
        return tau, lam, np.array([geos[ee].normals[i].length for ee, i in self.normals])

    def clearance_params(self, blocks: list) -> np.ndarray:
        """The program's parameters for up to ``SLOTS`` slots (the rest unused)."""
        out = np.zeros(self.n_clear_params)
        if blocks:
            flat = np.concatenate(blocks[:SLOTS])
            out[:len(flat)] = flat
        return out

    def _side(self, posed, body: tuple, ends: tuple) -> np.ndarray:
        """One side of a slot: the frame of ``body``, and each of its link's two ``ends``
        as the foot or the tip's origin it is."""
        L = self.layout
        nb, nf, ne = len(self.frames), len(self.feet), len(L.end_effectors)
        out = np.zeros(self.clear_side)
        out[self.frames.index(tuple(body))] = 1.0
        for h, e in enumerate(ends):
            on = posed.end_on[e]
            at = nb + h * (nf + ne)
            out[at + (nf + L.end_effectors.index(on[0]) if on[-1] == "tip"
                      else self._feet_index[on])] = 1.0
        return out

    def _body_start(self, z0, lbx, ubx, lbg, ubg, p, layout, conditions, size) -> tuple:
        """The feet's unknowns where ``layout`` (:meth:`body_layout`) has them, their rows
        = 0, the normals' lengths within ``--link-length``, the layout as parameters."""
        tau, lam, _ = layout
        rows_lo, rows_hi = np.zeros(self.n_feet), np.zeros(self.n_feet)
        if self.n_lengths:
            lo, hi = conditions.link_length
            rows_lo = np.concatenate((rows_lo, np.full(self.n_lengths, (lo / size) ** 2)))
            rows_hi = np.concatenate((rows_hi, np.full(self.n_lengths, (hi / size) ** 2)))
        return (np.concatenate((z0, np.asarray(tau) / size)),
                np.concatenate((lbx, np.full(len(tau), -np.inf))),
                np.concatenate((ubx, np.full(len(tau), np.inf))),
                np.concatenate((lbg, rows_lo)), np.concatenate((ubg, rows_hi)),
                np.concatenate((p, lam)))

    def _clearance_start(self, z0, lbx, ubx, lbg, ubg, p, blocks, radius, size) -> tuple:
        """The clearance rows' unknowns (each slot's values where the start's motion is,
        its closest points where they were found, no shortfall), bounds (the lifting and
        closest-point rows = 0, each used slot's distance at least 2 r, the others free)
        and parameters."""
        m = self.layout.m
        params, used = self.clearance_params(blocks), min(len(blocks), SLOTS)
        w0, tu0 = [], []
        for n in range(SLOTS):
            at = n * self.clear_width
            C = params[at:at + m - 1]
            w0 += [float(C @ z0[idx]) for _, _, _, idx in self.tracks]
            tu0 += list(params[at + self.clear_width - 5:at + self.clear_width - 3])
        gap = np.full(SLOTS, -np.inf)
        gap[:used] = 2 * (1 + CLEARANCE_SLACK) * radius / size
        z0 = np.concatenate((z0, w0, tu0, np.zeros(SLOTS)))
        lbx = np.concatenate((lbx, np.full(len(w0), -np.inf), np.zeros(len(tu0)),
                              np.zeros(SLOTS)))
        ubx = np.concatenate((ubx, np.full(len(w0), np.inf), np.ones(len(tu0)),
                              np.full(SLOTS, np.inf)))
        lbg = np.concatenate((lbg, np.zeros(self.n_lift), gap))
        ubg = np.concatenate((ubg, np.zeros(self.n_lift), np.full(SLOTS, np.inf)))
        return z0, lbx, ubx, lbg, ubg, np.concatenate((p, params))
