"""3D pictures of a mechanism: the solution drawn at every task position, and its motion.

Along every path the joint axes are short thick segments at the feet of the common
normals (:mod:`~treesynth_cas.geometry`), the links run along the normals and the
offsets along the axes, and a thin line goes from the last axis to the tip.  The
mechanism at task position k is the reference one moved by the product of the joint
motions before each axis (Eq. 35's exponentials, with the solution's values of
position k; values in between are interpolated for the motion).  Every task frame
is a small triad; the mechanism at position 1 is solid, the others faded: an exact
solution puts each tip on its triad at every position.  matplotlib, ``[plot]`` extra.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np

from . import dualquat as dq
from .draw import PlotError, picture_format, pyplot, save
from .export.dh import matrix_of
from .files import write_bytes
from .geometry import cross, path_geometry

COLOURS = {"R": "#2e86c1", "P": "#e67e22", "H": "#8e44ad", "RP": "#16a085"}


def primitive_motion(sc: dict, value: float):
    """The displacement of one primitive screw by ``value`` (DESIGN.md section 1)."""
    s = sc["s"]
    if sc["kind"] == "P":
        return dq.screw_motion(s, (0.0, 0.0, 0.0), 1.0, 0.0, value)
    c, sn = math.cos(value / 2), math.sin(value / 2)
    d = sc["pitch"] * value if sc["kind"] == "H" else None
    return dq.screw_motion(s, sc["s0"], c, sn, d)


def _apply(T, p):
    return T[:3, :3] @ p + T[:3, 3]


def posed_segments(topology, joints: list, tips: dict, values: dict, geos=None) -> list:
    """Per path: (end-effector, axis segments with kinds, link segments, the tip line,
    the rigid body of each link and of the tip line -- named by the axes before it),
    moved by the joint ``values`` ((joint name, screw index) -> value; missing are 0)."""
    by_name = {j["name"]: j for j in joints}
    out = []
    for geo in geos or path_geometry(topology, joints, tips=tips):
        # the displacement before and after each axis of the path
        before, after, D, seen = [], [], (1.0, 0, 0, 0, 0, 0, 0, 0), {}
        for ax in geo.axes:
            before.append(matrix_of(D))
            joint = by_name[ax.joint]
            start = seen.setdefault(ax.joint, 0)        # the screws of this axis, in order
            for i in range(start, start + len(ax.kinds)):
                D = dq.dqmul(D, primitive_motion(joint["screws"][i],
                                                 values.get((ax.joint, i), 0.0)))
            seen[ax.joint] = start + len(ax.kinds)
            after.append(matrix_of(D))
        L = 0.5 * max([n.length for n in geo.normals] + [1e-3]) or 0.5
        axes, links, bodies = [], [], []    # bodies: the axes before each link's body
        for i, ax in enumerate(geo.axes):
            feet = ([geo.normals[i - 1].foot_b] if i else []) + (
                [geo.normals[i].foot_a] if i < len(geo.normals) else
                ([geo.tip_foot] if geo.tip_foot is not None else []))
            centre = np.mean(feet, axis=0) if feet else ax.point
            half = 0.25 * L + 0.5 * (np.ptp([f @ ax.s for f in feet]) if len(feet) > 1 else 0)
            axes.append((ax.kinds, _apply(before[i], centre - half * ax.s),
                         _apply(before[i], centre + half * ax.s)))
            # along the axis from the foot of the normal that comes in to the one that goes
            # out (or to the foot of the tip's), then along the normal to the next axis
            out_foot = (geo.normals[i].foot_a if i < len(geo.normals) else geo.tip_foot)
            body = tuple(a.label for a in geo.axes[:i + 1])
            if i and out_foot is not None:
                links.append((_apply(before[i], geo.normals[i - 1].foot_b),
                              _apply(after[i], out_foot)))
                bodies.append(body)
            if i < len(geo.normals):
                n = geo.normals[i]
                links.append((_apply(after[i], n.foot_a), _apply(after[i], n.foot_b)))
                bodies.append(body)
        tip = None
        if geo.tip_foot is not None and geo.axes:
            tip = (_apply(after[-1], geo.tip_foot), _apply(after[-1], dq.translation(geo.tip)))
        out.append((geo.end_effector, axes, links, tip,
                    bodies + [tuple(a.label for a in geo.axes)]))
    return out


def values_at(joints: list, k: float) -> dict:
    """Joint values at (fractional) position k: 0 at position 1, the solution's at k
    = 2..m, linear in between."""
    out = {}
    for j in joints:
        for n, sc in enumerate(j["screws"]):
            vals = [0.0] + [float(v) for v in sc["values"]]
            lo = min(int(math.floor(k)), len(vals))
            t = k - lo
            a = vals[lo - 1]
            b = vals[min(lo, len(vals) - 1)]
            out[(j["name"], n)] = a + t * (b - a)
    return out


def _triad(ax, T, size, alpha=1.0):
    for c, colour in zip(range(3), ("#c0392b", "#27ae60", "#2471a3")):
        p = T[:3, 3]
        q = p + size * T[:3, c]
        ax.plot(*zip(p, q), color=colour, lw=1.2, alpha=alpha)


def _draw_pose(ax, topology, joints, tips, values, alpha, lw=1.0):
    for _, axes, links, tip, _ in posed_segments(topology, joints, tips, values):
        for kinds, p, q in axes:
            ax.plot(*zip(p, q), color=COLOURS.get(kinds, "#555555"), lw=5 * lw, alpha=alpha,
                    solid_capstyle="round")
        for p, q in links:
            ax.plot(*zip(p, q), color="0.25", lw=1.8 * lw, alpha=alpha)
        if tip is not None:
            ax.plot(*zip(*tip), color="0.25", lw=1.0 * lw, alpha=alpha, ls="--")


def _extent(topology, joints, poses, m):
    pts = []
    tips = {ee: p[0] for ee, p in poses.items()}
    for k in range(1, m + 1):
        for _, axes, links, tip, _ in posed_segments(topology, joints, tips, values_at(joints, k)):
            for seg in [a[1:] for a in axes] + links + ([tip] if tip else []):
                pts += list(seg)
    pts += [np.array(dq.translation(P)) for ps in poses.values() for P in ps]
    pts = np.array(pts)
    centre = (pts.max(axis=0) + pts.min(axis=0)) / 2
    radius = 0.55 * float(np.max(pts.max(axis=0) - pts.min(axis=0))) or 1.0
    return centre, radius


def _frame_axes(plt, title):
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.set_title(title, fontsize=9)
    return fig, ax


def _finish(ax, centre, radius):
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - radius, c + radius)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")


def _legend(ax, plt):
    from matplotlib.lines import Line2D
    handles = [Line2D([], [], color=COLOURS["R"], lw=5, label="revolute axis"),
               Line2D([], [], color=COLOURS["P"], lw=5, label="prismatic axis"),
               Line2D([], [], color="0.25", lw=1.8, label="links (common normals)"),
               Line2D([], [], color="#c0392b", lw=1.2, label="task frames (x red)"),
               Line2D([], [], color="0.25", lw=1.8, alpha=0.3, label="positions 2..m")]
    ax.legend(handles=handles, loc="upper left", fontsize=7)


def mechanism_figure(topology, joints: list, poses: dict, title: str = ""):
    """The mechanism at every task position (position 1 solid), with every task frame."""
    plt = pyplot()
    m = len(next(iter(poses.values())))
    tips = {ee: p[0] for ee, p in poses.items()}
    centre, radius = _extent(topology, joints, poses, m)
    fig, ax = _frame_axes(plt, title or f"{topology} at its {m} task positions")
    for k in range(m, 0, -1):
        _draw_pose(ax, topology, joints, tips, values_at(joints, k), 1.0 if k == 1 else 0.3)
    for ps in poses.values():
        for P in ps:
            _triad(ax, matrix_of(P), 0.12 * radius)
    _finish(ax, centre, radius)
    _legend(ax, plt)
    fig.tight_layout()
    return fig


def plot_mechanism(topology, joints, poses, path, title: str = "") -> None:
    picture_format(path)
    save(mechanism_figure(topology, joints, poses, title), path)


def animate_mechanism(topology, joints: list, poses: dict, path, frames_per_step: int = 12,
                      title: str = "") -> int:
    """A GIF of the motion from position 1 through m (joint values interpolated between
    successive positions); returns the number of frames."""
    if not str(path).lower().endswith(".gif"):
        raise PlotError(f"{path}: the motion is written as .gif")
    plt = pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter
    m = len(next(iter(poses.values())))
    tips = {ee: p[0] for ee, p in poses.items()}
    centre, radius = _extent(topology, joints, poses, m)
    ks = [1 + i / frames_per_step for i in range((m - 1) * frames_per_step + 1)]
    fig, ax = _frame_axes(plt, title or f"{topology}: positions 1 to {m}")

    def frame(i):
        ax.cla()
        ax.set_title(f"{title or topology}: position {ks[i]:.2f} of {m}", fontsize=9)
        _draw_pose(ax, topology, joints, tips, values_at(joints, ks[i]), 1.0)
        for ps in poses.values():
            for P in ps:
                _triad(ax, matrix_of(P), 0.12 * radius)
        _finish(ax, centre, radius)
        return []
    anim = FuncAnimation(fig, frame, frames=len(ks), blit=False)
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".gif",
                               dir=target.parent if target.parent.exists() else None)
    os.close(fd)
    try:
        anim.save(tmp, writer=PillowWriter(fps=12))
        write_bytes(path, Path(tmp).read_bytes())
    finally:
        plt.close(fig)
        os.unlink(tmp)
    return len(ks)
