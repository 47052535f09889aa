"""Rows that remove a gauge: freedoms of x that move no end-effector.

Some trees carry more structural unknowns than their motions can tell apart: in a run
of prismatic joints only the span of the directions is structural (``PP``: the plane,
not the two directions in it), and in ``TS`` the Hooke joint's axis directions do not
move the end-effector at all (the spherical joint after it absorbs them).  Their
design equations are wide -- 42 rows for 45 unknowns in ``TS`` at its m = 7 -- so a
root is a point of a curve or surface of roots that all describe one mechanism, and
Newton cannot tell an isolated root from a drifting one.

The gauge is removed the way Eq. 29's extra equations c enter: rows on the structural
unknowns, chosen from a catalogue of normalizations that the orbits of these gauges
meet, each kept only if it raises the rank of the Jacobian (at a random feasible point,
in floating point, with a margin), until the rank is the number of unknowns.  Only a
gauge in the structural unknowns is removed so; one in the joint values (``SS``: the
turn about the line through the two centres, shared at every position) is left, and the
system stays wide -- its solutions must still reach the task exactly:

* ``("dot", A.s, B.s)``: two directions perpendicular, ``s_A . s_B = 0`` (Gram-Schmidt
  inside a prismatic run);
* ``("ortho", A.s0, e)``: a line's moment perpendicular to a fixed ``e`` (two of them stop a
  line that slides across a plane without moving anything: ``CE``, whose planar joint takes
  up any offset of the cylindrical axis normal to it);
* ``("ortho", A.s, e)``: a direction perpendicular to a fixed unit vector ``e``, drawn
  once from a seeded stream and recorded (turns what is left inside a span).

A normalization is data: a list of such tuples, recorded in the manifest and named in
the layout's rows (``gauge0: P1.s.P2.s``), so that a loaded system rebuilds the same rows.
"""

from __future__ import annotations

import numpy as np

from . import dualquat as dq
from .joints import JOINTS

SEED = 20261216          # the fixed vectors e: one stream, the same for every run
RANK_MARGIN = 1e-8       # relative singular value below which a direction adds nothing
ORTHO_PER_DIRECTION = 3  # fixed vectors tried against each direction


def directions(layout) -> list:
    """(joint, unknown) of every direction among the structural unknowns."""
    out = []
    for b in layout.blocks:
        model = JOINTS[b.type].model
        for key, _, _ in model.lines:       # a T joint's two axes are two lines
            out.append((b.joint, key))
    return out


def candidates(layout, topology=None) -> list:
    """The catalogue, in the order it is tried: perpendicular pairs of prismatic
    directions on one edge (a run whose span alone is structural: Gram-Schmidt), then
    every direction against fixed vectors (what turns inside a span, or a frame that
    moves nothing), then perpendicular pairs of prismatic directions across edges."""
    dirs = directions(layout)
    prismatic = [d for d in dirs if layout.block(d[0]).type == "P"]
    edge_of = {}
    for e in (topology.edges if topology is not None else []):
        for j in e.joints:
            edge_of[j.name] = e.name
    pairs = [(a, b) for i, a in enumerate(prismatic) for b in prismatic[i + 1:]]
    same = [p for p in pairs if edge_of.get(p[0][0], 0) == edge_of.get(p[1][0], 1)]
    rng = np.random.default_rng(SEED)
    ortho = []
    for d in dirs:
        for _ in range(ORTHO_PER_DIRECTION):
            e = rng.normal(size=3)
            ortho.append(("ortho", d, [float(v) for v in e / np.linalg.norm(e)]))
    # last, so that no tree normalized without them changes: a line's moment against fixed
    # vectors (a line that slides across a plane without moving anything: C before E)
    moments = []
    for b in layout.blocks:
        for key, partner, _ in JOINTS[b.type].model.lines:
            if partner:
                for _ in range(ORTHO_PER_DIRECTION):
                    e = rng.normal(size=3)
                    moments.append(("ortho", (b.joint, partner), [float(v) for v in e / np.linalg.norm(e)]))
    return ([("dot", a, b) for a, b in same] + ortho
            + [("dot", a, b) for a, b in pairs if (a, b) not in same] + moments)


def _vector(layout, u, ref):
    joint, key = ref
    b = layout.block(joint)
    for name, start, size in b.structural:
        if name == key:
            return [u[start + i] for i in range(size)]
    raise KeyError(f"{joint} has no unknown {key}")


def structural(items) -> list:
    """The items whose rows are on the structural unknowns alone."""
    return [item for item in items if item[0] not in ("slide", "twist")]


def slides(items) -> list:
    """The items whose rows are at every position (see :func:`position_rows`): ``("slide",
    B, A)`` and ``("twist", S, A, B)``."""
    return [item for item in items if item[0] in ("slide", "twist")]


def position_pairs(topology) -> list:
    """The gauges in the joint values, one at every position, of two joints one after the
    other on one edge, each with the item of its row (one root per orbit):

    * planar then planar (A, B): Trans(t_A) R_A Trans(t_B) R_B (``PlanarModel``: a slide,
      then a turn about n through the origin) is unchanged by t_A + a R_A (n_A x n_B),
      t_B - a (n_A x n_B), a line: ``("slide", B, A)``, the row t_B . (n_A x n_B);
    * spherical then spherical, planar then spherical, spherical then planar: the body
      between them turns freely about the line through both centres (SS) or about the
      planar joint's normal through the centre (ES, SE), a circle: S_A R(phi), R(phi)^-1
      S_B.  ``("twist", S, A, B)``: the vector part of the rotation quaternion of the
      spherical joint S (the first one of SS) along that line, v_S . u = 0 -- S turns
      about no axis along u.  On the orbit it is w sin(phi/2) |u|^2 + (v . u) cos(phi/2):
      one zero in a turn (phi and phi + 2 pi are one rotation, the quaternion's sign
      flips), where a function of the rotation alone would vanish an even number of
      times.  u = c_B - c_A for SS, the normal n for ES, SE."""
    out = []
    for e in topology.edges:
        js = list(e.joints)
        for a, b in zip(js, js[1:]):
            pair = a.type + b.type
            if pair == "EE":
                out.append(["slide", b.name, a.name])
            elif pair in ("SS", "ES", "SE"):
                out.append(["twist", a.name if a.type == "S" else b.name, a.name, b.name])
    return out


def _twist_axis(layout, u, a_name, b_name):
    """u of a ``twist`` item: c_B - c_A for two spherical joints, else the planar normal."""
    a, b = layout.block(a_name), layout.block(b_name)
    if a.type == "S" and b.type == "S":
        return dq.sub(_vector(layout, u, (b_name, "p")), _vector(layout, u, (a_name, "p")))
    return _vector(layout, u, (a_name if a.type == "E" else b_name, "n"))


def position_rows(layout, u, q, items, cos, sin) -> list:
    """At one position (values ``q``), the rows of the ``slide`` and ``twist`` items;
    ``cos``, ``sin`` of the scalar type (CasADi's, the complex homotopy's)."""
    out = []
    for item in slides(items):
        if item[0] == "slide":
            _, b_name, a_name = item
            na, nb = _vector(layout, u, (a_name, "n")), _vector(layout, u, (b_name, "n"))
            b = layout.block(b_name)
            tb = [q[b.q_offset + 1 + i] for i in range(3)]
            out.append(dq.dot(tb, dq.cross(na, nb)))
            continue
        _, s_name, a_name, b_name = item
        s = layout.block(s_name)
        motion = JOINTS["S"].model.motion({"p": _vector(layout, u, (s_name, "p"))},
                                          [q[s.q_offset + i] for i in range(3)], cos, sin)
        out.append(dq.dot(motion[1:4], _twist_axis(layout, u, a_name, b_name)))
    return out


def position_names(items) -> list:
    out = []
    for item in slides(items):
        if item[0] == "slide":
            _, b, a = item
            out.append(f"gauge: {b}.t.({a}.n x {b}.n)")
            continue
        _, s, a, b = item       # joint names start with their letter (S2, E1)
        u = f"({b}.p - {a}.p)" if a[0] == b[0] == "S" else f"{a if a != s else b}.n"
        out.append(f"gauge: {s}.rot.{u}")
    return out


def rows(layout, u, items) -> list:
    """The rows of a normalization on the structural unknowns ``u`` (any scalar type)."""
    out = []
    for item in structural(items):
        kind = item[0]
        a = _vector(layout, u, tuple(item[1]))
        if kind == "dot":
            b = _vector(layout, u, tuple(item[2]))
        elif kind == "ortho":
            b = list(item[2])
        else:
            raise ValueError(f"unknown normalization {kind!r}")
        out.append(sum(x * y for x, y in zip(a, b)))
    return out


def names(items) -> list:
    out = []
    for i, item in enumerate(structural(items)):
        (ja, ka) = item[1]
        other = (f"{item[2][0]}.{item[2][1]}" if item[0] == "dot"
                 else "e(" + ",".join(f"{v:.3f}" for v in item[2]) + ")")
        out.append(f"gauge{i}: {ja}.{ka}.{other}")
    return out


def choose(system, x, task) -> list:
    """The normalization of ``system`` (compiled without one) that makes its Jacobian
    at the feasible point ``x`` of ``task`` square and of full rank: greedily from
    :func:`candidates`, each row kept if it raises the rank there.  The catalogue holds
    only rows that every orbit of these gauges meets (Gram-Schmidt inside a prismatic
    run; a direction that turns freely -- inside a span, or a whole frame -- set
    perpendicular to fixed vectors); the rank says which of them the tree needs.  As
    many rows as it finds (fewer than the gauge if no more of them help)."""
    import casadi as ca
    L = system.layout
    J = np.asarray(system.jacobian(x, task)[1].full())
    n = J.shape[1]
    rank = _rank(J)
    if rank < J.shape[0]:
        return []       # the design rows are dependent there: no rows make it square
    catalogue = candidates(L, system.topology)
    U = ca.SX.sym("u", L.n_structural)
    every = ca.vertcat(*rows(L, [U[i] for i in range(L.n_structural)], catalogue))
    G = np.zeros((len(catalogue), n))       # each candidate's gradient, all in one call
    G[:, :L.n_structural] = np.asarray(ca.Function("g", [U], [ca.jacobian(every, U)])(
        x[:L.n_structural]))
    picked, A = [], J
    for item, g in zip(catalogue, G):
        if rank >= n:
            break
        B = np.vstack([A, g])
        r = _rank(B)
        if r > rank:
            picked.append(item)
            A, rank = B, r
    return picked


def onto(f, x, task):
    """x moved along its gauge until every row of ``f(x, task) -> (r, J)`` vanishes, or
    None: the rows' values at ``x`` (only the gauge rows are not 0 at a mechanism that
    reaches ``task``) are brought to 0 in steps (continuation: Newton alone diverges
    when a frame must turn far), each step corrected by minimum-norm Newton on all
    rows, the step halved where the corrector fails."""
    start = np.asarray(f(x, task)[0], dtype=float).ravel()
    t, h = 0.0, 0.125
    while t < 1.0:
        if h < 1e-4:
            return None
        tn = min(1.0, t + h)
        y = _newton(f, x, task, (1.0 - tn) * start)
        if y is None:
            h /= 2
            continue
        x, t, h = y, tn, min(0.5, h * 1.5)
    return x


def _newton(f, x, task, offset, iterations: int = 12):
    last = np.inf
    for _ in range(iterations):
        r, J = (np.asarray(v, dtype=float) for v in f(x, task))
        r = r.ravel() - offset
        e = float(np.max(np.abs(r)))
        if e < 1e-12:
            return x
        if not np.isfinite(e) or e > 2 * last:
            return None
        last = e
        x = x - np.linalg.lstsq(J, r, rcond=None)[0]
    return x if last < 1e-10 else None


def _rank(A: np.ndarray) -> int:
    s = np.linalg.svd(A, compute_uv=False)
    return int(np.sum(s > RANK_MARGIN * max(s[0], 1.0))) if s.size else 0
