"""The layout of a design system: its unknowns (x) and rows (r), named and in order;
the rows on the structural unknowns alone (the joints' own, the design constraints,
the gauge-removing rows)."""

from __future__ import annotations

from .. import dualquat as dq
from ..joints import JOINTS
from ..normalize import names as gauge_names
from ..normalize import position_names as position_gauge_names
from ..normalize import rows as gauge_rows
from ..records import field, record
from ..topology import Topology


@record(frozen=True)
class Block:
    """Where one joint's numbers sit in x."""

    joint: str
    type: str
    structural: tuple        # (name, start, size) of each structural unknown
    per_position: int
    q_offset: int            # row of its first value inside one position's column


@record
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
    # a mixed task (issue 32, :mod:`.mixed`): the positions with a velocity and with an
    # acceleration; their rates sit in x after the positions' values, one column of n_q
    # each, their targets in the task after the poses, 6 per end-effector each
    velocity_positions: list = field(default_factory=list)
    acceleration_positions: list = field(default_factory=list)
    # for each row after the pose system's (a mixed task's rate rows): does it read no
    # position of a line (the twist's and acceleration's angular part, the joints' own
    # constraint rates)?  The ``oriented`` method's first stage keeps those alone
    rate_rotational: list = field(default_factory=list)

    @property
    def n_specs(self) -> int:
        """Rate specifications: velocities and accelerations (each a column of rates)."""
        return len(self.velocity_positions) + len(self.acceleration_positions)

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
        return self.n_structural + (self.m - 1 + self.n_specs) * self.n_q

    @property
    def n_task(self) -> int:
        return (8 * self.m + 6 * self.n_specs) * len(self.end_effectors)

    @property
    def n_design(self) -> int:
        """The design rows (Eq. 35: each end-effector's poses), first in r; the rows after
        them -- the joints' own, the design constraints, the gauge rows -- say that every
        line is a line and every constraint holds, whatever the task."""
        return sum(self.rows_per_position) * (self.m - 1)

    def design_rows(self):
        """A mask of r's rows that carry the task (Eq. 35's design rows, then a mixed task's
        velocity and acceleration rows), against those that must hold whatever the task (the
        joints' own, the design constraints, the gauge rows, the joints' constraint rates):
        what a least-squares fit may miss and what it may not."""
        import numpy as np
        n_rate = len(self.rate_rotational)
        soft = np.zeros(len(self.r_names), dtype=bool)
        soft[:self.n_design] = True
        if n_rate:
            per = n_rate // self.n_specs              # one specification's rows
            ee_rows = sum(self.rows_per_position)
            start = len(self.r_names) - n_rate
            for i in range(self.n_specs):
                soft[start + i * per:start + i * per + ee_rows] = True
        return soft

    def values_at(self, x, k: int):
        """Every joint's values at position ``k`` from x (numbers): a column of n_q, zeros
        at k = 1, where values are counted from."""
        import numpy as np
        if k == 1:
            return np.zeros(self.n_q)
        start = self.n_structural + (k - 2) * self.n_q
        return np.asarray(x, dtype=float)[start:start + self.n_q]

    def q_index(self, joint: str, k: int, i: int = 0) -> int:
        """Index in x of value ``i`` of ``joint`` at position ``k`` (2..m)."""
        b = self.block(joint)
        return self.n_structural + (k - 2) * self.n_q + b.q_offset + i

    def value_track(self, joint: str, i: int = 0) -> slice:
        """Where in x value ``i`` of ``joint`` sits at k = 2..m: :meth:`q_index` for
        every position at once, as a slice (the canonical keys read every value of every
        start)."""
        start = self.q_index(joint, 2, i)
        return slice(start, start + (self.m - 1) * self.n_q, self.n_q)

    def rate_track(self, joint: str, i: int = 0) -> slice:
        """Where in x the rate (then the acceleration) of value ``i`` of ``joint`` sits at
        each of a mixed task's specifications: empty without them."""
        start = self.n_structural + (self.m - 1) * self.n_q + self.block(joint).q_offset + i
        return slice(start, start + self.n_specs * self.n_q, self.n_q)

    def value_indices(self, joint: str) -> list:
        """Indices in x of ``joint``'s values at every position, k = 2..m."""
        b = self.block(joint)
        return [self.q_index(joint, k, i) for k in range(2, self.m + 1)
                for i in range(b.per_position)]

    def columns(self, joint: str) -> list:
        """Every index in x that belongs to ``joint``: its structural unknowns, then its
        values at every position, then (a mixed task) its rates and accelerations."""
        b = self.block(joint)
        rates = [c for i in range(b.per_position)
                 for c in range(self.n_x)[self.rate_track(joint, i)]] if self.n_specs else []
        return [start + i for _, start, size in b.structural
                for i in range(size)] + self.value_indices(joint) + sorted(rates)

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
            from ..algebra import row_basis
            from ..counts import path_locus
            for i, ee in enumerate(t.end_effectors):
                space, basis = path_locus(ee, plan)
                if basis is not None and space.d < 6:
                    projections[i] = row_basis(basis)
    if rows is None:
        from ..algebra import locus_space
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
        from ..constraints import rows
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
