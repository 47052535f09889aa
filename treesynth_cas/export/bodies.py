"""A solution as a tree of rigid bodies joined by one-axis joints: what URDF and MJCF
both describe (:mod:`.urdf`, :mod:`.mjcf`).

Every primitive screw of the solutions format (the joint registry's primitives)
becomes one joint: R a revolute, P a prismatic joint; a joint of several
primitives becomes a run of them with massless bodies between (``C1.R``, ``C1.P``;
``T2.R1``, ``T2.R2``; ``S3.R1``..``S3.R3``; ``E4.P1``, ``E4.P2``, ``E4.R3``).  A helical
primitive has no type in either format and is refused by name.

In the reference configuration (task position 1, every joint value 0) each body's
frame has the world's orientation and its origin on the axis of the joint that
moves it (the foot from the world origin; a prismatic joint's body stays at its
parent's origin, a direction has no place).  So a joint's origin is a plain offset
from its parent body and its axis is the line's direction.  Each end-effector is a
fixed body ``Ei`` at its pose 1: at position k, with the solution's values there,
its frame is the task's pose k.
"""

from __future__ import annotations

import numpy as np

from .. import dualquat as dq
from ..records import field, record


class ExportError(ValueError):
    """A mechanism that the asked format cannot describe (named), or a bad request."""


@record
class Body:
    name: str
    parent: str            # a body's name, or "base"
    joint: str             # the joint that moves it (its name in the file)
    kind: str              # R (revolute) or P (prismatic)
    origin: np.ndarray     # world position in the reference configuration
    axis: np.ndarray       # unit, world = body orientation at the reference configuration
    values: list           # the joint's value at positions 2..m
    children: list = field(default_factory=list)


@record
class Tip:
    name: str              # E1 ..
    parent: str
    pose: np.ndarray       # pose 1, a unit dual quaternion


def primitive_labels(joint: dict) -> list:
    """The names a joint's primitives take in a file: its own (``label``, a graph joint's
    name where a loop's tree renumbers it, else ``name``), then the primitive's."""
    kinds = [sc["kind"] for sc in joint["screws"]]
    name = joint.get("label", joint["name"])
    if len(kinds) == 1:
        return [name]
    unique = len(set(kinds)) == len(kinds)
    return [f"{name}.{k}" if unique else f"{name}.{k}{i}" for i, k in enumerate(kinds, start=1)]


def body_tree(topology, joints: list, tips: dict, fmt: str) -> tuple:
    """(bodies in depth-first order, tips) of one solution; ``fmt`` names the format in
    the error for a helical joint."""
    by_name = {j["name"]: j for j in joints}
    bodies, last_body = [], {}
    ends = {}

    def add(parent, joint_name):
        joint = by_name[joint_name]
        for label, sc in zip(primitive_labels(joint), joint["screws"]):
            if sc["kind"] == "H":
                raise ExportError(f"{joint_name} is a helical joint: {fmt} has no helical joint "
                                  "type (a revolute and a prismatic joint coupled by the pitch)")
            s = np.asarray(sc["s"], dtype=float)
            s = s / np.linalg.norm(s)
            if sc["kind"] == "P":
                origin = parent_origin(parent)
            else:
                origin = np.cross(s, np.asarray(sc["s0"], dtype=float))
            b = Body(f"{label}_link", parent, label, sc["kind"], origin, s, list(sc["values"]))
            bodies.append(b)
            if parent != "base":
                body_of[parent].children.append(b)
            body_of[b.name] = b
            parent = b.name
        return parent

    body_of = {}

    def parent_origin(parent):
        return np.zeros(3) if parent == "base" else body_of[parent].origin

    for e in topology.edges:
        parent = "base" if e.tail == topology.root else last_body[e.tail]
        for j in e.joints:
            parent = add(parent, j.name)
        last_body[e.head] = parent
    for ee in topology.end_effectors:
        ends[ee.name] = Tip(ee.name, last_body[ee.vertex], np.asarray(tips[ee.name], dtype=float))
    return bodies, [ends[ee.name] for ee in topology.end_effectors], body_of


def rotation_matrix(P) -> np.ndarray:
    from .dh import matrix_of
    return matrix_of(P)[:3, :3]


def rpy(R) -> tuple:
    """URDF's roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation matrix."""
    pitch = float(np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0])))
    if abs(np.cos(pitch)) > 1e-12:
        roll = float(np.arctan2(R[2, 1], R[2, 2]))
        yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    else:                                        # gimbal lock: yaw carries it all
        roll, yaw = 0.0, float(np.arctan2(-R[0, 1], R[1, 1]))
    return roll, pitch, yaw


def z_to(axis) -> np.ndarray:
    """A rotation taking z to ``axis`` (for a visual cylinder along a joint axis)."""
    z = np.array([0.0, 0.0, 1.0])
    v, c = np.cross(z, axis), float(z @ axis)
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K / (1 + c)


def limits(values) -> tuple:
    """The range of the solution's values (0 at the reference) plus a margin of a tenth
    of it and 0.1 (rad, or the task's length unit)."""
    v = [0.0] + [float(x) for x in values]
    lo, hi = min(v), max(v)
    margin = 0.1 * (hi - lo) + 0.1
    return lo - margin, hi + margin


def num(v) -> str:
    """A number with full double precision."""
    return repr(float(v))


def tip_translation(tip: Tip) -> np.ndarray:
    return np.asarray(dq.translation(tip.pose), dtype=float)


def size_of(bodies, tips) -> float:
    """A length for the visuals: a twentieth of the mechanism's extent."""
    pts = [b.origin for b in bodies] + [tip_translation(t) for t in tips]
    return max(1e-3, 0.05 * float(np.max(np.ptp(np.array(pts), axis=0)) if len(pts) > 1 else 1.0))
