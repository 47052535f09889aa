"""Exact ranks of the design-equation map over a large prime field (Section 6.2).

"The design equations can always be expanded and checked for variable
dependencies": here the map

    (structural coordinates c, joint values q_1 .. q_K)  ->  relative displacements

of a rooted tree at K configurations is differentiated exactly, by forward-mode
arithmetic modulo the prime p = 2^31 - 1, at a random point (Schwartz-Zippel: a
rank found at a random point is the generic rank except with probability of
order degree/p).  Joint motions use the rational form ``1 + tan(theta/2) S`` of
:func:`treesynth_cas.dualquat.screw_motion`; the helical joint's slide
``h theta`` enters through the chain rule ``dt/dtheta = (1 + t^2)/2``, valid
because the graph of ``tan`` is Zariski-dense.

The Jacobian has the block form ``[diag(J_q^k) | J_c^k]``; its rank is
``sum_k rank J_q^k + rank(stack_k N_k J_c^k)`` with ``N_k`` the left null space
of ``J_q^k``.  So

* ``nj`` = rank of the joint map ``J_q`` (a freedom that changes nothing counts 0);
* ``ns`` = rank of the stacked ``N_k J_c^k``: the structural parameters that the
  displacements can tell apart, grown with K until one more configuration adds
  nothing;
* ``nRj``, ``nRs`` = the same for the rotation part of the displacements alone.

Rows are made scale-free without division: for a component ``x`` of a
displacement with scalar part ``w`` the row ``w dx - x dw`` is ``w^2 d(x/w)``.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

from . import dualquat as dq
from . import interrupt
from .joints import JOINTS
from .records import record

PRIME = 2 ** 31 - 1


def _inverse(v: int) -> int:
    """v^-1 mod p by Euclid (``pow(v, -1, p)``: 3.2 us against 22 us for Fermat's
    v^(p-2) on this machine), and 0 for 0 as Fermat gives."""
    v %= PRIME
    return pow(v, -1, PRIME) if v else 0


def _inv(values: np.ndarray) -> np.ndarray:
    """Elementwise modular inverse; values are few, so plain Python ints."""
    return np.array([_inverse(int(v)) for v in np.ravel(values)],
                    dtype=np.int64).reshape(np.shape(values))


class Jet:
    """A number mod p with its gradient, at K points at once: array (K, 1 + n).

    Python ints pass through untouched where the algebra multiplies by an exact
    0 or 1, which keeps the many structural zeros of dual quaternions free.
    """

    __slots__ = ("a",)

    def __init__(self, a: np.ndarray):
        self.a = a

    # arithmetic with ints short-circuits the common 0 and 1; a Jet of one column is a
    # value alone (no gradient), as the product rule of _product uses them
    def __add__(self, o):
        if isinstance(o, Jet):
            if o.a.shape[1] == self.a.shape[1]:
                return Jet((self.a + o.a) % PRIME)
            wide, narrow = (self, o) if self.a.shape[1] > o.a.shape[1] else (o, self)
            a = wide.a.copy()
            a[:, 0] = (a[:, 0] + narrow.a[:, 0]) % PRIME
            return Jet(a)
        if o == 0:
            return self
        a = self.a.copy()
        a[:, 0] = (a[:, 0] + o) % PRIME
        return Jet(a)

    __radd__ = __add__

    def __neg__(self):
        return Jet((-self.a) % PRIME)

    def __sub__(self, o):
        return self + (-o)

    def __rsub__(self, o):
        return (-self) + o

    def __mul__(self, o):
        if isinstance(o, Jet):
            x, y = self.a, o.a
            if x.shape[1] != y.shape[1]:        # one of them a value alone: it scales the other
                value, jet = (x, y) if x.shape[1] == 1 else (y, x)
                return Jet(jet * value % PRIME)
            out = (x[:, :1] * y + y[:, :1] * x) % PRIME
            out[:, 0] = (x[:, 0] * y[:, 0]) % PRIME
            return Jet(out)
        if o == 0:
            return 0
        if o == 1:
            return self
        return Jet((self.a * (o % PRIME)) % PRIME)

    __rmul__ = __mul__

    def inverse(self) -> "Jet":
        v = _inv(self.a[:, 0])
        out = np.empty_like(self.a)
        out[:, 0] = v
        out[:, 1:] = ((-self.a[:, 1:]) % PRIME) * ((v * v) % PRIME)[:, None] % PRIME
        return Jet(out)

    def __truediv__(self, o):
        if isinstance(o, Jet):
            return self * o.inverse()
        return self * _inverse(int(o))

    def __rtruediv__(self, o):
        return self.inverse() * o


def _parts(c, K: int, n: int):
    """Value (K,) and gradient (K, n) of a Jet or an exact int."""
    if isinstance(c, Jet):
        return c.a[:, 0], c.a[:, 1:]
    return np.full(K, c % PRIME, dtype=np.int64), np.zeros((K, n), dtype=np.int64)


def _scale_free_rows(D, components, K: int, n: int) -> np.ndarray:
    """Rows ``w dx - x dw`` for the chosen components of a dual quaternion: (K, len, n)."""
    w, gw = _parts(D[0], K, n)
    rows = []
    for i in components:
        x, gx = _parts(D[i], K, n)
        rows.append((gx * w[:, None] % PRIME - gw * x[:, None] % PRIME) % PRIME)
    return np.stack(rows, axis=1)


def _mod(x) -> int:
    """A given number (a constraint's vector or point) as an element of GF(p): its exact
    binary fraction."""
    f = Fraction(x)
    return f.numerator % PRIME * _inverse(f.denominator) % PRIME


def _design_jacobians(topology, K: int, rng: np.random.Generator, structure: np.ndarray,
                      plan=None):
    """Jacobians of all end-effector displacements at K configurations.

    Returns (full rows (K, 7b, n), rotation rows (K, 3b, n), the gradients of the
    constraint rows the placement leaves (rows, n_c) -- angles and distances,
    :func:`treesynth_cas.constraints.implicit_rows`); the columns are the structural
    coordinates first, then the joint values.  With ``plan`` the joints are placed by
    :func:`treesynth_cas.constraints.axes`, so the point satisfies the constraints.
    """
    n_c = sum(JOINTS[j.type].n_coordinates for j in topology.joints)
    n_q = sum(JOINTS[j.type].freedoms for j in topology.joints)
    n = n_c + n_q

    # each joint's columns: its coordinates, then its values; a joint's Jets carry only
    # the columns of the joints placed with it (a few against n): its own, or those of
    # every joint a design constraint ties it to (parallel axes share a direction,
    # concurrent ones a point, an angle's two axes enter one row)
    own_columns, c_col, q_col = {}, 0, n_c
    for j in topology.joints:
        jt = JOINTS[j.type]
        own_columns[j.name] = np.r_[c_col:c_col + jt.n_coordinates, q_col:q_col + jt.freedoms]
        c_col, q_col = c_col + jt.n_coordinates, q_col + jt.freedoms
    together = _placed_together([j.name for j in topology.joints], plan)
    columns = {j: np.concatenate([own_columns[g] for g in group])
               for j, group in together.items()}

    def seed(joint: str, col: int, values, slope=None) -> Jet:
        cols = columns[joint]
        a = np.zeros((K, 1 + len(cols)), dtype=np.int64)
        a[:, 0] = values
        a[:, 1 + int(np.flatnonzero(cols == col)[0])] = 1 if slope is None else slope
        return Jet(a)

    coords = {j.name: [seed(j.name, c, structure[c]) for c in own_columns[j.name][
        :JOINTS[j.type].n_coordinates]] for j in topology.joints}
    placed, implicit = {}, np.zeros((0, n_c), dtype=np.int64)
    if plan:
        from .constraints import axes, implicit_rows

        def own(name):
            c = coords[name]
            line = JOINTS[topology_type[name]].axis == "line"
            return dq.stereographic(c[0], c[1]), (c[2:5] if line else None), \
                (c[2] if line else None)
        topology_type = {j.name: j.type for j in topology.joints}
        placed = axes(plan, [j.name for j in topology.joints], own, _mod)
        lines = {name: (sv, dq.cross(pv, sv) if pv is not None else (0, 0, 0))
                 for name, (sv, pv) in placed.items()}
        grads = []
        for (a, _, _), (f, g) in zip(plan.angle + plan.distance, implicit_rows(plan, lines)):
            cols = columns[a]           # the row's two joints are placed together
            f0, df = _parts(f, K, len(cols))
            g0, dg = _parts(g, K, len(cols))
            ratio = f0[0] * _inverse(int(g0[0])) % PRIME
            row = np.zeros(n, dtype=np.int64)
            row[cols] = (df[0] - ratio * dg[0] % PRIME) % PRIME
            grads.append(row[:n_c])
        if grads:
            implicit = np.array(grads, dtype=np.int64)

    motions = {}
    for j in topology.joints:
        jt = JOINTS[j.type]
        if j.name in placed:
            screws = jt.place_axis(*placed[j.name], coords[j.name])
        else:
            screws = jt.place(coords[j.name])
        factors = []
        for screw, q in zip(screws, own_columns[j.name][jt.n_coordinates:]):
            t = rng.integers(1, PRIME, size=K)
            if screw.kind == "R":
                f = dq.screw_motion(screw.s, screw.s0, 1, seed(j.name, q, t))
            elif screw.kind == "P":
                f = dq.screw_motion(screw.s, screw.s0, 1, 0, seed(j.name, q, t))
            else:  # H: rotation through t = tan(theta/2), slide h theta, one freedom theta
                theta = seed(j.name, q, rng.integers(1, PRIME, size=K))
                slope = (1 + t * t % PRIME) % PRIME * pow(2, -1, PRIME) % PRIME
                f = dq.screw_motion(screw.s, screw.s0, 1, seed(j.name, q, t, slope),
                                    screw.pitch * theta)
            factors.append((f, columns[j.name]))
        motions[j.name] = factors

    # displacement of every end-effector from the root (Eq. 4), by the product rule
    path = {topology.root: []}
    for e in topology.edges:
        path[e.head] = path[e.tail] + [f for j in e.joints for f in motions[j.name]]
    at = {ee.vertex: _product(path[ee.vertex], K, n) for ee in topology.end_effectors}
    full = np.concatenate([_scale_free_rows(at[ee.vertex], range(1, 8), K, n)
                           for ee in topology.end_effectors], axis=1)
    rot = np.concatenate([_scale_free_rows(at[ee.vertex], range(1, 4), K, n)
                          for ee in topology.end_effectors], axis=1)
    return full, rot, implicit


def _placed_together(names: list, plan) -> dict:
    """joint -> the joints the design constraints place with it (itself alone without
    any), in the topology's order: the connected parts of the constraints' relations."""
    parent = {j: j for j in names}

    def root(j):
        while parent[j] != j:
            parent[j] = parent[parent[j]]
            j = parent[j]
        return j
    if plan:
        related = [list(m) for m, _ in plan.parallel + plan.points] + [
            list(pair[:2]) for pair in plan.perpendicular + plan.intersect + plan.angle
            + plan.distance]
        for members in related:
            for j in members[1:]:
                parent[root(j)] = root(members[0])
    parts = {}
    for j in names:
        parts.setdefault(root(j), []).append(j)
    return {j: parts[root(j)] for j in names}


def _value(c):
    """A component's value alone: a Jet of one column (an int stays)."""
    return Jet(c.a[:, :1].copy()) if isinstance(c, Jet) else c


def _product(factors: list, K: int, n: int) -> tuple:
    """F_1 ... F_L with its gradient, as Jets over all n columns, from factors (F_i, the
    columns its Jets carry).  d(F_1 ... F_L) is the sum over i of
    (F_1 ... F_(i-1)) dF_i (F_(i+1) ... F_L), each term formed on F_i's own columns (a
    joint's coordinates and value: few against n) with the prefix and suffix as values
    alone, so that no product carries the whole gradient: exactly the forward-mode
    product (the same numbers mod p), with a fraction of its arithmetic on a hand."""
    one = (1, 0, 0, 0, 0, 0, 0, 0)
    values = [tuple(_value(c) for c in f) for f, _ in factors]
    prefix, suffix = [one], [one]
    for v in values:
        prefix.append(dq.dqmul(prefix[-1], v))
    for v in reversed(values):
        suffix.append(dq.dqmul(v, suffix[-1]))
    suffix.reverse()                    # suffix[i]: F_(i+1) ... F_L (0-based: after F_i)
    grad = np.zeros((8, K, n), dtype=np.int64)
    for i, (f, cols) in enumerate(factors):
        term = dq.dqmul(dq.dqmul(prefix[i], f), suffix[i + 1])
        for k, c in enumerate(term):
            if isinstance(c, Jet) and c.a.shape[1] > 1:
                grad[k][:, cols] += c.a[:, 1:]
    grad %= PRIME
    out = []
    for k, v in enumerate(prefix[-1]):
        if not isinstance(v, Jet) and not grad[k].any():
            out.append(v)
            continue
        a = np.empty((K, 1 + n), dtype=np.int64)
        a[:, 0] = v.a[:, 0] if isinstance(v, Jet) else v % PRIME
        a[:, 1:] = grad[k]
        out.append(Jet(a))
    return tuple(out)


def rank_mod(A: np.ndarray) -> int:
    """Rank of an integer matrix over GF(p)."""
    A = np.array(A, dtype=np.int64) % PRIME
    rows, cols = A.shape
    r = 0
    for col in range(cols):
        if r == rows:
            break
        # the counts of a hand take seconds: Ctrl-C and SIGTERM are honoured here even
        # where a library swallowed the KeyboardInterrupt the first time
        interrupt.check()
        nz = np.flatnonzero(A[r:, col])
        if nz.size == 0:
            continue
        p = r + nz[0]
        if p != r:
            A[[r, p]] = A[[p, r]]
        # a pivot (never 0); the columns before it are 0 in every row from r on
        A[r, col:] = A[r, col:] * pow(int(A[r, col]), -1, PRIME) % PRIME
        below = A[r + 1:, col:]
        below -= below[:, :1] * A[r, col:] % PRIME
        below %= PRIME
        r += 1
    return r


def _eliminate_joint_columns(J: np.ndarray, n_c: int):
    """Row-reduce each configuration's ``[J_c | J_q]`` on the joint columns.

    Returns (rank of J_q per configuration, the structural part of the rows
    left with zero joint part, i.e. the row space of ``N_k J_c^k``).
    """
    K, R, n = J.shape
    M = J.copy()
    used = np.zeros((K, R), dtype=bool)
    ks = np.arange(K)
    for col in range(n_c, n):
        interrupt.check()
        cand = (M[:, :, col] != 0) & ~used
        has = cand.any(axis=1)
        if not has.any():
            continue
        piv = cand.argmax(axis=1)
        prow = M[ks, piv]                                              # (K, n)
        prow = prow * _inv(np.where(has, prow[:, col], 1))[:, None] % PRIME
        factor = np.where(has[:, None] & ~used, M[:, :, col], 0)
        factor[ks, piv] = 0
        M = (M - factor[:, :, None] * prow[:, None, :] % PRIME) % PRIME
        used[ks[has], piv[has]] = True
    return used.sum(axis=1), [M[k][~used[k]][:, :n_c] for k in range(K)]


@record(frozen=True)
class RankCounts:
    """Rank-derived counts of a rooted tree (Section 6.2, 6.3)."""

    ns: int
    nj: int
    nRs: int
    nRj: int
    configurations: int


def _structure_rank(leftovers, K: int, implicit=None) -> tuple:
    """(rank of the structural rows of K configurations, of K - 1), each on the tangent
    space of the constraints the placement leaves: rank([A; G]) - rank(G)."""
    def rank(rows):
        if implicit is not None and len(implicit):
            rows = rows + [implicit]
            return rank_mod(np.concatenate(rows)) - rank_mod(implicit)
        stack = np.concatenate(rows) if rows else np.zeros((0, 0), dtype=np.int64)
        return rank_mod(stack) if stack.size else 0
    return rank(list(leftovers[:K])), rank(list(leftovers[:K - 1]))


def rank_counts(topology, seed: int = 20131122, plan=None) -> RankCounts:
    """ns, nj, nRs, nRj of a rooted tree by exact ranks, K grown to saturation; with
    ``plan``, of the mechanisms that satisfy its design constraints."""
    rng = np.random.default_rng(seed)
    n_c = sum(JOINTS[j.type].n_coordinates for j in topology.joints)
    structure = rng.integers(1, PRIME, size=n_c)

    full, rot, G = _design_jacobians(topology, 2, rng, structure, plan)
    nj_k, left = _eliminate_joint_columns(full, n_c)
    nRj_k, left_R = _eliminate_joint_columns(rot, n_c)
    per_config = max(rank_mod(left[0]) if left[0].size else 0,
                     rank_mod(left_R[0]) if left_R[0].size else 0)
    if per_config == 0:
        return RankCounts(0, int(nj_k.max()), 0, int(nRj_k.max()), 2)

    K = math.ceil(n_c / per_config) + 2
    while True:
        full, rot, G = _design_jacobians(topology, K, rng, structure, plan)
        nj_k, left = _eliminate_joint_columns(full, n_c)
        nRj_k, left_R = _eliminate_joint_columns(rot, n_c)
        ns, ns_before = _structure_rank(left, K, G)
        nRs, nRs_before = _structure_rank(left_R, K, G)
        if ns == ns_before and nRs == nRs_before:
            return RankCounts(ns, int(nj_k.max()), nRs, int(nRj_k.max()), K)
        K *= 2


def rank_at(topology, K: int, seed: int = 20131122, plan=None) -> tuple:
    """(rank of the design map at exactly K configurations, number of its unknowns
    ns + K nj): the design equations at m = K + 1 positions are independent
    (Section 6.3) when the rank equals ``RankCounts.ns + K nj``."""
    rng = np.random.default_rng(seed)
    n_c = sum(JOINTS[j.type].n_coordinates for j in topology.joints)
    structure = rng.integers(1, PRIME, size=n_c)
    full, _, G = _design_jacobians(topology, K, rng, structure, plan)
    nj_k, left = _eliminate_joint_columns(full, n_c)
    return int(nj_k.sum()) + _structure_rank(left, K, G)[0]
