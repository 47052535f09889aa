"""Geometry of a mechanism in its reference configuration (task position 1).

For every path root -> Ei the joint axes are taken in order from the primitive
screws of the solutions format (DESIGN.md section 3; the joint registry says which
primitives a joint has), and between consecutive axes the **common normal**: its
feet on both axes, its direction, the link length ``a`` (its length) and the twist
``alpha`` (the angle from the first axis to the second about it), as in the
Denavit-Hartenberg description of a serial chain.  The offset ``d`` of an axis is
the distance along it from the foot of the normal that comes in to the foot of the
one that goes out.

Degenerate pairs are handled without dividing by a vanishing cross product:

* parallel axes have a one-parameter family of normals: the one through the foot
  already on the first axis (or the point given) is taken, so offsets stay zero
  where they can;
* intersecting axes give a normal of length 0 along ``s_a x s_b``;
* a prismatic axis is a direction only (its ``s0`` is ignored): it is placed
  through the foot already on the axis before it, the nearest choice;
* primitives of one joint on one line (the R and the P of a C joint) are one axis.

Nearly parallel axes have a true common normal whose feet run off along the axes (the
index finger of the human hand model of ``treesynth task --grasp``: flexion axes a few
degrees apart, their normals 60 cm and 164 cm long on a 17 cm hand).  That normal is
what the Denavit-Hartenberg tables need (:mod:`~treesynth_cas.export.dh` takes it), not a
body anyone would build: :func:`path_geometry` given a ``reach`` (the bodies' layout of
the criteria and the pictures, :mod:`~treesynth_cas.motion`) takes the pair as parallel
where a foot would lie far outside the path's reach about its tip, so that the link runs
from the last foot on the path square to the next axis, as a phalanx does.
"""

from __future__ import annotations

import math

import numpy as np

from . import dualquat as dq
from .records import field, record

TOL = 1e-9
REACH_MARGIN = 1.5      # the bodies' ball about a tip, over the farthest axis (path_geometry)


@record(frozen=True)
class Axis:
    """One joint axis: the joint, the label of its primitive(s) (``R3``, ``C1``,
    ``T2.R1``, ``S1.R3``, ``E1.P2``), the primitive kinds on the line, and the
    line as a unit direction and a point on it."""

    joint: str
    label: str
    kinds: str
    s: np.ndarray
    point: np.ndarray


@record(frozen=True)
class CommonNormal:
    """The common normal from axis ``a`` to axis ``b``."""

    a: Axis
    b: Axis
    foot_a: np.ndarray
    foot_b: np.ndarray
    direction: np.ndarray     # unit, from foot_a to foot_b (s_a x s_b where they meet)
    length: float             # a >= 0
    twist: float              # alpha in (-pi, pi], about ``direction``
    parallel: bool
    intersecting: bool


@record
class PathGeometry:
    """The axes of the path root -> ``end_effector``, the normals between consecutive
    ones, each inner axis' offset, and the line from the last axis to the tip."""

    end_effector: str
    axes: list
    normals: list
    offsets: list = field(default_factory=list)   # axes[1:-1]: d along each
    tip: np.ndarray = None          # the tip's pose 1 (dual quaternion), when known
    tip_foot: np.ndarray = None     # the foot on the last axis of the normal to the tip origin

    @property
    def link_lengths(self) -> list:
        return [n.length for n in self.normals]


def cross(a, b) -> np.ndarray:
    """a x b for 3-vectors (numpy's cross costs ~100x more on one pair)."""
    return np.array(dq.cross(a, b), dtype=float)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def closest_point(s, point, q) -> np.ndarray:
    """The point of the line (s, point) nearest to q."""
    return point + s * float(s @ (np.asarray(q, dtype=float) - point))


def perpendicular(s) -> np.ndarray:
    """A unit vector normal to s."""
    k = int(np.argmin(np.abs(s)))
    e = np.zeros(3)
    e[k] = 1.0
    return _unit(cross(s, e))


def common_normal(a: Axis, b: Axis, near=None, tol: float = TOL,
                  within: tuple = None) -> CommonNormal:
    """The common normal from ``a`` to ``b``; for parallel axes the one through the
    point of ``a`` nearest to ``near`` (default: ``a.point``); with ``within`` (a
    centre, a radius), also for axes whose normal has a foot outside that ball (the
    module's docstring: then ``parallel`` is set and the segment is square to ``b``
    only)."""
    n = cross(a.s, b.s)
    nn = float(np.linalg.norm(n))
    w = b.point - a.point
    fa = None
    if nn > tol:
        # the feet minimise |a.point + ta s_a - b.point - tb s_b|
        ta = float(cross(w, b.s) @ n) / nn ** 2
        tb = float(cross(w, a.s) @ n) / nn ** 2
        fa, fb = a.point + ta * a.s, b.point + tb * b.s
        parallel = False
        if within is not None and max(np.linalg.norm(fa - within[0]),
                                      np.linalg.norm(fb - within[0])) > within[1]:
            fa = None
    if fa is None:
        fa = closest_point(a.s, a.point, a.point if near is None else near)
        fb = closest_point(b.s, b.point, fa)
        parallel = True
    gap = fb - fa
    length = float(np.linalg.norm(gap))
    scale = max(1.0, float(np.linalg.norm(fa)), float(np.linalg.norm(fb)))
    intersecting = length <= tol * scale
    if not intersecting:
        u = gap / length
    elif not parallel:
        u, length = n / nn, 0.0
    else:                           # one line twice: any normal to it
        u, length = perpendicular(a.s), 0.0
    twist = math.atan2(float(cross(a.s, b.s) @ u), float(a.s @ b.s))
    return CommonNormal(a, b, fa, fb, u, length, twist, parallel, intersecting)


def joint_axes(joint: dict) -> list:
    """The axes of one joint of the solutions format, primitives on one line merged."""
    name, screws = joint["name"], joint["screws"]
    shown = joint.get("label", name)      # a graph joint's own name, where a tree renumbers it
    axes = []
    for i, sc in enumerate(screws, start=1):
        s = _unit(sc["s"])
        kind = sc["kind"]
        if kind == "P":
            point = None                      # a direction: placed along the path
        else:
            point = cross(s, np.asarray(sc["s0"], dtype=float))   # foot from the origin
        label = shown if len(screws) == 1 else f"{shown}.{kind}{i}"
        if axes and abs(abs(float(axes[-1].s @ s)) - 1) <= TOL and (
                point is None or axes[-1].point is None or
                np.linalg.norm(cross(point - axes[-1].point, s)) <= TOL *
                max(1.0, float(np.linalg.norm(point)))):
            prev = axes.pop()                 # the same line: one axis (C: R and P)
            point = prev.point if prev.point is not None else point
            axes.append(Axis(name, shown, prev.kinds + kind, prev.s, point))
            continue
        axes.append(Axis(name, label, kind, s, point))
    return axes


def path_geometry(topology, joints: list, tips: dict = None, base=(0.0, 0.0, 0.0),
                  reach: float = None) -> list:
    """The geometry of every path root -> Ei of ``topology`` for the joints of one
    solution (solutions format).  ``tips`` (end-effector -> pose 1 as a dual
    quaternion) adds the tip frames.  Prismatic axes are placed through the foot
    already on the axis before them (``base`` for the first).  ``reach`` (with
    ``tips``): the bodies' layout (the module's docstring), nearly parallel axes taken
    as parallel where a normal's foot lies farther from the path's tip than
    ``REACH_MARGIN`` times the larger of ``reach`` and the farthest of the path's axes
    from the tip (on the human hand of ``treesynth task --grasp --seed 1`` the true
    feet of the wrist's and knuckles' normals are within 1.08x that, those of the
    nearly parallel flexion axes at 1.65-6.8x)."""
    by_name = {j["name"]: j for j in joints}
    per_joint = {name: joint_axes(j) for name, j in by_name.items()}
    out = []
    for ee in topology.end_effectors:
        axes, normals, offsets = [], [], []
        here = np.asarray(base, dtype=float)      # the last foot along the path
        ball = None
        if reach is not None and tips and ee.name in tips:
            tip = np.asarray(dq.translation(tips[ee.name]), dtype=float)
            far = max([float(np.linalg.norm(cross(ax.s, tip - ax.point))) for j in ee.joints
                       for ax in per_joint[j.name] if ax.point is not None] + [reach])
            ball = (tip, REACH_MARGIN * far)
        for j in ee.joints:
            for ax in per_joint[j.name]:
                if ax.point is None:
                    ax = Axis(ax.joint, ax.label, ax.kinds, ax.s, closest_point(ax.s, here, here))
                if axes:
                    nrm = common_normal(axes[-1], ax, near=here, within=ball)
                    if len(normals):
                        offsets.append(float(axes[-1].s @ (nrm.foot_a - normals[-1].foot_b)))
                    normals.append(nrm)
                    here = nrm.foot_b
                else:
                    here = closest_point(ax.s, ax.point, here)
                axes.append(ax)
        geo = PathGeometry(ee.name, axes, normals, offsets)
        if tips and ee.name in tips:
            geo.tip = np.asarray(tips[ee.name], dtype=float)
            if axes:
                geo.tip_foot = closest_point(axes[-1].s, axes[-1].point,
                                             dq.translation(geo.tip))
        out.append(geo)
    return out
