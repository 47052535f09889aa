"""The bodies of an export as a simulator needs them: shapes, masses, inertias, gains.

The synthesis gives lines, not bodies.  An export lays its bodies out as the criteria
and the pictures do (:class:`~treesynth_cas.motion.PosedPaths`: each link along a common
normal between neighbouring axes, each axis between the feet of its normals, the tip line
from the last axis to the tip) and makes every segment a **capsule** of one radius, in the
rigid body that carries it.  A body no segment lies in (between the primitives of a C, T,
S or E joint) is a sphere on its joint, a tip a sphere at its frame's origin, so that every
body has a mass.  Masses and inertias are the capsules' and spheres' at one density
(their overlaps counted twice: a few per cent at the joints), about each body's centre of
mass.

Lengths are written in metres: ``units`` names the task's length unit (the task file's
``"units"``, or ``--units``) and scales every length and every prismatic value by it; a
task that names none is taken as written in metres (said in the file's comment).

A position servo per joint holds the mechanism against gravity (-z of the task's frame, as
MuJoCo puts it): its stiffness ``kp`` turns the largest gravity load of the joint's subtree
in the reference configuration (masses times their lever arms about the axis) into a sag
of :data:`HOLD` (rad, or m for a slide), and the joint carries an armature (a gearbox's
reflected inertia) that keeps ``sqrt(kp / armature)`` at :data:`OMEGA_DT` over the time step,
which an explicit stiffness integrates stably.
"""

from __future__ import annotations

import numpy as np

from ..motion import PosedPaths
from .bodies import ExportError, primitive_labels
from .units import UNITS
from ..palette import SHARED, path_colour

DENSITY = 1200.0            # kg/m^3: printed plastic (PLA, ABS: 1050-1250)
RADIUS_FRACTION = 0.025     # the default link radius over the mechanism's extent
GRAVITY = 9.81
HOLD = 1e-5                 # the sag the servos allow under gravity (rad, or m)
TIMESTEP = 0.002            # MuJoCo's default step (s)
OMEGA_DT = 0.25             # sqrt(kp / armature) * timestep


def unit_scale(units) -> float:
    """Metres per task length unit (1 where the task names none)."""
    if units is None:
        return 1.0
    if units not in UNITS:
        raise ExportError(f"--units {units}: not a length unit this export knows "
                          f"({', '.join(UNITS)})")
    return UNITS[units]


def capsule_mass(p, q, r: float, density: float) -> tuple:
    """(mass, centre, inertia about the centre) of a capsule from ``p`` to ``q`` of radius
    ``r``: the cylinder and the two hemispheres (a sphere where p = q)."""
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    d = q - p
    L = float(np.linalg.norm(d))
    mc = density * np.pi * r * r * L
    mh = density * 4.0 / 3.0 * np.pi * r ** 3
    axial = mc * r * r / 2 + mh * 2 * r * r / 5
    across = mc * (L * L / 12 + r * r / 4) + mh * (2 * r * r / 5 + L * L / 4 + 3 * L * r / 8)
    u = d / L if L > 0 else np.array([0.0, 0.0, 1.0])
    uu = np.outer(u, u)
    return mc + mh, (p + q) / 2, across * (np.eye(3) - uu) + axial * uu


def combined(parts: list) -> tuple:
    """(mass, centre, inertia about it) of rigid parts (mass, centre, inertia about theirs)
    in one frame: the parallel-axis theorem."""
    mass = sum(m for m, _, _ in parts)
    c = sum(m * np.asarray(x) for m, x, _ in parts) / mass
    inertia = np.zeros((3, 3))
    for m, x, I in parts:
        r = np.asarray(x) - c
        inertia += I + m * (float(r @ r) * np.eye(3) - np.outer(r, r))
    return mass, c, inertia


class Physical:
    """The capsules (body -> [(p, q)], world coordinates in metres, reference
    configuration), the mass properties (body -> (mass, centre, inertia), world axes) and
    the servo gains (joint -> (kp, armature)) of one export's bodies."""

    def __init__(self, topology, joints: list, tips: dict, bodies: list, ends: list,
                 reach: float = None, radius: float = None, density: float = DENSITY,
                 scale: float = 1.0):
        posed = PosedPaths(topology, joints, tips, reach=reach)
        by_name = {j["name"]: j for j in joints}
        self.scale = scale

        def body(key) -> str:
            if not key:
                return "base"
            joint, screws = posed.frames[key]
            return primitive_labels(by_name[joint])[screws[-1]] + "_link"

        points = posed.reference * scale
        pts = [points] + [np.array([b.origin * scale for b in bodies])]
        extent = float(np.max(np.ptp(np.vstack(pts), axis=0))) if len(points) else 1.0
        self.radius = radius * scale if radius is not None else RADIUS_FRACTION * max(extent, 1e-6)
        self.posed = posed
        self.segments = {b.name: [] for b in bodies}   # body -> [(a, b)]: rows of posed.reference
        self.segments["base"] = []
        seen = set()

        self.frame_of = {"base": 0}    # body -> the row of posed.transforms it moves with

        def add(a, b, key):
            name = body(key)
            self.frame_of[name] = posed.index[key]
            tag = (name, tuple(np.round(np.concatenate((points[a], points[b])) / self.radius, 6)))
            if tag not in seen and (name, tag[1][3:] + tag[1][:3]) not in seen:
                seen.add(tag)
                self.segments[name].append((a, b))

        frame_keys = list(posed.frames)
        for _, axes, _, _, _ in posed.paths:
            for _, a, b in axes:                       # an axis rides on the body before it
                add(a, b, frame_keys[posed.on[a]])
        for a, b, key in posed.links():
            add(a, b, key)
        self.capsules = self.at(points)
        r, rho = self.radius, density
        self.spheres = {}          # a body with no segment: a sphere at its joint; each tip
        for b in bodies:
            if not self.capsules[b.name]:
                self.spheres[b.name] = b.origin * scale
        self.tip_spheres = {t.name: np.asarray(_translation(t.pose)) * scale for t in ends}
        self.mass = {}
        for b in bodies:
            parts = [capsule_mass(p, q, r, rho) for p, q in self.capsules[b.name]]
            if b.name in self.spheres:
                parts.append(capsule_mass(self.spheres[b.name], self.spheres[b.name], r, rho))
            self.mass[b.name] = combined(parts)
        for t in ends:
            c = self.tip_spheres[t.name]
            self.mass[t.name] = capsule_mass(c, c, r / 2, rho)
        self.gains = self._gains(bodies, ends)

    def at(self, points) -> dict:
        """body -> its capsules [(p, q)] with the segment ends at ``points`` (rows of the
        layout's reference, moved: :meth:`~treesynth_cas.motion.PosedPaths.points`)."""
        return {n: [(points[a], points[b]) for a, b in segs] for n, segs in self.segments.items()}

    def touching(self, values: dict, off: list) -> list:
        """The pairs of bodies, not in ``off``, whose capsules are closer than two radii at
        the joint ``values`` (:func:`~treesynth_cas.motion.values_at`).  The spheres of the
        small bodies inside a compound joint are left out (they sit on its axis, next to
        bodies it joins)."""
        T = self.posed.transforms(values)
        ref, r = self.posed.reference * self.scale, self.radius
        geo = {}
        for n, segs in self.segments.items():
            if segs:      # rigidly with the body (a slide's link keeps its length here)
                R, t = T[self.frame_of[n]][:, :3], T[self.frame_of[n]][:, 3] * self.scale
                geo["world" if n == "base" else n] = [(R @ ref[a] + t, R @ ref[b] + t, r)
                                                      for a, b in segs]
        for ee, (labels, point) in self.posed.tip_points.items():
            R, t = T[self.posed.index[labels]][:, :3], T[self.posed.index[labels]][:, 3]
            c = (R @ point + t) * self.scale
            geo[ee] = [(c, c, r / 2)]
        return self._pairs(geo, {frozenset(p) for p in off})

    def touching_over(self, joints: list, m: int, off: list) -> list:
        """(k, body, body) of every pair not in ``off`` that touches at task position k."""
        from ..motion import path_tracks, values_at
        tracks = path_tracks(joints)
        return [(k, a, b) for k in range(1, m + 1)
                for a, b in self.touching(values_at(joints, k, tracks), off)]

    def _pairs(self, geo: dict, skip: set) -> list:
        """The pairs of ``geo``'s bodies (body -> [(p, q, radius)]), not in ``skip``,
        whose capsules overlap: every segment pair at once (criteria's vectorized
        distances; a 33-frame hand asks for some 10^5 of them)."""
        from ..criteria import segment_distances
        names = list(geo)
        pairs, rows = [], []
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                if frozenset((a, b)) not in skip:
                    rows += [(len(pairs), p, q, u, v, ra + rb)
                             for p, q, ra in geo[a] for u, v, rb in geo[b]]
                    pairs.append((a, b))
        if not rows:
            return []
        who, p, q, u, v, reach = (np.array(c) for c in zip(*rows))
        close = segment_distances(p, q, u, v) < reach * (1 - 1e-9)
        hit = set(who[close].tolist())
        return [pair for n, pair in enumerate(pairs) if n in hit]

    def excluded(self, adjacent: list) -> list:
        """The pairs of bodies whose contacts are off: ``adjacent`` (joined by a joint) and
        those whose capsules touch in the reference configuration (a shared foot of
        intersecting axes), as a robot's collision set-up disables the pairs adjacent or in
        contact at its default pose.  "base" is called "world" here, as MuJoCo does."""
        out, seen = [], set()
        for a, b in adjacent:
            if frozenset((a, b)) not in seen:
                seen.add(frozenset((a, b)))
                out.append((a, b))
        r = self.radius
        geo = {("world" if n == "base" else n): [(p, q, r) for p, q in caps] + (
            [(self.spheres[n], self.spheres[n], r)] if n in self.spheres else [])
            for n, caps in self.capsules.items()}
        geo = {n: c for n, c in geo.items() if c}
        geo.update({t: [(c, c, r / 2)] for t, c in self.tip_spheres.items()})
        return out + self._pairs(geo, seen)

    def _gains(self, bodies, ends) -> dict:
        below = {b.name: [b.name] for b in bodies}
        for b in reversed(bodies):                       # depth-first: children after parents
            for c in b.children:
                below[b.name] += below[c.name]
        tips_on = {}
        for t in ends:
            tips_on.setdefault(t.parent, []).append(t.name)
        out = {}
        for b in bodies:
            names = below[b.name] + [t for n in below[b.name] for t in tips_on.get(n, [])]
            if b.kind == "P":
                load = GRAVITY * sum(self.mass[n][0] for n in names)
            else:
                o, u = b.origin * self.scale, b.axis
                load = GRAVITY * sum(self.mass[n][0] * float(np.linalg.norm(
                    np.cross(u, self.mass[n][1] - o))) for n in names)
            kp = max(load, 1e-9) / HOLD
            out[b.joint] = (kp, kp * (TIMESTEP / OMEGA_DT) ** 2)
        return out


def body_colours(bodies, ends) -> dict:
    """body name -> its path's colour (:mod:`~treesynth_cas.palette`)."""
    index = {t.name: i for i, t in enumerate(ends)}
    reaches = {b.name: set() for b in bodies}
    by = {b.name: b for b in bodies}
    for t in ends:
        n = t.parent
        while n != "base":
            reaches[n].add(t.name)
            n = by[n].parent
    return {n: path_colour(index[next(iter(s))]) if len(s) == 1 else SHARED
            for n, s in reaches.items()}


def adjacent_pairs(bodies) -> list:
    """(parent, child) of every pair of bodies joined by a joint of the topology, and
    through the massless bodies between the primitives of one joint (the world named as
    MuJoCo names it)."""
    by = {b.name: b for b in bodies}
    out = []
    for b in bodies:
        n = b.parent
        while True:
            out.append(("world" if n == "base" else n, b.name))
            if n == "base" or by[n].joint.split(".")[0] != b.joint.split(".")[0]:
                break
            n = by[n].parent
    return out


def _translation(pose) -> np.ndarray:
    from .. import dualquat as dq
    return np.asarray(dq.translation(pose), dtype=float)
