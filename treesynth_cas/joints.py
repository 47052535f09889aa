"""The joint catalogue: one registry read by the grammar, the counts and the equations.

Each joint type of Table 2 is described once: the primitive screws it is made
of (R revolute, P prismatic, H helical), the constraints that tie those screws
together, and a *generic placement*: a map from free coordinates to the
primitive screws of one placement of the joint.  The map may use more
coordinates than the joint has structural parameters (a line through a point
``p`` uses 3 coordinates for the point where 2 matter); the counts take ranks,
so redundant coordinates cost nothing and the structural-parameter count is
derived, never typed in.

The T joint is taken to be the universal (Hooke) joint: two revolute axes that
meet at right angles.  Its derived row differs from the printed Table 2 row,
see docs in README.md and ``tests/test_counts.py``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

from . import dualquat as dq


@dataclass(frozen=True)
class Screw:
    """One primitive screw of a placed joint: kind, line ``(s, s0)``, pitch (H only)."""

    kind: str
    s: tuple
    s0: tuple
    pitch: object = None

    def twist(self) -> tuple:
        """The screw as an element ``(w; v)`` of se(3) (Eqs. 6-7)."""
        if self.kind == "P":
            z = 0 * self.s[0]
            return (z, z, z) + tuple(self.s)
        if self.kind == "H":
            return tuple(self.s) + dq.add(self.s0, dq.scale(self.pitch, self.s))
        return tuple(self.s) + tuple(self.s0)


def _line_through(s, p) -> tuple:
    return s, dq.cross(p, s)


def _place_R(c):
    s, s0 = _line_through(dq.stereographic(c[0], c[1]), c[2:5])
    return [Screw("R", s, s0)]


def _place_P(c):
    s = dq.stereographic(c[0], c[1])
    z = 0 * c[0]
    return [Screw("P", s, (z, z, z))]


def _place_H(c):
    s, s0 = _line_through(dq.stereographic(c[0], c[1]), c[2:5])
    return [Screw("H", s, s0, pitch=c[5])]


def _place_C(c):
    s, s0 = _line_through(dq.stereographic(c[0], c[1]), c[2:5])
    return [Screw("R", s, s0), Screw("P", s, s0)]


def _place_T(c):
    # Hooke joint: the second axis is perpendicular to the first by construction.
    p = c[0:3]
    s1 = dq.stereographic(c[3], c[4])
    s2 = dq.cross(s1, c[5:8])
    return [Screw("R", *_line_through(s1, p)), Screw("R", *_line_through(s2, p))]


def _place_E(c):
    # Planar joint: two slides spanning a plane, then a rotation normal to it.
    u = dq.stereographic(c[0], c[1])
    v = dq.cross(u, c[2:5])
    n = dq.cross(u, v)
    z = 0 * c[0]
    return [Screw("P", u, (z, z, z)), Screw("P", v, (z, z, z)),
            Screw("R", *_line_through(n, c[5:8]))]


def _place_S(c):
    p = c[0:3]
    return [Screw("R", *_line_through(c[3 + 3 * i:6 + 3 * i], p)) for i in range(3)]


@dataclass(frozen=True)
class JointType:
    """One joint type of the catalogue (Table 2)."""

    letter: str
    name: str
    primitives: tuple
    constraints: str
    n_coordinates: int
    place: Callable[[Sequence], list] = field(repr=False, compare=False)

    @property
    def freedoms(self) -> int:
        """Joint variables: one per primitive screw."""
        return len(self.primitives)


JOINTS: dict = {j.letter: j for j in [
    JointType("R", "revolute", ("R",), "a line", 5, _place_R),
    JointType("P", "prismatic", ("P",), "a direction", 2, _place_P),
    JointType("H", "helical", ("H",), "a line and a pitch", 6, _place_H),
    JointType("C", "cylindrical", ("R", "P"), "an R and a P on one line", 5, _place_C),
    JointType("T", "universal (Hooke)", ("R", "R"),
              "two R axes meeting at right angles", 8, _place_T),
    JointType("E", "planar", ("P", "P", "R"),
              "two P spanning a plane and an R normal to it", 8, _place_E),
    JointType("S", "spherical", ("R", "R", "R"), "three R through one point", 12, _place_S),
]}

LETTERS = "".join(JOINTS)


def joint_type(letter: str) -> JointType:
    return JOINTS[letter]
