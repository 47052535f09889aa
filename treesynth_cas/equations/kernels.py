"""The CasADi pieces of the equations: each path's motion (Eq. 35) and residual as
an SX kernel, the constraint rows as SX functions, and the assembly of the sparse
Jacobian from the kernels' outputs."""

from __future__ import annotations


import casadi as ca
import numpy as np

from .. import dualquat as dq
from ..files import sha256
from ..joints import JOINTS
from ..normalize import position_rows as position_gauge_rows
from ..records import record
from ..topology import Topology
from .layout import Block, Layout, _structural_rows, _unknowns, unit_lines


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


@record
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
            signature += "_L" + sha256(repr(P).encode()).hexdigest()[:8]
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
