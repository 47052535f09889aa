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

import os
import tempfile
from pathlib import Path

import numpy as np

from . import dualquat as dq
from .draw import PlotError, picture_format, pyplot, save
from .export.dh import matrix_of
from .files import write_bytes
from .motion import PosedPaths, values_at
from .task import task_size

COLOURS = {"R": "#2e86c1", "P": "#e67e22", "H": "#8e44ad", "RP": "#16a085"}


def _triad(ax, T, size, alpha=1.0):
    for c, colour in zip(range(3), ("#c0392b", "#27ae60", "#2471a3")):
        p = T[:3, 3]
        q = p + size * T[:3, c]
        ax.plot(*zip(p, q), color=colour, lw=1.2, alpha=alpha)


def _draw_pose(ax, posed: PosedPaths, values, alpha, lw=1.0):
    for _, axes, links, tip, _ in posed.at(values):
        for kinds, p, q in axes:
            ax.plot(*zip(p, q), color=COLOURS.get(kinds, "#555555"), lw=5 * lw, alpha=alpha,
                    solid_capstyle="round")
        for p, q in links:
            ax.plot(*zip(p, q), color="0.25", lw=1.8 * lw, alpha=alpha)
        if tip is not None:
            ax.plot(*zip(*tip), color="0.25", lw=1.0 * lw, alpha=alpha, ls="--")


def _extent(posed: PosedPaths, joints, poses, m):
    pts = [posed.points(values_at(joints, k)) for k in range(1, m + 1)]
    pts = np.vstack(pts + [np.array([dq.translation(P) for ps in poses.values() for P in ps])])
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
    posed = PosedPaths(topology, joints, {ee: p[0] for ee, p in poses.items()},
                       reach=task_size(poses))
    centre, radius = _extent(posed, joints, poses, m)
    fig, ax = _frame_axes(plt, title or f"{topology} at its {m} task positions")
    for k in range(m, 0, -1):
        _draw_pose(ax, posed, values_at(joints, k), 1.0 if k == 1 else 0.3)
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
    posed = PosedPaths(topology, joints, {ee: p[0] for ee, p in poses.items()},
                       reach=task_size(poses))
    centre, radius = _extent(posed, joints, poses, m)
    ks = [1 + i / frames_per_step for i in range((m - 1) * frames_per_step + 1)]
    fig, ax = _frame_axes(plt, title or f"{topology}: positions 1 to {m}")

    def frame(i):
        ax.cla()
        ax.set_title(f"{title or topology}: position {ks[i]:.2f} of {m}", fontsize=9)
        _draw_pose(ax, posed, values_at(joints, ks[i]), 1.0)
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
