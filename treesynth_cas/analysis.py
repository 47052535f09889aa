"""The analysis of a topology (Sections 5-8): the conditions of every edge (Eqs. 22,
25, 26), every subgraph of every rooting and its counts (Table 3), the verdict of
Definition 8.3, the task scenario (Section 6.4) and what the design constraints change;
the counts themselves are :mod:`treesynth_cas.counts`."""

from __future__ import annotations

import sympy as sp

from .algebra import _R3, ScrewSurface, _intersection_dim, locus_space, screw_surface
from .counts import (Counts, _path_letters, chain_counts, counts_from, edge_vectors, fmt,
                     in_Qplus, path_plan, per_edge_counts, tree_counts, tree_ranks)
from .joints import JOINTS
from .ranks import rank_at
from .records import field, record
from .topology import Topology, format_chain, format_topology
from .topology import parse as parse_topology


@record(frozen=True)
class EdgeReport:
    name: str
    chain: str
    counts: Counts
    redundancy: int           # Eq. 22: sum f_k - dim L
    screw_surface_dim: int    # dim $ (Eq. 23)
    eq25: bool                # sum f_k = dim $ < dim L
    eq26: bool                # R3 is not inside $
    substitute: str = None
    message: str = None

    @property
    def finite(self) -> bool:
        return self.eq25 and self.eq26

    def to_dict(self) -> dict:
        return {"name": self.name, "chain": self.chain, **self.counts.to_dict(),
                "redundancy": self.redundancy, "screw_surface_dim": self.screw_surface_dim,
                "eq25": self.eq25, "eq26": self.eq26, "substitute": self.substitute,
                "message": self.message}


def _finite_conditions(chain: str):
    L = locus_space(frozenset(chain))
    S = screw_surface(chain)
    f = sum(JOINTS[c].freedoms for c in chain)
    return L, S, f, (f == S.dim and S.dim < L.d), S.dim_R3 < 3


def _constrained_conditions(joints, sub):
    """Eqs. 25-26 for an edge whose joints carry design constraints: the screw surface
    of one generic placement that satisfies them, the locus space of every such one."""
    import random

    from .algebra import _basis, placed_locus, placed_twists
    L, _ = placed_locus(joints, sub)
    basis = _basis(placed_twists(joints, sub, random.Random(5)))
    S = ScrewSurface(len(basis), _intersection_dim(basis, _R3))
    f = sum(JOINTS[j.type].freedoms for j in joints)
    return L, S, f, (f == S.dim and S.dim < L.d), S.dim_R3 < 3


def edge_report(name: str, letters: str, joints=None, plan=None) -> EdgeReport:
    """Eqs. 22, 25, 26 for one edge, given its joint letters in order; with ``plan``,
    of the placements of its ``joints`` that satisfy the design constraints among them
    (four parallel revolutes span a planar motion of 3: one is redundant)."""
    chain = format_chain(letters)
    counts = chain_counts(chain)
    sub = plan.restricted({j.name: j.name for j in joints}) if plan and joints else None
    if sub:
        L, S, f, ok25, ok26 = _constrained_conditions(joints, sub)
        message = None
        if not (ok25 and ok26):
            why = []
            if not ok25:
                why.append(f"Eq. 25 fails with its constraints ({'; '.join(c.text for c in sub.items)}): "
                           f"{f} joint freedoms, dim $ = {S.dim}, dim L = {L.d}")
            if not ok26:
                why.append("Eq. 26 fails: its screw surface $ holds all of R3")
            message = (f"{name} ({chain}): " + "; ".join(why) + "; drop a joint or change a "
                       "constraint (a redundant freedom leaves the joint values free)")
        return EdgeReport(name, chain, counts, f - L.d, S.dim, ok25, ok26, None, message)
    L, S, f, ok25, ok26 = _finite_conditions(letters)
    substitute = message = None
    if not (ok25 and ok26):
        why = []
        if not ok25:
            why.append(f"Eq. 25 fails: {f} joint freedoms, dim $ = {S.dim}, dim L = {L.d}"
                       + (f" (redundant by {f - L.d}, Eq. 22)" if f > L.d else ""))
        if not ok26:
            why.append("Eq. 26 fails: its screw surface $ holds all of R3 (every pure translation)")
        # a substitute keeps L and drops redundant slides (4P -> 2P, Section 5)
        candidate = letters
        while "P" in candidate:
            i = candidate.rindex("P")
            candidate = candidate[:i] + candidate[i + 1:]
            if not candidate:
                break
            L2, _, _, a, b = _finite_conditions(candidate)
            if L2 == L and a and b:
                substitute = format_chain(candidate)
                break
        tail = (f"; substitute {substitute}, which keeps L = {L.name}" if substitute
                else "; no substitute chain is derived: not suitable for exact synthesis")
        message = f"{name} ({chain}): " + "; ".join(why) + tail
    return EdgeReport(name, chain, counts, f - L.d, S.dim, ok25, ok26, substitute, message)


# -- subgraphs and solvability (Sections 8.2-8.3) ---------------------------------------

@record(frozen=True)
class SubgraphReport:
    root: str
    end_effectors: tuple
    topology: str
    counts: Counts
    per_edge: Counts

    @property
    def terminals(self) -> frozenset:
        return frozenset(self.end_effectors) | {self.root}

    @property
    def b(self) -> int:
        return len(self.end_effectors)

    @property
    def separately_solvable(self) -> bool:
        """m_i in Q+ (Section 8.2)."""
        return in_Qplus(self.counts.m)

    def to_dict(self) -> dict:
        c = self.counts
        return {"root": self.root, "end_effectors": list(self.end_effectors),
                "topology": self.topology, "b": self.b, "nj": c.nj, "r": c.r,
                "ns": c.ns, "m": fmt(c.m), "mR": fmt(c.mR), "mT": fmt(c.mT),
                "nx": fmt(c.nx()), "nf": fmt(c.nf()),
                "separately_solvable": self.separately_solvable,
                "per_edge": {"ns": self.per_edge.ns, "nj": self.per_edge.nj,
                             "m": fmt(self.per_edge.m), "mR": fmt(self.per_edge.mR),
                             "mT": fmt(self.per_edge.mT)}}


@record
class Analysis:
    """Everything Sections 4-8 say about one topology."""

    topology: Topology
    counts: Counts
    per_edge: Counts
    edges: list
    subgraphs: list
    solvable: bool
    scenario: int
    positions_with_rotation: object
    messages: list = field(default_factory=list)
    constraints: list = field(default_factory=list)    # design constraints, task-file objects

    @property
    def separately_solvable(self) -> list:
        """One report per distinct mechanism (terminal set) with m_i in Q+."""
        seen, out = set(), []
        for s in self.subgraphs:
            if s.separately_solvable and s.terminals not in seen:
                seen.add(s.terminals)
                out.append(s)
        return out

    def to_dict(self) -> dict:
        return {"topology": format_topology(self.topology),
                "counts": self.counts.to_dict(), "per_edge": self.per_edge.to_dict(),
                "vectors": edge_vectors(self.topology),
                "solvable": self.solvable, "scenario": self.scenario,
                "positions_with_rotation": fmt(self.positions_with_rotation),
                "edges": [e.to_dict() for e in self.edges],
                "subgraphs": [s.to_dict() for s in self.subgraphs],
                "constraints": list(self.constraints),
                "messages": list(self.messages)}


def _scenario(c: Counts):
    """Section 6.4: 1 arbitrary poses; 2 only mR of them rotate; 3 rotations
    solvable but translations not.  None when m is not in Q+."""
    if not in_Qplus(c.m):
        return None, None
    limited = in_Qplus(c.mR) and c.mR < c.m
    if not limited:
        return 1, c.m
    return (2 if in_Qplus(c.mT) else 3), sp.floor(c.mR)


# Every subgraph of every rooting: (b + 1) 2^b of them.  b = 8 takes 6 s on this
# machine (2 cores, 2026-12-16), each further end-effector about 2.5x more.
MAX_ANALYZED_END_EFFECTORS = 10


def analyze(topology, plan=None) -> Analysis:
    """Counts, edge conditions, every subgraph of every rooting, and the verdict
    of Definition 8.3 for a topology (text or :class:`Topology`), with the design
    constraints of ``plan`` in force (each subgraph keeps those among its joints)."""
    t = parse_topology(topology) if isinstance(topology, str) else topology
    if t.b > MAX_ANALYZED_END_EFFECTORS:
        raise ValueError(f"{t} has {t.b} end-effectors: the analysis of every subgraph of "
                         f"every rooting ({(t.b + 1) * 2 ** t.b} of them) is done for at most "
                         f"{MAX_ANALYZED_END_EFFECTORS}; `treesynth compile` still derives the "
                         "whole tree's m")
    counts = tree_counts(t, plan)
    per_edge = per_edge_counts(t, counts)
    edges = [edge_report(e.name, "".join(j.type for j in e.joints), e.joints, plan)
             for e in t.edges]
    messages = [e.message for e in edges if e.message]
    if plan:
        messages += constraint_messages(t, plan, counts)

    by_terminals: dict = {}
    reports = []
    roots = [t.root_origin] + [ee.name for ee in t.end_effectors]
    for root in roots:
        for sg in t.rooted_subgraphs(root):
            sub = None
            if plan:
                sub = plan.restricted({j.origin[0] if j.origin else j.name: j.name
                                       for j in sg.topology.joints})
            if sg.terminals not in by_terminals:
                by_terminals[sg.terminals] = (counts_from(sg.topology, tree_ranks(sg.topology, sub),
                                                          sub, tree_ranks(sg.topology))
                                              if sub else tree_counts(sg.topology))
            sc = by_terminals[sg.terminals]
            reports.append(SubgraphReport(root, sg.end_effectors, format_topology(sg.topology),
                                          sc, per_edge_counts(sg.topology, sc)))
    if t.out_degree(t.root) > 1:
        messages.append("the base has several edges: subgraphs that would hold the base "
                        "inside them, rooted at an end-effector, cannot be written and are left out")

    # Definition 8.3
    m, mR = counts.m, counts.mR
    solvable = in_Qplus(m)
    if not solvable:
        messages.append(f"not solvable: m = {fmt(m)} is not in Q+ (Definition 8.3, 1)")
    # positions that carry rotations: all m unless Eq. 43 limits them (Section 6.4)
    rotating = min(m, mR) if in_Qplus(mR) else m
    for e in edges:
        if not e.finite:
            solvable = False
            messages.append(f"not solvable as written: edge {e.name} ({e.chain}) has no finite "
                            "synthesis and must be substituted first (Section 5, Eqs. 25-26)")
    told = set()
    for s in reports:
        if not in_Qplus(m) or s.terminals in told:
            continue
        if in_Qplus(s.counts.m) and m > s.counts.m:
            solvable = False
            told.add(s.terminals)
            messages.append(f"not solvable: rooted at {s.root}, the subgraph {s.topology} "
                            f"(end-effectors {', '.join(s.end_effectors)}) needs m = "
                            f"{fmt(s.counts.m)} < {fmt(m)} and is overdetermined (Definition 8.3, 2)")
        if in_Qplus(s.counts.mR) and rotating > s.counts.mR:
            solvable = False
            told.add(s.terminals)
            messages.append(f"not solvable: rooted at {s.root}, the rotation part of {s.topology} "
                            f"takes mR = {fmt(s.counts.mR)} < {fmt(rotating)} orientations "
                            "(Definition 8.3, 3)")
    if per_edge.m != counts.m or per_edge.mR != counts.mR or per_edge.mT != counts.mT:
        messages.append(
            f"the rank-derived counts (m {fmt(counts.m)}, mR {fmt(counts.mR)}, mT {fmt(counts.mT)}; "
            f"ns {counts.ns}, nj {counts.nj}, nRs {counts.nRs}, nRj {counts.nRj}) differ from the "
            f"per-edge sums of Eqs. 40-43 (m {fmt(per_edge.m)}, mR {fmt(per_edge.mR)}, "
            f"mT {fmt(per_edge.mT)}; ns {per_edge.ns}, nj {per_edge.nj}, nRs {per_edge.nRs}, "
            f"nRj {per_edge.nRj}); the ranks decide")
    if in_Qplus(m) and m.is_integer and m >= 2:
        # Section 6.3: the equations counted by Eq. 42 need not be independent
        got = rank_at(t, int(m) - 1, plan=plan)
        want = counts.ns - counts.c + (int(m) - 1) * counts.nj
        if got < want:
            solvable = False
            messages.append(f"degenerate at m = {fmt(m)} (Section 6.3): the design equations at "
                            f"{fmt(m)} positions have rank {got}, not ns - c + (m - 1) nj = {want}, "
                            "so their solutions come in families")
    scenario, rotating_positions = _scenario(counts)
    return Analysis(t, counts, per_edge, edges, reports, solvable, scenario,
                    rotating_positions, messages, plan.to_list() if plan else [])


def constraint_messages(t: Topology, plan, counts: Counts) -> list:
    """What the design constraints do to the counts: c, and every path whose locus
    space they shrink (its rows per position), or whose mechanisms each move in a
    smaller subgroup that turns with the structure (the counts cannot use it)."""
    out = [f"design constraints: {'; '.join(c.text for c in plan.items)}: c = {counts.c} "
           f"independent equations (Eq. 29; cR = {counts.cR} on the rotations)"]
    from .algebra import LocusSpace, closure, placed_twists
    import random
    for ee, L in zip(t.end_effectors, counts.locus):
        sub = path_plan(ee, plan)
        if sub is None:
            continue
        free = locus_space(_path_letters(ee))
        if L.d < free.d:
            out.append(f"path {ee.name}: the constraints make its locus space {L.name} "
                       f"(d = {L.d}, was {free.name}): {L.d} design equations per position, "
                       "and its poses must move within it")
            continue
        one = closure(placed_twists(ee.joints, sub, random.Random(3)))
        own = LocusSpace(len(one), 0, 0)
        if own.d < L.d and own.d >= 3:
            out.append(f"path {ee.name}: each of its mechanisms moves in a {own.d}-dimensional "
                       "subgroup that turns with its structure (e.g. axes parallel to one "
                       "another but to no given direction); the counts take every placement "
                       f"(d = {L.d}); a direction or a point fixes it")
    return out
