"""Criteria to choose among the solutions (Section 9.3: "many different solutions are
obtained, making it necessary to establish some criteria to choose"; Section 10: the
pass from the finite positions to a continuous motion).

For one solution, from its geometry (:mod:`~treesynth_cas.geometry`) and its motion
from position 1 through m with the joint values interpolated between successive
positions (as :mod:`~treesynth_cas.plot` draws it):

* ``largest_offset``: the largest |s0| of the joint lines (the "most compact" order);
* ``largest_link`` and ``total_link_length``: the common normals between consecutive
  joint axes (each counted once where paths share them);
* ``joint_travel``: the sum over every primitive of |value_k - value_(k-1)| from
  position to position (R, H in radians; P divided by the task's size, so the two add);
* ``smallest_singular_value``: the smallest over the motion and over the end-effectors
  of the smallest singular value of the end-effector's screw Jacobian (columns: the
  joint twists in their moved places, moments divided by the task's size) -- near 0
  where the motion meets a singularity between the task positions;
* ``clearance``: the smallest distance over the motion between two links (segments
  along the normals and axes, as capsules of radius 0) that are not adjacent -- 0
  where the motion makes links cross.
"""

from __future__ import annotations

import math

import numpy as np

from . import dualquat as dq
from .export.dh import matrix_of
from .geometry import cross, path_geometry
from .plot import values_at, posed_segments, primitive_motion


def _scale(poses: dict) -> float:
    t = [np.linalg.norm(dq.translation(P)) for ps in poses.values() for P in ps]
    return max(1.0, float(max(t)))


def segment_distance(p, q, r, s) -> float:
    """The distance between the segments pq and rs (capsules of radius 0)."""
    d1, d2, w = q - p, s - r, p - r
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ w)
    if a <= 1e-300 and e <= 1e-300:
        return float(np.linalg.norm(w))
    if a <= 1e-300:
        t, u = 0.0, min(1.0, max(0.0, f / e))
    else:
        c = float(d1 @ w)
        if e <= 1e-300:
            t, u = min(1.0, max(0.0, -c / a)), 0.0
        else:
            b = float(d1 @ d2)
            den = a * e - b * b
            t = min(1.0, max(0.0, (b * f - c * e) / den)) if den > 1e-300 else 0.0
            u = (b * t + f) / e
            if u < 0.0:
                t, u = min(1.0, max(0.0, -c / a)), 0.0
            elif u > 1.0:
                t, u = min(1.0, max(0.0, (b - c) / a)), 1.0
    return float(np.linalg.norm((p + t * d1) - (r + u * d2)))


def jacobian_singular_values(topology, joints: list, values: dict, length: float) -> dict:
    """Per end-effector: the singular values of its screw Jacobian at joint ``values``."""
    by_name = {j["name"]: j for j in joints}
    out = {}
    for ee in topology.end_effectors:
        D, cols = (1.0, 0, 0, 0, 0, 0, 0, 0), []
        for j in ee.joints:
            for n, sc in enumerate(by_name[j.name]["screws"]):
                T = matrix_of(D)
                w = T[:3, :3] @ np.asarray(sc["s"], dtype=float)
                w /= np.linalg.norm(w)
                if sc["kind"] == "P":
                    cols.append(np.r_[np.zeros(3), w])
                else:
                    p = cross(np.asarray(sc["s"], dtype=float), np.asarray(sc["s0"], dtype=float))
                    v = cross(T[:3, :3] @ p + T[:3, 3], w) / length
                    if sc["kind"] == "H":
                        v = v + sc["pitch"] * w / length
                    cols.append(np.r_[w, v])
                D = dq.dqmul(D, primitive_motion(sc, values.get((j.name, n), 0.0)))
        out[ee.name] = np.linalg.svd(np.array(cols).T, compute_uv=False)
    return out


def _links(topology, joints, tips, values, geos):
    """Distinct non-degenerate link segments, each with its rigid body (the axes before
    it: paths share the bodies of their common part)."""
    segs, seen = [], set()
    for _, _, links, tip, bodies in posed_segments(topology, joints, tips, values, geos):
        for (p, q), body in zip(links + ([tip] if tip else []), bodies):
            key = (body, tuple(np.round(np.r_[p, q], 9)))
            if np.linalg.norm(q - p) > 1e-9 and key not in seen:
                seen.add(key)
                segs.append((p, q, body))
    return segs


def _adjacent(a: tuple, b: tuple) -> bool:
    """One rigid body, or two joined by one joint (the segments may touch there)."""
    short, long_ = sorted((a, b), key=len)
    return long_[:len(short)] == short and len(long_) - len(short) <= 1


def criteria(topology, joints: list, poses: dict, samples: int = 16) -> dict:
    """The criteria of one solution (see the module's docstring)."""
    m = len(next(iter(poses.values())))
    tips = {ee: p[0] for ee, p in poses.items()}
    L = _scale(poses)
    normals = {}
    geos = path_geometry(topology, joints, tips=tips)      # the reference, once
    for geo in geos:
        for n in geo.normals:
            normals[(n.a.label, n.b.label)] = n.length
    travel = 0.0
    for j in joints:
        for sc in j["screws"]:
            vals = [0.0] + [float(v) for v in sc["values"]]
            step = sum(abs(b - a) for a, b in zip(vals, vals[1:]))
            travel += step / L if sc["kind"] == "P" else step
    ks = [1 + i / samples for i in range((m - 1) * samples + 1)]
    sigma, clear, where_sigma, where_clear = math.inf, math.inf, None, None
    for k in ks:
        values = values_at(joints, k)
        for ee, sv in jacobian_singular_values(topology, joints, values, L).items():
            if sv[-1] < sigma:
                sigma, where_sigma = float(sv[-1]), (ee, k)
        segs = _links(topology, joints, tips, values, geos)
        for i in range(len(segs)):
            for j in range(i + 1, len(segs)):
                if _adjacent(segs[i][2], segs[j][2]):
                    continue
                d = segment_distance(*segs[i][:2], *segs[j][:2])
                if d < clear:
                    clear, where_clear = d, (i, j, k)
    offsets = [float(np.linalg.norm(sc["s0"])) for j in joints for sc in j["screws"]
               if sc["kind"] != "P"]
    return {"largest_offset": max(offsets, default=0.0),
            "largest_link": max(normals.values(), default=0.0),
            "total_link_length": float(sum(normals.values())),
            "joint_travel": float(travel),
            "smallest_singular_value": sigma,
            "smallest_singular_value_at": None if where_sigma is None else
            {"end_effector": where_sigma[0], "position": round(where_sigma[1], 6)},
            "clearance": clear if math.isfinite(clear) else None,
            "clearance_at": None if where_clear is None else {"position": round(where_clear[2], 6)}}


# how each --sort / --by key orders the solutions: the criterion, and whether larger is better
ORDERS = {"compact": ("largest_offset", False), "travel": ("joint_travel", False),
          "singularity": ("smallest_singular_value", True), "clearance": ("clearance", True)}


def order(values: list, by: str) -> list:
    """The indices of ``values`` (criteria dicts) in the order ``by`` asks for, the best
    first; ties keep their order."""
    key, larger = ORDERS[by]

    def k(i):
        v = values[i][key]
        v = -math.inf if v is None else v
        return -v if larger else v
    return sorted(range(len(values)), key=k)
