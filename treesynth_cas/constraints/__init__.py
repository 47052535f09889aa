"""Design constraints between joint axes: the paper's c (Section 6.1, Eq. 29).

"In addition to the design equations, different equations can be included, for
example relationships between joint axes would be considered as additional
constraints c."  A constraint names joints of the topology that have one axis (the
joint registry's ``axis``: a line for R, H, C; a direction for P) and says how their
axes lie, in the base frame at the reference position:

============== ===================== =====================================================
kind           joints                numbers
============== ===================== =====================================================
parallel       two or more           --
perpendicular  two                   --
intersect      two (lines)           --
concurrent     two or more (lines)   -- (the axes meet in one point, itself unknown)
direction      one                   vector x y z
through        one (line)            point x y z
line           one (line)            point x y z, then vector x y z
distance       two (lines)           the length of their common normal
angle          two                   degrees between the axes, 0-180 (lines have no sign)
============== ===================== =====================================================

Written on the command line as ``"parallel R4 R5 R6"``, ``"direction R1 0 0 1"``,
``"line R2 0 0 0 0 0 1"``; in a task file as objects with named keys
(``{"kind": "distance", "joints": ["R3", "R4"], "value": 0.04}``, ``"point"``,
``"vector"``, ``"degrees"``).  :func:`resolve` checks them against a topology and
reduces them to a :class:`Plan`: parallel axes in groups (merged where they share a
joint), points shared by concurrent axes, the rest as pairs.  Its rows (:func:`rows`)
enter the design equations beside the joints' own |s|^2 = 1, s.s0 = 0, replacing those
a constraint implies, so that a constrained tree is still square.  Every row is
unchanged by ``(s, s0) -> (-s, -s0)`` except ``s_B - s_A`` inside a parallel group
with no given direction, whose lines turn over together (:meth:`Plan.sign_groups`).
The counts (:mod:`treesynth_cas.ranks`, :mod:`treesynth_cas.algebra`) place the
joints through :meth:`Plan.axes`, a parameterization that satisfies the constraints
identically (parallel axes share a direction, concurrent ones a point, ...).
"""

from .place import axes, implicit_rows
from .plan import Plan, resolve
from .rows import nearest_point, reciprocal, rows, violations
from .spec import KINDS, Constraint, ConstraintError, from_dict, load_list, parse

__all__ = ["KINDS", "Constraint", "ConstraintError", "Plan", "axes", "from_dict",
           "implicit_rows", "load_list", "nearest_point", "parse", "reciprocal", "resolve",
           "rows", "violations"]
