"""The constraint rows (Eq. 29's c), on any scalar type: CasADi SX and plain numbers."""

from __future__ import annotations

from .. import dualquat as dq
from .plan import Plan

def rows(plan: Plan, axis_of, aux: dict) -> tuple:
    """The constraint rows and what they replace.

    ``axis_of(joint) -> (s, s0)`` gives a joint's direction and moment (s0 None for a
    direction only), ``aux[name]`` the constraints' own unknowns.  Returns (rows as
    [(name, expression)], the joints' own rows they replace as {(joint, "unit" |
    "moment")}): ``s_B = s_A`` implies |s_B| = 1, ``s0 = p x s`` implies s.s0 = 0."""
    out, drop = [], set()
    for gi, (members, v) in enumerate(plan.parallel):
        if v is not None:
            # s = v with its sign fixed (the line is pinned in the normal form), not
            # s.a = s.b = 0: equally square; on 10 planar Burmester tasks x 200 starts it
            # converged from 1769 starts against 1711, found 26 pairs against 25, and took
            # 2.8 ms a start against 6.4 (benchmarks/bench_constraints.py, 2026-12-16)
            for j in members:
                s = axis_of(j)[0]
                out += [(f"{j}.s-v[{i}]", s[i] - v[i]) for i in range(3)]
                drop.add((j, "unit"))
        else:
            head = axis_of(members[0])[0]
            for j in members[1:]:
                s = axis_of(j)[0]
                out += [(f"{j}.s-{members[0]}.s[{i}]", s[i] - head[i]) for i in range(3)]
                drop.add((j, "unit"))
    for i, (members, p) in enumerate(plan.points):
        X = tuple(p) if p is not None else tuple(aux[f"point{i}"])
        tag = "p" if p is not None else f"point{i}"
        for j in members:
            s, s0 = axis_of(j)
            out += [(f"{j}.s0-{tag}xs[{k}]", e) for k, e in enumerate(dq.sub(s0, dq.cross(X, s)))]
            drop.add((j, "moment"))
    for a, b in plan.perpendicular:
        out.append((f"{a}.s.{b}.s", dq.dot(axis_of(a)[0], axis_of(b)[0])))
    for a, b in plan.intersect:
        out.append((f"{a}x{b}", reciprocal(axis_of(a), axis_of(b))))
    for a, b, cos2 in plan.angle:
        c = dq.dot(axis_of(a)[0], axis_of(b)[0])
        out.append((f"angle.{a}.{b}", c * c - cos2))
    for a, b, d in plan.distance:
        g = plan.group_of(a)
        out.append((f"distance.{a}.{b}", distance_row(axis_of(a), axis_of(b), d,
                                                       g is not None and b in g[0])))
    return out, drop


def distance_row(A, B, d, parallel: bool):
    """The row of lines A, B at distance d: for parallel lines |s0_B - (s_A.s_B) s0_A| is
    their distance, whatever their signs; for others the reciprocal product is d times
    |s_A x s_B| (and for parallel lines both are 0, whatever d)."""
    (sa, s0a), (sb, s0b) = A, B
    if parallel:
        w = dq.sub(s0b, dq.scale(dq.dot(sa, sb), s0a))
        return dq.dot(w, w) - d * d
    rec, n = reciprocal(A, B), dq.cross(sa, sb)
    return rec * rec - d * d * dq.dot(n, n)


def reciprocal(A, B):
    """The reciprocal product ``s_A.s0_B + s_B.s0_A``: zero when two lines meet."""
    return dq.dot(A[0], B[1]) + dq.dot(B[0], A[1])


def violations(plan: Plan, lines: dict) -> dict:
    """Each constraint row's value at numeric lines ``{joint: (s, s0)}`` (unit s), with
    the common points of concurrent axes taken where the axes pass nearest."""
    import numpy as np
    aux = {}
    for i, (members, p) in enumerate(plan.points):
        if p is None:
            aux[f"point{i}"] = nearest_point([lines[j] for j in members])
    rws, _ = rows(plan, lambda j: lines[j], aux)
    return {name: float(np.asarray(v, dtype=float)) for name, v in rws}


def nearest_point(lines) -> tuple:
    """The point nearest (least squares) to lines ``(s, s0)`` with unit s: each line is
    ``s x X = -s0``."""
    import numpy as np
    A, b = [], []
    for s, s0 in lines:
        s = np.asarray(s, dtype=float)
        A.append(np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]]))
        b.append(-np.asarray(s0, dtype=float))
    return tuple(np.linalg.lstsq(np.vstack(A), np.concatenate(b), rcond=None)[0])
