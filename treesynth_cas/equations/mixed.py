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
    from .rates import constraint_rates, path_rate_functions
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
    F = constraint_rates(L)
    n_c = F.numel_out(1) if F is not None else 0
    assert n_c == _constraint_count(L)
    rows, b = [], len(L.end_effectors)
    for kind, ks in (("v", V), ("a", A)):
        first = tb + (0 if kind == "v" else 6 * len(V) * b)    # ee-major, as task_vector
        for k in ks:
            for i, (ee, (u_index, q_rows, (_, _, vel, acc))) in enumerate(
                    zip(L.end_effectors, kernels)):
                at = first + 6 * (i * len(ks) + ks.index(k))
                target = task[at:at + 6]
                qk = q_at(k)[q_rows.tolist()]
                args = (u[u_index.tolist()], qk, rate[("qd", k)][q_rows.tolist()])
                r = vel(*args, target) if kind == "v" else \
                    acc(*args, rate[("qdd", k)][q_rows.tolist()], target)
                assert r.numel() == L.rows_per_position[i]
                rows.append(r)
            if n_c:
                qdd_k = rate[("qdd", k)] if kind == "a" else ca.DM.zeros(nq, 1)
                rows.append(F(u, q_at(k), rate[("qd", k)], qdd_k)[1 if kind == "v" else 2])
    rr = ca.vertcat(*rows)
    Jr = ca.jacobian(rr, x)
    J = ca.vertcat(ca.horzcat(J0, ca.MX(J0.size1(), L.n_x - nb)), Jr)
    name = mixed_name(base.name, V, A)
    residual = ca.Function(f"{name}_residual", [x, task], [ca.vertcat(r0, rr)], ["x", "task"], ["r"])
    jacobian = ca.Function(f"{name}_jacobian", [x, task], [ca.vertcat(r0j, rr), J],
                           ["x", "task"], ["r", "J"])
    fk = ca.Function(f"{name}_fk", [x], [base.fk(x[:nb])], ["x"], ["poses"])
    return MixedSystem(base.topology, m, L, residual, jacobian, fk, base.counts, name)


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

