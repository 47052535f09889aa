"""Design equations of a mixed task: poses at m positions, and velocities and
accelerations at some of them (Section 6.1, ref. [45]; issue 32).

The pose system (:func:`~treesynth_cas.equations.compile`) is kept whole; after it come

* in x, a column of n_q joint rates for each velocity position, then one of joint
  accelerations for each acceleration position (the layout's ``velocity_positions`` and
  ``acceleration_positions``);
* in the task, after the poses, each end-effector's spatial twist at each velocity
  position, then its spatial acceleration at each acceleration position (six numbers each,
  :func:`~treesynth_cas.twists.spatial_twist` of the task file's frame velocities);
* in r, after every row of the pose system: for each velocity position k and each
  end-effector, ``xi(u, q_k, qdot_k) - V_k`` read by the path's locus rows
  (:mod:`.rates`); the derivative of every joint's own per-position constraint along
  qdot_k (the planar joint's slide stays in its plane); then the same for each
  acceleration.  q_1 = 0 (values are counted from position 1).

The Jacobian of the rate rows is CasADi's exact sparse one.  A velocity or acceleration
adds what a position adds (:func:`~treesynth_cas.counts.mixed_positions`), so the system is
square where m_p + V + A is the topology's m.  Its C is generated and cached as a pose
system's is; the manifest records the positions with velocities and accelerations, and
:func:`mixed_layout` names every scalar again from them without a CasADi graph.
"""

from __future__ import annotations

import copy

import numpy as np

from .. import dualquat as dq
from ..joints import JOINTS
from .layout import COMPONENTS
from .system import DesignSystem


class MixedSystem(DesignSystem):
    """A :class:`DesignSystem` whose x, task and r go on with the rates (module doc)."""

    @property
    def exact(self) -> bool:
        return self.topology_m == self.m + self.layout.n_specs

    @property
    def below(self) -> bool:
        m = self.topology_m
        return m is not None and self.m + self.layout.n_specs < m

    def task_vector(self, poses: dict, rates=None) -> np.ndarray:
        """Poses and the rates' spatial targets (``rates``: :class:`~treesynth_cas.twists.Rates`)."""
        from ..twists import spatial_acceleration, spatial_twist
        base = super().task_vector(poses)
        L = self.layout
        if rates is None:
            raise ValueError("a mixed system takes the task's velocities and accelerations too")
        out = []
        for ee in L.end_effectors:
            for k in L.velocity_positions:
                p = dq.translation(poses[ee][k - 1])
                v = rates.velocities[ee][k]
                out += list(spatial_twist(v[:3], v[3:], p))
        for ee in L.end_effectors:
            for k in L.acceleration_positions:
                p = dq.translation(poses[ee][k - 1])
                v, a = rates.velocities[ee][k], rates.accelerations[ee][k]
                out += list(spatial_acceleration(a[:3], a[3:], v[:3], v[3:], p))
        return np.concatenate([base, np.array(out, dtype=float)])

    def time_unit(self, task) -> float:
        """The time unit tau in which the task's fastest end-effector turns one radian or
        crosses the task's size (:func:`~treesynth_cas.task.task_size`), or reaches that
        speed from rest in one tau by its accelerations: max(speed tau, acceleration tau^2)
        = 1, or tau = 1 where nothing moves.  A task written in seconds or in hours is the
        same task; a solver that weights the rate rows by tau and tau^2 sees it so."""
        from ..task import task_size
        from ..twists import frame_acceleration, frame_velocity
        L, task = self.layout, np.asarray(task, dtype=float).ravel()
        ees, m = L.end_effectors, self.m
        poses = {ee: [task[8 * (i * m + k):8 * (i * m + k + 1)] for k in range(m)]
                 for i, ee in enumerate(ees)}
        size = task_size(poses)
        V, A = L.velocity_positions, L.acceleration_positions
        at, twist, speed, accel = 8 * m * len(ees), {}, 0.0, 0.0
        for ee in ees:
            for k in V:
                twist[ee, k] = task[at:at + 6]
                w, v = frame_velocity(twist[ee, k], dq.translation(poses[ee][k - 1]))
                speed = max(speed, np.linalg.norm(w), np.linalg.norm(v) / size)
                at += 6
        for ee in ees:
            for k in A:
                al, a = frame_acceleration(twist[ee, k], task[at:at + 6],
                                           dq.translation(poses[ee][k - 1]))
                accel = max(accel, np.linalg.norm(al), np.linalg.norm(a) / size)
                at += 6
        rate = max(speed, np.sqrt(accel))
        return 1.0 / rate if np.isfinite(rate) and rate > 1e-12 else 1.0

    def rate_weights(self, task) -> np.ndarray:
        """Row weights that measure the rate rows in the task's own time unit
        (:meth:`time_unit`): 1 on the pose rows, tau on the velocity rows (and the joints'
        constraint rates), tau^2 on the acceleration rows."""
        L = self.layout
        tau = self.time_unit(task)
        n = len(L.rate_rotational)
        per = n // (len(L.velocity_positions) + len(L.acceleration_positions))
        nv = per * len(L.velocity_positions)
        return np.concatenate([np.ones(self.shape[0] - n), np.full(nv, tau),
                               np.full(n - nv, tau * tau)])

    def expand(self) -> "MixedSystem":
        return MixedSystem(self.topology, self.m, self.layout, self.residual.expand(),
                           self.jacobian.expand(), self.fk.expand(), self.counts, self.name)

    def rate_columns(self, x) -> tuple:
        """({k: joint rates}, {k: joint accelerations}) of x, each a column of n_q."""
        L = self.layout
        x = np.asarray(x, dtype=float).ravel()
        start = L.n_structural + (self.m - 1) * L.n_q
        cols = [x[start + i * L.n_q:start + (i + 1) * L.n_q] for i in range(L.n_specs)]
        V = len(L.velocity_positions)
        return dict(zip(L.velocity_positions, cols[:V])), dict(zip(L.acceleration_positions,
                                                                   cols[V:]))

    def mechanism(self, x) -> list:
        """The joints, each screw with its ``rates`` (and ``accelerations``) as
        ``[[k, value], ...]`` (DESIGN.md section 3)."""
        from .rates import screw_rates
        joints = super().mechanism(x)
        qd, qdd = self.rate_columns(x)
        for key, table in (("rates", screw_rates(self, x, qd)),
                           ("accelerations", screw_rates(self, x, qdd) if qdd else {})):
            for j in joints:
                for n, sc in enumerate(j["screws"]):
                    if (j["name"], n) in table:
                        sc[key] = table[(j["name"], n)]
        return joints

    def x_from_mechanism(self, joints: list) -> np.ndarray:
        """Solutions-format joints, with their screws' rates, -> x."""
        x = super().x_from_mechanism(joints)
        L = self.layout
        by_name = {j["name"]: j for j in joints}
        start = L.n_structural + (self.m - 1) * L.n_q
        for i, (key, k) in enumerate([("rates", k) for k in L.velocity_positions] +
                                     [("accelerations", k) for k in L.acceleration_positions]):
            for b in L.blocks:
                screws = by_name[b.joint]["screws"]
                try:
                    per = [dict(sc[key])[k] for sc in screws]
                except (KeyError, TypeError, ValueError):
                    raise KeyError(f"{b.joint}: its screws give no {key} at position {k}") \
                        from None
                fake = [dict(sc, values=[v]) for sc, v in zip(screws, per)]
                _, values = JOINTS[b.type].model.from_screws(fake)
                for n in range(b.per_position):
                    x[start + i * L.n_q + b.q_offset + n] = values[0][n]
        return x


def compile_mixed(topology, positions: int, velocities: list, accelerations: list = (),
                  constraints=None) -> MixedSystem:
    """The design equations of a mixed task (module doc): poses at ``positions``
    positions, velocities at the positions ``velocities`` (1-based) and accelerations at
    ``accelerations`` (each with a velocity)."""
    import casadi as ca
    from . import compile as compile_poses
    from .kernels import _RowAssembler
    from .rates import constraint_rate_jacobians, path_rate_functions
    V, A = sorted(set(velocities)), sorted(set(accelerations))
    if not set(A) <= set(V) or any(not 1 <= k <= positions for k in V):
        raise ValueError(f"velocities at {V} and accelerations at {A} on {positions} "
                         "positions: each between 1 and m, an acceleration only with a velocity")
    base = compile_poses(topology, positions, constraints=constraints)
    m_top = base.topology_m
    if m_top is not None and m_top.denominator == 1 and m_top == positions + len(V) + len(A) \
            and int(m_top) != positions:
        # square as the pose system at the topology's m is: with the rows that remove its
        # gauge (a slide two joints share, :mod:`treesynth_cas.normalize`), if it has them
        from .layout import _layout, gauge_of
        at_m = _layout(base.topology, int(m_top), plan=base.layout.__dict__.get("_plan"))
        rows = compile_poses(topology, int(m_top), constraints=constraints).layout.normalization \
            if gauge_of(at_m, base.counts)[0] > 0 else []      # (a layout costs no graph)
        if rows:
            base = compile_poses(topology, positions, normalization=rows,
                                 constraints=constraints)
    Lb = base.layout
    L = mixed_layout(Lb, V, A)
    m, nq = positions, L.n_q
    x = ca.MX.sym("x", L.n_x)
    task = ca.MX.sym("task", L.n_task)
    nb, tb = Lb.n_x, Lb.n_task
    r0 = base.residual(x[:nb], task[:tb])
    r0j, J0 = base.jacobian(x[:nb], task[:tb])
    u = x[:L.n_structural]

    def q_at(k):
        return ca.DM.zeros(nq, 1) if k == 1 else x[L.n_structural + (k - 2) * nq:
                                                   L.n_structural + (k - 1) * nq]
    col = L.n_structural + (m - 1) * nq
    rate = {("qd", k): x[col + i * nq:col + (i + 1) * nq] for i, k in enumerate(V)}
    rate.update({("qdd", k): x[col + (len(V) + i) * nq:col + (len(V) + i + 1) * nq]
                 for i, k in enumerate(A)})
    kernels = path_rate_functions(base)
    F = constraint_rate_jacobians(L)
    n_c = F.numel_out(0) if F is not None else 0
    assert n_c == _constraint_count(L)
    rows, jrows, Jr = [], [], _RowAssembler()
    b = len(L.end_effectors)

    def q_cols(k):        # x's columns of the values at k (none at k = 1, held at 0)
        return None if k == 1 else np.arange(L.n_structural + (k - 2) * nq,
                                             L.n_structural + (k - 1) * nq)
    rate_cols = {("qd", k): np.arange(col + i * nq, col + (i + 1) * nq) for i, k in enumerate(V)}
    rate_cols.update({("qdd", k): np.arange(col + (len(V) + i) * nq, col + (len(V) + i + 1) * nq)
                      for i, k in enumerate(A)})

    def target(kind, i, k):     # the task's twist or acceleration: ee-major, as task_vector
        at = tb + (6 * (i * len(V) + V.index(k)) if kind == "v" else
                   6 * len(V) * b + 6 * (i * len(A) + A.index(k)))
        return task[at:at + 6]

    # each path's rows at each position: one kernel gives (r, JT) of both a velocity and an
    # acceleration where k has both (their motions and twists shared: 3R-(3R,3R,3R)
    # 3+3+3's Jacobian 247 -> 222 us, docs/mixed.md)
    path_rows = {}
    for i, (u_index, q_rows, fns) in enumerate(kernels):
        qr = q_rows.tolist()
        for k in V:
            args = [u[u_index.tolist()], q_at(k)[qr], rate[("qd", k)][qr]]
            blocks = [(u_index, len(u_index)),
                      (None if k == 1 else q_cols(k)[q_rows], len(qr)),
                      (rate_cols[("qd", k)][q_rows], len(qr))]
            path_rows["v", i, k] = (fns.vel(*args, target("v", i, k)), blocks)
            if k in A:
                qdd = rate[("qdd", k)][qr]
                rv, JTv, ra, JTa = fns.both_jac(*args, qdd, target("v", i, k), target("a", i, k))
                path_rows["v", i, k] += (rv, JTv)
                path_rows["a", i, k] = (fns.acc(*args, qdd, target("a", i, k)),
                                        blocks + [(rate_cols[("qdd", k)][q_rows], len(qr))],
                                        ra, JTa)
            else:
                path_rows["v", i, k] += fns.vel_jac(*args, target("v", i, k))
    for kind, ks in (("v", V), ("a", A)):
        for k in ks:
            for i in range(b):
                r, blocks, rj, JT = path_rows[kind, i, k]
                assert r.numel() == L.rows_per_position[i]
                rows.append(r)
                jrows.append(rj)
                Jr.rows(*_placed(JT, blocks, r.numel()))
            if n_c:      # the joints' constraint rates: JT dense on [u; q; qd; qdd]
                out = F(u, q_at(k), rate[("qd", k)],
                        rate[("qdd", k)] if kind == "a" else ca.DM.zeros(nq, 1))
                c, cT = (out[0], out[1]) if kind == "v" else (out[2], out[3])
                rows.append(c)
                jrows.append(c)
                Jr.rows(*_placed(cT, [(np.arange(L.n_structural), L.n_structural),
                                      (q_cols(k), nq), (rate_cols[("qd", k)], nq),
                                      (rate_cols[("qdd", k)] if kind == "a" else None, nq)],
                                 n_c))
    rr = ca.vertcat(*rows)
    J = ca.vertcat(ca.horzcat(J0, ca.MX(J0.size1(), L.n_x - nb)), Jr.build(L.n_x))
    rrj = ca.vertcat(*jrows)
    name = mixed_name(base.name, V, A)
    residual = ca.Function(f"{name}_residual", [x, task], [ca.vertcat(r0, rr)], ["x", "task"], ["r"])
    jacobian = ca.Function(f"{name}_jacobian", [x, task], [ca.vertcat(r0j, rrj), J],
                           ["x", "task"], ["r", "J"])
    fk = ca.Function(f"{name}_fk", [x], [base.fk(x[:nb])], ["x"], ["poses"])
    return MixedSystem(base.topology, m, L, residual, jacobian, fk, base.counts, name)


def _placed(JT, blocks, nrow: int) -> tuple:
    """(values, columns per row) for the Jacobian assembler from a kernel's JT, dense on
    consecutive input blocks [(x's columns, size), ...]: a block with no columns (the
    values at k = 1, held at 0; accelerations a velocity row does not read) is left out.
    The columns ascend as the blocks do (u, q_k, qd_k, qdd_k)."""
    cols, keep, at = [], [], 0
    for where, size in blocks:
        if where is not None:
            cols.append(np.asarray(where))
            keep.append(at + np.arange(size))
        at += size
    return JT[np.concatenate(keep).tolist(), :], [np.concatenate(cols)] * nrow


def mixed_name(name: str, velocities, accelerations) -> str:
    """The C name of a mixed system: its pose system's, then the positions with a
    velocity and with an acceleration (``treesynth_3Ro3Rc3Rc3Rx_m3_v1_2_3_a1_2_3``)."""
    V, A = sorted(velocities), sorted(accelerations)
    return f"{name}_v{'_'.join(map(str, V))}" + (f"_a{'_'.join(map(str, A))}" if A else "")


def mixed_layout(Lb, velocities, accelerations):
    """The layout of a mixed system over its pose system's layout ``Lb`` (module doc),
    every scalar of x, task and r named, built on numbers alone: a manifest's mixed layout
    is made again from it without a CasADi graph (:func:`~treesynth_cas.codegen.load`)."""
    V, A = sorted(set(velocities)), sorted(set(accelerations))
    L = copy.copy(Lb)           # the pose system's layout, its plan and caches with it
    L.x_names, L.task_names, L.r_names = list(Lb.x_names), list(Lb.task_names), list(Lb.r_names)
    L.x_position, L.r_position = list(Lb.x_position), list(Lb.r_position)
    L.velocity_positions, L.acceleration_positions = V, A
    L.rate_rotational = []
    for kind, ks in (("qd", V), ("qdd", A)):
        for k in ks:
            for b in L.blocks:
                L.x_names += ([f"{b.joint}.{kind}{k}"] if b.per_position == 1 else
                              [f"{b.joint}.{kind}{k}[{i}]" for i in range(b.per_position)])
            L.x_position += [-k] * L.n_q
    for kind, ks in (("V", V), ("A", A)):
        for ee in L.end_effectors:
            L.task_names += [f"{ee}.{kind}{k}[{c}]" for k in ks for c in range(6)]
    n_c = _constraint_count(L)
    for kind, ks in (("v", V), ("a", A)):
        for k in ks:
            for i, ee in enumerate(L.end_effectors):
                names = _rate_row_names(L, i, L.rows_per_position[i])
                L.r_names += [f"{ee}.{kind}{k}.{c}" for c in names]
                L.r_position += [-k] * len(names)
                L.rate_rotational += L.rotational(i)
            L.r_names += [f"{kind}{k}.c{i}" for i in range(n_c)]
            L.r_position += [-k] * n_c
            L.rate_rotational += [True] * n_c
    return L


def _constraint_count(L) -> int:
    """The joints' own per-position constraint rows, counted on numbers."""
    from .kernels import constraint_rows
    return len(constraint_rows(L, [0.0] * L.n_structural, [0.0] * L.n_q)[1])


def _rate_row_names(L, i: int, n: int) -> list:
    if n == 6:
        return list(COMPONENTS)
    if n == 3 and not (L.projections and L.projections[i]):
        return list(COMPONENTS[3:])
    return [f"L{j}" for j in range(n)]

