"""What the report's 3D view draws of one design, computed here once: the segments of
:class:`~treesynth_cas.motion.PosedPaths` (links and tip lines as bodies, joint axes) and
the motion of each of their frames along the task, sampled at every task position and
between (:func:`frames`), so that the page only moves points (``R p + t``) and never does
kinematics of its own.

Numbers travel as little-endian int16 in base64, each array over its largest magnitude
(rotations over 1): 3e-5 of the mechanism's size, below a pixel, at half of float32's
size (a 12-joint hand over 51 samples: 25 kB a design).
"""

from __future__ import annotations

import base64
import math

import numpy as np

from ..export.dh import matrix_of
from ..motion import PosedPaths, path_tracks, values_at
from ..palette import SHARED, path_colour
from ..task import task_size

SAMPLES = 48        # samples of the whole motion at least (a 3-position task: 24 a step)


def frames(m: int) -> list:
    """The fractional positions the view is sampled at: every task position and, between
    two, enough that the whole motion has at least :data:`SAMPLES` (1, 1.04, .., 3 for
    Table 5; 1, 1.5, .., 33 for a 33-frame grasp)."""
    per = max(1, math.ceil(SAMPLES / max(1, m - 1)))
    return [1 + i / per for i in range((m - 1) * per + 1)]


Q = 32767


def q16(a, scale: float) -> str:
    """``a / scale`` (within [-1, 1]) as int16 in base64."""
    q = np.clip(np.rint(np.asarray(a, dtype=float) / scale * Q), -Q, Q)
    return base64.b64encode(q.astype("<i2").tobytes()).decode()


def _scale(a) -> float:
    return max(float(np.max(np.abs(a))) if np.size(a) else 0.0, 1e-300)


def targets(poses: dict, ees: list) -> list:
    """Per task position, per end-effector: the task frame as 12 numbers (rows of [R|t])."""
    m = len(poses[ees[0]])
    return [[[round(float(v), 6) for v in matrix_of(poses[ee][k])[:3].ravel()] for ee in ees]
            for k in range(m)]


def scene(topology, joints: list, poses: dict, ks: list) -> dict:
    """The view's data of one design: reference points, the frame each rides on, the
    frames' motion at ``ks``, and what to draw between the points."""
    ees = [ee.name for ee in topology.end_effectors]
    posed = PosedPaths(topology, joints, {ee: p[0] for ee, p in poses.items()},
                       reach=task_size(poses))
    tracks = path_tracks(joints)
    T = np.array([posed.transforms(values_at(joints, k, tracks)) for k in ks])   # (F, K, 3, 4)
    links, axes, tips = posed.drawing()
    links = [list(r) for r in links]
    axes = [list(r) for r in axes]
    tips = [list(r) for r in tips]
    Ton = T[:, posed.on]
    pts = np.einsum("fnij,nj->fni", Ton[..., :3], posed.reference) + Ton[..., 3]
    task_pts = np.array([matrix_of(P)[:3, 3] for ps in poses.values() for P in ps])
    allp = np.vstack([pts.reshape(-1, 3), task_pts, np.zeros((1, 3))])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    rs, ts = _scale(posed.reference), _scale(T[..., 3])
    Tn = T.copy()
    Tn[..., 3] /= ts
    return {"ref": q16(posed.reference, rs), "ref_scale": rs, "on": [int(i) for i in posed.on],
            "K": int(T.shape[1]), "T": q16(Tn.reshape(len(ks), -1), 1.0), "t_scale": ts,
            "links": links, "axes": axes, "tips": tips,
            "centre": [round(float(c), 6) for c in (lo + hi) / 2],
            "half": round(float(0.55 * max(np.max(hi - lo), 1e-9)), 6),
            "thumb": thumbnail(posed.reference, links, ees)}


def thumbnail(points, links: list, ees: list, w: int = 96, h: int = 72) -> str:
    """An SVG of the design at position 1, seen from one fixed direction (azimuth 45 deg,
    elevation 25 deg), orthographic, fitted to the box."""
    az, el = math.radians(45), math.radians(25)
    right = np.array([-math.sin(az), math.cos(az), 0.0])
    up = np.array([-math.cos(az) * math.sin(el), -math.sin(az) * math.sin(el), math.cos(el)])
    uv = np.stack([points @ right, points @ up], axis=1)
    used = sorted({i for a, b, _ in links for i in (a, b)}) or list(range(len(points)))
    lo, hi = uv[used].min(axis=0), uv[used].max(axis=0)
    s = 0.9 * min(w / max(hi[0] - lo[0], 1e-12), h / max(hi[1] - lo[1], 1e-12))
    c = (lo + hi) / 2

    def xy(i):
        return (w / 2 + s * (uv[i, 0] - c[0]), h / 2 - s * (uv[i, 1] - c[1]))

    lines = []
    for a, b, e in links:
        (x1, y1), (x2, y2) = xy(a), xy(b)
        lines.append(f'<line x1="{x1:.1f}" y1="{y1:.1f}" x2="{x2:.1f}" y2="{y2:.1f}" '
                     f'stroke="{SHARED if e < 0 else path_colour(e)}"/>')
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" '
            f'viewBox="0 0 {w} {h}" stroke-width="2" stroke-linecap="round">'
            + "".join(lines) + "</svg>")
