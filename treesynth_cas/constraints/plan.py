"""A checked set of constraints: joint names, axes, repeats and contradictions, and the
groups (parallel axes, common points) that the rows and placements use."""

from __future__ import annotations

import math

from .. import dualquat as dq
from ..files import warn
from ..joints import JOINTS
from ..records import field, record
from .spec import KINDS, TOL, Constraint, ConstraintError, _at

def _unit(v) -> tuple:
    n = math.sqrt(sum(c * c for c in v))
    return tuple(c / n for c in v)


@record
class Plan:
    """Constraints checked against a topology and reduced to what the rows and the
    placements use.  ``items``: the constraints as written after normalisation (an
    angle of 90 degrees is ``perpendicular``, ...), recorded in manifests and files."""

    items: list
    parallel: list = field(default_factory=list)        # [members, unit vector or None]
    points: list = field(default_factory=list)          # [members, point or None]
    perpendicular: list = field(default_factory=list)   # (A, B)
    intersect: list = field(default_factory=list)       # (A, B)
    angle: list = field(default_factory=list)           # (A, B, cos^2)
    distance: list = field(default_factory=list)        # (A, B, d)
    axis: dict = field(default_factory=dict)            # joint -> "line" | "direction"

    def __bool__(self) -> bool:
        return bool(self.items)

    @property
    def key(self) -> str:
        return ";".join(c.text for c in self.items)

    def group_of(self, joint: str):
        for g in self.parallel:
            if joint in g[0]:
                return g
        return None

    def point_of(self, joint: str):
        for g in self.points:
            if joint in g[0]:
                return g
        return None

    def sign_groups(self) -> list:
        """Joints whose lines turn over together in a normal form: a parallel group with
        no given direction is written ``s_B = s_A``."""
        return [list(g[0]) for g in self.parallel if g[1] is None and len(g[0]) > 1]

    def pinned(self) -> list:
        """Joints whose direction is written ``s = v``: a normal form never turns them over."""
        return [j for g in self.parallel if g[1] is not None for j in g[0]]

    def aux(self) -> list:
        """Unknowns of the constraints themselves: the common point of each group of
        concurrent axes, (name, size)."""
        return [(f"point{i}", 3) for i, g in enumerate(self.points) if g[1] is None]

    def to_list(self) -> list:
        return [c.to_dict() for c in self.items]

    def restricted(self, names: dict) -> "Plan":
        """The constraints among the joints of a subgraph, renamed (``names``: parent
        joint name -> subgraph joint name): parallel and concurrent axes keep the members
        inside it (two at least), every other constraint only if all its joints are."""
        kept = []
        for c in self.items:
            inside = tuple(names[j] for j in c.joints if j in names)
            if c.kind in ("parallel", "concurrent") and len(inside) >= 2:
                kept.append(Constraint(c.kind, inside, where=c.where))
            elif len(inside) == len(c.joints):
                kept.append(Constraint(c.kind, inside, c.point, c.vector, c.value, c.where))
        return _reduce(kept, {names[j]: a for j, a in self.axis.items() if j in names})


def resolve(constraints, topology) -> Plan:
    """Check constraints against a topology: joint names, axes, repeated and
    contradictory statements, each error one message naming the constraint."""
    constraints = list(constraints or [])
    joints = {j.name: j.type for j in topology.joints}
    axis = {}
    for c in constraints:
        for j in c.joints:
            if j not in joints:
                names = ", ".join(joints)
                raise c.error(f"{topology} has no joint {j} (its joints: {names})")
            jt = JOINTS[joints[j]]
            if jt.axis is None:
                takes = ", ".join(t.letter for t in JOINTS.values() if t.axis)
                raise c.error(f"{j} is a {jt.name} joint, which has no single axis; "
                              f"constraints take joints with one axis ({takes})")
            if KINDS[c.kind].axis == "line" and jt.axis != "line":
                takes = ", ".join(t.letter for t in JOINTS.values() if t.axis == "line")
                raise c.error(f"{j} is a {jt.name} joint: it has a direction but no axis line, "
                              f"and {c.kind} takes joints with a line ({takes})")
            axis[j] = jt.axis
    seen = {}
    for c in constraints:
        key = _canonical(c)
        if key in seen:
            raise c.error(f"repeats constraint '{seen[key].text}'{_at(seen[key].where)}")
        seen[key] = c
    # what the statements show by themselves (their own messages), then what the
    # equations show: no solution, or a constraint that the ones before it imply; an
    # implied one is said and dropped (its rows would leave the equations wider than square)
    while True:
        try:
            _reduce(constraints, axis)
            break
        except Redundant as err:
            constraints = [c for c in constraints if c is not err.constraint]
            warn(str(err))
    from .consistency import check
    implied = check([_normalised(c) for c in constraints], axis, constraints)
    for i, err in implied:
        warn(str(err))
    dropped = {i for i, _ in implied}
    constraints = [c for i, c in enumerate(constraints) if i not in dropped]
    plan = _reduce(constraints, axis)
    from .place import unplaced
    if unplaced(plan):
        # name the first constraint that the ones before it cannot be placed with
        for i, c in enumerate(constraints):
            part = _reduce(constraints[:i + 1], axis)
            if unplaced(part):
                raise c.error("the counts place constrained axes by a parameterization (parallel "
                              "axes share a direction, an axis perpendicular to another turns "
                              "about it, ...) that cannot hold this one together with the "
                              "constraints before it (an axis perpendicular to three others, "
                              "intersections that close a cycle); state it another way, e.g. "
                              "concurrent axes for axes that meet in one point")
    return plan


class Redundant(ConstraintError):
    """A constraint that follows from those before it, as the statements show."""

    def __init__(self, constraint: Constraint, why: str):
        super().__init__(str(constraint.error(why + "; it is dropped")))
        self.constraint = constraint


def _canonical(c: Constraint):
    joints = c.joints if c.kind in ("direction", "through", "line") else tuple(sorted(c.joints))
    return (c.kind, joints, c.point, c.vector and _unit(c.vector), c.value)


def _normalised(c: Constraint) -> Constraint:
    """The kind a constraint's numbers make it: an angle of 0 or 180 degrees is
    ``parallel``, of 90 ``perpendicular``; a distance of 0 ``intersect``; two
    concurrent axes ``intersect``."""
    if c.kind == "angle" and (abs(c.value) < TOL or abs(c.value - 180) < TOL):
        return Constraint("parallel", c.joints, where=c.where)
    if c.kind == "angle" and abs(c.value - 90) < TOL:
        return Constraint("perpendicular", c.joints, where=c.where)
    if c.kind == "distance" and c.value < TOL:
        return Constraint("intersect", c.joints, where=c.where)
    if c.kind == "concurrent" and len(c.joints) == 2:
        return Constraint("intersect", c.joints, where=c.where)
    return c


def _reduce(constraints: list, axis: dict) -> Plan:
    items = [_normalised(c) for c in constraints]
    original = {id(n): c for n, c in zip(items, constraints)}
    plan = Plan(items, axis=dict(axis))
    source = {}
    # parallel groups, merged where they share a joint; directions attach to them
    for c in items:
        if c.kind == "parallel":
            merged = [g for g in plan.parallel if set(g[0]) & set(c.joints)]
            members = list(dict.fromkeys(j for g in merged for j in g[0]))
            members += [j for j in c.joints if j not in members]
            plan.parallel = [g for g in plan.parallel if g not in merged] + [[members, None]]
            for j in members:
                source.setdefault(("parallel", j), c)
    for c in items:
        if c.kind in ("direction", "line"):
            (j,) = c.joints
            g = plan.group_of(j)
            if g is None:
                g = [[j], None]
                plan.parallel.append(g)
            v = _unit(c.vector)
            if g[1] is not None:
                other = source[("direction", g[0][0])]
                same = abs(abs(dq.dot(v, g[1])) - 1) < TOL
                why = (("follows from" if same else "contradicts")
                       + f" '{other.text}'{_at(other.where)}"
                       + ("" if len(g[0]) == 1 else f" with the parallel axes {', '.join(g[0])}"))
                raise Redundant(original[id(c)], why) if same else c.error(why)
            g[1] = v
            source[("direction", g[0][0])] = c
            for k in g[0]:
                source[("direction", k)] = c
    # points: a given point (through, line), or one shared by concurrent axes
    for c in items:
        if c.kind in ("through", "line"):
            (j,) = c.joints
            if plan.point_of(j) is not None:
                other = source[("point", j)]
                raise c.error(f"{j} already passes through a point ('{other.text}'"
                              f"{_at(other.where)}); an axis through two points is a line: "
                              "write 'line J px py pz vx vy vz'")
            plan.points.append([[j], tuple(float(x) for x in c.point)])
            source[("point", j)] = c
    for c in items:
        if c.kind == "concurrent":
            fixed = [plan.point_of(j) for j in c.joints if plan.point_of(j) is not None]
            if len(fixed) > 1:
                raise c.error(f"{fixed[0][0][0]} and {fixed[1][0][0]} already pass through "
                              "given points; the common point of concurrent axes is one point")
            if fixed:
                for j in c.joints:       # every axis through the given point
                    if plan.point_of(j) is None:
                        fixed[0][0].append(j)
                        source[("point", j)] = c
                continue
            plan.points.append([list(c.joints), None])
            for j in c.joints:
                source[("point", j)] = c
    for c in items:
        a, b = c.joints[:2] if len(c.joints) >= 2 else (None, None)
        if c.kind in ("perpendicular", "angle", "intersect", "distance"):
            ga, gb = plan.group_of(a), plan.group_of(b)
            same_group = ga is not None and ga is gb
            if c.kind in ("perpendicular", "angle") and same_group:
                raise c.error(f"{a} and {b} are parallel ('{source[('parallel', a)].text}')")
            if c.kind == "intersect" and same_group:
                raise c.error(f"{a} and {b} are parallel: two parallel axes do not meet")
            pa, pb = plan.point_of(a), plan.point_of(b)
            if c.kind == "intersect" and pa is not None and pa is pb:
                via = source[("point", a)]
                raise Redundant(original[id(c)], f"follows from '{via.text}'{_at(via.where)}: "
                                "both pass through one point")
            if c.kind in ("perpendicular", "angle") and ga and gb and ga[1] and gb[1]:
                cos = dq.dot(ga[1], gb[1])
                want = 0.0 if c.kind == "perpendicular" else math.cos(math.radians(c.value))
                same = abs(abs(cos) - abs(want)) < 1e-7
                da, db = source[("direction", a)], source[("direction", b)]
                why = (("follows from" if same else "contradicts") + f" the directions of {a} and "
                       f"{b} ('{da.text}'{_at(da.where)} and '{db.text}'{_at(db.where)})")
                raise Redundant(original[id(c)], why) if same else c.error(why)
        if c.kind == "perpendicular":
            plan.perpendicular.append((a, b))
        elif c.kind == "intersect":
            plan.intersect.append((a, b))
        elif c.kind == "angle":
            plan.angle.append((a, b, math.cos(math.radians(c.value)) ** 2))
        elif c.kind == "distance":
            plan.distance.append((a, b, float(c.value)))
    return plan
