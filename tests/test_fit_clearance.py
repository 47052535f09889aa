"""The capsules' clearance inside the fit (issue 30, ``--link-radius`` above m): rows
that are the judge's distances, feet held where the bodies' layout has them, and the
radius met as the judge measures it."""

import math

import numpy as np
import pytest

from treesynth_cas.conditions import make
from treesynth_cas.criteria import apart, criteria, pair_distances
from treesynth_cas.solver import solve
from treesynth_cas.solver.approximate import HARD_TOL, pose_errors
from treesynth_cas.solver.fit import FitProgram
from treesynth_cas.solver.fit_clearance import feet_rows, feet_table
from treesynth_cas.task import task_size
from treesynth_cas.topology import parse


def _finger(degrees: float) -> tuple:
    """RR: the z axis, and a second axis through (4, 0, 0) leaning ``degrees`` towards
    it in the xz plane; the tip at (8, 0, 0) (test_geometry's nearly parallel finger)."""
    from treesynth_cas import dualquat as dq
    a = math.radians(degrees)
    s2 = np.array([math.sin(a), 0.0, math.cos(a)])
    joints = [{"name": n, "type": "R", "screws": [{"kind": "R", "s": list(s), "s0": list(
        np.cross(p, s)), "values": [0.1]}]} for n, s, p in
        (("R1", [0, 0, 1.0], [0, 0, 0.0]), ("R2", s2, [4.0, 0, 0]))]
    tip = np.array(dq.screw_motion((1.0, 0, 0), (0, 0, 0), 1.0, 0.0, 8.0), dtype=float)
    return parse("RR"), joints, {"E1": tip}


@pytest.mark.parametrize("degrees,reach,common", [(30.0, 1.0, True), (2.0, 1.0, False),
                                                  (2.0, None, True)])
def test_the_feet_rows_hold_at_the_layouts_feet(degrees, reach, common):
    """The rows that tie the feet to the axes vanish at the feet the geometry lays out,
    a common normal (skew axes, or no reach) and one taken as between parallel axes (a
    nearly parallel pair within a reach): two implementations, SX rows and numpy feet."""
    import casadi as ca
    from treesynth_cas import dualquat as dq
    from treesynth_cas.geometry import path_geometry
    topo, joints, tips = _finger(degrees)
    (geo,) = path_geometry(topo, joints, tips=tips, reach=reach)
    assert geo.normals[0].parallel is not common
    s = {j["name"]: j["screws"][0]["s"] for j in joints}
    p = {j["name"]: list(np.cross(j["screws"][0]["s"], j["screws"][0]["s0"])) for j in joints}
    feet, normals = feet_table(topo)
    points = {("E1", 0, "a"): geo.normals[0].foot_a, ("E1", 0, "b"): geo.normals[0].foot_b,
              ("E1", "tip foot"): geo.tip_foot}
    T = ca.DM([float(np.asarray(s[j]) @ (points[key] - p[j])) for key, j in feet])
    lam = ca.DM([1.0 if common else 0.0])
    rows = feet_rows(topo, s, p, {"E1": dq.translation(tips["E1"])}, T, lam)
    assert np.max(np.abs([float(r) for r in rows])) < 1e-12


def test_the_rows_are_the_judges_distances(grasp10):
    """At the design they were chosen at, each row (CasADi: feet, one pass down the tree,
    the closest points) is the distance the judge (numpy) finds between its pair of
    links at its point of the motion, and the lifting and feet rows are met."""
    from treesynth_cas.motion import PosedPaths, values_at
    from treesynth_cas.solver.fit_clearance import SLOTS
    s, poses, plain = grasp10
    size, task = task_size(poses), s.task_vector(poses)
    program = FitProgram(s, clearance=True)
    posed, joints = program.posed(s, plain.x, task, size)
    blocks, clear = program.worst_pairs(posed, joints)
    assert len(blocks) == 8 and clear == pytest.approx(
        criteria(s.topology, s.mechanism(plain.x), poses)["clearance"], rel=1e-9)
    cond = make(link_radius=0.01)
    lbx, ubx, lbg, ubg = program.bounds(cond, size)
    scale = np.where(program.lengths, size, 1.0)
    p = np.concatenate((task, [size], np.where(program.translational, 1 / size, 1.0),
                        [1, 0, 0, 0]))
    start = program._body_start(plain.x / scale, lbx, ubx, lbg, ubg, p,
                                program.body_layout(posed, joints), cond, size)
    z0, *_, pe = program._clearance_start(*start, blocks, 0.01, size)
    g = np.asarray(program.solver.get_function("nlp_g")(z0, pe)).ravel()
    gaps = g[-SLOTS:][:len(blocks)] * size
    extra = g[-SLOTS - program.n_lift - program.n_feet:-SLOTS]
    assert np.max(np.abs(extra)) < 1e-9
    # the judge's own distances of the same pairs at the same points of the motion
    joints = s.mechanism(plain.x)
    m = s.m
    tips = {ee: task[8 * m * i:8 * m * i + 8] for i, ee in enumerate(s.layout.end_effectors)}
    posed = PosedPaths(s.topology, joints, tips, reach=size)
    pairs = apart(posed.links())
    ks = np.linspace(1, m, 16 * (m - 1) + 1)
    d = pair_distances(posed, pairs, np.array([posed.transforms(values_at(joints, k))
                                               for k in ks]))[0]
    # the closest (refined) first; each chosen among the 16 closest pairs as sampled, its
    # refined distance at most its sampled one
    assert gaps[0] == pytest.approx(clear, rel=1e-9)
    assert np.all(np.diff(gaps) >= -1e-9 * size)
    assert gaps[-1] <= np.sort(d.min(axis=0))[15] * (1 + 1e-9)


def test_link_radius_is_held_inside_the_fit(grasp10):
    """--link-radius above m: capsules of 2 % of the task's size do not fit the error
    fit's design (its links pass 0.62 cm apart, 0.78 asked); the fit with the rows keeps
    them apart along the whole motion as the judge measures it, for a small rise in the
    error (measured 0.99x: the error fit's own neighbourhood has room)."""
    s, poses, plain = grasp10
    size = task_size(poses)
    radius = 0.02 * size
    before = criteria(s.topology, s.mechanism(plain.x), poses)["clearance"]
    assert before < 2 * radius
    out = solve(s, poses, starts=1, jobs=1, seed=0, method="fit",
                conditions=make(link_radius=radius)).solutions[0]
    assert criteria(s.topology, s.mechanism(out.x), poses)["clearance"] >= 2 * radius
    e0 = pose_errors(s, plain.x, poses)["all"]["position_rms"]
    assert pose_errors(s, out.x, poses)["all"]["position_rms"] <= 1.5 * e0
    assert np.max(np.abs(np.asarray(s.residual(out.x, s.task_vector(poses))).ravel()[
        s.layout.n_design:])) <= HARD_TOL


def _links(s, x, poses) -> tuple:
    c = criteria(s.topology, s.mechanism(x), poses)
    return c["shortest_link"], c["largest_link"], c["total_link_length"]


def test_link_length_is_held_inside_the_fit(grasp10):
    """--link-length above m: asked at most 0.8x the error fit's longest link (6.4 cm),
    the fit keeps every normal within it as the judge measures it, for a small rise in
    the error (seeds 1-5: met on all five at 1.07-1.72x the error)."""
    s, poses, plain = grasp10
    longest = _links(s, plain.x, poses)[1]
    hi = 0.8 * longest
    out = solve(s, poses, starts=1, jobs=1, seed=0, method="fit",
                conditions=make(link_length=(0.0, hi))).solutions[0]
    assert _links(s, out.x, poses)[1] <= hi * (1 + 1e-6)
    e0 = pose_errors(s, plain.x, poses)["all"]["position_rms"]
    assert pose_errors(s, out.x, poses)["all"]["position_rms"] <= 1.5 * e0


def test_optimize_size_shortens_the_links_within_the_tolerance(grasp10):
    """--optimize size --tolerance: shorter links than the error fit's (their squared
    lengths' sum, as the judge lays them out), the RMS error within about the tolerance."""
    s, poses, plain = grasp10
    e0 = pose_errors(s, plain.x, poses)["all"]["position_rms"]
    out = solve(s, poses, starts=1, jobs=1, seed=0, method="fit",
                conditions=make(tolerance=1.5 * e0, optimize="size")).solutions[0]
    assert _links(s, out.x, poses)[2] < 0.9 * _links(s, plain.x, poses)[2]
    assert pose_errors(s, out.x, poses)["all"]["position_rms"] <= 1.3 * 1.5 * e0
