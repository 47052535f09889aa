"""Common normals between joint axes: known answers and the Plücker formulas."""

import math

import numpy as np
import pytest

from treesynth_cas import compile
from treesynth_cas.geometry import Axis, common_normal, joint_axes, path_geometry
from treesynth_cas.task import random_mechanism


def _axis(s, p, name="R1"):
    s = np.asarray(s, dtype=float)
    return Axis(name, name, "R", s / np.linalg.norm(s), np.asarray(p, dtype=float))


def test_skew_axes():
    n = common_normal(_axis([1, 0, 0], [0, 0, 0]), _axis([0, 1, 0], [5, 0, 1]))
    assert n.length == pytest.approx(1.0) and n.twist == pytest.approx(math.pi / 2)
    assert np.allclose(n.foot_a, [5, 0, 0]) and np.allclose(n.foot_b, [5, 0, 1])
    assert np.allclose(n.direction, [0, 0, 1]) and not (n.parallel or n.intersecting)


@pytest.mark.parametrize("sign,twist", [(1, 0.0), (-1, math.pi)])
def test_parallel_axes_take_the_normal_through_the_given_point(sign, twist):
    n = common_normal(_axis([0, 0, 1], [0, 0, 0]), _axis([0, 0, sign], [3, 4, -7]),
                      near=[0, 0, 5])
    assert n.parallel and n.length == pytest.approx(5.0)
    assert np.allclose(n.foot_a, [0, 0, 5]) and np.allclose(n.foot_b, [3, 4, 5])
    assert abs(n.twist) == pytest.approx(twist)


def test_intersecting_axes():
    n = common_normal(_axis([1, 0, 0], [1, 1, 1]), _axis([0, 1, 0], [1, 1, 1]))
    assert n.intersecting and n.length == 0.0
    assert np.allclose(n.direction, [0, 0, 1]) and n.twist == pytest.approx(math.pi / 2)
    assert np.allclose(n.foot_a, [1, 1, 1]) and np.allclose(n.foot_b, [1, 1, 1])


def test_one_line_twice():
    n = common_normal(_axis([0, 1, 0], [2, 0, 0]), _axis([0, 1, 0], [2, 9, 0]))
    assert n.parallel and n.intersecting and n.length == 0.0 and n.twist == pytest.approx(0.0)
    assert abs(n.direction @ [0, 1, 0]) < 1e-12


def test_random_lines_agree_with_the_pluecker_formulas():
    """Distance |s1.m2 + s2.m1| / |s1 x s2| (the reciprocal product) and cos alpha = s1.s2,
    computed from the moments alone; the feet lie on the lines, the gap is normal to both."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        s1, s2 = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
        p1, p2 = rng.uniform(-2, 2, (2, 3))
        m1, m2 = np.cross(p1, s1), np.cross(p2, s2)
        n = common_normal(_axis(s1, p1), _axis(s2, p2))
        assert n.length == pytest.approx(abs(s1 @ m2 + s2 @ m1) / np.linalg.norm(np.cross(s1, s2)),
                                         rel=1e-9, abs=1e-12)
        assert math.cos(n.twist) == pytest.approx(s1 @ s2, abs=1e-12)
        for foot, s, m in ((n.foot_a, s1, m1), (n.foot_b, s2, m2)):
            assert np.allclose(np.cross(foot, s), m, atol=1e-10)       # on the line
        assert abs(n.direction @ s1) < 1e-12 and abs(n.direction @ s2) < 1e-12


def _rotate(v, u, angle):
    return v * math.cos(angle) + np.cross(u, v) * math.sin(angle) + u * (u @ v) * (1 - math.cos(angle))


@pytest.mark.parametrize("topology", ["RR-(RR,R,R)", "3R-(4R,4R,5R,5R,5R)", "RPHC", "TS", "RE"])
def test_each_axis_follows_from_the_one_before_through_its_normal(topology):
    """Screw the previous axis along its normal by (a, alpha): the next one (the DH step)."""
    s = compile(topology, 2)
    joints = s.mechanism(random_mechanism(s, np.random.default_rng(3), 1.0))
    for geo in path_geometry(s.topology, joints):
        assert len(geo.normals) == len(geo.axes) - 1
        assert len(geo.offsets) == max(0, len(geo.axes) - 2)
        for n in geo.normals:
            assert np.allclose(n.foot_b, n.foot_a + n.length * n.direction, atol=1e-9)
            assert np.allclose(_rotate(n.a.s, n.direction, n.twist), n.b.s, atol=1e-9)
        for k, d in enumerate(geo.offsets):
            ax = geo.axes[k + 1]
            assert np.allclose(geo.normals[k].foot_b + d * ax.s, geo.normals[k + 1].foot_a,
                               atol=1e-9)


def test_joints_give_their_axes_from_the_registry():
    s = compile("CTSPE", 2)
    joints = {j["name"]: j for j in s.mechanism(random_mechanism(s, np.random.default_rng(1), 1.0))}
    assert [a.kinds for a in joint_axes(joints["C1"])] == ["RP"]          # one line
    t = joint_axes(joints["T2"])
    assert [a.label for a in t] == ["T2.R1", "T2.R2"]
    assert common_normal(*t).intersecting and abs(common_normal(*t).twist) == pytest.approx(math.pi / 2)
    sph = joint_axes(joints["S3"])
    assert len(sph) == 3 and all(common_normal(a, b).intersecting for a, b in zip(sph, sph[1:]))
    assert joint_axes(joints["P4"])[0].point is None                       # a direction only
    (geo,) = path_geometry(s.topology, list(joints.values()))
    p_normal = [n for n in geo.normals if n.b.joint == "P4"][0]
    assert p_normal.length == 0.0                                          # placed through the foot


def test_tips_and_link_lengths():
    s = compile("RR")
    x = random_mechanism(s, np.random.default_rng(5), 1.0)
    tip = np.array([1, 0, 0, 0, 0, 0.5, 0.0, 0.0])     # at (1, 0, 0)
    (geo,) = path_geometry(s.topology, s.mechanism(x), tips={"E1": tip})
    last = geo.axes[-1]
    assert abs((geo.tip_foot - [1, 0, 0]) @ last.s) < 1e-12
    assert geo.link_lengths == [geo.normals[0].length]


@pytest.mark.parametrize("degrees", [0.5, 2.0, 5.0])
def test_nearly_parallel_axes_are_laid_out_as_a_phalanx(degrees):
    """A planar finger whose second flexion axis leans ``degrees`` toward the first (the
    human hand model's axes are a few degrees apart): the true normal meets the first
    axis 4 / tan(angle) away, which the Denavit-Hartenberg tables keep; the bodies' layout
    (``reach``) takes the phalanx, the distance from the first axis' foot to the second
    axis, 4 cos(angle) (the foot of the origin on a line through (4, 0, 0))."""
    from treesynth_cas import dualquat as dq
    from treesynth_cas.topology import parse
    a = math.radians(degrees)
    s2 = np.array([math.sin(a), 0.0, math.cos(a)])
    joints = [{"name": n, "type": "R", "screws": [{"kind": "R", "s": list(s), "s0": list(
        np.cross(p, s)), "values": [0.1]}]} for n, s, p in
        (("R1", [0, 0, 1.0], [0, 0, 0.0]), ("R2", s2, [4.0, 0, 0]))]
    tips = {"E1": np.array(dq.screw_motion([0, 0, 1], [0, 0, 0], 1.0, 0.0, None), dtype=float)}
    tips["E1"] = np.array(dq.dqmul(tips["E1"], dq.screw_motion((1.0, 0, 0), (0, 0, 0), 1.0,
                                                                0.0, 8.0)), dtype=float)
    topo = parse("RR")
    exact = path_geometry(topo, joints, tips=tips)[0].normals[0]
    assert abs(exact.foot_a[2]) == pytest.approx(4 / math.tan(a), rel=1e-6)
    body = path_geometry(topo, joints, tips=tips, reach=1.0)[0].normals[0]
    assert body.parallel and np.allclose(body.foot_a, 0, atol=1e-12)
    assert body.length == pytest.approx(4 * math.cos(a), rel=1e-9)
    assert np.linalg.norm(np.cross(body.foot_b - [4, 0, 0], s2)) < 1e-9      # on axis 2


@pytest.mark.parametrize("topology", ["RR-(RR,R,R)", "3R-(3R,3R,3R)"])
def test_the_bodies_change_only_nearly_parallel_normals(topology):
    """On 40 random tasks the bodies' layout (reach: the task's size, as the criteria
    take it) keeps the true normal of every pair of axes more than 15 degrees apart
    (60 tasks each: it moved 4 of 420 and 4 of 900 normals, at 1.9-11.6 degrees)."""
    from treesynth_cas.task import feasible_task, task_size
    s = compile(topology)
    for seed in range(40):
        x, poses = feasible_task(s, seed)
        joints, tips = s.mechanism(x), {ee: p[0] for ee, p in poses.items()}
        exact = path_geometry(s.topology, joints, tips=tips)
        body = path_geometry(s.topology, joints, tips=tips, reach=task_size(poses))
        for g, h in zip(exact, body):
            for n, b in zip(g.normals, h.normals):
                apart = math.degrees(math.acos(min(1.0, abs(float(n.a.s @ n.b.s)))))
                if apart > 15:
                    assert np.allclose(n.foot_a, b.foot_a) and np.allclose(n.foot_b, b.foot_b)
