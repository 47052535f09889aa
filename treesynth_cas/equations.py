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

import hashlib
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from . import dualquat as dq
from .joints import JOINTS
from .normalize import names as gauge_names
from .normalize import position_pairs
from .normalize import position_names as position_gauge_names
from .normalize import position_rows as position_gauge_rows
from .normalize import rows as gauge_rows
from .topology import Topology
from .topology import parse as parse_topology


@dataclass(frozen=True)
class Block:
    """Where one joint's numbers sit in x."""

    joint: str
    type: str
    structural: tuple        # (name, start, size) of each structural unknown
    per_position: int
    q_offset: int            # row of its first value inside one position's column


@dataclass
class Layout:
    """Names of every scalar of x, task and r (DESIGN.md section 3, manifest)."""

    m: int
    blocks: list
    n_structural: int
    n_q: int                 # values per position, all joints
    end_effectors: list
    rows_per_position: list  # design rows per end-effector and position (6; fewer: R3, SE(2), ...)
    x_names: list = field(default_factory=list)
    task_names: list = field(default_factory=list)
    r_names: list = field(default_factory=list)
    x_position: list = field(default_factory=list)   # k of each scalar of x, 0 if structural
    r_position: list = field(default_factory=list)   # k of each row of r, 0 if structural
    # rows that remove a gauge (:mod:`treesynth_cas.normalize`), after the joints' own
    normalization: list = field(default_factory=list)
    # design constraints (:mod:`treesynth_cas.constraints`), as their task-file objects
    constraints: list = field(default_factory=list)
    # per end-effector: None (the six components of the residual) or the rows that read
    # it on a smaller locus space (:func:`treesynth_cas.algebra.row_basis`), 6-vectors
    projections: list = field(default_factory=list)
    aux: list = field(default_factory=list)          # (name, start, size): constraints' unknowns
    sign_groups: list = field(default_factory=list)  # joints whose lines turn over together
    pinned: list = field(default_factory=list)       # joints whose direction's sign is fixed
    dropped: list = field(default_factory=list)      # (joint, "unit" | "moment") rows replaced
    # at the topology's own m, a system wider than its rows: what moves nothing (undetermined())
    undetermined: list = field(default_factory=list)

    def rotational(self, i: int) -> list:
        """For each design row of one position of end-effector ``i``: does it read the
        rotation part of the residual (the ``oriented`` method's first stage)?"""
        P = self.projections[i] if self.projections else None
        if P is None:
            return [True] * 3 + [False] * 3 if self.rows_per_position[i] == 6 else \
                [False] * self.rows_per_position[i]
        return [any(abs(c) > 0 for c in row[:3]) for row in P]

    @property
    def n_x(self) -> int:
        return self.n_structural + (self.m - 1) * self.n_q

    @property
    def n_task(self) -> int:
        return 8 * self.m * len(self.end_effectors)

    def q_index(self, joint: str, k: int, i: int = 0) -> int:
        """Index in x of value ``i`` of ``joint`` at position ``k`` (2..m)."""
        b = self.block(joint)
        return self.n_structural + (k - 2) * self.n_q + b.q_offset + i

    def block(self, joint: str) -> Block:
        # a dict built on first use: x_vector, joints_of and the normal form ask for
        # every joint's block at every position of every start
        by_name = self.__dict__.get("_by_joint")
        if by_name is None:
            by_name = self.__dict__["_by_joint"] = {b.joint: b for b in self.blocks}
        return by_name[joint]


COMPONENTS = ("x", "y", "z", "dx", "dy", "dz")


def _locus_name(B) -> str:
    rot = int(sum(1 for row in B if any(abs(c) > 0 for c in row[:3])))
    trans = len(B) - rot
    return {(1, 2): "SE(2), planar", (3, 0): "SO(3), spherical", (0, 3): "R3",
            (0, 2): "R2"}.get((rot, trans), f"{len(B)}-dimensional")


def _row_names(P) -> list:
    """Names of the design rows of one position: the residual's components where a row
    reads one of them alone, else ``L0``, ``L1``, ... (a row of the locus basis)."""
    if P is None:
        return list(COMPONENTS)
    out = []
    for i, row in enumerate(P):
        nz = [k for k, c in enumerate(row) if c != 0]
        out.append(COMPONENTS[nz[0]] if len(nz) == 1 and row[nz[0]] == 1 else f"L{i}")
    return out


def _layout(t: Topology, m: int, rows: list = None, normalization: list = (),
            plan=None, projections: list = None) -> Layout:
    """Where every scalar of x, task and r sits.  ``rows``: design rows per position of
    each end-effector (6, or 3 for a path whose locus space has no rotation: R3
    paths); derived from the locus space when not given (a loaded manifest gives
    them, so that loading a cached system needs no sympy).  ``normalization``: the
    gauge-removing rows, named after the joints' structural constraints.  ``plan``:
    design constraints (:func:`treesynth_cas.constraints.resolve`), whose rows come
    after the joints' own, whose common points are unknowns after the joints', and
    whose locus spaces (``projections``, derived when not given) set the design rows
    of the paths they shrink."""
    blocks, start, q_off = [], 0, 0
    for j in t.joints:
        model = JOINTS[j.type].model
        structural = []
        for name, size in model.unknowns:
            structural.append((name, start, size))
            start += size
        blocks.append(Block(j.name, j.type, tuple(structural), model.per_position, q_off))
        q_off += model.per_position
    aux = []
    for name, size in (plan.aux() if plan else []):
        aux.append((name, start, size))
        start += size
    if projections is None:
        projections = [None] * len(t.end_effectors)
        if plan:
            from .algebra import row_basis
            from .counts import path_locus
            for i, ee in enumerate(t.end_effectors):
                space, basis = path_locus(ee, plan)
                if basis is not None and space.d < 6:
                    projections[i] = row_basis(basis)
    if rows is None:
        from .algebra import locus_space
        rows = [len(P) if P is not None else
                (6 if locus_space(frozenset(j.type for j in ee.joints)).dR else 3)
                for ee, P in zip(t.end_effectors, projections)]
    L = Layout(m, blocks, start, q_off, [ee.name for ee in t.end_effectors], rows,
               normalization=[list(item) for item in normalization],
               constraints=plan.to_list() if plan else [],
               projections=[None if P is None else [list(map(float, r)) for r in P]
                            for P in projections] if any(P is not None for P in projections)
               else [], aux=aux, sign_groups=plan.sign_groups() if plan else [],
               pinned=plan.pinned() if plan else [])
    L.__dict__["_plan"] = plan
    for b in blocks:
        for name, _, size in b.structural:
            L.x_names += [f"{b.joint}.{name}"] if size == 1 and name == "pitch" else \
                [f"{b.joint}.{name}[{i}]" for i in range(size)]
    for name, _, size in aux:
        L.x_names += [f"{name}[{i}]" for i in range(size)]
    L.x_position = [0] * len(L.x_names) + [k for k in range(2, m + 1) for _ in range(q_off)]
    for k in range(2, m + 1):
        for b in blocks:
            L.x_names += ([f"{b.joint}.q{k}"] if b.per_position == 1 else
                          [f"{b.joint}.q{k}[{i}]" for i in range(b.per_position)])
    for ee in L.end_effectors:
        L.task_names += [f"{ee}.P{k}[{c}]" for k in range(1, m + 1) for c in range(8)]
    for i, (ee, nrow) in enumerate(zip(L.end_effectors, rows)):
        P = L.projections[i] if L.projections else None
        use = _row_names(P) if P is not None else (list(COMPONENTS) if nrow == 6
                                                     else list(COMPONENTS[3:]))
        L.r_names += [f"{ee}.k{k}.{c}" for k in range(2, m + 1) for c in use]
        L.r_position += [k for k in range(2, m + 1) for _ in use]
    # the constraints, counted on numbers: each model returns one expression per row
    zeros = [0.0] * L.n_structural
    names, _, drop = _structural_rows(L, zeros)
    L.dropped = [list(d) for d in sorted(drop)]
    L.r_names += names
    L.r_position += [0] * (len(L.r_names) - len(L.r_position))
    models = [(b, JOINTS[b.type].model) for b in blocks]
    per_k = [(b, i) for b, model in models
             for i in range(len(model.position_constraints(_unknowns(b, zeros),
                                                           [0.0] * b.per_position)))]
    slide = position_gauge_names(L.normalization)
    L.r_names += [f"{b.joint}.k{k}.c{i}" for k in range(2, m + 1) for b, i in per_k] + \
        [name.replace("gauge:", f"gauge k{k}:") for k in range(2, m + 1) for name in slide]
    L.r_position += [k for k in range(2, m + 1) for _ in per_k] + \
        [k for k in range(2, m + 1) for _ in slide]
    return L


# the joints' own rows a design constraint can replace: index in model.constraints()
_OWN_ROW = {"unit": 0, "moment": 1}


def _axis_of(L: Layout, u):
    """joint -> (s, s0 or None) on the structural unknowns ``u``."""
    def axis_of(joint):
        b = L.block(joint)
        un = _unknowns(b, u)
        key, partner, _ = JOINTS[b.type].model.lines[0]
        return un[key], (un[partner] if partner else None)
    return axis_of


def _plan(L: Layout):
    return L.__dict__.get("_plan")


def _structural_rows(L: Layout, u) -> tuple:
    """(names, expressions, the joints' own rows replaced) of the rows on the structural
    unknowns alone: each joint's constraints but those a design constraint replaces, the
    design constraints (Eq. 29's c), the gauge-removing rows."""
    names, out = [], []
    plan = _plan(L)
    drop = set()
    design = []
    if plan:
        from .constraints import rows
        aux = {name: [u[start + i] for i in range(size)] for name, start, size in L.aux}
        design, drop = rows(plan, _axis_of(L, u), aux)
    for b in L.blocks:
        own = JOINTS[b.type].model.constraints(_unknowns(b, u))
        skip = {_OWN_ROW[what] for joint, what in drop if joint == b.joint}
        for i, e in enumerate(own):
            if i not in skip:
                names.append(f"{b.joint}.c{i}")
                out.append(e)
    names += [f"con: {name}" for name, _ in design]
    out += [e for _, e in design]
    names += gauge_names(L.normalization)
    out += gauge_rows(L, u, L.normalization)
    return names, out, drop


def _unknowns(block: Block, u) -> dict:
    """The joint's structural unknowns as lists of scalars, from the vector ``u``."""
    return {name: [u[start + i] for i in range(size)] for name, start, size in block.structural}


def unit_lines(un: dict, sqrt, model) -> dict:
    """The same lines with unit direction and a moment orthogonal to it.

    Plucker coordinates are homogeneous, so (s, s0) and (s, s0)/|s| are one line;
    the kinematics evaluated on unit lines cannot lower the residual by shrinking
    a direction, while the constraint rows |s|^2 = 1, s.s0 = 0 still fix the scale."""
    out = dict(un)
    for key, partner, _ in model.lines:
        s = un[key]
        inv = 1 / sqrt(dq.dot(s, s))
        out[key] = dq.scale(inv, s)
        if partner:
            s0 = dq.scale(inv, un[partner])
            out[partner] = dq.sub(s0, dq.scale(dq.dot(out[key], s0), out[key]))
    return out


def _chain_motion(blocks, u, q, cos, sin, sqrt=None):
    """Forward kinematics of relative displacements along a path (Eq. 3);
    with ``sqrt`` given, on the unit lines (:func:`unit_lines`)."""
    D = (1, 0, 0, 0, 0, 0, 0, 0)
    for b in blocks:
        model = JOINTS[b.type].model
        vals = [q[b.q_offset + i] for i in range(b.per_position)]
        un = _unknowns(b, u)
        if sqrt is not None:
            un = unit_lines(un, sqrt, model)
        D = dq.dqmul(D, model.motion(un, vals, cos, sin))
    return D


@dataclass
class _Kernel:
    """One end-effector's design equations at one position, in SX, on its path only."""

    ee: str
    u_index: np.ndarray      # entries of x that are structural unknowns of the path
    q_rows: np.ndarray       # rows of one position's column of values, for the path
    nrow: int
    fk: ca.Function          # (u, q) -> Q
    res: ca.Function         # (u, q, Pk, P1) -> r
    jac: ca.Function         # (u, q, Pk, P1) -> (r, [dr/du dr/dq]^T), dense


def path_blocks(L: Layout, ee) -> tuple:
    """The joints on the path root -> ``ee``: where their structural unknowns sit in x
    (``u_index``), their rows in one position's column of values (``q_rows``), and
    their blocks renumbered from 0 on the path alone (``local``)."""
    path = [L.block(j.name) for j in ee.joints]
    u_index = np.array([start + i for b in path for _, start, size in b.structural
                        for i in range(size)], dtype=int)
    q_rows = np.array([b.q_offset + i for b in path for i in range(b.per_position)], dtype=int)
    local, ustart, qstart = [], 0, 0
    for b in path:
        structural = []
        for name, _, size in b.structural:
            structural.append((name, ustart, size))
            ustart += size
        local.append(Block(b.joint, b.type, tuple(structural), b.per_position, qstart))
        qstart += b.per_position
    return u_index, q_rows, local


def _kernels(t: Topology, L: Layout, normalize: bool = False) -> list:
    """One kernel per end-effector; paths with the same joint types share one
    Function, so the generated C holds each distinct path once."""
    out, shared = [], {}
    for i, (ee, nrow) in enumerate(zip(t.end_effectors, L.rows_per_position)):
        u_index, q_rows, local = path_blocks(L, ee)
        P = L.projections[i] if L.projections else None
        signature = "".join(b.type for b in local) + f"_{nrow}"
        if P is not None:
            signature += "_L" + hashlib.sha256(repr(P).encode()).hexdigest()[:8]
        if signature not in shared:
            shared[signature] = _path_functions(local, nrow, signature, normalize, P)
        out.append(_Kernel(ee.name, u_index, q_rows, nrow, *shared[signature]))
    return out


def project(r, P):
    """The design rows of one position: the residual's six components ``r`` read by
    the rows ``P`` of a locus basis (a component alone where a row is one), or all six."""
    if P is None:
        return list(r)
    out = []
    for row in P:
        nz = [k for k, c in enumerate(row) if c != 0]
        if len(nz) == 1 and row[nz[0]] == 1:
            out.append(r[nz[0]])
        else:
            out.append(sum(row[k] * r[k] for k in nz))
    return out


def _path_functions(local: list, nrow: int, signature: str, normalize: bool, P=None) -> tuple:
    n_u = sum(size for b in local for _, _, size in b.structural)
    n_q = sum(b.per_position for b in local)
    u, q = ca.SX.sym("u", n_u), ca.SX.sym("q", n_q)
    Pk, P1 = ca.SX.sym("Pk", 8), ca.SX.sym("P1", 8)
    Q = _chain_motion(local, u, q, ca.cos, ca.sin, ca.sqrt if normalize else None)
    target = dq.dqmul([Pk[i] for i in range(8)], dq.dqconj([P1[i] for i in range(8)]))
    r = dq.vector_residual(Q, target)
    r = ca.vertcat(*(project(r, P) if P is not None else r if nrow == 6 else r[3:]))
    return (ca.Function(f"fk_{signature}", [u, q], [ca.vertcat(*Q)], ["u", "q"], ["Q"]),
            ca.Function(f"res_{signature}", [u, q, Pk, P1], [r], ["u", "q", "Pk", "P1"], ["r"]),
            ca.Function(f"jac_{signature}", [u, q, Pk, P1],
                        [r, ca.densify(ca.vertcat(ca.jacobian(r, u).T, ca.jacobian(r, q).T))],
                        ["u", "q", "Pk", "P1"], ["r", "JT"]))


def constraint_rows(L: Layout, u, q, cos=ca.cos, sin=ca.sin) -> tuple:
    """Every joint's constraints, the design constraints and the gauge rows on the
    structural unknowns ``u`` and, at one position, the joints' constraints on their
    values ``q`` (any scalar type, with its ``cos`` and ``sin``): two lists, in the
    layout's row order."""
    cq = []
    for b in L.blocks:
        model = JOINTS[b.type].model
        cq += model.position_constraints(_unknowns(b, u),
                                         [q[b.q_offset + i] for i in range(b.per_position)])
    return _structural_rows(L, u)[1], cq + position_gauge_rows(L, u, q, L.normalization,
                                                                cos, sin)


def _constraints(L: Layout):
    """SX functions: structural constraints c(u) with their Jacobian, and the
    per-position ones cq(u, q) with theirs."""
    u = ca.SX.sym("u", L.n_structural)
    q = ca.SX.sym("q", L.n_q)
    c, cq = constraint_rows(L, u, q)
    c = ca.vertcat(*c) if c else ca.SX(0, 1)
    cq = ca.vertcat(*cq) if cq else ca.SX(0, 1)
    return (ca.Function("constraints", [u], [c, ca.jacobian(c, u).T]),
            ca.Function("position_constraints", [u, q],
                        [cq, ca.densify(ca.vertcat(ca.jacobian(cq, u).T, ca.jacobian(cq, q).T))]))


class _RowAssembler:
    """Builds the sparse Jacobian from kernel outputs that hold it row by row.

    Each kernel gives the transposed Jacobian of its rows, dense on the path's
    unknowns: after ``map`` the values of consecutive rows lie one after the
    other, columns ascending -- exactly the compressed-column storage of J^T.
    So J^T is one MX over the concatenated outputs, and J one transpose: no
    permutation of nonzeros is stored in the generated code.
    """

    def __init__(self):
        self.columns, self.values = [], []   # per row of J: its columns; value blocks

    def rows(self, values: ca.MX, columns_per_row: list):
        self.columns += [np.asarray(c, dtype=int) for c in columns_per_row]
        self.values.append(ca.vec(values))

    def build(self, ncol: int) -> ca.MX:
        colind = np.concatenate([[0], np.cumsum([len(c) for c in self.columns])]).astype(int)
        row = np.concatenate(self.columns).astype(int) if self.columns else np.zeros(0, int)
        spT = ca.Sparsity(ncol, len(self.columns), colind.tolist(), row.tolist())
        return ca.MX(spT, ca.vertcat(*self.values)).T


class DesignSystem:
    """The compiled design equations of one topology at m positions.

    ``residual(x, task) -> r``, ``jacobian(x, task) -> (r, J)`` and
    ``fk(x) -> poses`` are CasADi Functions with named inputs and outputs;
    ``layout`` names every scalar of x, task and r.
    """

    def __init__(self, topology: Topology, m: int, layout: Layout, residual, jacobian, fk,
                 counts=None, name: str = None):
        self.name = name
        self.topology = topology
        self.m = m
        self.layout = layout
        self.residual = residual
        self.jacobian = jacobian
        self.fk = fk
        self.counts = counts

    @property
    def shape(self) -> tuple:
        return self.jacobian.sparsity_out(1).shape

    @property
    def square(self) -> bool:
        rows, cols = self.shape
        return rows == cols

    @property
    def exact(self) -> bool:
        """The system is at the topology's own m (Eq. 42): a task it solves is reached
        exactly, and a point that misses it is no solution, square system or not."""
        c = self.counts
        if c is not None:
            return bool(c.m.is_finite and c.m == self.m)
        m = ((getattr(self, "manifest", None) or {}).get("counts") or {}).get("m")
        return m is not None and str(m) == str(self.m)

    @property
    def gauge(self) -> int:
        """Freedoms of x that change no motion, left after the normalization rows: see
        :func:`gauge_of`."""
        if self.counts is None:
            return None
        return gauge_of(self.layout, self.counts)[0]

    # -- numbers in and out ---------------------------------------------------------
    def task_vector(self, poses: dict) -> np.ndarray:
        """Absolute poses {E1: [8-vectors, m of them], ...} -> the task input."""
        out = []
        for ee in self.layout.end_effectors:
            ps = poses[ee]
            if len(ps) != self.m:
                raise ValueError(f"{ee} has {len(ps)} poses; this system takes {self.m}")
            out += [float(c) for p in ps for c in p]
        return np.array(out)

    def x_vector(self, joints: dict) -> np.ndarray:
        """Mechanism -> x.  ``joints`` maps joint names to (unknowns, values) with
        ``values[k - 2]`` the joint's values at position k."""
        L = self.layout
        x = np.zeros(L.n_x)
        for b in L.blocks:
            un, values = joints[b.joint]
            for name, start, size in b.structural:
                x[start:start + size] = np.ravel(un[name])[:size]
            if len(values) != self.m - 1:
                raise ValueError(f"{b.joint} has values at {len(values)} positions; "
                                 f"this system takes {self.m - 1} (k = 2..{self.m})")
            for k, v in enumerate(values, start=2):
                for i in range(b.per_position):
                    x[L.q_index(b.joint, k, i)] = v[i]
        return self.with_aux(x)

    def with_aux(self, x) -> np.ndarray:
        """x with the constraints' own unknowns (the common point of concurrent axes)
        set from its lines: the point nearest to all of them."""
        plan = _plan(self.layout)
        if not plan or not self.layout.aux:
            return x
        from .constraints import nearest_point
        x = np.array(x, dtype=float)
        axis_of = _axis_of(self.layout, x)
        where = {name: (start, size) for name, start, size in self.layout.aux}
        for i, (members, p) in enumerate(plan.points):
            if p is None:
                lines = []
                for j in members:
                    sv, s0 = (np.asarray(v, dtype=float) for v in axis_of(j))
                    n = np.linalg.norm(sv)
                    lines.append((sv / n, s0 / n - (sv @ s0) / n ** 3 * sv))
                start, size = where[f"point{i}"]
                x[start:start + size] = nearest_point(lines)
        return x

    @property
    def constraints(self) -> list:
        """The design constraints of the system, as task-file objects."""
        return list(self.layout.constraints)

    def check_task(self, poses: dict, tol: float = 1e-8) -> None:
        """Raise ValueError naming the end-effector and pose where a task leaves the
        locus space the design constraints give a path (planar about z, spherical about
        a point): its design rows read only that space, so such a pose could not be told
        from a reachable one."""
        L = self.layout
        for i, ee in enumerate(L.end_effectors):
            P = L.projections[i] if L.projections else None
            if P is None:
                continue
            B = np.asarray(P, dtype=float)
            first = np.asarray(poses[ee][0], dtype=float)
            for k, pose in enumerate(poses[ee][1:], start=2):
                D = np.asarray(dq.dqmul(np.asarray(pose, dtype=float), dq.dqconj(first)))
                v = D[[1, 2, 3, 5, 6, 7]]
                off = float(np.linalg.norm(v - B.T @ (B @ v)))
                if off > tol * max(1.0, float(np.linalg.norm(v))):
                    raise ValueError(
                        f"{ee}, pose {k}: the design constraints make the locus space of its "
                        f"path {_locus_name(B)}, and the motion from pose 1 to pose {k} leaves "
                        f"it (by {off:.3g}): no mechanism with these constraints reaches it")

    def joints_of(self, x) -> dict:
        """Inverse of :meth:`x_vector`."""
        L = self.layout
        x = np.asarray(x, dtype=float).ravel()
        out = {}
        for b in L.blocks:
            un = {name: x[start:start + size].copy() for name, start, size in b.structural}
            values = [[x[L.q_index(b.joint, k, i)] for i in range(b.per_position)]
                      for k in range(2, self.m + 1)]
            out[b.joint] = (un, values)
        return out

    def mechanism(self, x) -> list:
        """x -> the joints of the solutions format (DESIGN.md section 3)."""
        return [{"name": name, "type": self.layout.block(name).type,
                 "screws": JOINTS[self.layout.block(name).type].model.screws(un, values)}
                for name, (un, values) in self.joints_of(x).items()]

    def x_from_mechanism(self, joints: list) -> np.ndarray:
        """Solutions-format joints -> x."""
        by_name = {j["name"]: j for j in joints}
        parsed = {}
        for b in self.layout.blocks:
            if b.joint not in by_name:
                raise KeyError(f"the mechanism has no joint {b.joint}")
            parsed[b.joint] = JOINTS[b.type].model.from_screws(by_name[b.joint]["screws"])
        return self.x_vector(parsed)

    def max_residual(self, x, task) -> float:
        return float(np.max(np.abs(np.asarray(self.residual(x, task)))))

    def expand(self) -> "DesignSystem":
        """The same Functions as SX graphs (every map unrolled): the SX virtual machine."""
        return DesignSystem(self.topology, self.m, self.layout, self.residual.expand(),
                            self.jacobian.expand(), self.fk.expand(), self.counts, self.name)


def as_plan(constraints, t: Topology):
    """A :class:`~treesynth_cas.constraints.Plan` from constraints given as a Plan,
    :class:`~treesynth_cas.constraints.Constraint` objects, texts (``"parallel R4 R5"``)
    or task-file objects; None when there are none."""
    if not constraints:
        return None
    from . import constraints as cons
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
    from .counts import fmt, tree_counts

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
    if normalization is None:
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
        cols = [L.q_index(b.joint, k, i) for k in range(2, L.m + 1) for i in range(b.per_position)]
        sub = pure[:, cols]
        d = int(np.sum(np.linalg.svd(sub, compute_uv=False) > 1e-6)) if sub.size else 0
        if d:
            out.append([f"{b.joint}.q", d])
    return out


def _undetermined_at_a_task(system) -> list:
    from .task import feasible_task
    try:
        x, poses = feasible_task(system, seed=0)
    except ValueError:
        return []
    return undetermined(system, x, system.task_vector(poses))


C_NAME_CHARS = 96      # file names (NAME.c, NAME.so, .NAME.so.xxxx) stay under 255 bytes


def gauge_of(L: Layout, counts) -> tuple:
    """(gauge, its structural part) of a layout: unknowns minus constraint rows minus the
    rank-derived ``ns + (m - 1) nj`` -- freedoms of x that change no motion -- and the
    same over the structural unknowns alone (``n_structural`` - their constraints - ns).
    A run of prismatic joints has one for each direction that can turn inside the span
    of the run (``PP``: 2), ``TS`` the Hooke joint's frame (3), ``SS`` one turn in the
    joint values at each position (6, none structural)."""
    m = L.m
    n_constraints = len(L.r_names) - sum(L.rows_per_position) * (m - 1)
    structural_rows = sum(p == 0 for p in L.r_position[len(L.r_position) - n_constraints:])
    return (L.n_x - n_constraints - (counts.ns + (m - 1) * counts.nj),
            L.n_structural - structural_rows - counts.ns)


def _normalization(t, m: int, counts, name: str, plan=None) -> list:
    """The gauge-removing rows of ``t`` at ``m``: none unless m is the topology's own and
    the system without them is wide by a gauge."""
    if not (counts.m.is_finite and counts.m == m):
        return []
    gauge, structural = gauge_of(_layout(t, m, plan=plan), counts)
    if gauge > 0 and structural == 0:
        items = position_pairs(t)        # a slide or a turn two joints share, a row a position
        if items and len(items) * (m - 1) == gauge:
            return items
    if gauge <= 0 or structural != gauge:
        return []       # none; or one in the joint values, which no row here removes
    plain = compile(t, m, name=name, normalization=[], constraints=plan)
    from .normalize import choose
    from .task import feasible_task
    x, poses = feasible_task(plain, seed=0)
    return choose(plain, x, plain.task_vector(poses))


def c_name(topology, m: int, plan=None) -> str:
    """A C identifier for a topology at m positions, one-to-one with the canonical
    text: '-(' -> 'o', ',' -> 'c', ')' -> 'x' (``RR-(RR,R,R)``, 3 -> ``treesynth_RRoRRcRcRx_m3``).
    A long text keeps its first characters and a hash of the whole."""
    from .topology import format_topology
    text = format_topology(topology) if isinstance(topology, Topology) else topology
    enc = text.replace("-(", "o").replace("(", "o").replace(",", "c").replace(")", "x")
    if len(enc) > C_NAME_CHARS:
        enc = enc[:C_NAME_CHARS - 17] + "_" + hashlib.sha256(text.encode()).hexdigest()[:16]
    if plan:
        # constraints change the equations: their own name (and cache entry)
        return f"treesynth_{enc}_m{m}_c" + hashlib.sha256(plan.key.encode()).hexdigest()[:10]
    return f"treesynth_{enc}_m{m}"
