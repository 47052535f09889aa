"""Topology + number of positions -> CasADi design equations (Eqs. 27, 35).

For every end-effector i and position k = 2..m the design equation is

    prod_{j on the path root -> i} exp(dtheta_kj / 2 S_j)  =  +- P^i_1k,   P^i_1k = P^i_k (P^i_1)^-1

written as the six vector components of ``Q_fk (x) conj(P_1k)`` (zero exactly
when ``Q_fk = +-P_1k`` for unit dual quaternions, DESIGN.md section 5); a path
whose locus space is R3 contributes only the three translational components.
Then come the constraints of every joint (|s|^2 - 1, s.s0, and its own).

Built for structure: one SX kernel per end-effector, mapped over the m - 1
positions with CasADi ``map``, so graph size, C size and compile time grow with
the number of branches and not with branches x m.  Everything is assembled in
MX; the Jacobian is CasADi's exact sparse Jacobian of that graph.
"""

from __future__ import annotations

import numpy as np

from ..files import sha256
from ..normalize import position_pairs, slides
from ..topology import Topology
from ..topology import parse as parse_topology
from .layout import _layout, gauge_of
from .system import DesignSystem


def as_plan(constraints, t: Topology):
    """A :class:`~treesynth_cas.constraints.Plan` from constraints given as a Plan,
    :class:`~treesynth_cas.constraints.Constraint` objects, texts (``"parallel R4 R5"``)
    or task-file objects; None when there are none."""
    if not constraints:
        return None
    from .. import constraints as cons
    if isinstance(constraints, cons.Plan):
        return constraints
    items = [c if isinstance(c, cons.Constraint) else
             cons.parse(c, f"constraint {i + 1}") if isinstance(c, str) else
             cons.from_dict(c, f"constraint {i + 1}") for i, c in enumerate(constraints)]
    return cons.resolve(items, t)


def compile(topology, positions: int = None, name: str = None,
            normalize: bool = False, normalization: list = None,
            constraints=None) -> DesignSystem:
    """Compile a topology into CasADi design equations at ``positions`` positions.

    ``positions`` defaults to the rank-derived m (Eq. 42) when it is an integer.  At
    that m a tree whose unknowns carry a gauge (a run of prismatic joints, ``TS``) gets
    the rows that remove it (:mod:`treesynth_cas.normalize`), chosen at a random
    feasible point, so that its system is square and its roots isolated; or give
    ``normalization`` (as a manifest records it).  ``constraints``: design constraints
    between joint axes (:func:`as_plan`), whose rows join the system (Eq. 29's c) and
    whose counts set m.
    """
    import casadi as ca         # here: a system loaded from the cache needs none of it
    from ..counts import fmt, tree_counts
    from .kernels import _RowAssembler, _constraints, _kernels

    t = parse_topology(topology) if isinstance(topology, str) else topology
    plan = as_plan(constraints, t)
    counts = tree_counts(t, plan)
    if positions is None:
        m = counts.m
        if not (m.is_finite and m.is_integer and m >= 2):
            raise ValueError(f"{t} needs m = {fmt(m)} positions (Eq. 42), which is not an "
                             "integer of at least 2: give the number of positions")
        positions = int(m)
    if int(positions) != positions or positions < 2:
        raise ValueError(f"the number of positions must be an integer of at least 2, not {positions}")
    m = int(positions)
    name = name or c_name(t, m, plan)
    chosen = normalization is None
    if chosen:
        normalization = _normalization(t, m, counts, name, plan)
    L = _layout(t, m, normalization=normalization, plan=plan)
    kernels = _kernels(t, L, normalize)
    cons, pcons = _constraints(L)

    x = ca.MX.sym("x", L.n_x)
    task = ca.MX.sym("task", L.n_task)
    u = x[:L.n_structural]
    Q = ca.reshape(x[L.n_structural:], L.n_q, m - 1)
    rows, res_rows, poses = [], [], []
    J = _RowAssembler()
    for i, k in enumerate(kernels):
        P = ca.reshape(task[8 * m * i:8 * m * (i + 1)], 8, m)
        uk, qk = x[k.u_index.tolist()], Q[k.q_rows.tolist(), :]
        r_k, JT = k.jac.map(m - 1)(uk, qk, P[:, 1:], P[:, 0])
        rows.append(ca.vec(r_k))
        # the residual alone from the residual kernel: the Jacobian kernel computes
        # every derivative even when its JT output is not wanted (3.5 us against the
        # residual kernel's 1.x on Table 5, and LM takes 2-4 residuals per Jacobian)
        res_rows.append(ca.vec(k.res.map(m - 1)(uk, qk, P[:, 1:], P[:, 0])))
        poses.append(k.fk.map(m - 1)(uk, qk))
        J.rows(JT, [np.concatenate([k.u_index, L.n_structural + pos * L.n_q + k.q_rows])
                    for pos in range(m - 1) for _ in range(k.nrow)])
    c, dcT = cons(u)
    rows.append(c)
    res_rows.append(c)
    r_of_dc, c_of_dc = dcT.sparsity().get_triplet()       # J^T pattern of the constraints
    J.rows(dcT.nz[:] if dcT.nnz() else ca.MX(0, 1),
           [np.asarray(r_of_dc, dtype=int)[np.asarray(c_of_dc) == i] for i in range(c.numel())])
    if pcons.numel_out(0):
        nc = pcons.numel_out(0)
        cq, JTq = pcons.map(m - 1)(u, Q)
        rows.append(ca.vec(cq))
        res_rows.append(ca.vec(cq))
        J.rows(JTq, [np.concatenate([np.arange(L.n_structural),
                                     L.n_structural + pos * L.n_q + np.arange(L.n_q)])
                     for pos in range(m - 1) for _ in range(nc)])
    r = ca.vertcat(*rows)
    Jm = J.build(L.n_x)

    residual = ca.Function(f"{name}_residual", [x, task], [ca.vertcat(*res_rows)],
                           ["x", "task"], ["r"])
    jacobian = ca.Function(f"{name}_jacobian", [x, task], [r, Jm], ["x", "task"], ["r", "J"])
    fk = ca.Function(f"{name}_fk", [x], [ca.horzcat(*poses)], ["x"], ["poses"])
    system = DesignSystem(t, m, L, residual, jacobian, fk, counts, name)
    if chosen and slides(normalization) and not _isolates(system):
        # rows at every position that leave no isolated root (the design rows themselves
        # dependent): the tree stays wide, its roots reported as not isolated
        return compile(t, m, name, normalize, [], plan)
    if system.exact and not system.square and L.n_x > len(L.r_names):
        L.undetermined = _undetermined_at_a_task(system)
    return system


def undetermined(system, x, task) -> list:
    """What moves no end-effector at ``x``: [name, dimension] for each joint's structural
    unknowns (``R5``) and each constraint point that the null space of the Jacobian reaches
    (SVD, relative 1e-9), and the joint values of a joint over all positions (``R5.q``)
    that move alone, not with a structural freedom."""
    L = system.layout
    J = np.asarray(system.jacobian(x, task)[1].full())
    _, sv, vt = np.linalg.svd(J)
    rank = int(np.sum(sv > 1e-9 * sv[0])) if sv.size else 0
    N = vt[rank:]
    if not len(N):
        return []

    def dim(cols):
        sub = N[:, cols]
        s = np.linalg.svd(sub, compute_uv=False) if sub.size else np.zeros(0)
        return int(np.sum(s > 1e-6))
    out = []
    for b in L.blocks:
        cols = [start + i for _, start, size in b.structural for i in range(size)]
        if cols and dim(cols):
            out.append([b.joint, dim(cols)])
    for name, start, size in L.aux:
        if dim(list(range(start, start + size))):
            out.append([name, dim(list(range(start, start + size)))])
    # joint values that move alone (SS: a turn about the line through both centres), not
    # with a structural freedom: the null vectors whose structural part vanishes
    Ns = N[:, :L.n_structural]
    _, ss, ct = np.linalg.svd(Ns.T) if Ns.size else (None, np.zeros(0), np.eye(len(N)))
    pure = ct[int(np.sum(ss > 1e-6)):] @ N
    for b in L.blocks:
        sub = pure[:, L.value_indices(b.joint)]
        d = int(np.sum(np.linalg.svd(sub, compute_uv=False) > 1e-6)) if sub.size else 0
        if d:
            out.append([f"{b.joint}.q", d])
    return out


def _undetermined_at_a_task(system) -> list:
    from ..task import feasible_task
    try:
        x, poses = feasible_task(system, seed=0)
    except ValueError:
        return []
    return undetermined(system, x, system.task_vector(poses))


C_NAME_CHARS = 96      # file names (NAME.c, NAME.so, .NAME.so.xxxx) stay under 255 bytes


def _normalization(t, m: int, counts, name: str, plan=None) -> list:
    """The gauge-removing rows of ``t`` at ``m``: none unless m is the topology's own and
    the system without them is wide by a gauge."""
    if not (counts.m.is_finite and counts.m == m):
        return []
    gauge, structural = gauge_of(_layout(t, m, plan=plan), counts)
    if gauge > 0 and structural == 0:
        items = position_pairs(t)        # a slide or a turn two joints share, a row a position
        if items and len(items) * (m - 1) == gauge:
            return items        # kept if they isolate the roots (compile checks)
    if gauge <= 0 or structural != gauge:
        return []       # none; or one in the joint values, which no row here removes
    plain = compile(t, m, name=name, normalization=[], constraints=plan)
    from ..normalize import choose
    from ..task import feasible_task
    x, poses = feasible_task(plain, seed=0)
    return choose(plain, x, plain.task_vector(poses))


def _isolates(system) -> bool:
    """Whether ``system``'s Jacobian at a random feasible point is square and
    nonsingular.  Where the design rows themselves are dependent there (``SS-(R,T)`` at its
    m = 5: 56 rows of rank 54), gauge rows at every position would give a square system
    with no isolated root, and no start would ever count."""
    from ..normalize import _rank
    from ..task import feasible_task
    try:
        x, poses = feasible_task(system, seed=0)
    except ValueError:
        return False
    J = np.asarray(system.jacobian(x, system.task_vector(poses))[1].full())
    return J.shape[0] == J.shape[1] == _rank(J)


def c_name(topology, m: int, plan=None) -> str:
    """A C identifier for a topology at m positions, one-to-one with the canonical
    text: '-(' -> 'o', ',' -> 'c', ')' -> 'x' (``RR-(RR,R,R)``, 3 -> ``treesynth_RRoRRcRcRx_m3``).
    A long text keeps its first characters and a hash of the whole."""
    from ..topology import format_topology
    text = format_topology(topology) if isinstance(topology, Topology) else topology
    enc = text.replace("-(", "o").replace("(", "o").replace(",", "c").replace(")", "x")
    if len(enc) > C_NAME_CHARS:
        enc = enc[:C_NAME_CHARS - 17] + "_" + sha256(text.encode()).hexdigest()[:16]
    if plan:
        # constraints change the equations: their own name (and cache entry)
        return f"treesynth_{enc}_m{m}_c" + sha256(plan.key.encode()).hexdigest()[:10]
    return f"treesynth_{enc}_m{m}"
