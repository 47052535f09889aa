"""Velocity and acceleration kernels beside the pose kernel (Section 6.1, ref. [45];
issue 32).

With Q(u, q) the path's relative displacement from position 1 (Eq. 35's product, the
pose kernel's ``fk``), the end-effector's pose is Q P_1 and its spatial twist about the base
origin is the dual vector

    xi = 2 dQ/dt conj(Q) = (w, v_O),   dQ/dt = (dQ/dq) qdot

(P_1 is fixed).  Its time derivative, the spatial acceleration, is

    dxi/dt = 2 (d2Q/dt2 conj(Q) + dQ/dt conj(dQ/dt)),
    d2Q/dt2 = (dQ/dq) qddot + d/dq((dQ/dq) qdot) qdot,

whose second term holds the Lie-bracket terms [S_i, S_j] qdot_i qdot_j between the joint
twists.  Both are taken here by CasADi's forward derivatives (``jtimes``) of the pose kernel's
own expression, so every joint type has its twist from its motion, written once in the joint
registry.  A velocity row reads ``xi(u, q_k, qdot_k) - V_k`` and an acceleration row
``dxi/dt(u, q_k, qdot_k, qddot_k) - A_k``, with V_k and A_k the task's, made spatial
(:mod:`~treesynth_cas.twists`), and each through the path's locus rows as the pose rows are.
"""

from __future__ import annotations

from typing import NamedTuple

import casadi as ca
import numpy as np

from .. import dualquat as dq
from .kernels import path_blocks, project


def _path_rates(local: list, u, q, qd, qdd) -> tuple:
    """(xi, dxi/dt) of a path, six each, summed joint by joint over the product
    Q = M_1 M_2 ... M_n of the joints' motions (Eq. 3; each M_i from the registry):

        xi    = sum_i Z_i,   Z_i = P_i zeta_i conj(P_i),   P_i = M_1 ... M_(i-1),
        dxi   = sum_i P_i dzeta_i conj(P_i) + (xi_i Z_i - Z_i xi_i) / 2,

    with zeta_i = 2 dM_i/dt conj(M_i) the joint's own twist in the reference frame,
    dzeta_i its derivative (both CasADi ``jtimes`` of M_i alone) and xi_i the twist of the
    joints before i: the Lie brackets between the joint twists.  Linear in the joints
    where ``jtimes`` of the whole product is quadratic, and its Jacobian a tenth of the
    size (3R-(3R,3R,3R)'s mixed C: see docs/mixed.md)."""
    from .kernels import _unknowns
    from ..joints import JOINTS
    zero = (0,) * 8
    P, xi, dxi = (1, 0, 0, 0, 0, 0, 0, 0), zero, zero
    for b in local:
        model = JOINTS[b.type].model
        rows = list(range(b.q_offset, b.q_offset + b.per_position))
        vals = ca.vertcat(*[q[i] for i in rows])
        M = ca.vertcat(*model.motion(_unknowns(b, u), [vals[i] for i in range(len(rows))],
                                     ca.cos, ca.sin))
        v1, v2 = ca.vertcat(*[qd[i] for i in rows]), ca.vertcat(*[qdd[i] for i in rows])
        screws = model.rate_screws(_unknowns(b, u))
        if screws is not None:
            # one axis: the twist is the rates times the joint's own lines, whose derivative
            # the accelerations give alone (3R-(3R,3R,3R) 3+3+3's Jacobian: 222 -> 148 us)
            zeta, dzeta = (0,) * 8, (0,) * 8
            for j, S in enumerate(screws):
                zeta = dq.add(zeta, dq.scale(v1[j], S))
                dzeta = dq.add(dzeta, dq.scale(v2[j], S))
        else:
            Md = ca.jtimes(M, vals, v1)
            Mdd = ca.jtimes(M, vals, v2) + ca.jtimes(Md, vals, v1)
            Mc, Mdc = dq.dqconj([M[i] for i in range(8)]), dq.dqconj([Md[i] for i in range(8)])
            zeta = dq.dqmul([2 * Md[i] for i in range(8)], Mc)
            dzeta = dq.add(dq.dqmul([2 * Mdd[i] for i in range(8)], Mc),
                           dq.dqmul([2 * Md[i] for i in range(8)], Mdc))
        Pc = dq.dqconj(P)
        Z = dq.dqmul(dq.dqmul(P, zeta), Pc)
        bracket = dq.sub(dq.dqmul(xi, Z), dq.dqmul(Z, xi))
        dxi = dq.add(dxi, dq.add(dq.dqmul(dq.dqmul(P, dzeta), Pc), dq.scale(0.5, bracket)))
        xi = dq.add(xi, Z)
        P = dq.dqmul(P, [M[i] for i in range(8)])
    return (ca.vertcat(xi[1], xi[2], xi[3], xi[5], xi[6], xi[7]),
            ca.vertcat(dxi[1], dxi[2], dxi[3], dxi[5], dxi[6], dxi[7]))


def _rows(e, nrow: int, P):
    return ca.vertcat(*(project(e, P) if P is not None else e if nrow == 6 else e[3:]))


class RateKernels(NamedTuple):
    """The SX functions of one path's rates (:func:`rate_functions`)."""
    twist: ca.Function
    dtwist: ca.Function
    vel: ca.Function
    acc: ca.Function
    vel_jac: ca.Function
    both_jac: ca.Function


def rate_functions(local: list, nrow: int, P=None, name: str = "path") -> RateKernels:
    """SX functions of one path (its blocks ``local``, as :func:`path_blocks` gives them):

    * ``twist(u, q, qd) -> xi`` and ``dtwist(u, q, qd, qdd) -> dxi/dt``, six each;
    * ``vel(u, q, qd, V) -> rows`` and ``acc(u, q, qd, qdd, A) -> rows``, the design rows
      of a velocity and an acceleration (V, A spatial, six each);
    * ``vel_jac(u, q, qd, V) -> (rows, JT)``, with JT the rows' transposed Jacobian dense on
      [u; q; qd], what the pose kernel's ``jac`` gives, so that the mixed system's Jacobian
      is assembled row by row as the pose system's is, not by CasADi's sweeps over the
      whole graph; and ``both_jac(u, q, qd, qdd, V, A) -> (rows_v, JT_v, rows_a, JT_a)``
      at a position with an acceleration (which always has its velocity), JT_a dense on
      [u; q; qd; qdd], the two sharing the joints' motions and twists."""
    n_u = sum(size for b in local for _, _, size in b.structural)
    n_q = sum(b.per_position for b in local)
    u, q = ca.SX.sym("u", n_u), ca.SX.sym("q", n_q)
    qd, qdd = ca.SX.sym("qd", n_q), ca.SX.sym("qdd", n_q)
    V, A = ca.SX.sym("V", 6), ca.SX.sym("A", 6)
    xi, dxi = _path_rates(local, u, q, qd, qdd)
    rv = _rows([xi[i] - V[i] for i in range(6)], nrow, P)
    ra = _rows([dxi[i] - A[i] for i in range(6)], nrow, P)

    def jt(r, *wrt):
        return ca.densify(ca.vertcat(*[ca.jacobian(r, w).T for w in wrt]))
    return RateKernels(
        ca.Function(f"twist_{name}", [u, q, qd], [xi], ["u", "q", "qd"], ["xi"]),
        ca.Function(f"dtwist_{name}", [u, q, qd, qdd], [dxi], ["u", "q", "qd", "qdd"], ["dxi"]),
        ca.Function(f"vel_{name}", [u, q, qd, V], [rv], ["u", "q", "qd", "V"], ["r"]),
        ca.Function(f"acc_{name}", [u, q, qd, qdd, A], [ra], ["u", "q", "qd", "qdd", "A"], ["r"]),
        ca.Function(f"veljac_{name}", [u, q, qd, V], [rv, jt(rv, u, q, qd)],
                    ["u", "q", "qd", "V"], ["r", "JT"]),
        ca.Function(f"ratesjac_{name}", [u, q, qd, qdd, V, A],
                    [rv, jt(rv, u, q, qd), ra, jt(ra, u, q, qd, qdd)],
                    ["u", "q", "qd", "qdd", "V", "A"], ["rv", "JTv", "ra", "JTa"]))


def constraint_rates(L) -> ca.Function:
    """``(u, q, qd, qdd) -> (C, dc, ddc)`` of the joints' own per-position constraints
    c(u, q) = 0 (the planar joint's slide in its plane; the gauge rows of one position):
    C = dc/dq, and their first and second time derivatives along q(t) with rates qd and
    accelerations qdd, which a motion through a valid configuration keeps at 0.  None
    where the layout has none."""
    from .kernels import constraint_rows
    u, q = ca.SX.sym("u", L.n_structural), ca.SX.sym("q", L.n_q)
    qd, qdd = ca.SX.sym("qd", L.n_q), ca.SX.sym("qdd", L.n_q)
    cq = constraint_rows(L, list(u.nz), list(q.nz))[1]
    if not cq:
        return None
    c = ca.vertcat(*cq)
    dc = ca.jtimes(c, q, qd)
    return ca.Function("constraint_rates", [u, q, qd, qdd],
                       [ca.jacobian(c, q), dc, ca.jtimes(c, q, qdd) + ca.jtimes(dc, q, qd)],
                       ["u", "q", "qd", "qdd"], ["C", "dc", "ddc"])


def constraint_rate_jacobians(L) -> ca.Function:
    """``(u, q, qd, qdd) -> (dc, dcT, ddc, ddcT)``: :func:`constraint_rates`' first and second
    derivatives with their transposed Jacobians, dense on [u; q; qd; qdd] (the mixed
    system's rows assembled as the pose kernels' are); None where the layout has none."""
    F = constraint_rates(L)
    if F is None:
        return None
    u, q = ca.SX.sym("u", L.n_structural), ca.SX.sym("q", L.n_q)
    qd, qdd = ca.SX.sym("qd", L.n_q), ca.SX.sym("qdd", L.n_q)
    _, dc, ddc = F(u, q, qd, qdd)
    w = ca.vertcat(u, q, qd, qdd)
    return ca.Function("constraint_rate_rows", [u, q, qd, qdd],
                       [dc, ca.densify(ca.jacobian(dc, w).T), ddc,
                        ca.densify(ca.jacobian(ddc, w).T)],
                       ["u", "q", "qd", "qdd"], ["dc", "dcT", "ddc", "ddcT"])


def path_rate_functions(system) -> list:
    """Per end-effector of a compiled ``system``: (u_index, q_rows, rate_functions).
    Paths of one shape (their joints' types and unknowns, rows and projection alike: the
    fingers of a hand) share their functions, so that the generated C has each once
    (3R-(3R,3R,3R)'s mixed C: a third of the size, docs/mixed.md).  Kept on the system:
    each design's rate errors ask for them again (solver/approximate.py)."""
    got = getattr(system, "_rate_kernels", None)
    if got is not None:
        return got
    L = system.layout
    out, made = [], {}
    for i, (ee, nrow) in enumerate(zip(system.topology.end_effectors, L.rows_per_position)):
        u_index, q_rows, local = path_blocks(L, ee)
        P = L.projections[i] if L.projections else None
        shape = (tuple((b.type, b.per_position, tuple((n, size) for n, _, size in b.structural))
                       for b in local), nrow,
                 None if P is None else tuple(tuple(float(c) for c in row) for row in P))
        if shape not in made:
            made[shape] = rate_functions(local, nrow, P, ee.name)
        out.append((u_index, q_rows, made[shape]))
    system._rate_kernels = out
    return out


def rate_ranks(system, seed: int = 20131122) -> dict:
    """What one velocity and one acceleration specification add to the design equations,
    by rank at a random mechanism and configuration (generic ranks: a random point gives
    them with probability 1): for each, the independent rows (equations) and the rank of
    those rows on its own rates (unknowns) where the joints' own constraints let them move,
    all end-effectors together.  The structural unknowns are the pose equations' already
    (Eq. 28), so they are not counted again."""
    from ..task import random_mechanism
    rng = np.random.default_rng(seed)
    x = random_mechanism(system, rng)
    L = system.layout
    u = x[:L.n_structural]
    q = rng.uniform(-np.pi, np.pi, L.n_q)
    qd, qdd = rng.normal(size=L.n_q), rng.normal(size=L.n_q)
    Jv, Ja, Jv_target, Ja_target = [], [], [], []
    for u_index, q_rows, fns in path_rate_functions(system):
        vel, acc = fns.vel, fns.acc
        args = (u[u_index], q[q_rows], qd[q_rows])
        qd_sym, qdd_sym = ca.SX.sym("qd", len(q_rows)), ca.SX.sym("qdd", len(q_rows))
        V, A = ca.SX.sym("V", 6), ca.SX.sym("A", 6)
        rv = vel(args[0], args[1], qd_sym, V)
        ra = acc(args[0], args[1], args[2], qdd_sym, A)
        n = ca.Function("n", [qd_sym, V, qdd_sym, A],
                        [ca.jacobian(rv, qd_sym), ca.jacobian(rv, V),
                         ca.jacobian(ra, qdd_sym), ca.jacobian(ra, A)])
        jv, tv, ja, ta = (np.asarray(m.full()) for m in n(qd[q_rows], np.zeros(6),
                                                           qdd[q_rows], np.zeros(6)))
        full = np.zeros((jv.shape[0], L.n_q))
        full[:, q_rows] = jv
        Jv.append(full)
        full = np.zeros((ja.shape[0], L.n_q))
        full[:, q_rows] = ja
        Ja.append(full)
        Jv_target.append(tv)
        Ja_target.append(ta)

    def rank(M) -> int:
        s = np.linalg.svd(M, compute_uv=False)
        return int(np.sum(s > 1e-9 * max(1.0, s[0]))) if s.size else 0

    # the joints' own per-position constraints hold along the motion too (the planar
    # joint's slide stays in its plane): the rates move only in the null space of their
    # derivative, d/dt c(q) = (dc/dq) qdot, and so do the accelerations
    F = constraint_rates(L)
    if F is not None:
        C = np.asarray(F(u, q, qd, qdd)[0].full())
        _, sv, vt = np.linalg.svd(C)
        N = vt[int(np.sum(sv > 1e-9 * max(1.0, sv[0]))):].T
    else:
        N = np.eye(L.n_q)

    return {"velocity": {"equations": sum(rank(t) for t in Jv_target),
                         "rates": rank(np.vstack(Jv) @ N)},
            "acceleration": {"equations": sum(rank(t) for t in Ja_target),
                             "rates": rank(np.vstack(Ja) @ N)}}


def spread(count: int, m: int) -> list:
    """``count`` task positions of 1..m spread over them, the first among them."""
    return sorted({int(round(v)) for v in np.linspace(1, m, count)}) if count else []


def feasible_mixed_task(system, velocities: int, accelerations: int = 0, seed: int = 0,
                        scale: float = 1.0) -> tuple:
    """A random mechanism, the poses it reaches (:func:`~treesynth_cas.task.feasible_task`)
    and, at ``velocities`` positions spread over the task (``accelerations`` of them the
    first), random joint rates and the end-effectors' velocities and accelerations they
    make: (x, poses, :class:`~treesynth_cas.twists.Rates`, {k: qdot}, {k: qddot}), each
    qdot and qddot a column of joint values (the layout's order of one position)."""
    from ..task import feasible_task
    from ..twists import Rates, frame_acceleration, frame_velocity
    if not 0 <= accelerations <= velocities <= system.m:
        raise ValueError(f"{velocities} velocities and {accelerations} accelerations on "
                         f"{system.m} positions: at most one velocity a position, and an "
                         "acceleration only where there is a velocity")
    x, poses = feasible_task(system, seed=seed, scale=scale)
    L = system.layout
    rng = np.random.default_rng([seed, 32])
    ks = spread(velocities, system.m)
    u = x[:L.n_structural]
    held = _held_rates(L, u)

    def values_at(k):
        return L.values_at(x, k)
    qd, qdd = {}, {}
    for n, k in enumerate(ks):      # rates that keep the joints' own constraints
        qd[k], a = held(values_at(k), rng.normal(size=L.n_q),
                        rng.normal(size=L.n_q) if n < accelerations else None)
        if a is not None:
            qdd[k] = a
    rates = Rates({ee: {} for ee in L.end_effectors},
                  {ee: {} for ee in L.end_effectors} if accelerations else {})
    for (u_index, q_rows, fns), ee in zip(path_rate_functions(system), L.end_effectors):
        twist, dtwist = fns.twist, fns.dtwist
        for k in ks:
            args = (u[u_index], values_at(k)[q_rows], qd[k][q_rows])
            xi = np.asarray(twist(*args)).ravel()
            p = np.asarray(dq.translation(poses[ee][k - 1]), dtype=float)
            rates.velocities[ee][k] = np.concatenate(frame_velocity(xi, p))
            if k in qdd:
                dxi = np.asarray(dtwist(*args, qdd[k][q_rows])).ravel()
                rates.accelerations[ee][k] = np.concatenate(frame_acceleration(xi, dxi, p))
    return x, poses, rates, qd, qdd


def _held_rates(L, u):
    """(q, qdot, qddot or None) -> the nearest rates (and accelerations) that keep every
    joint's own per-position constraint c(q) = 0 along the motion: (dc/dq) qdot = 0 and
    (dc/dq) qddot + d/dt((dc/dq) qdot) = 0 (the planar joint's slide in its plane)."""
    F = constraint_rates(L)
    if F is None:
        return lambda q, qd, qdd: (qd, qdd)
    zero = np.zeros(L.n_q)

    def held(q, qd, qdd):
        C = np.asarray(F(u, q, qd, zero)[0].full())
        P = np.linalg.pinv(C)
        qd = qd - P @ (C @ qd)
        if qdd is None:
            return qd, None
        h = np.asarray(F(u, q, qd, zero)[2].full()).ravel()    # the qd-only second term
        return qd, qdd - P @ (C @ qdd + h)
    return held


def screw_rates(system, x, column: dict) -> dict:
    """(joint, screw index) -> ``[[k, rate], ...]``: the columns of ``column`` ({k: a
    rate for each of one position's joint values}) in the terms of the solutions format's
    screws (each joint's map from its values to its screws' values is linear)."""
    from ..joints import JOINTS
    L = system.layout
    out = {}
    for name, (un, _) in system.joints_of(x).items():
        b = L.block(name)
        for k in sorted(column):
            col = column[k]
            screws = JOINTS[b.type].model.screws(
                un, [[float(col[b.q_offset + i]) for i in range(b.per_position)]])
            for n, sc in enumerate(screws):
                out.setdefault((name, n), []).append([k, sc["values"][0]])
    return out
