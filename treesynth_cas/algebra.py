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
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache

import sympy as sp

from .joints import JOINTS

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


@dataclass(frozen=True)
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
        if self.d == self.dR == 3:
            return "SO(3)"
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


@dataclass(frozen=True)
class ScrewSurface:
    """``dim $`` and ``dim($ n R3)`` of one generic placement of a chain (Eq. 23)."""

    dim: int
    dim_R3: int


def screw_surface(chain: str, seed: int = 5) -> ScrewSurface:
    rng = random.Random(seed)
    twists = [t for letter in chain for t in placement_twists(letter, rng)]
    basis = _basis(twists)
    return ScrewSurface(len(basis), _intersection_dim(basis, _R3))
