"""3D pictures of a mechanism: small multiples of the task positions, and its motion.

What is drawn comes from :meth:`~treesynth_cas.motion.PosedPaths.drawing`, as in the
report and the exports: the links (common normals and the offsets along the axes) as thick
bodies, in the colour of the one end-effector whose path runs through them, grey where
several paths share them (the wrist, the palm, whose links at the fork are also drawn as a
pale plate); each joint axis as a thin black segment with a dot at its positive end and
its label (``R3``); the base as a square; each tip as a dot labelled ``E1``..; and the
task frames of the position shown as small triads (x red, y green, z blue), each with a
ring in its tip's colour at its origin.  An exact
solution puts each tip on its triad at every position.

The static picture is one panel per task position (at most :data:`PANELS`, spread over the
task, or the positions asked for); the motion is one panel whose artists are made once and
moved from frame to frame.  matplotlib, ``[plot]`` extra.
"""

from __future__ import annotations

import io
import math

import numpy as np

from . import dualquat as dq
from .draw import PlotError, picture_format, pyplot, save
from .export.dh import matrix_of
from .files import write_bytes
from .motion import PosedPaths, path_tracks, values_at
from .palette import SHARED, TARGET, path_colour
from .task import task_size

PANELS = 6
GIVEN = "#d6007e"       # a mixed task's given velocities


def panel_positions(m: int, asked=None) -> list:
    """The positions the static picture shows: ``asked`` (1-based, checked), else all m up
    to :data:`PANELS`, else PANELS of them spread from the first to the last."""
    if asked:
        bad = [k for k in asked if not 1 <= k <= m]
        if bad:
            raise PlotError(f"--positions {bad[0]}: the task has positions 1 to {m}")
        return list(dict.fromkeys(asked))
    if m <= PANELS:
        return list(range(1, m + 1))
    return sorted({int(round(v)) for v in np.linspace(1, m, PANELS)})


class Scene:
    """The artists of one panel, made once and moved by :meth:`pose`."""

    def __init__(self, ax, posed: PosedPaths, poses: dict, ees: list, size: float,
                 names: dict = None, targets=None):
        """``names``: what each tip is shown as (a loop's tree renumbers them: E1..,
        L1.closing); ``targets``: the tips that have task frames (all by default)."""
        self.ax, self.posed, self.poses, self.ees, self.size = ax, posed, poses, ees, size
        names = names or {}
        self.targeted = [ee for ee in ees if targets is None or ee in targets]
        self.links, self.axes, self.tips = posed.drawing()
        self.palm = self._palm()
        self.link_lines = [ax.plot([], [], [], color=SHARED if e < 0 else path_colour(e),
                                   lw=4.5 if e < 0 else 3.5, solid_capstyle="round")[0]
                           for _, _, e in self.links]
        self.axis_lines = [ax.plot([], [], [], color="k", lw=1.0)[0] for _ in self.axes]
        self.axis_ends = ax.plot([], [], [], "o", color="k", ms=2.5)[0]
        self.axis_labels = [ax.text(0, 0, 0, label, fontsize=6.5, color="0.15")
                            for _, _, label, _ in self.axes]
        self.tip_dots = [ax.plot([], [], [], "o", color=path_colour(e), ms=5)[0]
                         for _, e in self.tips]
        self.tip_labels = [ax.text(0, 0, 0, names.get(ees[e], ees[e]), fontsize=8,
                                   color=path_colour(e), fontweight="bold")
                           for _, e in self.tips]
        ax.plot([0], [0], [0], "s", color="0.3", ms=6)
        ax.text(0, 0, 0, "  base", fontsize=7, color="0.3")
        self.triads = [[ax.plot([], [], [], color=c, lw=1.2)[0] for c in TARGET]
                       for _ in self.targeted]
        # each target's origin a ring in its tip's colour: whose frame it is
        self.rings = [ax.plot([], [], [], "o", mfc="none", mec=path_colour(ees.index(ee)), ms=8,
                              mew=1.2)[0] for ee in self.targeted]
        self.plate = None

    def _palm(self) -> list:
        """The points of the links of the deepest body the paths share, to draw it as a
        plate: the palm of a hand (no plate where fewer than three distinct points)."""
        shared = [(a, b, body) for (a, b, body), (_, _, e) in zip(self.posed.links(), self.links)
                  if e < 0]
        if len(self.ees) < 2 or not shared:
            return []
        deepest = max(len(body) for _, _, body in shared)
        idx = list(dict.fromkeys(i for a, b, body in shared if len(body) == deepest
                                 for i in (a, b)))
        pts = self.posed.reference[idx]
        distinct = len({tuple(np.round(q / max(self.size, 1e-12), 3)) for q in pts})
        return idx if distinct >= 3 else []

    def pose(self, values: dict, k: int) -> None:
        """The mechanism at the joint ``values``, with the task frames of position k."""
        p = self.posed.points(values)
        for line, (a, b, _) in zip(self.link_lines, self.links):
            line.set_data_3d(*zip(p[a], p[b]))
        ends = []
        for line, text, (a, b, _, _) in zip(self.axis_lines, self.axis_labels, self.axes):
            line.set_data_3d(*zip(p[a], p[b]))
            ends.append(p[b])
            c = (p[a] + p[b]) / 2
            text.set_position((c[0], c[1]))
            text.set_3d_properties(c[2], None)
        if ends:
            self.axis_ends.set_data_3d(*np.array(ends).T)
        for dot, text, (i, _) in zip(self.tip_dots, self.tip_labels, self.tips):
            dot.set_data_3d([p[i][0]], [p[i][1]], [p[i][2]])
            text.set_position((p[i][0], p[i][1]))
            text.set_3d_properties(p[i][2], None)
        for lines, ring, ee in zip(self.triads, self.rings, self.targeted):
            T = matrix_of(self.poses[ee][k - 1])
            ring.set_data_3d([T[0, 3]], [T[1, 3]], [T[2, 3]])
            for c, line in enumerate(lines):
                q = T[:3, 3] + self.size * T[:3, c]
                line.set_data_3d(*zip(T[:3, 3], q))
        if self.palm:
            from mpl_toolkits.mplot3d.art3d import Poly3DCollection
            pts = _hull(p[self.palm])
            if self.plate is None:
                self.plate = Poly3DCollection([pts], facecolor="0.75", edgecolor="0.55",
                                              alpha=0.35)
                self.ax.add_collection3d(self.plate)
            else:
                self.plate.set_verts([pts])


def _hull(pts: np.ndarray) -> np.ndarray:
    """The points in order around their centre, in their best-fitting plane."""
    c = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - c)
    u, v = (pts - c) @ vt[0], (pts - c) @ vt[1]
    return pts[np.argsort(np.arctan2(v, u))]


def _extent(posed: PosedPaths, joints, poses, ks):
    tracks = path_tracks(joints)
    pts = [posed.points(values_at(joints, k, tracks)) for k in ks]
    pts = np.vstack(pts + [np.array([dq.translation(P) for ps in poses.values() for P in ps]),
                           np.zeros((1, 3))])
    centre = (pts.max(axis=0) + pts.min(axis=0)) / 2
    radius = 0.55 * float(np.max(pts.max(axis=0) - pts.min(axis=0))) or 1.0
    return centre, radius


def _finish(ax, centre, radius):
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - radius, c + radius)
    ax.set_box_aspect((1, 1, 1))
    ax.tick_params(labelsize=6, pad=0)
    for name in ("x", "y", "z"):
        getattr(ax, f"set_{name}label")(name, fontsize=7, labelpad=-4)


def _legend(fig, ees, given: bool = False):
    from matplotlib.lines import Line2D
    handles = [Line2D([], [], color=path_colour(i), lw=3.5, label=f"{ee}'s path")
               for i, ee in enumerate(ees)]
    handles += [Line2D([], [], color=SHARED, lw=4.5, label="shared links"),
                Line2D([], [], color="k", lw=1.0, marker="o", ms=2.5, markevery=[1],
                       label="joint axis (dot: its direction)"),
                Line2D([], [], color=TARGET[0], lw=1.2, marker="o", mfc="none", mec="0.3",
                       markevery=[0], label="task frame x, y, z (ring: its tip's colour)")]
    if given:
        handles.append(Line2D([], [], color=GIVEN, lw=2.0, label="given velocity of the origin"))
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 5), fontsize=7,
               frameon=False)


def _posed(topology, joints, poses):
    return PosedPaths(topology, joints, {ee: p[0] for ee, p in poses.items()},
                      reach=task_size(poses))


def _velocity_arrows(ax, poses: dict, rates, k: int, ees: list, length: float) -> None:
    """A mixed task's given velocities at position k: an arrow at each task frame's origin
    along the linear velocity, the longest ``length`` long, magenta (no path's colour)."""
    if not rates or k not in rates.velocity_positions:
        return
    vs = {ee: np.asarray(rates.velocities[ee][k][3:], dtype=float) for ee in ees}
    top = max(float(np.linalg.norm(v)) for v in vs.values()) or 1.0
    for i, ee in enumerate(ees):
        p = matrix_of(poses[ee][k - 1])[:3, 3]
        d = vs[ee] * (length / top)
        ax.quiver(*p, *d, color=GIVEN, lw=2.0, arrow_length_ratio=0.25)
        ax.text(*(p + d), f" v {ee}", fontsize=7, color=GIVEN)


def mechanism_figure(topology, joints: list, poses: dict, title: str = "", positions=None,
                     rates=None, names: dict = None, targets=None):
    """One panel per task position shown (:func:`panel_positions`); ``rates``: a mixed
    task's (:mod:`~treesynth_cas.twists`), its given velocities drawn as arrows;
    ``names`` and ``targets``: as :class:`Scene` takes them (a mechanism with loops)."""
    plt = pyplot()
    m = len(next(iter(poses.values())))
    ks = panel_positions(m, positions)
    ees = [ee.name for ee in topology.end_effectors]
    posed = _posed(topology, joints, poses)
    centre, radius = _extent(posed, joints, poses, ks)
    cols = min(len(ks), 3)
    rows = math.ceil(len(ks) / cols)
    fig = plt.figure(figsize=(3.6 * cols + 0.4, 3.5 * rows + 0.7))
    tracks = path_tracks(joints)
    for n, k in enumerate(ks):
        ax = fig.add_subplot(rows, cols, n + 1, projection="3d")
        Scene(ax, posed, poses, ees, 0.12 * radius, names, targets).pose(
            values_at(joints, k, tracks), k)
        _velocity_arrows(ax, poses, rates, k, ees, 0.5 * radius)
        ax.set_title(f"position {k} of {m}" + (", velocity given" if rates and k in
                                                rates.velocity_positions else ""), fontsize=9)
        _finish(ax, centre, radius)
    fig.suptitle(title or f"{topology} at its task positions", fontsize=10)
    _legend(fig, [(names or {}).get(ee, ee) for ee in ees], given=bool(rates))
    fig.subplots_adjust(left=0.02, right=0.98, top=0.86 if rows == 1 else 0.92,
                        bottom=0.12 if rows == 1 else 0.07, wspace=0.05, hspace=0.12)
    return fig


def plot_mechanism(topology, joints, poses, path, title: str = "", positions=None,
                   rates=None, names: dict = None, targets=None) -> None:
    picture_format(path)
    save(mechanism_figure(topology, joints, poses, title, positions, rates, names, targets),
         path)


def animate_mechanism(topology, joints: list, poses: dict, path, frames_per_step: int = 12,
                      title: str = "") -> int:
    """A GIF of the motion from position 1 through m (joint values interpolated between
    successive positions); returns the number of frames.  The artists are made once and
    moved (a 30-frame hand: a few seconds, ``benchmarks/bench_pictures.py``)."""
    if not str(path).lower().endswith(".gif"):
        raise PlotError(f"{path}: the motion is written as .gif")
    plt = pyplot()
    m = len(next(iter(poses.values())))
    ees = [ee.name for ee in topology.end_effectors]
    posed = _posed(topology, joints, poses)
    ks = [1 + i / frames_per_step for i in range((m - 1) * frames_per_step + 1)]
    centre, radius = _extent(posed, joints, poses, range(1, m + 1))
    fig = plt.figure(figsize=(6.4, 6.0))
    ax = fig.add_subplot(projection="3d")
    scene = Scene(ax, posed, poses, ees, 0.12 * radius)
    _finish(ax, centre, radius)
    _legend(fig, ees)
    fig.subplots_adjust(left=0.0, right=1.0, top=0.94, bottom=0.08)
    heading = ax.set_title("", fontsize=9)
    tracks = path_tracks(joints)

    from PIL import Image
    images = []
    try:
        # drawn and grabbed here: matplotlib's writers draw every frame twice
        for k in ks:
            scene.pose(values_at(joints, k, tracks), min(m, max(1, int(round(k)))))
            heading.set_text(f"{title or topology}: position {k:.2f} of {m}")
            fig.canvas.draw()
            images.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3])
                          .quantize(colors=128, method=Image.Quantize.MEDIANCUT))
    finally:
        plt.close(fig)
    buffer = io.BytesIO()
    images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:],
                   duration=int(1000 / 12), loop=0)
    write_bytes(path, buffer.getvalue())
    return len(ks)
