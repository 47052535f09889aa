"""Denavit-Hartenberg tables of every path root -> Ei, modified (Craig) convention.

Frame i has z_i along joint axis i and x_i along the common normal from axis i to
axis i + 1 (:mod:`~treesynth_cas.geometry`), its origin at that normal's foot on
axis i.  Row i takes frame i-1 to frame i:

    T_i = Rot_x(alpha_{i-1}) Trans_x(a_{i-1}) Rot_z(theta_i) Trans_z(d_i)

A tree's paths do not start on a common z axis, so each path has a fixed ``base``
transform (frame 1 in the world at the reference configuration, task position 1;
row 1 is then the identity there) and a fixed ``tip`` transform from its last
frame to the end-effector's frame at pose 1.  At position k the joint values add
the solution's ``values`` (theta for R and H, d for P; d = pitch * theta for H):

    pose_k = base * T_1(k) * ... * T_n(k) * tip

which is the task's pose k for an exact solution (the product of exponentials of
Eq. 35 written in link frames).
"""

from __future__ import annotations

import math

import numpy as np

from .. import dualquat as dq
from ..geometry import perpendicular, joint_axes, path_geometry
from ..records import record


def _rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x=0.0, z=0.0):
    T = np.eye(4)
    T[0, 3], T[2, 3] = x, z
    return T


def matrix_of(P) -> np.ndarray:
    """A unit dual quaternion as a homogeneous 4x4 transform."""
    w, x, y, z = (float(c) for c in P[:4])
    t = dq.translation(P)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y), t[0]],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x), t[1]],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y), t[2]],
                     [0.0, 0.0, 0.0, 1.0]])


@record
class DHRow:
    """Row i: the joint axis it moves about, a_{i-1}, alpha_{i-1}, and d_i, theta_i in
    the reference configuration; which of theta and d vary (``kinds``: R, P, H, RP) and
    by how much at positions 2..m (``dtheta``, ``dd``)."""

    label: str
    kinds: str
    a: float
    alpha: float
    d: float
    theta: float
    dtheta: list
    dd: list
    pitch: float = 0.0

    def transform(self, k: int) -> np.ndarray:
        """T_i at task position k (1 = the reference configuration)."""
        th = self.theta + (self.dtheta[k - 2] if k > 1 else 0.0)
        d = self.d + (self.dd[k - 2] if k > 1 else 0.0)
        return _rot_x(self.alpha) @ _trans(x=self.a) @ _rot_z(th) @ _trans(z=d)


@record
class DHChain:
    end_effector: str
    base: np.ndarray
    rows: list
    tip: np.ndarray

    def pose(self, k: int) -> np.ndarray:
        """The end-effector's pose at task position k, from the table alone."""
        T = self.base.copy()
        for row in self.rows:
            T = T @ row.transform(k)
        return T @ self.tip


def _frame(z, x, origin) -> np.ndarray:
    F = np.eye(4)
    F[:3, 0], F[:3, 1], F[:3, 2], F[:3, 3] = x, np.cross(z, x), z, origin
    return F


def _values(joint: dict, kinds_labels) -> dict:
    """Per axis label of the joint: (dtheta list, dd list, pitch)."""
    out, screws, i = {}, joint["screws"], 0
    for label, kinds in kinds_labels:
        dth, dd, pitch = None, None, 0.0
        for kind in kinds:
            sc = screws[i]
            i += 1
            if kind in "RH":
                dth = list(sc["values"])
                if kind == "H":
                    pitch = float(sc["pitch"])
                    dd = [pitch * v for v in sc["values"]]
            else:
                dd = list(sc["values"])
        m1 = len(screws[0]["values"])
        out[label] = (dth or [0.0] * m1, dd or [0.0] * m1, pitch)
    return out


def dh_chains(topology, joints: list, tips: dict) -> list:
    """The DH chain of every path of ``topology`` for one solution (solutions-format
    ``joints``), with ``tips`` the end-effectors' poses 1 (dual quaternions)."""
    by_name = {j["name"]: j for j in joints}
    chains = []
    for geo in path_geometry(topology, joints, tips=tips):
        axes, normals = geo.axes, geo.normals
        tip_origin = dq.translation(geo.tip)
        frames = []
        for i, ax in enumerate(axes):
            if i < len(normals):
                origin, x = normals[i].foot_a, normals[i].direction
            else:
                origin = geo.tip_foot
                gap = tip_origin - origin
                x = gap / np.linalg.norm(gap) if np.linalg.norm(gap) > 1e-12 else (
                    normals[-1].direction if normals else perpendicular(ax.s))
            frames.append(_frame(ax.s, x, origin))
        values = {}
        for ax in axes:
            if ax.label not in values:
                joint = by_name[ax.joint]
                labels = [(a.label, a.kinds) for a in joint_axes(joint)]
                values.update(_values(joint, labels))
        rows = []
        for i, (ax, F) in enumerate(zip(axes, frames)):
            dth, dd, pitch = values[ax.label]
            if i == 0:
                a = alpha = d = theta = 0.0
            else:
                n, prev = normals[i - 1], frames[i - 1]
                a, alpha = n.length, n.twist
                d = float(ax.s @ (F[:3, 3] - n.foot_b))
                xp, xi = prev[:3, 0], F[:3, 0]
                theta = math.atan2(float(np.cross(xp, xi) @ ax.s), float(xp @ xi))
            rows.append(DHRow(ax.label, ax.kinds, a, alpha, d, theta, dth, dd, pitch))
        tip = np.linalg.inv(frames[-1]) @ matrix_of(geo.tip)
        chains.append(DHChain(geo.end_effector, frames[0], rows, tip))
    return chains


def dh_text(chains: list, topology: str) -> str:
    """The tables as text: one block per path, angles in radians, lengths in the task's
    units, every number with full double precision."""
    def num(v):
        return repr(float(v))
    lines = [f"# Denavit-Hartenberg tables of {topology}, modified (Craig) convention:",
             "#   T_i = Rot_x(alpha_{i-1}) Trans_x(a_{i-1}) Rot_z(theta_i) Trans_z(d_i)",
             "#   pose_k = base * T_1 ... T_n * tip; theta_i and d_i at position k add the "
             "joint's values (R, H: dtheta; P: dd; H: dd = pitch * dtheta)"]
    for ch in chains:
        lines += ["", f"path {ch.end_effector}", "base " + " ".join(num(v) for v in ch.base.ravel()),
                  "joint kinds a alpha d theta dtheta[2..m] dd[2..m]"]
        for r in ch.rows:
            lines.append(" ".join([r.label, r.kinds, num(r.a), num(r.alpha), num(r.d), num(r.theta),
                                   "[" + ",".join(num(v) for v in r.dtheta) + "]",
                                   "[" + ",".join(num(v) for v in r.dd) + "]"]))
        lines.append("tip " + " ".join(num(v) for v in ch.tip.ravel()))
    return "\n".join(lines) + "\n"
