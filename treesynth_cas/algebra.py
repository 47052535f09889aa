"""Linkage locus space and ordered screw surface, in exact arithmetic (Sections 4-5).

The locus space of a chain (Eqs. 11-20) is the smallest subalgebra of se(3)
that contains the screws of *every* placement of its joints: the span of the
screws of many random rational placements, closed under the Lie bracket
(Eq. 12, ``L = $*_1 (+) ... (+) $*_n``) by adding brackets until they are
linear combinations of what was found (Eq. 14).  The ordered screw surface
``$`` (Eq. 23) is the span of the screws of one generic placement.
Everything is sympy ``Rational``; ranks are exact.
"""

from __future__ import annotations

import random
from fractions import Fraction
from functools import lru_cache

import sympy as sp

from .joints import JOINTS
from .records import record

_PLACEMENTS_PER_JOINT = 4  # se(3) has dimension 6; a joint's screws span at most that


def bracket(a, b) -> tuple:
    """Lie bracket of se(3) on twists ``(w; v)``: ``(w1 x w2; w1 x v2 - w2 x v1)``."""
    w1, v1, w2, v2 = a[:3], a[3:], b[:3], b[3:]

    def cross(x, y):
        return (x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0])

    w = cross(w1, w2)
    v = tuple(p - q for p, q in zip(cross(w1, v2), cross(w2, v1)))
    return w + v


def _basis(vectors) -> list:
    """A basis (rows of the reduced echelon form) of the span of ``vectors``."""
    if not vectors:
        return []
    M = sp.Matrix([list(v) for v in vectors])
    R, pivots = M.rref()
    return [tuple(R.row(i)) for i in range(len(pivots))]


def _dim(vectors) -> int:
    return len(_basis(vectors)) if vectors else 0


def closure(vectors) -> list:
    """Basis of the smallest Lie subalgebra of se(3) containing ``vectors`` (Eq. 14)."""
    basis = _basis(vectors)
    while True:
        grown = _basis(basis + [bracket(a, b) for i, a in enumerate(basis) for b in basis[i + 1:]])
        if len(grown) == len(basis):
            return basis
        basis = grown


def _rng_rational(rng: random.Random) -> sp.Rational:
    return sp.Rational(Fraction(rng.randint(-9, 9), rng.randint(1, 7)))


def placement_twists(letter: str, rng: random.Random) -> list:
    """The primitive screws of one random rational placement of a joint, as twists."""
    joint = JOINTS[letter]
    coords = [_rng_rational(rng) for _ in range(joint.n_coordinates)]
    return [screw.twist() for screw in joint.place(coords)]


_SO3 = [(1, 0, 0, 0, 0, 0), (0, 1, 0, 0, 0, 0), (0, 0, 1, 0, 0, 0)]
_R3 = [(0, 0, 0, 1, 0, 0), (0, 0, 0, 0, 1, 0), (0, 0, 0, 0, 0, 1)]


def _intersection_dim(basis, other) -> int:
    return len(basis) + len(other) - _dim(list(basis) + list(other))


@record(frozen=True)
class LocusSpace:
    """``dim L``, ``dim(L n so(3))`` and ``dim(L n R3)`` of a chain (Section 4, 6.3)."""

    d: int
    dR: int
    dT: int

    @property
    def name(self) -> str:
        if self.d == 6:
            return "SE(3)"
        if self.d == self.dT == 3:
            return "R3"
        if self.d == 3 and self.dT == 0:
            return "SO(3)"      # rotations about one point (the origin when dR = 3)
        if self.d == 3 and self.dT == 2:
            return "SE(2)"      # planar: rotations about one direction, slides normal to it
        if self.d == self.dT == 2:
            return "R2"
        if self.d == 4 and self.dT == 3:
            return "X"          # Schoenflies: SE(2) and the slide along its normal
        return f"{self.d}-dim"


@lru_cache(maxsize=None)
def locus_space(letters: frozenset) -> LocusSpace:
    """Locus space of a chain made of the joint types in ``letters`` (Eq. 12).

    Only the set of joint types matters: every placement of every joint is
    taken, so order and repetition do not change the closure.
    """
    rng = random.Random(12)
    gens = [t for letter in sorted(letters) for _ in range(_PLACEMENTS_PER_JOINT)
            for t in placement_twists(letter, rng)]
    L = closure(gens)
    return LocusSpace(len(L), _intersection_dim(L, _SO3), _intersection_dim(L, _R3))


@record(frozen=True)
class ScrewSurface:
    """``dim $`` and ``dim($ n R3)`` of one generic placement of a chain (Eq. 23)."""

    dim: int
    dim_R3: int


def screw_surface(chain: str, seed: int = 5) -> ScrewSurface:
    rng = random.Random(seed)
    twists = [t for letter in chain for t in placement_twists(letter, rng)]
    basis = _basis(twists)
    return ScrewSurface(len(basis), _intersection_dim(basis, _R3))


# -- with design constraints: placements that satisfy them ----------------------------------

def _rational(x) -> sp.Rational:
    return sp.Rational(Fraction(x))


def placed_twists(joints, plan, rng: random.Random) -> list:
    """The primitive screws of one random rational placement of ``joints`` (objects
    with ``name`` and ``type``) that satisfies the design constraints of ``plan``
    (:func:`treesynth_cas.constraints.axes`), as twists."""
    from .constraints import axes
    coords = {j.name: [_rng_rational(rng) for _ in range(JOINTS[j.type].n_coordinates)]
              for j in joints}
    kind = {j.name: j.type for j in joints}

    def own(name):
        c = coords[name]
        line = JOINTS[kind[name]].axis == "line"
        return (_unit_rational(c[0], c[1]), tuple(c[2:5]) if line else None,
                c[2] if line else None)
    placed = axes(plan, [j.name for j in joints], own, _rational)
    out = []
    for j in joints:
        jt = JOINTS[j.type]
        screws = jt.place_axis(*placed[j.name], coords[j.name]) if j.name in placed \
            else jt.place(coords[j.name])
        out += [screw.twist() for screw in screws]
    return out


def _unit_rational(a, b) -> tuple:
    from .dualquat import stereographic
    return tuple(sp.Rational(c) for c in stereographic(a, b))


def placed_locus(joints, plan, placements: int = _PLACEMENTS_PER_JOINT):
    """Locus space of a path whose joints carry design constraints, and a basis of it:
    the closure of the screws of several random placements that satisfy them (every
    placement, as Eq. 12 takes every placement of an unconstrained joint).  Two axes
    along z make the planar SE(2); two through one given point, SO(3) about it."""
    rng = random.Random(12)
    gens = [t for _ in range(placements) for t in placed_twists(joints, plan, rng)]
    L = closure(gens)
    return LocusSpace(len(L), _intersection_dim(L, _SO3), _intersection_dim(L, _R3)), L


def row_basis(L) -> list:
    """Rows that read a residual's vector part (w; v) on the locus space L, one per
    dimension of L, each either rotational (b; 0) or translational (0; b): an
    orthonormal basis of L's rotation parts, then one of L's pure translations.  They
    are independent on L, so on L they vanish only where the residual does."""
    import numpy as np
    A = np.array([[float(c) for c in v] for v in L], dtype=float).reshape(-1, 6)
    rows = []
    U, s, _ = np.linalg.svd(A[:, :3].T, full_matrices=False) if len(A) else (None, [], None)
    rot = U[:, :int(np.sum(np.asarray(s) > 1e-12))] if len(A) else np.zeros((3, 0))
    if rot.shape[1] == 3:
        rot = np.eye(3)         # every rotation: the components themselves
    inter = _translations_in(L)
    T = np.array(inter, dtype=float).reshape(-1, 3)
    if len(T) == 3:
        T = np.eye(3)
    elif len(T):
        q, r = np.linalg.qr(T.T)
        T = q[:, :len(T)].T
    for b in rot.T:
        rows.append(_clean(list(b)) + [0.0, 0.0, 0.0])
    for b in T:
        rows.append([0.0, 0.0, 0.0] + _clean(list(b)))
    return rows


def _translations_in(L) -> list:
    """A basis of L n R3 (the pure translations in L), as 3-vectors."""
    if not L:
        return []
    M = sp.Matrix([list(v) for v in L])
    # combinations of L's basis with no rotation part: the null space of its w block
    null = M[:, :3].T.nullspace()
    return [tuple((sp.Matrix([list(n)]) * M)[0, 3:]) for n in null]


def _clean(v) -> list:
    """Round numerical noise away and fix the sign (largest component positive)."""
    out = [0.0 if abs(c) < 1e-14 else float(c) for c in v]
    i = max(range(len(out)), key=lambda k: abs(out[k]))
    return out if out[i] >= 0 else [-c for c in out]
