"""Whether design constraints can hold together, and which of them say nothing new.

:mod:`.plan` sees what the statements show by themselves (two directions given to one
axis, an angle between parallel axes).  Here the constraints are taken as what they
are, equations on the joints' lines -- ``|s|^2 = 1`` and ``s.s0 = 0`` for every axis,
then each constraint's own rows (:func:`constraint_rows`) -- and

* **contradictory** when those equations have no real solution: the least squares of
  every row, from several starts, stays above zero (two angles on one pair, an angle of
  45 degrees between perpendicular axes, a distance of 1 between intersecting axes, two
  axes through one point at a distance, three angles that break the triangle inequality
  on the sphere).  The constraint named is the first whose addition leaves no solution,
  with the fewest earlier ones it cannot hold with;
* **redundant** when, at a solution of them all, its rows add nothing to the rank of the
  rows before it: the constraints before it already imply it, and it would make the
  design equations wider than square.  It is named with the earlier constraints that
  imply it, and dropped.

The rank is taken at a point found from random starts, so generic on the set the
constraints leave: there a constraint that lowers no rank lowers no dimension.
Constraints that share no joint are independent; each connected part is solved on its
own (a few axes each on a hand).  Lengths are divided by the largest given one, so
that the tolerances are relative.
"""

from __future__ import annotations

import math

import numpy as np

from .. import dualquat as dq
from .rows import distance_row, reciprocal
from .spec import Constraint

FEASIBLE = 1e-9        # a solution: every row at most this (lengths in units of the largest)
CONTRADICTION = 1e-6   # no solution: the least squares stay above this from every start
STARTS = 12            # random starts before a part is declared to have no solution
RANK_TOL = 1e-8        # singular values below this (relative) are zero


class Jet:
    """A value and its gradient (forward mode): what :mod:`~treesynth_cas.dualquat`'s
    ``+``, ``-``, ``*`` on the rows need, for their exact Jacobian at a point."""

    __slots__ = ("v", "g")

    def __init__(self, v, g):
        self.v, self.g = v, g

    def __add__(self, o):
        return Jet(self.v + o.v, self.g + o.g) if isinstance(o, Jet) else Jet(self.v + o, self.g)

    __radd__ = __add__

    def __sub__(self, o):
        return Jet(self.v - o.v, self.g - o.g) if isinstance(o, Jet) else Jet(self.v - o, self.g)

    def __rsub__(self, o):
        return Jet(o - self.v, -self.g)

    def __neg__(self):
        return Jet(-self.v, -self.g)

    def __mul__(self, o):
        if isinstance(o, Jet):
            return Jet(self.v * o.v, self.g * o.v + o.g * self.v)
        return Jet(self.v * o, self.g * o)

    __rmul__ = __mul__


def _parallel_pairs(items: list) -> set:
    """Pairs of joints that the parallel constraints make parallel (their groups)."""
    groups = []
    for c in items:
        if c.kind == "parallel":
            merged = [g for g in groups if g & set(c.joints)]
            groups = [g for g in groups if g not in merged] + [set(c.joints).union(*merged)]
    return {frozenset((a, b)) for g in groups for a in g for b in g if a != b}


def _not_parallel(c: Constraint, parallel: set) -> bool:
    """Whether a constraint says its two axes are not parallel without its rows saying
    so: intersecting axes meet in a point (parallel ones do not, as the equations write
    them: their reciprocal product vanishes), and the distance of skew-or-meeting axes is
    written for axes that are not parallel (for parallel ones it is 0 = 0)."""
    return c.kind == "intersect" or (c.kind == "distance" and frozenset(c.joints) not in parallel)


def constraint_rows(c: Constraint, line, aux, parallel: set, length: float) -> list:
    """The rows of one constraint on lines ``line(j) -> (s, s0)`` (s0 None for a
    direction), ``aux`` the common point of concurrent axes; lengths divided by
    ``length``.  Each is zero exactly where the constraint holds (a direction or a
    parallel as ``s_A x s_B = 0``, whatever the signs of the lines)."""
    J = c.joints
    if c.kind == "parallel":
        return [e for j in J[1:] for e in dq.cross(line(J[0])[0], line(j)[0])]
    if c.kind == "perpendicular":
        return [dq.dot(line(J[0])[0], line(J[1])[0])]
    if c.kind == "intersect":
        return [reciprocal(line(J[0]), line(J[1]))]
    if c.kind == "concurrent":
        return [e for j in J for e in dq.sub(line(j)[1], dq.cross(aux, line(j)[0]))]
    if c.kind == "angle":
        cos = math.cos(math.radians(c.value))
        d = dq.dot(line(J[0])[0], line(J[1])[0])
        return [d * d - cos * cos]
    if c.kind == "distance":
        return [distance_row(line(J[0]), line(J[1]), c.value / length,
                             frozenset(J) in parallel)]
    out = []
    s, s0 = line(J[0])
    if c.kind in ("direction", "line"):
        v = np.asarray(c.vector, dtype=float) / math.hypot(*c.vector)
        out += list(dq.cross(s, tuple(v)))
    if c.kind in ("through", "line"):
        p = tuple(float(x) / length for x in c.point)
        out += list(dq.sub(s0, dq.cross(p, s)))
    return out


class _Part:
    """The equations of constraints on some joints: unknowns, rows, their Jacobian."""

    def __init__(self, items: list, axis: dict, parallel: set, length: float):
        self.items, self.length, self.parallel = items, length, parallel
        joints = list(dict.fromkeys(j for c in items for j in c.joints))
        self.slots, n = {}, 0
        for j in joints:
            size = 6 if axis[j] == "line" else 3
            self.slots[j] = (n, axis[j] == "line")
            n += size
        self.aux, self.apart = {}, {}
        for i, c in enumerate(items):
            if c.kind == "concurrent":
                self.aux[i], n = n, n + 3
            if _not_parallel(c, parallel):
                self.apart[i], n = n, n + 1
        self.n = n

    def rows(self, y, which=None) -> tuple:
        """(values, Jacobian, owner of each row: -1 for a joint's own, else the item's
        index) at y, of the joints' rows and the constraints ``which`` (default all)."""
        eye = np.eye(self.n)
        jets = [Jet(float(y[i]), eye[i]) for i in range(self.n)]

        def line(j):
            k, has_line = self.slots[j]
            return tuple(jets[k:k + 3]), (tuple(jets[k + 3:k + 6]) if has_line else None)
        out, owner = [], []
        for j, (k, has_line) in self.slots.items():
            s, s0 = line(j)
            out.append(dq.dot(s, s) - 1)
            owner.append(-1)
            if has_line:
                out.append(dq.dot(s, s0))
                owner.append(-1)
        for i, c in enumerate(self.items):
            if which is not None and i not in which:
                continue
            aux = tuple(jets[self.aux[i]:self.aux[i] + 3]) if i in self.aux else None
            rows = constraint_rows(c, line, aux, self.parallel, self.length)
            for e in rows:
                out.append(e if isinstance(e, Jet) else Jet(float(e), np.zeros(self.n)))
                owner.append(i)
            if i in self.apart:
                # t |s_A x s_B|^2 = 1: the axes are not parallel.  An inequality, which
                # cuts no dimension: its row (and t) stay out of the ranks (owner -2)
                n = dq.cross(line(c.joints[0])[0], line(c.joints[1])[0])
                out.append(jets[self.apart[i]] * dq.dot(n, n) - 1)
                owner.append(-2)
        return (np.array([e.v for e in out]), np.array([e.g for e in out]), np.array(owner))

    def start(self, rng) -> np.ndarray:
        y = rng.normal(size=self.n)
        for j, (k, has_line) in self.slots.items():
            s = y[k:k + 3] / np.linalg.norm(y[k:k + 3])
            y[k:k + 3] = s
            if has_line:
                y[k + 3:k + 6] = np.cross(rng.normal(size=3), s)
        for i, k in self.apart.items():
            a, b = (self.slots[j][0] for j in self.items[i].joints[:2])
            n = np.cross(y[a:a + 3], y[b:b + 3])
            y[k] = 1.0 / max(float(n @ n), 1e-6)
        return y

    def solve(self, which=None, seed: int = 0) -> tuple:
        """(point, largest row) of the best of up to STARTS Levenberg-Marquardt runs on
        the rows of ``which``; stops at the first that reaches FEASIBLE."""
        rng = np.random.default_rng(seed)
        best = (None, math.inf)
        for _ in range(STARTS):
            y, e = _levenberg_marquardt(lambda z: self.rows(z, which)[:2], self.start(rng))
            if e < best[1]:
                best = (y, e)
            if e <= FEASIBLE:
                break
        return best


def _levenberg_marquardt(f, y, iterations: int = 200) -> tuple:
    """Levenberg's damping ``(J'J + lam I)``, not Marquardt's scaled one: the unknowns no
    row holds (a moment where only the direction is given) get no step and stay put,
    instead of running off along the null space.  Ends at a root, or where the gradient
    vanishes against the residual (a least-squares point above zero: no solution)."""
    r, J = f(y)
    cost = float(r @ r)
    lam = 1e-3
    eye = np.eye(len(y))
    history = [cost]
    for it in range(iterations):
        if it >= 12 and cost > FEASIBLE ** 2 and cost > 0.5 * history[-12]:
            break               # creeping, above zero: a limit at infinity, or no root
        history.append(cost)
        if not np.max(np.abs(r), initial=0.0) > 1e-15:
            break
        g = J.T @ r
        if np.linalg.norm(g) <= 1e-13 * max(1.0, math.sqrt(cost)):
            break               # stationary
        A = J.T @ J
        step = -np.linalg.solve(A + lam * (1.0 + np.max(np.diag(A))) * eye, g)
        yn = y + step
        rn, Jn = f(yn)
        cn = float(rn @ rn)
        if np.isfinite(cn) and cn < cost:
            small = cost - cn <= 1e-14 * cost
            y, r, J, cost, lam = yn, rn, Jn, cn, max(lam / 5, 1e-15)
            if small and cost > FEASIBLE ** 2:
                break           # no more progress above zero
        else:
            lam *= 5
            if lam > 1e10:
                break
    return y, float(np.max(np.abs(r), initial=0.0))


def _rank(A: np.ndarray) -> int:
    if A.size == 0:
        return 0
    sv = np.linalg.svd(A, compute_uv=False)
    return int(np.sum(sv > RANK_TOL * max(1.0, sv[0])))


def _connected(items: list) -> list:
    """The indices of ``items`` in groups that share joints (through any chain)."""
    parts = []
    for i, c in enumerate(items):
        touching = [p for p in parts if any(set(items[k].joints) & set(c.joints) for k in p)]
        parts = [p for p in parts if p not in touching] + [sorted({i}.union(*touching))]
    return parts


def _names(items: list, which) -> str:
    from .spec import _at
    return " and ".join(f"'{items[k].text}'{_at(items[k].where)}" for k in which)


def check(items: list, axis: dict, written: list = None) -> list:
    """Contradictions raise the first constraint's :class:`~.spec.ConstraintError`;
    returns [(index, message)] of the redundant ones (each implied by those before it),
    which the caller drops.  ``items``: normalised constraints (:func:`.plan._normalised`),
    ``axis``: joint -> "line" | "direction"; ``written``: the constraints as the user
    wrote them, which the messages name (default ``items``)."""
    if not items:
        return []
    written = written or items
    numbers = [abs(float(x)) for c in items for x in (c.point or ())] + \
        [float(c.value) for c in items if c.kind == "distance"]
    length = max([1.0] + numbers)
    parallel = _parallel_pairs(items)
    redundant = []
    for part in _connected(items):
        sub = [items[k] for k in part]
        shown = [written[k] for k in part]
        eq = _Part(sub, axis, parallel, length)
        y, e = eq.solve()
        if e > CONTRADICTION:
            _contradiction(eq, shown)
        if e > FEASIBLE:
            continue            # a solution only in the limit: no rank is taken there
        _, J, owner = eq.rows(y)
        base = J[owner == -1]
        rank = _rank(base)
        for i in range(len(sub)):
            with_it = np.vstack([base, J[owner == i]])
            r = _rank(with_it)
            if r == rank:
                why = _implying(J, owner, i)
                redundant.append((part[i], shown[i].error(
                    f"follows from {_names(shown, why)} (it changes no rank: the constraints "
                    "before it already make it hold); it is dropped")))
            else:
                base, rank = with_it, r
    return redundant


def _implying(J, owner, i) -> list:
    """The fewest constraints before ``i`` that, with the joints' own rows, already hold
    its rows in their span (a deletion filter on the rank)."""
    keep = list(range(i))

    def implied(ks):
        rows = J[(owner == -1) | np.isin(owner, ks)]
        return _rank(np.vstack([rows, J[owner == i]])) == _rank(rows)
    for k in reversed(list(keep)):
        trial = [x for x in keep if x != k]
        if implied(trial):
            keep = trial
    return keep


def _contradiction(eq: _Part, items: list):
    """Raise for the first constraint that leaves no solution with those before it,
    naming the fewest of them it cannot hold with."""
    def feasible(which):
        return eq.solve(set(which), seed=1)[1] <= CONTRADICTION
    first = next(i for i in range(len(items)) if not feasible(range(i + 1)))
    keep = list(range(first))
    for k in reversed(list(keep)):
        trial = [x for x in keep if x != k]
        if not feasible(trial + [first]):
            keep = trial
    c = items[first]
    with_what = f"contradicts {_names(items, keep)}" if keep else "cannot hold"
    raise c.error(f"{with_what}: no axes satisfy them together (the least squares of their "
                  "equations stay above zero from every start)")
