"""Placements that satisfy the constraints identically, for the exact counts."""

from __future__ import annotations

from .. import dualquat as dq
from .plan import Plan
from .rows import reciprocal

def axes(plan: Plan, joints: list, own, const) -> dict:
    """Direction and point of every constrained joint, from free coordinates:
    ``own(joint) -> (direction, point, lam)`` of the joint's own placement
    coordinates (any scalar type: Jets mod p, rationals), ``const(x)`` a given number
    in that type.  Parallel axes share their group's direction (a given one, or the
    first member's), perpendicular groups take ``s_A x w``, concurrent axes share a
    point, the second axis of an intersecting pair passes through ``p_A + lam s_A``.
    Angles and distances are not parameterized (the counts take their rows' gradients
    at the point).  Returns {joint: (s, p or None)} for the joints in ``joints``."""
    in_plan = {j for j in plan.axis}
    group_dir = {}
    groups = sorted(range(len(plan.parallel)), key=lambda i: plan.parallel[i][1] is None)
    # in the order the constraints name them, whatever order ``joints`` has, so that
    # :func:`unplaced` checks the placement the counts use
    single = [[[j], None] for j in plan.axis if plan.group_of(j) is None]
    all_groups = [plan.parallel[i] for i in groups] + single

    def gid(j):
        for i, g in enumerate(all_groups):
            if j in g[0]:
                return i
        return None

    perp = {}
    for a, b in plan.perpendicular:
        perp.setdefault(gid(a), []).append(gid(b))
        perp.setdefault(gid(b), []).append(gid(a))
    for i, (members, v) in enumerate(all_groups):
        if v is not None:
            group_dir[i] = tuple(const(c) for c in v)
            continue
        before = [h for h in perp.get(i, []) if h in group_dir]
        own_dir = own(members[0])[0]
        if not before:
            group_dir[i] = own_dir
        elif len(before) == 1:
            group_dir[i] = dq.cross(group_dir[before[0]], own_dir)
        else:
            group_dir[i] = dq.cross(group_dir[before[0]], group_dir[before[1]])
    out = {j: [group_dir[gid(j)], None] for j in joints if j in in_plan}
    for members, p in plan.points:
        X = tuple(const(c) for c in p) if p is not None else own(members[0])[1]
        for j in members:
            if j in out:
                out[j][1] = X
    for a, b in plan.intersect:
        for first, second in ((a, b), (b, a)):
            if first in out and second in out and out[second][1] is None:
                pa = out[first][1] if out[first][1] is not None else own(first)[1]
                out[first][1] = pa
                out[second][1] = dq.add(pa, dq.scale(own(second)[2], out[first][0]))
                break
    for j in out:
        if out[j][1] is None and plan.axis.get(j) == "line":
            out[j][1] = own(j)[1]
    return {j: tuple(v) for j, v in out.items()}


def implicit_rows(plan: Plan, screws: dict) -> list:
    """The constraints the placement does not satisfy by construction -- angles and
    distances -- as pairs ``(f, g)`` of functions of placed lines ``{joint: (s, s0)}``
    whose row is ``f - (f0 / g0) g`` (f0, g0 their values at the placement): the counts
    need only the rows' gradients at a point of the constrained set, and a generic
    angle or length has the ranks of any other (0, 90 and 180 degrees, and length 0,
    are other kinds, :func:`_normalised`)."""
    out = []
    for a, b, _ in plan.angle:
        c = dq.dot(screws[a][0], screws[b][0])
        out.append((c * c, 1))
    for a, b, _ in plan.distance:
        (sa, s0a), (sb, s0b) = screws[a], screws[b]
        g = plan.group_of(a)
        if g is not None and b in g[0]:
            w = dq.sub(s0b, dq.scale(dq.dot(sa, sb), s0a))
            out.append((dq.dot(w, w), 1))
        else:
            rec, n = reciprocal(screws[a], screws[b]), dq.cross(sa, sb)
            out.append((rec * rec, dq.dot(n, n)))
    return out


def unplaced(plan: Plan, seed: int = 7) -> str:
    """The name of a constraint row that :func:`axes` does not satisfy at a random
    placement (angles and distances aside, which the counts take by their rows), or
    None: constraints that the parameterization cannot place together (an axis
    perpendicular to three others, intersections that close a cycle) would give wrong
    counts, so :func:`~treesynth_cas.constraints.resolve` refuses them."""
    import numpy as np

    from .rows import nearest_point, rows
    rng = np.random.default_rng(seed)
    own_numbers = {}
    for j in plan.axis:
        s = rng.normal(size=3)
        own_numbers[j] = (tuple(s / np.linalg.norm(s)), tuple(rng.normal(size=3)),
                          float(rng.normal()))
    placed = axes(plan, list(plan.axis), lambda j: own_numbers[j], float)
    lines = {}
    for j, (s, p) in placed.items():
        s = np.asarray(s, dtype=float)
        s = s / np.linalg.norm(s)
        lines[j] = (s, np.cross(np.asarray(p, dtype=float), s) if p is not None else np.zeros(3))
    aux = {f"point{i}": nearest_point([lines[j] for j in members])
           for i, (members, p) in enumerate(plan.points) if p is None}
    for name, value in rows(plan, lambda j: lines[j], aux)[0]:
        if name.startswith(("angle.", "distance.")):
            continue
        if abs(float(value)) > 1e-8:
            return name
    return None
