"""Criteria on cases whose answer is known: a singular configuration met between two
positions, links made to cross, distances between segments."""

import json
import math

import numpy as np
import pytest

from treesynth_cas import parse
from treesynth_cas.criteria import criteria, segment_distance


def _r(name, point, values):
    s = np.array([0.0, 0.0, 1.0])
    return {"name": name, "type": "R",
            "screws": [{"kind": "R", "s": list(s), "s0": list(np.cross(point, s)),
                        "values": values}]}


def _tip_poses(point, m):
    P = [1.0, 0, 0, 0, 0, point[0] / 2, point[1] / 2, point[2] / 2]
    return {"E1": [np.array(P)] * m}     # only pose 1 (and the task's size) is used


@pytest.mark.parametrize("p,q,r,s,d", [
    ([0, 0, 0], [2, 0, 0], [1, -1, 0], [1, 1, 0], 0.0),          # crossing
    ([0, 0, 0], [2, 0, 0], [0, 1, 0], [2, 1, 0], 1.0),           # parallel
    ([0, 0, 0], [1, 0, 0], [3, 0, 0], [4, 0, 0], 2.0),           # collinear, apart
    ([0, 0, 0], [1, 0, 0], [0.5, -1, 2], [0.5, 1, 2], 2.0),      # skew
    ([0, 0, 0], [0, 0, 0], [3, 4, 0], [3, 4, 0], 5.0),           # two points
])
def test_segment_distance(p, q, r, s, d):
    assert segment_distance(*map(np.array, (p, q, r, s))) == pytest.approx(d, abs=1e-12)


def test_segment_distance_against_sampling():
    rng = np.random.default_rng(3)
    t = np.linspace(0, 1, 201)
    for _ in range(50):
        p, q, r, s = rng.uniform(-1, 1, (4, 3))
        a = p + t[:, None] * (q - p)
        b = r + t[:, None] * (s - r)
        brute = np.min(np.linalg.norm(a[:, None] - b[None], axis=-1))
        assert segment_distance(p, q, r, s) <= brute + 1e-12
        assert segment_distance(p, q, r, s) >= brute - 2e-2


@pytest.mark.parametrize("dtheta2,singular", [(-1.0, True), (1.0, False)])
def test_a_planar_3r_chain_driven_through_its_stretched_configuration(dtheta2, singular):
    """Axes along z through (0,0), (1,0) and (1 + cos .5, sin .5): turning the middle
    joint by -1 passes the three in a line (half-way), where the screw Jacobian of the
    planar 3R loses rank; turning it by +1 does not."""
    p3 = np.array([1 + math.cos(0.5), math.sin(0.5), 0.0])
    joints = [_r("R1", np.zeros(3), [0.0]), _r("R2", np.array([1.0, 0, 0]), [dtheta2]),
              _r("R3", p3, [0.0])]
    c = criteria(parse("3R"), joints, _tip_poses(p3 + [0.5, 0, 0], 2))
    if singular:
        assert c["smallest_singular_value"] < 1e-9
        assert c["smallest_singular_value_at"]["position"] == pytest.approx(1.5)
    else:
        assert c["smallest_singular_value"] > 0.05
    assert c["joint_travel"] == pytest.approx(1.0)


def test_links_made_to_cross_have_no_clearance():
    """A planar 4R whose first and third links cross (a bow tie)."""
    pts = [np.array(v, dtype=float) for v in ([0, 0, 0], [2, 0, 0], [0, 1, 0], [2, -1, 0])]
    joints = [_r(f"R{i + 1}", p, [0.0]) for i, p in enumerate(pts)]
    c = criteria(parse("4R"), joints, _tip_poses(pts[-1] + [0, 0, 1], 2))
    assert c["clearance"] == pytest.approx(0.0, abs=1e-12)
    assert c["largest_link"] == pytest.approx(math.hypot(2, 2))
    assert c["total_link_length"] == pytest.approx(2 + math.hypot(2, 1) + math.hypot(2, 2))
    # moved apart (the last axis to (2, 2)): the links no longer meet
    pts[3] = np.array([2.0, 2.0, 0.0])
    joints = [_r(f"R{i + 1}", p, [0.0]) for i, p in enumerate(pts)]
    assert criteria(parse("4R"), joints, _tip_poses(pts[-1] + [0, 0, 1], 2))["clearance"] > 0.1


def _clearance_one_sample_at_a_time(topology, joints, poses, samples=16):
    """The smallest distance between non-adjacent links with a length, by the scalar
    segment_distance, sample by sample and pair by pair (the criteria's first form)."""
    from treesynth_cas.motion import posed_segments, values_at
    m = len(next(iter(poses.values())))
    tips = {ee: p[0] for ee, p in poses.items()}
    best = math.inf
    for k in [1 + i / samples for i in range((m - 1) * samples + 1)]:
        segs = []
        for _, _, links, tip, bodies in posed_segments(topology, joints, tips, values_at(joints, k)):
            segs += [(p, q, b) for (p, q), b in zip(links + ([tip] if tip else []), bodies)
                     if np.linalg.norm(q - p) > 1e-9]
        for i, (p, q, a) in enumerate(segs):
            for r, t, b in segs[i + 1:]:
                short, long_ = sorted((a, b), key=len)
                if not (long_[:len(short)] == short and len(long_) - len(short) <= 1):
                    best = min(best, segment_distance(p, q, r, t))
    return best if math.isfinite(best) else None


@pytest.mark.parametrize("topology,m", [("RPH", 4), ("CH-(E,P)", 4), ("EE", 5), ("PRC-(HR,T)", 4),
                                        ("RR-(RR,R,R)", 3)])
def test_clearance_is_that_of_every_pair_at_every_sample(topology, m):
    """Against the plain double loop over samples and pairs; links along a slide change
    length with it (EE's reach a length only once its slides extend)."""
    from treesynth_cas import compile
    from treesynth_cas.task import feasible_task
    s = compile(topology, m)
    x, poses = feasible_task(s, seed=2)
    joints = s.mechanism(x)
    want = _clearance_one_sample_at_a_time(s.topology, joints, poses)
    got = criteria(s.topology, joints, poses)["clearance"]
    assert (got is None) == (want is None)
    if want is not None:
        # the smallest sample's neighbourhood is sampled again (criteria._refined): at most
        # the 16-sample value, and at most what 64 samples a step find
        fine = _clearance_one_sample_at_a_time(s.topology, joints, poses, samples=64)
        assert got <= want + 1e-12 and got <= fine + 1e-9, (got, want, fine)


@pytest.mark.parametrize("topology,m", [("RR-(RR,R,R)", 3), ("3R-(3R,3R,3R)", 9),
                                        ("R-(R-(R,R),PR)", 4)])
def test_each_end_effectors_criteria_are_those_of_its_own_path(topology, m):
    """Per end-effector: the travel of the joints root -> tip (counted here on the
    shortest turn by numpy's own angle), its largest step and link, and its clearance;
    the whole's are the worst of them (each pair of links has a link on some path)."""
    from treesynth_cas import compile
    from treesynth_cas.task import feasible_task
    s = compile(topology, m)
    x, poses = feasible_task(s, seed=4)
    joints = s.mechanism(x)
    c = criteria(s.topology, joints, poses)
    by = {j["name"]: j for j in joints}
    from treesynth_cas.task import task_size
    size = task_size(poses)
    per = c["per_end_effector"]
    for ee in s.topology.end_effectors:
        travel = 0.0
        for j in ee.joints:
            for sc in by[j.name]["screws"]:
                v = np.concatenate(([0.0], sc["values"]))
                d = np.diff(v) / size if sc["kind"] == "P" else np.angle(np.exp(1j * np.diff(v)))
                travel += float(np.sum(np.abs(d)))
        assert per[ee.name]["joint_travel"] == pytest.approx(travel, rel=1e-9, abs=1e-12)
    assert c["largest_step"] == pytest.approx(max(e["largest_step"] for e in per.values()))
    assert c["largest_link"] == pytest.approx(max(e["largest_link"] for e in per.values()))
    if c["clearance"] is not None:
        assert c["clearance"] == pytest.approx(min(e["clearance"] for e in per.values()
                                                   if "clearance" in e), rel=1e-9)


def test_table_5_solutions_have_criteria():
    from treesynth_cas import compile
    from treesynth_cas.solver import solve
    from treesynth_cas.task import builtin_task
    task = builtin_task()
    s = compile(task.topology)
    out = solve(s, task, starts=32, jobs=1)
    for sol in out.solutions:
        c = criteria(s.topology, s.mechanism(sol.x), task.poses)
        assert 0 < c["largest_link"] <= c["total_link_length"]
        assert c["joint_travel"] > 0 and c["smallest_singular_value"] > 0
        assert c["clearance"] is not None and c["clearance"] >= 0


def test_solve_sort_and_rank_order_by_the_criteria(tmp_path, capsys):
    import json

    from treesynth_cas.cli import main
    from treesynth_cas.criteria import ORDERS
    sols = tmp_path / "s.json"
    assert main(["solve", "--starts", "32", "--jobs", "1", "--sort", "singularity",
                 "-o", str(sols)]) == 0
    assert "farthest from a singularity first" in capsys.readouterr().out
    data = json.loads(sols.read_text())
    sig = [s["criteria"]["smallest_singular_value"] for s in data["solutions"]]
    assert sig == sorted(sig, reverse=True) and data["search"]["sort"] == "singularity"
    data["solutions"] = data["solutions"][:4]           # (each `rank` takes the criteria again)
    sols.write_text(json.dumps(data))
    for by, (key, larger) in ORDERS.items():
        if by == "speed":       # a mixed task's (test_mixed); the Table 5 task has no rates
            continue
        out = tmp_path / f"{by}.json"
        assert main(["rank", str(sols), "--by", by, "-o", str(out)]) == 0
        table = capsys.readouterr().out
        assert f"ordered by {by}" in table and "min sigma" in table
        v = [s["criteria"][key] for s in json.loads(out.read_text())["solutions"]]
        assert v == sorted(v, reverse=larger)
        assert main(["check", "RR-(RR,R,R)", str(out), str(out)]) == 0   # still whole
        capsys.readouterr()
    before = sols.read_bytes()
    assert main(["rank", str(sols), "--by", "travel"]) == 0
    assert "not rewritten" in capsys.readouterr().out and sols.read_bytes() == before
    assert main(["rank", str(sols), "--by", "travel", "--in-place"]) == 0
    assert f"wrote {sols}" in capsys.readouterr().out
    v = [s["criteria"]["joint_travel"] for s in json.loads(sols.read_text())["solutions"]]
    assert v == sorted(v)


def test_rank_errors(tmp_path, capsys):
    from treesynth_cas.cli import main
    (tmp_path / "t.json").write_text("{}")
    assert main(["rank", str(tmp_path / "t.json"), "--by", "travel"]) == 2
    assert "not a solutions file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["rank", str(tmp_path / "t.json"), "--by", "beauty"])


def test_criteria_are_written_on_request(tmp_path, capsys):
    import json

    from treesynth_cas.cli import main
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["solve", "--starts", "8", "--jobs", "1", "-o", str(a)]) == 0
    assert main(["solve", "--starts", "8", "--jobs", "1", "--criteria", "-o", str(b)]) == 0
    assert "criteria" not in json.loads(a.read_text())["solutions"][0]
    assert json.loads(b.read_text())["solutions"][0]["criteria"]["clearance"] >= 0


# -- the motion on the shortest turn; twists at the end-effector (issue 30) -------------

def test_a_step_of_almost_a_turn_is_the_short_way_back():
    """R2 turned by 2 pi - 0.1 is where -0.1 puts it: the motion takes the short step
    (the travel 0.1, half-way at -0.05), a slide and a helical turn are taken as written."""
    from treesynth_cas.motion import path_values, values_at
    joints = [_r("R1", np.zeros(3), [0.3, 0.3 + 2 * math.pi]),
              _r("R2", np.array([1.0, 0, 0]), [2 * math.pi - 0.1, 2 * math.pi - 0.2])]
    assert path_values(joints[1]["screws"][0]) == pytest.approx([0, -0.1, -0.2])
    assert path_values(joints[0]["screws"][0]) == pytest.approx([0, 0.3, 0.3])
    assert values_at(joints, 1.5)[("R2", 0)] == pytest.approx(-0.05)
    c = criteria(parse("2R"), joints, _tip_poses([2.0, 0, 0], 3))
    assert c["joint_travel"] == pytest.approx(0.5)
    assert c["largest_step"] == pytest.approx(0.3)
    assert c["largest_step_at"] == {"joint": "R1", "position": 2}
    assert c["largest_range"] == pytest.approx(0.3) and c["largest_range_at"] == {"joint": "R1"}
    helical = {"kind": "H", "s": [0, 0, 1], "s0": [0, 0, 0], "pitch": 0.1, "values": [6.2]}
    assert path_values(helical) == [0.0, 6.2]
    slide = {"kind": "P", "s": [0, 0, 1], "s0": [0, 0, 0], "values": [6.2]}
    assert path_values(slide) == [0.0, 6.2]


def _moved(joints, poses, R, t):
    """The mechanism and its task moved by the rigid motion (R, t): another world origin."""
    out = []
    for j in joints:
        screws = []
        for sc in j["screws"]:
            s, s0 = R @ np.asarray(sc["s"]), R @ np.asarray(sc["s0"])
            screws.append(dict(sc, s=list(s), s0=list(s0 + np.cross(t, s))))
        out.append(dict(j, screws=screws))
    from treesynth_cas import dualquat as dq
    G = dq.from_rotation_translation(dq.quat_from_matrix(R), t)
    return out, {ee: [np.array(dq.dqmul(G, p)) for p in ps] for ee, ps in poses.items()}


@pytest.mark.parametrize("topology", ["RR-(RR,R,R)", "3R", "CRP"])
def test_the_criteria_do_not_depend_on_where_the_origin_is(topology):
    """The same mechanism and task written about another origin (a rigid motion of both):
    the singular values along the motion, the links, travel and clearance are the same."""
    from treesynth_cas import compile
    from treesynth_cas.task import feasible_task
    s = compile(topology)
    x, poses = feasible_task(s, seed=5)
    joints = s.mechanism(x)
    a = criteria(s.topology, joints, poses)
    rng = np.random.default_rng(1)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R = q * np.sign(np.linalg.det(q))
    moved, moved_poses = _moved(joints, poses, R, np.array([10.0, -4.0, 7.0]))
    b = criteria(s.topology, moved, moved_poses)
    for key in ("smallest_singular_value", "largest_link", "total_link_length", "joint_travel",
                "largest_step"):
        assert b[key] == pytest.approx(a[key], rel=1e-7, abs=1e-10), key
    for ee in a["per_end_effector"]:
        assert b["per_end_effector"][ee]["smallest_singular_value"] == pytest.approx(
            a["per_end_effector"][ee]["smallest_singular_value"], rel=1e-7)
    assert a["largest_offset"] != pytest.approx(b["largest_offset"], rel=1e-3)   # this one does


def test_the_singular_values_are_those_of_the_tips_velocities():
    """Against finite differences of plain 4x4 matrices: a 3R chain's tip frame turned by
    each joint in turn gives its angular velocity and its origin's linear velocity; their
    singular values (moments over the task's size) are the criterion's at position 1."""
    from treesynth_cas.criteria import jacobian_singular_values, screw_table
    from treesynth_cas.motion import PosedPaths
    import importlib.util
    from pathlib import Path
    spec = importlib.util.spec_from_file_location("helpers", Path(__file__).with_name("helpers.py"))
    helpers = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(helpers)
    rng = np.random.default_rng(4)
    joints = []
    for i in range(3):
        sv = rng.normal(size=3)
        sv /= np.linalg.norm(sv)
        joints.append({"name": f"R{i + 1}", "type": "R", "screws": [
            {"kind": "R", "s": list(sv), "s0": list(np.cross(rng.normal(size=3), sv)),
             "values": [0.0]}]})
    tip = np.array([0.3, -0.2, 1.5])
    poses = _tip_poses(tip, 2)
    L = 2.0
    posed = PosedPaths(parse("3R"), joints, {ee: p[0] for ee, p in poses.items()})
    got = jacobian_singular_values(screw_table(posed, joints), posed.transforms({}), L)["E1"]
    h, cols = 1e-6, []
    for j in joints:
        sc = j["screws"][0]
        M = helpers.revolute(sc["s"], sc["s0"], h)
        R, p = M[:3, :3], M[:3, :3] @ tip + M[:3, 3]
        K = (R - R.T) / (2 * h)
        cols.append(np.r_[K[2, 1], K[0, 2], K[1, 0], (p - tip) / h / L])
    want = np.linalg.svd(np.array(cols).T, compute_uv=False)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)


def test_the_criteria_do_not_depend_on_the_units():
    """The same mechanism and task in cm instead of m (every length times 100): the same
    singular values, travel and steps; lengths 100 times larger."""
    from treesynth_cas import compile
    from treesynth_cas.task import feasible_task
    s = compile("RR-(RR,R,R)")
    x, poses = feasible_task(s, seed=6)
    joints = s.mechanism(x)
    cm = [dict(j, screws=[dict(sc, s0=[100 * v for v in sc["s0"]]) for sc in j["screws"]])
          for j in joints]
    cm_poses = {ee: [np.r_[p[:4], 100 * np.asarray(p[4:])] for p in ps] for ee, ps in poses.items()}
    a, b = criteria(s.topology, joints, poses), criteria(s.topology, cm, cm_poses)
    for key in ("smallest_singular_value", "joint_travel", "largest_step", "largest_range"):
        assert b[key] == pytest.approx(a[key], rel=1e-7), key
    assert b["largest_link"] == pytest.approx(100 * a["largest_link"], rel=1e-9)


def test_the_commands_offer_every_order_of_the_criteria():
    from treesynth_cas.cli.parser import SORTS
    from treesynth_cas.criteria import ORDERS
    assert SORTS == list(ORDERS)


@pytest.mark.parametrize("by", ["size", "step"])
def test_rank_by_size_and_step(by, tmp_path, capsys):
    from treesynth_cas.cli import main
    from treesynth_cas.criteria import ORDERS
    out = tmp_path / "s.json"
    assert main(["solve", "--starts", "16", "--jobs", "1", "-o", str(out), "--sort", by]) == 0
    values = [s["criteria"][ORDERS[by][0]] for s in json.loads(out.read_text())["solutions"]]
    assert values == sorted(values) and len(values) > 1
    assert main(["rank", str(out), "--by", by]) == 0
    assert "max step" in capsys.readouterr().out


def test_a_singularity_between_two_samples_is_met():
    """The planar 3R of the test above driven through its stretched configuration at 47 %
    of the step (between samples 7 and 8 of 16): the sample's neighbourhood is sampled
    again, and the smallest singular value found is the singularity's (< 1e-4; the
    samples alone give 0.03)."""
    p3 = np.array([1 + math.cos(0.5), math.sin(0.5), 0.0])
    joints = [_r("R1", np.zeros(3), [0.0]), _r("R2", np.array([1.0, 0, 0]), [-1.06]),
              _r("R3", p3, [0.0])]
    c = criteria(parse("3R"), joints, _tip_poses(p3 + [0.5, 0, 0], 2))
    assert c["smallest_singular_value"] < 1e-4
    assert c["smallest_singular_value_at"]["position"] == pytest.approx(1 + 0.5 / 1.06, abs=1e-3)
    import treesynth_cas.criteria as cr
    rounds = cr.REFINE_ROUNDS
    try:
        cr.REFINE_ROUNDS = 0
        coarse = criteria(parse("3R"), joints, _tip_poses(p3 + [0.5, 0, 0], 2))
    finally:
        cr.REFINE_ROUNDS = rounds
    assert coarse["smallest_singular_value"] > 10 * c["smallest_singular_value"]
