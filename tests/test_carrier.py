"""Runs whose axes' places move nothing, solved through the carrier (issue 15's
anthropomorphic hand): which runs are found, that the carrier's counts are the tree's
(both by exact rank), that the tree's own generating mechanism is a root of the carrier
(the planar motion of three parallel revolutes computed here with plain 4x4 matrices),
and that every lifted solution reaches every pose by plain matrices and keeps every
constraint."""

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from treesynth_cas import constraints as C
from treesynth_cas.constraints.carrier import FREE, STRETCH, carrier
from treesynth_cas.counts import tree_counts
from treesynth_cas.equations import compile
from treesynth_cas.solver.carrier import solve_carried
from treesynth_cas.task import feasible_task
from treesynth_cas.topology import parse

_spec = importlib.util.spec_from_file_location("helpers", Path(__file__).with_name("helpers.py"))
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)

FINGER = ["perpendicular R2 R3", "parallel R3 R4 R5"]      # a free axis, abduction, flexion
WRIST = ["concurrent R1 R2 R3"]                             # a spherical wrist, then RR
HAND = ["concurrent R1 R2 R3",
        "perpendicular R4 R5", "parallel R5 R6 R7", "perpendicular R8 R9", "parallel R9 R10 R11",
        "perpendicular R13 R14", "parallel R14 R15 R16", "perpendicular R18 R19",
        "parallel R19 R20 R21", "perpendicular R23 R24", "parallel R24 R25 R26"]


def plan(topology, texts):
    return C.resolve([C.parse(t, f"--constraint {i + 1}") for i, t in enumerate(texts)],
                     parse(topology))


def carrier_of(topology, texts):
    return carrier(parse(topology), plan(topology, texts))


@pytest.mark.parametrize("topology, texts, carried, constraints, runs", [
    ("5R", FINGER, "RRE", ["perpendicular R2 E3"], [("planar", ("R3", "R4", "R5"), "E3")]),
    ("5R", WRIST, "SRR", [], [("spherical", ("R1", "R2", "R3"), "S1")]),
    ("3R-(4R,4R,5R,5R,5R)", HAND, "S-(RE,RE,RRE,RRE,RRE)",
     ["perpendicular R2 E3", "perpendicular R4 E5", "perpendicular R7 E8",
      "perpendicular R10 E11", "perpendicular R13 E14"],
     [("spherical", ("R1", "R2", "R3"), "S1"), ("planar", ("R5", "R6", "R7"), "E3"),
      ("planar", ("R9", "R10", "R11"), "E5"), ("planar", ("R14", "R15", "R16"), "E8"),
      ("planar", ("R19", "R20", "R21"), "E11"), ("planar", ("R24", "R25", "R26"), "E14")]),
    ("R-(3R,RR)", ["parallel R2 R3 R4", "angle R2 R5 30"], "R-(E,RR)", ["angle E2 R3 30"],
     [("planar", ("R2", "R3", "R4"), "E2")]),
])
def test_the_runs_and_the_carrier_are_found(topology, texts, carried, constraints, runs):
    car = carrier_of(topology, texts)
    assert car.topology == carried
    assert [c.text for c in car.constraints] == constraints
    assert [(r.kind, r.joints, r.carrier) for r in car.runs] == runs
    # the carrier's text names its joints as the carrier says
    names = [j.name for j in parse(car.topology).joints]
    assert set(car.names.values()) | {r.carrier for r in car.runs} == set(names)


@pytest.mark.parametrize("topology, texts", [
    ("5R", ["parallel R3 R4 R5", "through R3 1 0 0"]),       # a place given: it moves things
    ("5R", ["parallel R3 R4 R5", "distance R2 R3 0.5"]),
    ("5R", ["parallel R2 R3 R4 R5"]),                         # four in a row: redundant
    ("5R", ["parallel R1 R3 R5"]),                            # not in a row
    ("5R", ["concurrent R1 R2 R3", "direction R1 0 0 1"]),   # a direction given
    ("5R", ["concurrent R1 R2 R3 R4"]),
    ("5R", ["perpendicular R1 R2"]),
])
def test_no_carrier_where_a_run_is_not_free(topology, texts):
    assert carrier_of(topology, texts) is None


@pytest.mark.parametrize("topology, texts", [("5R", FINGER), ("5R", WRIST),
                                             ("R3R", ["parallel R2 R3 R4"])])
def test_the_carrier_has_the_trees_counts_and_is_square(topology, texts):
    """m of the tree and of its carrier by exact rank, each with its own constraints; the
    tree's system wider by FREE per run, exactly the unknowns the null space names."""
    car = carrier_of(topology, texts)
    tree_m = tree_counts(parse(topology), plan(topology, texts)).m
    carrier_m = tree_counts(parse(car.topology), plan(car.topology, [c.text for c in
                                                                     car.constraints])).m
    assert tree_m == carrier_m and tree_m.is_integer
    tree = compile(topology, constraints=texts)
    assert tree.shape[1] - tree.shape[0] == FREE * len(car.runs)
    assert sum(d for _, d in tree.layout.undetermined) == FREE * len(car.runs)
    assert compile(car.topology, constraints=[c.text for c in car.constraints]).square


# -- the tree's mechanism is a root of its carrier (plain matrices) -------------------------

def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _as_carrier(car, joints):
    """The carrier's mechanism for the tree's: a planar run's motion at each position
    (the product of its three rotations, 4x4) as E's rotation about its normal through
    the origin after a slide; a spherical run's rotation as x-y-z angles about its point."""
    by = {j["name"]: j["screws"][0] for j in joints}
    out = [{"name": c, "type": "R", "screws": [by[t]]} for t, c in car.names.items()]
    for run in car.runs:
        lines = [by[n] for n in run.joints]
        moves = [np.linalg.multi_dot([helpers.revolute(sc["s"], sc["s0"], sc["values"][k])
                                      for sc in lines]) for k in range(len(lines[0]["values"]))]
        if run.kind == "planar":
            n = np.asarray(lines[0]["s"], float)
            a = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
            a /= np.linalg.norm(a)
            b = np.cross(n, a)
            phi = [math.atan2(M[:3, :3] @ a @ b, M[:3, :3] @ a @ a) for M in moves]
            screws = [{"kind": "P", "s": list(a), "s0": [0, 0, 0], "values": [M[:3, 3] @ a for M in moves]},
                      {"kind": "P", "s": list(b), "s0": [0, 0, 0], "values": [M[:3, 3] @ b for M in moves]},
                      {"kind": "R", "s": list(n), "s0": [0, 0, 0], "values": phi}]
            out.append({"name": run.carrier, "type": "E", "screws": screws})
        else:
            s, s0 = (np.array([sc[k] for sc in lines], float) for k in ("s", "s0"))
            p = np.linalg.lstsq(np.vstack([_skew(v) for v in s]), -s0.ravel(), rcond=None)[0]
            angles = []
            for M in moves:
                R = M[:3, :3]
                angles.append((math.atan2(-R[1, 2], R[2, 2]), math.asin(R[0, 2]),
                               math.atan2(-R[0, 1], R[0, 0])))
            axes = np.eye(3)
            out.append({"name": run.carrier, "type": "S", "screws": [
                {"kind": "R", "s": list(axes[i]), "s0": list(np.cross(p, axes[i])),
                 "values": [v[i] for v in angles]} for i in range(3)]})
    return out


@pytest.mark.parametrize("topology, texts, seed", [("5R", FINGER, 1), ("5R", FINGER, 2),
                                                   ("5R", WRIST, 1)])
def test_the_trees_generating_mechanism_is_a_root_of_its_carrier(topology, texts, seed):
    car = carrier_of(topology, texts)
    tree = compile(topology, constraints=texts)
    x, poses = feasible_task(tree, seed=seed)
    other = compile(car.topology, constraints=[c.text for c in car.constraints])
    y = other.x_from_mechanism(_as_carrier(car, tree.mechanism(x)))
    assert other.max_residual(y, other.task_vector(poses)) < 1e-10


# -- solved through the carrier, lifted, checked by plain matrices -------------------------

def _reaches_by_matrices(joints, poses, topology):
    t = parse(topology)
    by = {j["name"]: j["screws"] for j in joints}
    for ee in t.end_effectors:
        P = [helpers.dq_matrix(q) for q in np.asarray(poses[ee.name])]
        for k in range(1, len(P)):
            M = np.eye(4)
            for j in ee.joints:
                for sc in by[j.name]:
                    M = M @ helpers.primitive_matrix(sc, sc["values"][k - 1])
            np.testing.assert_allclose(M, P[k] @ np.linalg.inv(P[0]), atol=1e-9)


@pytest.mark.parametrize("topology, texts, seed", [("5R", FINGER, 3), ("5R", FINGER, 4),
                                                   ("5R", WRIST, 2),
                                                   ("R3R", ["parallel R2 R3 R4"], 1)])
def test_solutions_through_the_carrier_reach_every_pose_and_keep_the_constraints(
        topology, texts, seed):
    car = carrier_of(topology, texts)
    tree = compile(topology, constraints=texts)
    other = compile(car.topology, constraints=[c.text for c in car.constraints])
    _, poses = feasible_task(tree, seed=seed)
    out = solve_carried(tree, other, car, poses, starts=24, seed=0, jobs=1)
    assert out.solutions and out.carrier["topology"] == car.topology
    assert out.system is tree
    for sol in out.solutions:
        joints = tree.mechanism(sol.x)
        _reaches_by_matrices(joints, poses, topology)
        J = {j["name"]: j["screws"][0] for j in joints}
        s = {n: np.asarray(J[n]["s"]) for n in J}
        for run in car.runs:
            a, b, c = run.joints
            if run.kind == "planar":
                assert max(np.linalg.norm(np.cross(s[a], s[n])) for n in (b, c)) < 1e-12
                if run.before:
                    if f"perpendicular {run.before} {a}" in texts:
                        assert abs(s[run.before] @ s[a]) < 1e-10
                    # the first flexion axis meets the one before it (the abduction axis)
                    d, _ = helpers.line_distance_angle(s[run.before], J[run.before]["s0"],
                                                       s[a], J[a]["s0"])
                    assert d < 1e-9
                # two equal links, never stretched past STRETCH
                feet = [np.cross(s[n], J[n]["s0"]) for n in run.joints]
                l1, l2 = (np.linalg.norm(np.cross(s[a], feet[i + 1] - feet[i])) for i in (0, 1))
                assert l1 == pytest.approx(l2, rel=1e-9) and l1 > 1e-3
            else:
                lines = [(s[n], np.asarray(J[n]["s0"])) for n in run.joints]
                p = C.nearest_point(lines)
                for sv, s0 in lines:
                    np.testing.assert_allclose(np.cross(p, sv), s0, atol=1e-10)


def test_a_lifted_planar_run_is_within_its_reach(tmp_path):
    """At every position the two links reach the third axis at most STRETCH of full
    stretch: the lift's own promise, measured on the lifted lines."""
    car = carrier_of("5R", FINGER)
    tree = compile("5R", constraints=FINGER)
    other = compile(car.topology, constraints=[c.text for c in car.constraints])
    _, poses = feasible_task(tree, seed=5)
    out = solve_carried(tree, other, car, poses, starts=16, seed=0, jobs=1)
    assert out.solutions
    for sol in out.solutions:
        J = {j["name"]: j["screws"][0] for j in tree.mechanism(sol.x)}
        n = np.asarray(J["R3"]["s"])
        feet = [np.cross(np.asarray(J[k]["s"]), J[k]["s0"]) for k in ("R3", "R4", "R5")]
        ell = np.linalg.norm(np.cross(n, feet[1] - feet[0]))
        for k in range(tree.m - 1):
            # where the third axis is at position k: moved by the first two rotations
            M = helpers.revolute(J["R3"]["s"], J["R3"]["s0"], J["R3"]["values"][k]) @ \
                helpers.revolute(J["R4"]["s"], J["R4"]["s0"], J["R4"]["values"][k])
            q = M[:3, :3] @ feet[2] + M[:3, 3]
            reach = np.linalg.norm(np.cross(n, q - feet[0]))
            assert reach <= 2 * ell * STRETCH + 1e-9


# -- the command line -----------------------------------------------------------------------

_run = helpers.run_cli


def test_solve_goes_through_the_carrier_and_writes_the_trees_mechanisms(capsys, tmp_path):
    task, sols = tmp_path / "finger.json", tmp_path / "out.json"
    argv = ["task", "5R", "--seed", "6", "-o", str(task)]
    assert _run(argv + [a for c in FINGER for a in ("--constraint", c)], capsys)[0] == 0
    code, out = _run(["solve", str(task), "--starts", "16", "--jobs", "1", "-o", str(sols)],
                     capsys)
    assert code == 0
    assert ("where the axes of R3 R4 R5 (parallel, as E3) lie moves no end-effector of 5R: "
            "solving its carrier RRE") in out.err
    assert "moving nothing" not in out.err
    assert "solved through the carrier RRE (R3 R4 R5 as E3" in out.out
    assert "6-parameter family" in out.out
    data = json.loads(sols.read_text())
    assert data["topology"] == "5R" and data["carrier"]["topology"] == "RRE"
    assert data["carrier"]["runs"] == [{"kind": "planar", "joints": ["R3", "R4", "R5"],
                                        "as": "E3", "free": 6}]
    assert data["solutions"]
    for sol in data["solutions"]:
        assert [j["name"] for j in sol["joints"]] == ["R1", "R2", "R3", "R4", "R5"]
        assert sol["residual"] <= 1e-10
        _reaches_by_matrices(sol["joints"], data["task"]["end_effectors"], "5R")


def test_the_shortest_reach_is_the_smallest_enclosing_circle_for_slides():
    """Motions that only slide, by (0, 0), (2, 0), (1, 1.5): the farthest the last axis is
    carried from the first is least when they sit at the centre of the smallest circle
    round the three points, whose radius (an acute triangle's circumradius) is
    abc / (4 area) = 13/12."""
    from treesynth_cas.constraints.carrier import _shortest_reach
    moves = [np.zeros(2), np.array([2.0, 0.0]), np.array([1.0, 1.5])]
    P1, P3 = _shortest_reach(None, [0.0, 0.0, 0.0], moves)
    reach = max(np.linalg.norm(P3 + t - P1) for t in moves)
    assert 13 / 12 <= reach + 1e-9 and reach <= 13 / 12 * 1.02


def test_the_python_api_goes_through_the_carrier_too():
    import treesynth_cas as ts
    tree = ts.compile("5R", constraints=FINGER)
    _, poses = feasible_task(tree, seed=7)
    out = ts.solve(tree, poses, starts=16, seed=0, jobs=1)
    assert out.carrier["topology"] == "RRE" and out.system is tree and out.solutions
    assert all(helpers.reaches(tree, poses, sol) for sol in out.solutions)
    wide = ts.solve(tree, poses, starts=2, seed=0, jobs=1, carrier=False)
    assert wide.carrier is None


def test_analyze_names_the_runs_and_the_carrier(capsys):
    flags = [a for c in FINGER for a in ("--constraint", c)]
    code, out = _run(["analyze", "5R"] + flags, capsys)
    assert code == 0
    assert "R3 R4 R5 (parallel, as E3)" in out.out
    assert "`treesynth solve` solves the carrier RRE (perpendicular R2 E3)" in out.out
    code, out = _run(["analyze", "5R", "--json"] + flags, capsys)
    assert json.loads(out.out)["carrier"]["topology"] == "RRE"
    code, out = _run(["analyze", "5R", "--constraint", "parallel R3 R4 R5",
                      "--constraint", "through R3 1 0 0"], capsys)
    assert code == 0 and "carrier" not in out.out


@pytest.mark.parametrize("fmt", ["urdf", "mjcf"])
def test_a_lifted_finger_exports_and_a_robotics_library_reaches_the_task(fmt):
    """The placed finger in URDF (yourdfpy) and MJCF (MuJoCo): their forward kinematics
    at each position's values puts the fingertip at the task's pose."""
    pytest.importorskip("yourdfpy" if fmt == "urdf" else "mujoco")
    spec = importlib.util.spec_from_file_location(
        "export_robots", Path(__file__).with_name("test_export_robots.py"))
    robots = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(robots)
    from treesynth_cas.export.dh import matrix_of
    from treesynth_cas.export.mjcf import mjcf_text
    from treesynth_cas.export.urdf import urdf_text
    tree = compile("5R", constraints=FINGER)
    car = carrier_of("5R", FINGER)
    other = compile(car.topology, constraints=[c.text for c in car.constraints])
    _, poses = feasible_task(tree, seed=8)
    out = solve_carried(tree, other, car, poses, starts=8, seed=0, jobs=1)
    assert out.solutions
    joints = tree.mechanism(out.solutions[0].x)
    text = (urdf_text if fmt == "urdf" else mjcf_text)(tree.topology, joints,
                                                        {"E1": poses["E1"][0]})
    fk = robots._urdf_poses if fmt == "urdf" else robots._mjcf_poses
    for k, got in fk(text, joints, tree.m, ["E1"]):
        assert np.allclose(got["E1"], matrix_of(poses["E1"][k - 1]), atol=1e-9), k


def test_an_interrupted_run_through_the_carrier_keeps_the_trees_mechanisms(capsys, tmp_path):
    """Ctrl-C during a long run: the file holds the placed mechanisms found so far (the
    checkpoints are placed too), with the carrier entry, and the exit status says SIGINT."""
    import os
    import signal
    import subprocess
    import sys
    import time
    task, sols = tmp_path / "finger.json", tmp_path / "out.json"
    argv = ["task", "5R", "--seed", "9", "-o", str(task)]
    assert _run(argv + [a for c in FINGER for a in ("--constraint", c)], capsys)[0] == 0
    proc = subprocess.Popen([sys.executable, "-m", "treesynth_cas.cli", "solve", str(task),
                             "--starts", "100000", "--jobs", "2", "-o", str(sols)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    t0 = time.monotonic()
    while not sols.exists():            # the first checkpoint
        assert proc.poll() is None and time.monotonic() - t0 < 120, proc.communicate()
        time.sleep(0.05)
    checkpoint = json.loads(sols.read_text())
    assert checkpoint["carrier"]["topology"] == "RRE" and checkpoint["topology"] == "5R"
    os.killpg(proc.pid, signal.SIGINT)
    try:
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, stderr
    data = json.loads(sols.read_text())
    assert data["search"]["stopped"] == "interrupted" and data["carrier"]["topology"] == "RRE"
    assert len(data["solutions"]) >= len(checkpoint["solutions"]) > 0
    for sol in data["solutions"][:5]:
        _reaches_by_matrices(sol["joints"], data["task"]["end_effectors"], "5R")
