"""Counts of a tree topology (Sections 4, 6-7; Table 2): ns, nj, d and m, mR, mT, by exact
ranks and by the paper's per-edge sums.  Solvability over every subgraph of every rooting
(Section 8) is :mod:`treesynth_cas.analysis`.

Everything is derived: the locus spaces by exact Lie closure
(:mod:`treesynth_cas.algebra`), the structural parameters and joint freedoms
by exact ranks of the design-equation map (:mod:`treesynth_cas.ranks`), the
numbers of positions by Eqs. 30/42 (m), 33/43 (mR) and 34 (mT) as exact
fractions.  Constraints are implicit in the rank-derived ns (c = 0), as
Table 2 counts them.

Two sets of counts are kept for every tree:

* ``counts``: the ranks of the whole tree's map.  These decide.
* ``per_edge``: Eqs. 40-43 with the paper's vectors D: each edge's own chain
  rank for ns and nj (Table 2 per edge), and per joint for the rotational part
  (Eq. 52 counts 2 rotational parameters per revolute joint).  This is how the
  paper evaluates Eqs. 49-53; it differs from the ranks where prismatic
  directions meet across an edge (``P-(PP,PP)``: ns 6 by edges, 5 by rank) and
  where a tree's joint map fills its locus space (the hand's rotation part:
  nRj = 15 by rank, so Eq. 43 gives 0/0 = inf; by joints 26, giving -41/11).
"""

from __future__ import annotations

from functools import lru_cache

import sympy as sp

from .algebra import locus_space
from .joints import JOINTS
from .parse import Branch
from .ranks import RankCounts, rank_counts
from .records import record
from .topology import Topology, format_chain, format_topology
from .topology import parse as parse_topology

INF = sp.oo


# -- the position formulas -------------------------------------------------------

def positions(params, equations_per_position, freedoms) -> sp.Expr:
    """``params / (equations - freedoms) + 1`` (Eqs. 30, 33, 34, 42, 43, 46).

    A zero denominator gives inf; a negative value is kept (it is not in Q+).
    """
    den = equations_per_position - freedoms
    if den == 0:
        return INF
    return sp.Rational(params, den) + 1


def in_Qplus(x) -> bool:
    """Positive and finite (the paper's Q+)."""
    return x is not None and bool(x.is_finite) and bool(x > 0)


def fmt(x) -> str:
    """Fractions as strings: ``"5/2"``, ``"-41/11"``, ``"27"``, ``"inf"``."""
    if x is None:
        return None
    return "inf" if x == INF else str(sp.nsimplify(x))


@record(frozen=True)
class Counts:
    """The counts of one rooted tree or chain (Table 2 columns, Eqs. 28-34, 40-43)."""

    ns: int
    nj: int
    d: int
    dR: int
    dT: int
    nRs: int
    nRj: int
    joints: int              # sum of joint freedoms, the paper's sum f_k
    locus: tuple = ()        # the locus space of each end-effector's path
    c: int = 0               # independent design constraints (Eq. 29): ns - the constrained rank
    cR: int = 0              # the same for the rotation part (nRs - its constrained rank)

    @property
    def m(self):
        """Eq. 42 with Eq. 29's c: ``(m - 1) nj + ns = (m - 1) d + c``."""
        return positions(self.ns - self.c, self.d, self.nj)

    @property
    def mR(self):
        # no rotation in the locus space: one orientation is all there is (Table 2, P and PP)
        return sp.Integer(1) if self.dR == 0 else positions(self.nRs - self.cR, self.dR, self.nRj)

    @property
    def mT(self):
        return positions(self.ns - self.c, self.dT, self.nj)

    @property
    def r(self) -> int:
        """Redundant freedoms: joint freedoms that do not move the end-effectors
        independently (Eq. 22 with the rank of the joint map for dim L)."""
        return self.joints - self.nj

    def nx(self, m=None):
        """Unknowns ``(m - 1) nj + ns`` (Eq. 28, 40)."""
        m = self.m if m is None else m
        return INF if m == INF else (m - 1) * self.nj + self.ns

    def nf(self, m=None):
        """Independent equations ``(m - 1) d + c`` (Eq. 29, 41)."""
        m = self.m if m is None else m
        return INF if m == INF else (m - 1) * self.d + self.c

    @property
    def L(self) -> str:
        names = sorted({space.name for space in self.locus})
        return names[0] if len(names) == 1 else " x ".join(space.name for space in self.locus)

    def to_dict(self) -> dict:
        return {"ns": self.ns, "nj": self.nj, "d": self.d, "dR": self.dR, "dT": self.dT,
                "nRs": self.nRs, "nRj": self.nRj, "m": fmt(self.m), "mR": fmt(self.mR),
                "mT": fmt(self.mT), "joints": self.joints, "r": self.r, "L": self.L,
                "nx": fmt(self.nx()), "nf": fmt(self.nf()), "c": self.c, "cR": self.cR}


# -- derivations ---------------------------------------------------------------------

def _path_letters(ee) -> frozenset:
    return frozenset(j.type for j in ee.joints)


def _sorted_text(branch: Branch) -> str:
    """Text of a tree with branches sorted: counts do not depend on branch order."""
    inner = ",".join(sorted(_sorted_text(c) for c in branch.children))
    return f"{format_chain(branch.chain)}-({inner})" if branch.children else format_chain(branch.chain)


_RANKS: dict = {}


def clear_caches() -> None:
    """Forget every derived count (for benchmarks and tests that time a cold start)."""
    _RANKS.clear()
    chain_counts.cache_clear()
    locus_space.cache_clear()


def tree_ranks(t: Topology, plan=None) -> RankCounts:
    """Exact ranks of a tree, with the design constraints of ``plan`` in force."""
    # constraints name joints, so a constrained tree is keyed by its own text
    key = _sorted_text(t.shape) if not plan else (format_topology(t), plan.key)
    if key not in _RANKS:
        _RANKS[key] = rank_counts(t, plan=plan)
    return _RANKS[key]


def path_plan(ee, plan):
    """The constraints among the joints of one end-effector's path, or None."""
    if not plan:
        return None
    sub = plan.restricted({j.name: j.name for j in ee.joints})
    return sub if sub else None


def path_locus(ee, plan=None):
    """(locus space of a path, a basis of it or None): by joint types (Eq. 12) where no
    constraint binds the path's joints, else of the placements that satisfy them."""
    sub = path_plan(ee, plan)
    if sub is None:
        return locus_space(_path_letters(ee)), None
    key = ("locus", tuple((j.name, j.type) for j in ee.joints), sub.key)
    if key not in _RANKS:
        from .algebra import placed_locus
        _RANKS[key] = placed_locus(ee.joints, sub)
    return _RANKS[key]


def _locus(t: Topology, plan=None) -> tuple:
    return tuple(path_locus(ee, plan)[0] for ee in t.end_effectors)


def counts_from(t: Topology, ranks: RankCounts, plan=None, free: RankCounts = None) -> Counts:
    """Counts from ranks; with constraints, ``free`` holds the ranks without them, so
    that ns is the paper's (every structural parameter) and c what the constraints take."""
    loci = _locus(t, plan)
    free = free or ranks
    return Counts(ns=free.ns, nj=ranks.nj, d=sum(s.d for s in loci),
                  dR=sum(s.dR for s in loci), dT=sum(s.dT for s in loci),
                  nRs=free.nRs, nRj=ranks.nRj,
                  joints=sum(JOINTS[j.type].freedoms for j in t.joints), locus=loci,
                  c=free.ns - ranks.ns, cR=free.nRs - ranks.nRs)


def tree_counts(t: Topology, plan=None) -> Counts:
    """Rank-derived counts of a whole rooted tree (or serial chain), with the design
    constraints of ``plan`` (:func:`treesynth_cas.constraints.resolve`) in force."""
    if not plan:
        return counts_from(t, tree_ranks(t))
    return counts_from(t, tree_ranks(t, plan), plan, tree_ranks(t))


@lru_cache(maxsize=None)
def chain_counts(chain: str) -> Counts:
    """Table 2 row of a serial chain, e.g. ``"PRR"``."""
    return tree_counts(parse_topology(chain))


def edge_vectors(t: Topology) -> dict:
    """The vectors of Section 8.1 (Eqs. 49-50, 52): per edge D^e_j, D^e_s (the
    edge's chain, Table 2) and D^eR_j, D^eR_s (summed over its joints); per
    end-effector D^n_ee, D^nR_ee (its path's locus space); D^n_c = 0."""
    edge = [chain_counts(e.chain) for e in t.edges]
    by_joint = [[chain_counts(j.type) for j in e.joints] for e in t.edges]
    loci = _locus(t)
    return {"De_j": [c.nj for c in edge], "De_s": [c.ns for c in edge],
            "DeR_j": [sum(c.nRj for c in js) for js in by_joint],
            "DeR_s": [sum(c.nRs for c in js) for js in by_joint],
            "Dn_ee": [s.d for s in loci], "DnR_ee": [s.dR for s in loci],
            "DnT_ee": [s.dT for s in loci], "Dn_c": [0 for _ in loci]}


def per_edge_counts(t: Topology, c: Counts = None) -> Counts:
    """Eqs. 40-43 with the paper's vectors (:func:`edge_vectors`); the design
    constraints enter as Eq. 41's D^n_c, the c of the ranks (``c``: the tree's counts)."""
    D = edge_vectors(t)
    loci = c.locus if c is not None else _locus(t)
    return Counts(ns=sum(D["De_s"]), nj=sum(D["De_j"]), d=sum(s.d for s in loci),
                  dR=sum(s.dR for s in loci), dT=sum(s.dT for s in loci), nRs=sum(D["DeR_s"]),
                  nRj=sum(D["DeR_j"]),
                  joints=sum(JOINTS[j.type].freedoms for j in t.joints), locus=loci,
                  c=c.c if c is not None else 0, cR=c.cR if c is not None else 0)


# -- edges: Eqs. 22, 25, 26 ------------------------------------------------------------


# -- mixed tasks: velocities and accelerations (Section 6.1, issue 32) -------------------

def mixed_positions(counts: Counts, velocities: int, accelerations: int, rates: dict) -> tuple:
    """(positions, why): the task positions a task with ``velocities`` velocity and
    ``accelerations`` acceleration specifications per end-effector needs, and None, or
    None and why there is no such number.  ``rates``: what one specification adds by rank
    (:func:`~treesynth_cas.equations.rates.rate_ranks`): each adds its equations and its
    rates' unknowns, so Eqs. 28-29 balance when

        ns - c + (m_p - 1) nj + V n_v + A n_a = (m_p - 1) d + V e_v + A e_a,

    which is m_p + V + A = m where every specification adds what a position adds
    (e = d, n = nj)."""
    V, A = int(velocities), int(accelerations)
    ev, nv = rates["velocity"]["equations"], rates["velocity"]["rates"]
    ea, na = rates["acceleration"]["equations"], rates["acceleration"]["rates"]
    den = counts.d - counts.nj
    if A > V:
        return None, (f"{A} accelerations and {V} velocities: an acceleration at a position "
                      "needs the velocity there")
    if den == 0:
        return None, "the joints fill the locus space (d = nj): no number of positions is finite"
    mp = 1 + sp.Rational(counts.ns - counts.c - V * (ev - nv) - A * (ea - na), den)
    if not mp.is_integer:
        return None, (f"the counts give {fmt(mp)} positions with {V} velocities and {A} "
                      "accelerations: not a whole number")
    if mp < 1 or mp < V:
        return None, (f"{V} velocities and {A} accelerations leave {fmt(mp)} positions: "
                      + ("fewer than 1" if mp < 1 else f"fewer than the {V} positions the "
                         "velocities are given at") + " (too many rate specifications)")
    return int(mp), None
