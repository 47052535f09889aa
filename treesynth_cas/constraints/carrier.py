"""Runs of revolutes whose axes' places move nothing, solved as the pair they make.

Three parallel revolutes in a row (a planar 3R) reach every planar motion near their
reference, wherever their axes lie in the plane; three concurrent revolutes (a spherical
wrist) every rotation about their point, whatever their directions.  A tree with such a
run leaves 6 structural parameters of it undetermined at its m (``layout.undetermined``:
``R5 (2), R6 (2), R7 (2)``): its equations are wider than their rows and its roots are
not isolated, so a multistart on them meets a reach it cannot see (docs/constraints.md).

The *carrier* of the tree replaces each run by the joint of the same motions -- a planar
pair E whose normal is the run's direction, a spherical pair S at the run's point -- and
carries every other constraint over (``perpendicular R4 R5`` becomes ``perpendicular R4
E5``).  Its counts are the tree's (the lost 6 per run moved nothing) and its equations
square.  Each root of the carrier is a 6-per-run family of the tree's solutions, all
within reach once the axes are placed for it; :func:`lift` places them:

- a planar run: two equal links, as short as reaching every position allows, the farthest
  position at STRETCH = 90 % of full stretch; the first axis meets the joint before it
  where that is a line not along the run's direction (a finger's flexion axis meeting its
  abduction axis).  The first and last axes' places are those that carry the last least
  far from the first over the positions (a convex problem: :func:`_shortest_reach`); the
  middle axis on one side of the two at the reference.  Each position's joint values by
  the two-link inverse kinematics, the elbow on its reference side.
- a spherical run: three lines through the point along the base frame's x, y and z, the
  pair's own axes, with its values.

The tree's own equations then verify every lifted mechanism (the constraints included).
"""

from __future__ import annotations

import math

import numpy as np

from ..joints import JOINTS
from ..records import record
from .spec import KINDS, Constraint, ConstraintError

FREE = 6        # structural parameters of a run that move nothing (two per line in a plane;
                # two per direction through a point), checked by tests/test_carrier.py
STRETCH = 0.9   # the longest reach a lifted planar run needs, as a share of its full stretch


@record(frozen=True)
class Run:
    """Three revolutes of one edge, base to tip, and the carrier's joint for them."""

    kind: str           # "planar" (parallel axes) | "spherical" (concurrent axes)
    joints: tuple
    carrier: str        # the carrier's joint name (E5, S1)
    before: str = None  # the tree's joint just before the run on its edge, if any


@record
class Carrier:
    """A tree with its runs replaced: the carrier's topology text and constraints, the
    runs, the carrier's joint for each joint of the tree that is kept, and the tree's
    joints in order."""

    tree: str
    topology: str
    constraints: list
    runs: tuple
    names: dict
    joints: tuple = ()

    def describe(self) -> str:
        """The runs as a sentence says them: ``R3 R4 R5 (parallel, as E3); ...``."""
        return "; ".join(f"{' '.join(r.joints)} ({'parallel' if r.kind == 'planar' else 'concurrent'}"
                         f", as {r.carrier})" for r in self.runs)

    def tree_names(self, carrier_names) -> list:
        """The tree's joints for some of the carrier's (a run's joint: its three)."""
        back = {v: (k,) for k, v in self.names.items()}
        back.update({r.carrier: r.joints for r in self.runs})
        return [t for c in carrier_names for t in back[c]]

    def to_dict(self) -> dict:
        return {"topology": self.topology,
                "constraints": [c.to_dict() for c in self.constraints],
                "runs": [{"kind": r.kind, "joints": list(r.joints), "as": r.carrier,
                          "free": FREE} for r in self.runs],
                "placement": "planar runs: two equal links, as short as reaching every "
                             f"position allows, {STRETCH:.0%} of full stretch at the farthest, "
                             "the first axis meeting the joint before it where that is a "
                             "line; spherical runs: axes along x, y, z"}


def carrier(topology, plan) -> Carrier | None:
    """The carrier of a tree under a :class:`~treesynth_cas.constraints.Plan`, or None
    where no run of three parallel or concurrent revolutes has its axes' places free."""
    if not plan:
        return None
    from ..parse import Branch
    from ..topology import Topology
    in_line = {j for c in plan.items if KINDS[c.kind].axis == "line" and c.kind != "concurrent"
               for j in c.joints}
    runs, chains = [], {}
    for edge in topology.edges:
        letters, names, i = [], [j.name for j in edge.joints], 0
        while i < len(names):
            run = _run_at(plan, edge.joints, i, in_line)
            if run:
                tip = next(e for e in topology.end_effectors
                           if names[i] in [j.name for j in e.joints])
                path = [j.name for j in tip.joints]
                at = path.index(names[i])
                runs.append((run, tuple(names[i:i + 3]), path[at - 1] if at else None))
                letters.append("E" if run == "planar" else "S")
                i += 3
            else:
                letters.append(edge.joints[i].type)
                i += 1
        chains[edge.name] = tuple(letters)
    if not runs:
        return None

    def rebuilt(branch, edges):
        chain = chains[next(edges).name] if branch.chain else ()
        return Branch(chain, tuple(rebuilt(c, edges) for c in branch.children), (), branch.leaf)
    edges = iter(topology.edges)
    carried = Topology(rebuilt(topology.shape, edges))
    # the carrier's joints in the order of the tree's, a run's three as one
    names, out_runs, k = {}, [], 0
    starts = {r[1][0]: r for r in runs}
    inside = {j for r in runs for j in r[1]}
    for j in topology.joints:
        if j.name in starts:
            kind, joints, before = starts[j.name]
            out_runs.append(Run(kind, joints, carried.joints[k].name, before))
            k += 1
        elif j.name not in inside:
            names[j.name] = carried.joints[k].name
            k += 1
    as_carrier = dict(names)
    as_carrier.update({j: r.carrier for r in out_runs for j in r.joints})
    kept = []
    for c in plan.items:
        joints = tuple(dict.fromkeys(as_carrier[j] for j in c.joints))
        if c.kind in ("parallel", "concurrent") and len(joints) < 2:
            continue                        # the run itself
        kept.append(Constraint(c.kind, joints, c.point, c.vector, c.value, c.where))
    try:
        from .plan import resolve
        resolve(kept, carried)
    except ConstraintError:
        return None
    return Carrier(str(topology), str(carried), kept, tuple(out_runs), names,
                   tuple(j.name for j in topology.joints))


def _run_at(plan, joints, i, in_line):
    """"planar" or "spherical" where joints[i:i + 3] is such a run, else None."""
    three = joints[i:i + 3]
    if len(three) < 3 or any(j.type != "R" for j in three):
        return None
    names = [j.name for j in three]
    group = plan.group_of(names[0])
    if group is not None and all(j in group[0] for j in names) and not in_line & set(names):
        if not any(plan.point_of(j) for j in names):
            around = [joints[k].name for k in (i - 1, i + 3) if 0 <= k < len(joints)]
            if not set(around) & set(group[0]):                # four in a row: redundant
                return "planar"
        return None
    point = plan.point_of(names[0])
    if point is not None and set(point[0]) == set(names) and point[1] is None:
        others = [c for c in plan.items if set(c.joints) & set(names) and c.kind != "concurrent"]
        if not others:
            return "spherical"
    return None


# -- the lift: a carrier's mechanism -> the tree's ------------------------------------------

def lift(carrier: Carrier, joints: list, stretch: float = STRETCH) -> list:
    """The tree's mechanism (solutions-format joints, in the tree's order) made from a
    root of its carrier (``joints``: the carrier's, same format): see the module's
    docstring for the placement; ``stretch``, the share of a planar run's full stretch
    its farthest position takes."""
    by_name = {j["name"]: j for j in joints}
    lifted = {}
    for run in carrier.runs:
        screws = by_name[run.carrier]["screws"]
        if run.kind == "spherical":
            new = [[sc] for sc in screws]           # already three lines through the point
        else:
            before = by_name[carrier.names[run.before]] if run.before in carrier.names else None
            new = [[sc] for sc in _planar_lines(screws, before, stretch)]
        for name, sc in zip(run.joints, new):
            lifted[name] = {"name": name, "type": "R", "screws": sc}
    out = []
    for name in carrier.joints:
        if name in lifted:
            out.append(lifted[name])
        else:
            j = dict(by_name[carrier.names[name]])
            j["name"] = name
            out.append(j)
    return out


def _planar_lines(screws, before, stretch) -> list:
    """Three R screws along E's normal making, position by position, the motions of
    E's screws (slide a, slide b, then the rotation about n through the origin)."""
    pa, pb, rot = screws
    n = np.asarray(rot["s"], float)
    n = n / np.linalg.norm(n)
    e1 = np.asarray(pa["s"], float)
    e1 = e1 - n * (n @ e1)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)                             # e1 x e2 = n: angles about n
    a, b = np.asarray(pa["s"], float), np.asarray(pb["s"], float)
    flat = lambda v: np.array([v @ e1, v @ e2])      # noqa: E731
    phi = [0.0] + [float(t) for t in rot["values"]]
    moves = [np.zeros(2)] + [flat(da * a + db * b) for da, db in zip(pa["values"], pb["values"])]
    P1, P3 = _shortest_reach(_meeting_line(before, n, flat), phi, moves)
    q = [_rot2(f) @ P3 + t for f, t in zip(phi, moves)]
    d = np.array([np.linalg.norm(qk - P1) for qk in q])
    ell = max(d.max() / (2 * stretch), 1e-9)
    mid, half = (P1 + P3) / 2, np.linalg.norm(P3 - P1) / 2
    u = P3 - P1
    perp = np.array([-u[1], u[0]]) / max(np.linalg.norm(u), 1e-300)
    P2 = mid + perp * math.sqrt(max(ell * ell - half * half, 0.0))
    u, v = P2 - P1, P3 - P2
    alpha = _angle(u, v)
    values = [[], [], []]
    for f, qk, dk in zip(phi[1:], q[1:], d[1:]):
        c = (dk * dk - ell * ell - ell * ell) / (2 * ell * ell)
        t2 = math.copysign(math.acos(min(1.0, max(-1.0, c))), alpha) - alpha
        w = u + _rot2(t2) @ v
        t1 = math.atan2(*(qk - P1)[::-1]) - math.atan2(w[1], w[0])
        t1, t2 = _wrap(t1), _wrap(t2)
        for i, t in enumerate((t1, t2, _wrap(f - t1 - t2))):
            values[i].append(t)
    out = []
    for P, vals in zip((P1, P2, P3), values):
        p = P[0] * e1 + P[1] * e2
        out.append({"kind": "R", "s": [float(c) for c in n],
                    "s0": [float(c) for c in np.cross(p, n)], "values": vals})
    return out


def _meeting_line(before, n, flat):
    """(point, direction) in the plane of the line the run's first axis must meet -- the
    joint before it, where that is a line not along n (every line along n through a point
    of its shadow on the plane meets it: a finger's flexion axis meeting its abduction
    axis) -- or (the point where a line along n crosses the plane, None), or None where
    there is no line before the run."""
    if before is None or JOINTS[before["type"]].axis != "line":
        return None
    sc = before["screws"][0]
    s = np.asarray(sc["s"], float)
    size = np.linalg.norm(s)
    foot = np.cross(s / size, np.asarray(sc["s0"], float) / size)   # its point nearest 0
    d2 = flat(s / size)
    if np.linalg.norm(d2) < 1e-9:                   # along n: it crosses the plane once
        return flat(foot), None
    return flat(foot), d2 / np.linalg.norm(d2)


def _shortest_reach(line, phi, moves):
    """(P1, P3): the first axis's point (on ``line`` where there is one: see
    :func:`_meeting_line`) and the last's, such that the farthest the last is carried
    from the first over the positions, max_k |R_k P3 + t_k - P1|, is least -- the
    shortest two equal links that reach every position.  That max of norms of affine
    maps is convex; it is minimised through the smooth sum of their p-th powers
    (Newton's method, p = 8, 32, 128: within 11^(1/128) - 1 < 2 % of the max's least
    value at m = 11), from the least-squares point."""
    R = [_rot2(f) for f in phi]
    if line is None:                                 # z = (P1, P3)
        A = np.array([np.hstack([-np.eye(2), Rk]) for Rk in R])
        b = -np.array(moves)
        unpack = lambda z: (z[:2], z[2:])           # noqa: E731
    elif line[1] is None:                            # P1 fixed, z = P3
        A = np.array(R)
        b = line[0] - np.array(moves)
        unpack = lambda z: (line[0], z)             # noqa: E731
    else:                                            # z = (lambda, P3), P1 = F + lambda u
        F, u = line
        A = np.array([np.hstack([-u[:, None], Rk]) for Rk in R])
        b = F - np.array(moves)
        unpack = lambda z: (F + z[0] * u, z[1:])    # noqa: E731
    z = np.linalg.lstsq(A.reshape(-1, A.shape[2]), b.ravel(), rcond=None)[0]
    for p in (8, 32, 128):
        for _ in range(60):
            r = np.einsum("kij,j->ki", A, z) - b
            norms = np.linalg.norm(r, axis=1)
            top = norms.max()
            if top == 0:
                break
            q = norms / top
            w = q ** (p - 2)
            g = np.einsum("k,kij,ki->j", w, A, r / top)
            Ar = np.einsum("kij,ki->kj", A, r / top)
            safe = np.where(q > 0, q, 1.0)
            H = np.einsum("k,kij,kil->jl", w, A, A) + \
                (p - 2) * np.einsum("k,kj,kl->jl", w / safe ** 2, Ar, Ar)
            step = np.linalg.solve(H + 1e-14 * np.trace(H) * np.eye(len(z)), g) * top

            def f(y):
                return float(np.sum((np.linalg.norm(np.einsum("kij,j->ki", A, y) - b, axis=1)
                                     / top) ** p))
            t, f0 = 1.0, f(z)
            while t > 1e-6 and f(z - t * step) > f0:
                t /= 2
            z = z - t * step
            if t * np.linalg.norm(step) <= 1e-13 * (1 + np.linalg.norm(z)):
                break
    return unpack(z)


def _rot2(f) -> np.ndarray:
    c, s = math.cos(f), math.sin(f)
    return np.array([[c, -s], [s, c]])


def _angle(u, v) -> float:
    return math.atan2(u[0] * v[1] - u[1] * v[0], u @ v)


def _wrap(t) -> float:
    return (t + math.pi) % (2 * math.pi) - math.pi
