"""Criteria to choose among the solutions (Section 9.3: "many different solutions are
obtained, making it necessary to establish some criteria to choose"; Section 10: the
pass from the finite positions to a continuous motion).

For one solution, from its geometry (:mod:`~treesynth_cas.geometry`) and its motion
from position 1 through m with the joint values interpolated between successive
positions, rotations on the shortest turn (:func:`~treesynth_cas.motion.path_values`,
as :mod:`~treesynth_cas.plot` draws it):

* ``largest_offset``: the largest |s0| of the joint lines (the "most compact" order; it
  depends on where the task's origin is: ``largest_link`` does not);
* ``largest_link``, ``shortest_link`` and ``total_link_length``: the common normals between consecutive
  joint axes (each counted once where paths share them);
* ``joint_travel``: the sum over every primitive of |value_k - value_(k-1)| from
  position to position (R on the shortest turn, H in radians; P divided by the task's
  size, so the two add); ``largest_step`` the largest of those steps and
  ``largest_range`` the largest spread of one primitive's values over the task, each
  with the joint (and position) where it is;
* ``smallest_singular_value``: the smallest over the motion and over the end-effectors
  of the smallest singular value of the end-effector's screw Jacobian (columns: the
  joint twists in their moved places, taken at the end-effector's origin, moments
  divided by the task's size, :func:`~treesynth_cas.task.task_size`) -- near 0 where the motion meets a singularity between
  the task positions; ``per_end_effector`` gives it for each;
* ``clearance``: the smallest distance over the motion between two links (segments
  along the normals and axes, as capsules of radius 0) that are not adjacent -- 0
  where the motion makes links cross.

``per_end_effector`` has, for each end-effector's own path (the joints root -> tip):
its smallest singular value (``at`` the position along the motion), ``joint_travel``,
``largest_step`` (and where), ``largest_link``, and ``clearance`` (its links against
every link not adjacent to them, and where).
"""

from __future__ import annotations

import math

import numpy as np

from .geometry import path_geometry
from .motion import PosedPaths, path_tracks, path_values, values_at
from .task import task_size


def segment_distances(p, q, r, s) -> np.ndarray:
    """The distances between the segments p_i q_i and r_i s_i, rows of (N, 3) arrays
    (capsules of radius 0)."""
    return segment_closest(p, q, r, s)[2]


def segment_closest(p, q, r, s) -> tuple:
    """(t, u, distances): the closest points ``p + t (q - p)`` and ``r + u (s - r)`` of
    the segments p_i q_i and r_i s_i (rows of (N, 3) arrays) by Ericson's clamped
    parameters, and their distances."""
    p, q, r, s = (np.atleast_2d(np.asarray(v, dtype=float)) for v in (p, q, r, s))
    d1, d2, w = q - p, s - r, p - r
    a, e = np.einsum("ij,ij->i", d1, d1), np.einsum("ij,ij->i", d2, d2)
    b, c, f = (np.einsum("ij,ij->i", *uv) for uv in ((d1, d2), (d1, w), (d2, w)))
    tiny = 1e-300
    a_, e_ = np.where(a > tiny, a, 1.0), np.where(e > tiny, e, 1.0)
    den = a * e - b * b
    t = np.where(den > tiny, np.clip((b * f - c * e) / np.where(den > tiny, den, 1.0), 0, 1), 0.0)
    u = (b * t + f) / e_
    below, above = u < 0.0, u > 1.0
    t = np.where(below, np.clip(-c / a_, 0, 1), np.where(above, np.clip((b - c) / a_, 0, 1), t))
    u = np.clip(u, 0.0, 1.0)
    # one segment a point: the closest point of the other one
    only_q = (a <= tiny) & (e > tiny)
    only_s = (e <= tiny) & (a > tiny)
    t = np.where(a <= tiny, 0.0, np.where(only_s, np.clip(-c / a_, 0, 1), t))
    u = np.where(e <= tiny, 0.0, np.where(only_q, np.clip(f / e_, 0, 1), u))
    gap = (p + t[:, None] * d1) - (r + u[:, None] * d2)
    return t, u, np.sqrt(np.einsum("ij,ij->i", gap, gap))


def segment_distance(p, q, r, s) -> float:
    """The distance between the segments pq and rs (capsules of radius 0)."""
    return float(segment_distances(p, q, r, s)[0])


def screw_table(posed: PosedPaths, joints: list) -> dict:
    """Per end-effector, its primitive screws as arrays: the frame before each one's axis
    (its row of :meth:`PosedPaths.transforms`), the direction s, a point p = s x s0 on
    the line, whether it is prismatic, its pitch; then the end-effector's own frame and
    its origin at position 1 (where the twists are taken), or None without a tip."""
    by_name = {j["name"]: j for j in joints}
    out = {}
    for ee, screws in posed.screws.items():
        scs = [by_name[joint]["screws"][n] for _, joint, n in screws]
        s = np.array([sc["s"] for sc in scs], dtype=float).reshape(-1, 3)
        s0 = np.array([sc["s0"] if sc["kind"] != "P" else (0, 0, 0) for sc in scs],
                      dtype=float).reshape(-1, 3)
        tip = posed.tip_points.get(ee)
        out[ee] = (np.array([posed.index[frame] for frame, _, _ in screws], dtype=np.intp),
                   s, np.cross(s, s0), np.array([sc["kind"] == "P" for sc in scs], dtype=bool),
                   np.array([sc.get("pitch", 0.0) if sc["kind"] == "H" else 0.0 for sc in scs]),
                   None if tip is None else (posed.index[tip[0]], tip[1]))
    return out


def jacobian_singular_values(table: dict, transforms: np.ndarray, length: float) -> dict:
    """Per end-effector: the singular values of its screw Jacobian, whose columns are the
    primitives' twists (:func:`screw_table`) moved by the motion before each one's axis
    (``transforms``, :meth:`PosedPaths.transforms`, or a stack of them: one row of
    singular values per configuration), moments divided by ``length``.

    The twists are taken at the end-effector: their linear parts are the velocities of
    its origin where it is in that configuration (``v_P = v_O + w x P``), as pinocchio's
    LOCAL_WORLD_ALIGNED frame Jacobian has them, so the measure does not depend on where
    the task's world origin is (taken about that origin, a hand 10 cm away from it had
    its rotations weighted by 10 cm levers, and the ranking changed with the origin).
    The primitives on one axis (C's R and P) move along it, which keeps it in place."""
    out = {}
    for ee, (frame, s, p, prismatic, pitch, tip) in table.items():
        T = transforms[..., frame, :, :]
        R, t = T[..., :3], T[..., 3]
        w = np.einsum("...nij,nj->...ni", R, s)
        w /= np.linalg.norm(w, axis=-1, keepdims=True)
        v = np.cross(np.einsum("...nij,nj->...ni", R, p) + t, w) + pitch[:, None] * w
        if tip is not None:
            Tt = transforms[..., tip[0], :, :]
            at = np.einsum("...ij,j->...i", Tt[..., :3], tip[1]) + Tt[..., 3]
            v = v + np.cross(w, at[..., None, :])
        v = v / length
        cols = np.where(prismatic[:, None], np.concatenate((np.zeros_like(w), w), axis=-1),
                        np.concatenate((w, v), axis=-1))
        out[ee] = np.linalg.svd(np.swapaxes(cols, -1, -2), compute_uv=False)
    return out


REFINE_ROUNDS, REFINE_SAMPLES = 3, 16


def _refined(f, ks: list, values: np.ndarray, i: int) -> tuple:
    """(value, k): the minimum of ``f`` (an array of fractional positions -> values) near
    sample ``i`` of the grid ``ks`` (``values`` at them): the motion between the smallest
    sample's neighbours sampled again REFINE_SAMPLES times, around the smallest of those,
    REFINE_ROUNDS times (each interval 2/16 of the last: down to 1/2048 of a step at 16
    samples a step), so that a singularity or a crossing between two samples is met
    where the samples fall towards it.  A dip that no sample of the first grid falls
    towards (narrower than a sixteenth of a step, away from the smallest sample) is not
    seen."""
    best_v, best_k = float(values[i]), ks[i]
    lo, hi = ks[max(i - 1, 0)], ks[min(i + 1, len(ks) - 1)]
    for _ in range(REFINE_ROUNDS):
        if not hi > lo:
            break
        grid = np.linspace(lo, hi, REFINE_SAMPLES + 1)
        vals = np.asarray(f(grid), dtype=float)
        j = int(np.argmin(vals))
        if vals[j] < best_v - 1e-12 * max(1.0, abs(best_v)):
            best_v, best_k = float(vals[j]), float(grid[j])
        width = (hi - lo) / REFINE_SAMPLES
        lo, hi = max(ks[0], grid[j] - width), min(ks[-1], grid[j] + width)
    return best_v, best_k


def _first_smallest(v: np.ndarray) -> int:
    """The first index where ``v`` reaches its minimum to rounding (a distance or a
    singular value that stays the same along a stretch of the motion is reported where
    the stretch begins, whatever its last bits)."""
    low = float(np.min(v))
    return int(np.flatnonzero(v <= low + 1e-12 * max(1.0, abs(low)))[0]) if np.isfinite(low) \
        else 0


def pair_distances(posed: PosedPaths, pairs: np.ndarray, T: np.ndarray) -> tuple:
    """(distances, t, u), each (samples, pairs): the links' ``pairs`` (rows of
    :func:`apart`) at every sample of the motion (``T``, a stack of
    :meth:`PosedPaths.transforms`), with their closest points' parameters
    (:func:`segment_closest`).  A link of no length at a sample is no link there (a
    slide not yet extended): its distances are inf."""
    moved = np.array([posed.points(None, t) for t in T])
    ends = [moved[:, pairs[:, c]] for c in range(4)]     # (samples, pairs, 3) each
    real = ((np.linalg.norm(ends[1] - ends[0], axis=-1) > 1e-9)
            & (np.linalg.norm(ends[3] - ends[2], axis=-1) > 1e-9)).ravel()
    t, u, d = segment_closest(*(e.reshape(-1, 3) for e in ends))
    shape = (len(T), len(pairs))
    return np.where(real, d, np.inf).reshape(shape), t.reshape(shape), u.reshape(shape)


def apart(links: list) -> np.ndarray:
    """The pairs of links that are not adjacent, as rows (p, q, r, s) of indices of
    their ends (a link pq, a link rs) among the moved points."""
    return np.array([(*links[i][:2], *links[j][:2]) for i, j in _apart_links(links)],
                    dtype=np.intp).reshape(-1, 4)


def _apart_links(links: list) -> list:
    """(i, j) of the links of each row of :func:`apart`, in its order."""
    return [(i, j) for i in range(len(links)) for j in range(i + 1, len(links))
            if not _adjacent(links[i][2], links[j][2])]


def _adjacent(a: tuple, b: tuple) -> bool:
    """One rigid body, or two joined by one joint (the segments may touch there)."""
    short, long_ = sorted((a, b), key=len)
    return long_[:len(short)] == short and len(long_) - len(short) <= 1


def fastest(joints: list, key: str, size: float) -> tuple:
    """(the largest |rate| of any screw at any position, where: joint and position) of a
    mixed task's design, its screws' ``key`` ("rates" or "accelerations", [[k, value],
    ...]): rad for rotations, the task's size for slides, per the task's time unit (squared)."""
    worst, at = 0.0, None
    for j in joints:
        for n, sc in enumerate(j["screws"]):
            for k, v in sc.get(key) or []:
                v = abs(v) / (size if sc["kind"] == "P" else 1.0)
                if v > worst:
                    label = j["name"] + (f".{sc['kind']}{n + 1}" if len(j["screws"]) > 1 else "")
                    worst, at = float(v), {"joint": label, "position": int(k)}
    return worst, at


def criteria(topology, joints: list, poses: dict, samples: int = 16) -> dict:
    """The criteria of one solution (see the module's docstring)."""
    m = len(next(iter(poses.values())))
    tips = {ee: p[0] for ee, p in poses.items()}
    L = task_size(poses)
    normals = {}
    # the reference, once; nearly parallel axes laid out as bodies are (geometry)
    geos = path_geometry(topology, joints, tips=tips, reach=L)
    posed = PosedPaths(topology, joints, tips, geos)
    pairs, table = apart(posed.links()), screw_table(posed, joints)
    for geo in geos:
        for n in geo.normals:
            normals[(n.a.label, n.b.label)] = n.length
    travel, step, spread = 0.0, (0.0, None), (0.0, None)
    moves = {}              # each joint's travel and largest step (for its end-effectors)
    for j in joints:
        for n, sc in enumerate(j["screws"]):
            # rotations on the shortest turn (motion.path_values), slides over the task's size
            vals = np.array(path_values(sc)) / (L if sc["kind"] == "P" else 1.0)
            steps = np.abs(np.diff(vals))
            travel += float(steps.sum())
            name = j["name"] + (f".{sc['kind']}{n + 1}" if len(j["screws"]) > 1 else "")
            at = {"joint": name, "position": int(np.argmax(steps)) + 2} if steps.size else None
            t0, s0 = moves.get(j["name"], (0.0, (0.0, None)))
            moves[j["name"]] = (t0 + float(steps.sum()),
                                max(s0, (float(steps.max()) if steps.size else 0.0, at),
                                    key=lambda v: v[0]))
            if steps.size and steps.max() > step[0]:
                step = (float(steps.max()), at)
            if float(np.ptp(vals)) > spread[0]:
                spread = (float(np.ptp(vals)), {"joint": name})
    ks = [1 + i / samples for i in range((m - 1) * samples + 1)]
    tracks = path_tracks(joints)
    Ts = np.array([posed.transforms(values_at(joints, k, tracks)) for k in ks])
    # the first smallest in the order (sample, end-effector) and (sample, pair)
    smallest = {ee: sv[:, -1] for ee, sv in jacobian_singular_values(table, Ts, L).items()}

    seen = {}

    def transforms(grid):
        # each end-effector's refinement around the whole's smallest sample starts on the
        # same grid: its frames once
        key = np.asarray(grid, dtype=float).tobytes()
        if key not in seen:
            seen[key] = np.array([posed.transforms(values_at(joints, k, tracks))
                                  for k in grid])
        return seen[key]

    per_ee = {}
    for ee, sv in smallest.items():
        v, k = _refined(lambda g, ee=ee: jacobian_singular_values(
            {ee: table[ee]}, transforms(g), L)[ee][:, -1], ks, sv, _first_smallest(sv))
        per_ee[ee] = {"smallest_singular_value": v, "at": round(k, 6)}
    # the first smallest in the order of the end-effectors
    where_ee = min(per_ee, key=lambda ee: (per_ee[ee]["smallest_singular_value"],
                                           list(per_ee).index(ee)))
    sigma = per_ee[where_ee]["smallest_singular_value"]
    where_sigma = (where_ee, per_ee[where_ee]["at"])
    clear, where_clear = math.inf, None
    if len(pairs):
        d = pair_distances(posed, pairs, Ts)[0]
        n = _first_smallest(d.ravel())
        if np.isfinite(d.ravel()[n]):
            # the whole's: the least of the end-effectors' (each pair has a link on a path)
            _per_end_effector_clearance(posed, pairs, d, ks, transforms, per_ee,
                                        n // len(pairs))
            got = [(e["clearance"], e["clearance_at"]) for e in per_ee.values()
                   if "clearance" in e]
            if got:
                clear, where_clear = min(got, key=lambda v: v[0])
    for geo in geos:        # travel, steps and links of each end-effector's own path
        names = list(dict.fromkeys(a.joint for a in geo.axes))
        own = [moves[nm] for nm in names if nm in moves]
        worst = max((st for _, st in own), key=lambda v: v[0], default=(0.0, None))
        per_ee.setdefault(geo.end_effector, {}).update(
            {"joint_travel": float(sum(t for t, _ in own)), "largest_step": worst[0],
             "largest_step_at": worst[1],
             "largest_link": max(geo.link_lengths, default=0.0)})
    offsets = [float(np.linalg.norm(sc["s0"])) for j in joints for sc in j["screws"]
               if sc["kind"] != "P"]
    rates = {}              # a mixed task's design: its fastest joint (issue 32)
    for key, name in (("rates", "fastest_rate"), ("accelerations", "fastest_acceleration")):
        if any(sc.get(key) for j in joints for sc in j["screws"]):
            rates[name], rates[f"{name}_at"] = fastest(joints, key, L)
    return {**rates, "largest_offset": max(offsets, default=0.0),
            "largest_link": max(normals.values(), default=0.0),
            "shortest_link": min(normals.values(), default=0.0),
            "total_link_length": float(sum(normals.values())),
            "joint_travel": float(travel),
            "largest_step": step[0], "largest_step_at": step[1],
            "largest_range": spread[0], "largest_range_at": spread[1],
            "smallest_singular_value": sigma,
            "smallest_singular_value_at": None if where_sigma is None else
            {"end_effector": where_sigma[0], "position": round(where_sigma[1], 6)},
            "clearance": clear if math.isfinite(clear) else None,
            "clearance_at": None if where_clear is None else {"position": round(where_clear, 6)},
            "per_end_effector": per_ee}


def _per_end_effector_clearance(posed, pairs, d, ks, transforms, per_ee, least: int) -> None:
    """Each end-effector's clearance: the smallest distance along the motion between a
    link of its path and any link not adjacent to it (``d``: the sampled distances,
    samples x pairs), refined (:func:`_refined`) where its own samples are least and
    where every pair's are (sample ``least``), so that the least of them is the whole's
    refined minimum."""
    links = posed.links()
    rows = _apart_links(links)
    for ee, _, _, _, bodies in posed.paths:
        mine = set(bodies)
        cols = [n for n, (i, j) in enumerate(rows) if links[i][2] in mine or links[j][2] in mine]
        if not cols:
            continue
        per_sample = d[:, cols].min(axis=1)
        own = _first_smallest(per_sample)
        if not np.isfinite(per_sample[own]):
            continue

        def f(g, c=cols):
            return pair_distances(posed, pairs[c], transforms(g))[0].min(axis=1)
        v, at = min((_refined(f, ks, per_sample, i) for i in dict.fromkeys((own, least))
                     if np.isfinite(per_sample[i])), key=lambda r: (r[0], r[1]))
        per_ee.setdefault(ee, {}).update({"clearance": v, "clearance_at": round(at, 6)})


# how each --sort / --by key orders the solutions: the criterion, and whether larger is better
ORDERS = {"compact": ("largest_offset", False), "travel": ("joint_travel", False),
          "singularity": ("smallest_singular_value", True), "clearance": ("clearance", True),
          "size": ("largest_link", False), "step": ("largest_step", False),
          "speed": ("fastest_rate", False)}


def order(values: list, by: str) -> list:
    """The indices of ``values`` (criteria dicts) in the order ``by`` asks for, the best
    first; ties keep their order."""
    key, larger = ORDERS[by]
    if values and all(key not in v for v in values):
        raise ValueError(f"{by} orders a mixed task's designs by their fastest joint, and "
                         "these designs have no rates (their task gives no velocities)")

    def k(i):
        v = values[i].get(key)
        v = -math.inf if v is None else v
        return -v if larger else v
    return sorted(range(len(values)), key=k)
