"""A mechanism moved: its segments (axes, links, tip lines) at any joint values.

The mechanism at task position k is the reference one moved by the product of the
joint motions before each axis (Eq. 35's exponentials, with the solution's values of
position k; values in between are interpolated for a motion).  The pictures
(:mod:`~treesynth_cas.plot`) draw these segments; the criteria
(:mod:`~treesynth_cas.criteria`) measure them along the motion.
"""

from __future__ import annotations

import math

import numpy as np

from . import dualquat as dq
from .export.dh import matrix_of
from .geometry import path_geometry


def primitive_motion(sc: dict, value: float):
    """The displacement of one primitive screw by ``value`` (DESIGN.md section 1)."""
    s = sc["s"]
    if sc["kind"] == "P":
        return dq.screw_motion(s, (0.0, 0.0, 0.0), 1.0, 0.0, value)
    c, sn = math.cos(value / 2), math.sin(value / 2)
    d = sc["pitch"] * value if sc["kind"] == "H" else None
    return dq.screw_motion(s, sc["s0"], c, sn, d)


class PosedPaths:
    """The segments of every path, laid out once from the reference geometry and moved
    by the joint values of any number of configurations (:meth:`at`, :meth:`points`):
    the reference part (axis ends, feet, the transform each end rides on) does not
    change along a motion, only the transforms before and after each axis do, and
    paths share those of their common part."""

    def __init__(self, topology, joints: list, tips: dict, geos=None, reach: float = None):
        self.by_name = {j["name"]: j for j in joints}
        self.frames = {(): None}    # the axes moved through -> the last one's (joint, screws)
        self.screws = {}            # end-effector -> (frame before it, joint, index) per screw
        self.tip_points = {}        # end-effector -> (its frame, its origin at position 1)
        self._points, self._on = [], []
        # what each link end is: (end-effector, i, "a" | "b"), a foot of the path's normal
        # i; (end-effector, "tip foot") or (end-effector, "tip"); None for the ends of the
        # axes as drawn (the fit's clearance rows write the link ends so: fit_clearance)
        self.end_on = []
        # reach: the bodies' layout of nearly parallel axes (geometry's docstring)
        self.geos = geos or path_geometry(topology, joints, tips=tips, reach=reach)
        self.paths = [self._layout(geo) for geo in self.geos]
        self.reference = np.array(self._points).reshape(-1, 3)
        keys = list(self.frames)
        self.index = {k: n for n, k in enumerate(keys)}
        self._keys, self._parent = keys, [self.index.get(k[:-1], 0) for k in keys]
        self.on = np.array([self.index[k] for k in self._on], dtype=np.intp)

    def _end(self, p, frame: tuple, on: tuple = None) -> int:
        self._points.append(np.asarray(p, dtype=float))
        self._on.append(frame)
        self.end_on.append(on)
        return len(self._points) - 1

    def _layout(self, geo):
        """The path's segment ends in the reference, each riding on the motion of the axes
        before it (before axis i: ``labels[:i]``; after it: ``labels[:i + 1]``)."""
        L = 0.5 * max([n.length for n in geo.normals] + [1e-3]) or 0.5
        labels, seen = tuple(a.label for a in geo.axes), {}
        for i, ax in enumerate(geo.axes):
            start = seen.setdefault(ax.joint, 0)        # the screws of this axis, in order
            self.frames.setdefault(labels[:i + 1], (ax.joint, range(start, start + len(ax.kinds))))
            seen[ax.joint] = start + len(ax.kinds)
        axes, links, bodies = [], [], []
        self.screws[geo.end_effector] = [(labels[:i], ax.joint, n) for i, ax in enumerate(geo.axes)
                                         for n in self.frames[labels[:i + 1]][1]]
        for i, ax in enumerate(geo.axes):
            before, after = labels[:i], labels[:i + 1]
            feet = ([geo.normals[i - 1].foot_b] if i else []) + (
                [geo.normals[i].foot_a] if i < len(geo.normals) else
                ([geo.tip_foot] if geo.tip_foot is not None else []))
            centre = np.mean(feet, axis=0) if feet else ax.point
            half = 0.25 * L + 0.5 * (np.ptp([f @ ax.s for f in feet]) if len(feet) > 1 else 0)
            axes.append((ax.kinds, self._end(centre - half * ax.s, before),
                         self._end(centre + half * ax.s, before)))
            # along the axis from the foot of the normal that comes in to the one that goes
            # out (or to the foot of the tip's), then along the normal to the next axis
            ee = geo.end_effector
            out_foot, out_on = ((geo.normals[i].foot_a, (ee, i, "a")) if i < len(geo.normals)
                                else (geo.tip_foot, (ee, "tip foot")))
            if i and out_foot is not None:
                links.append((self._end(geo.normals[i - 1].foot_b, before, (ee, i - 1, "b")),
                              self._end(out_foot, after, out_on)))
                bodies.append(after)
            if i < len(geo.normals):
                n = geo.normals[i]
                links.append((self._end(n.foot_a, after, (ee, i, "a")),
                              self._end(n.foot_b, after, (ee, i, "b"))))
                bodies.append(after)
        if geo.tip is not None:
            self.tip_points[geo.end_effector] = (labels, np.asarray(dq.translation(geo.tip),
                                                                    dtype=float))
        tip = None
        if geo.tip_foot is not None and geo.axes:
            tip = (self._end(geo.tip_foot, labels, (geo.end_effector, "tip foot")),
                   self._end(dq.translation(geo.tip), labels, (geo.end_effector, "tip")))
        return geo.end_effector, axes, links, tip, bodies + [labels]

    def transforms(self, values: dict) -> np.ndarray:
        """The motion of every frame (the axes moved through, :attr:`index`) as rows
        [R | t] of a (K, 3, 4) array, at the joint ``values`` ((joint name, screw index)
        -> value; missing are 0)."""
        D, Ts = [(1.0, 0, 0, 0, 0, 0, 0, 0)], [np.eye(4)[:3]]
        for key, parent in zip(self._keys[1:], self._parent[1:]):
            joint, screws = self.frames[key]
            M = D[parent]
            for i in screws:
                M = dq.dqmul(M, primitive_motion(self.by_name[joint]["screws"][i],
                                                 values.get((joint, i), 0.0)))
            D.append(M)
            Ts.append(matrix_of(M)[:3])
        return np.array(Ts)

    def points(self, values: dict, transforms=None) -> np.ndarray:
        """Every segment end (rows of :attr:`reference`) moved by the joint ``values``
        (or by their :meth:`transforms`, when given)."""
        Ts = (self.transforms(values) if transforms is None else transforms)[self.on]
        return np.einsum("nij,nj->ni", Ts[:, :, :3], self.reference) + Ts[:, :, 3]

    def at(self, values: dict) -> list:
        """Per path: (end-effector, axis segments with kinds, link segments, the tip line,
        the rigid body of each link and of the tip line -- named by the axes before it),
        moved by the joint ``values``."""
        moved = self.points(values)
        return [(ee, [(k, moved[a], moved[b]) for k, a, b in axes],
                 [(moved[a], moved[b]) for a, b in links],
                 None if tip is None else (moved[tip[0]], moved[tip[1]]), bodies)
                for ee, axes, links, tip, bodies in self.paths]

    def links(self) -> list:
        """The distinct links (and tip lines) of every path: (end, end, rigid body) with the
        ends as rows of :attr:`reference`; paths share the links of their common part.  A
        link along a prismatic axis runs from a foot before the slide to one after it, so
        its length changes with the motion: one of no length here may have one elsewhere."""
        out, seen = [], set()
        for _, _, links, tip, bodies in self.paths:
            for (a, b), body in zip(links + ([tip] if tip else []), bodies):
                key = (body, int(self.on[a]), int(self.on[b]),
                       tuple(np.round(np.concatenate((self.reference[a], self.reference[b])), 9)))
                if key not in seen:
                    seen.add(key)
                    out.append((a, b, body))
        return out


    def drawing(self) -> tuple:
        """What a picture draws, as rows of :attr:`reference` (the pictures and the report,
        :mod:`~treesynth_cas.plot`, :mod:`~treesynth_cas.report.scene`):

        * links (and tip lines) ``(a, b, path)``, ``path`` the index of the one
          end-effector whose path runs through the link's body, or -1 for a body several
          paths share (the wrist, the palm);
        * joint axes ``(a, b, label, kinds)``, each once, a -> b along its direction;
        * tips ``(point, path)``."""
        labels = [tuple(a.label for a in geo.axes) for geo in self.geos]

        def path(body) -> int:
            on = [i for i, lab in enumerate(labels) if lab[:len(body)] == body]
            return on[0] if len(on) == 1 else -1

        links = [(int(a), int(b), path(body)) for a, b, body in self.links()]
        axes, seen = [], set()
        for (_, path_axes, _, _, _), geo in zip(self.paths, self.geos):
            for (kinds, a, b), ax in zip(path_axes, geo.axes):
                key = (ax.label, tuple(np.round(self.reference[a], 9)))
                if key not in seen:
                    seen.add(key)
                    axes.append((int(a), int(b), ax.label, kinds))
        tips = [(int(tip[1]), i) for i, (_, _, _, tip, _) in enumerate(self.paths)
                if tip is not None]
        return links, axes, tips


def posed_segments(topology, joints: list, tips: dict, values: dict, geos=None,
                   reach: float = None) -> list:
    """:meth:`PosedPaths.at` for one configuration."""
    return PosedPaths(topology, joints, tips, geos, reach).at(values)


def shortest_turn(d: float) -> float:
    """``d`` less the whole turns that bring it nearest 0: in [-pi, pi]."""
    return d - 2 * math.pi * round(d / (2 * math.pi))


def path_values(sc: dict) -> list:
    """The values of one primitive screw at task positions 1..m (0 at position 1) as the
    motion takes them.  A rotation (R) steps from each position to the next by the
    shortest turn: the solution's value and one 2 pi away put the mechanism in the same
    place, and only the shorter step is a motion a designer would drive (a step of 2 pi
    less 0.1 had been drawn, and counted in the travel, as the long way round).  A slide
    (P) and a helical turn (H, whose slide does not repeat with the turn) as they are."""
    vals = [0.0] + [float(v) for v in sc["values"]]
    if sc["kind"] != "R":
        return vals
    out = [0.0]
    for a, b in zip(vals, vals[1:]):
        out.append(out[-1] + shortest_turn(b - a))
    return out


def path_tracks(joints: list) -> dict:
    """(joint name, screw index) -> :func:`path_values` of every primitive: what
    :func:`values_at` reads, computed once for the many samples of a motion."""
    return {(j["name"], n): path_values(sc) for j in joints for n, sc in enumerate(j["screws"])}


def values_at(joints: list, k: float, tracks: dict = None) -> dict:
    """Joint values at (fractional) position k: 0 at position 1, the solution's at k
    = 2..m (rotations on the shortest turn from each position to the next,
    :func:`path_values`; ``tracks``: :func:`path_tracks` of ``joints``, if known),
    linear in between."""
    out = {}
    for j in joints:
        for n, sc in enumerate(j["screws"]):
            vals = tracks[(j["name"], n)] if tracks is not None else path_values(sc)
            lo = min(int(math.floor(k)), len(vals))
            t = k - lo
            a = vals[lo - 1]
            b = vals[min(lo, len(vals) - 1)]
            out[(j["name"], n)] = a + t * (b - a)
    return out
