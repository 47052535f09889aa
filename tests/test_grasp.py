"""Human grasps as tasks (issue 30): the generating hand reaches its own poses, the
motion is a human one, the noise is what it says, and the command's errors."""

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from treesynth_cas import compile, dualquat as dq, grasp
from treesynth_cas.criteria import criteria
from treesynth_cas.topology import parse

_spec = importlib.util.spec_from_file_location("helpers", Path(__file__).with_name("helpers.py"))
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)
run_cli = helpers.run_cli


@pytest.mark.parametrize("tree, hand_tree", [("3R-(3R,3R,3R)", "3R-(4R,4R,4R)"),
                                             ("RR-(RR,R)", "3R-(4R,4R)")])
def test_the_hand_reaches_its_own_noiseless_poses(tree, hand_tree):
    """The hand written beside the task is a mechanism of its own tree (four joints a
    finger) whose motion makes the task to rounding where there is no noise -- checked
    by the design equations of that tree, not by the code that made the poses."""
    poses, joints, info = grasp.grasp_task(tree, 7, seed=4, noise=0.0)
    assert info["hand_topology"] == hand_tree
    s = compile(hand_tree, 7)
    x = s.x_from_mechanism(joints)
    assert s.max_residual(x, s.task_vector(poses)) <= 1e-12


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_a_grasp_is_a_human_motion(seed):
    """Each joint turns at most 1.6 rad over the grasp (the human hand), moves a little
    at each of 33 frames, and every fingertip ends nearer the palm than it began; hands
    differ in size from seed to seed."""
    poses, joints, info = grasp.grasp_task("3R-(3R,3R,3R)", 33, seed=seed, noise=0.0)
    assert info["largest_travel_rad"] <= 1.6
    for j in joints:
        v = [0.0] + j["screws"][0]["values"]
        assert max(abs(b - a) for a, b in zip(v, v[1:])) <= 0.12
    palm = np.array([6.0, 1.0, -4.0])
    for ps in poses.values():
        first, last = (np.array(dq.translation(p)) for p in (ps[0], ps[-1]))
        assert np.linalg.norm(last - palm) < np.linalg.norm(first - palm)
    sizes = {grasp.grasp_task("3R-(3R,3R,3R)", 3, seed=s, noise=0.0)[2]["hand_size_cm"]
             for s in range(6)}
    assert len(sizes) == 6 and min(sizes) >= 0.85 * 9.3 - 1e-9 and max(sizes) <= 1.15 * 9.3


def test_the_noise_is_what_it_says():
    """Positions off by ``noise`` cm a coordinate (standard deviation), orientations by
    noise/5 rad: measured over 3 x 200 frames against the same grasp without noise."""
    clean = grasp.grasp_task("3R-(3R,3R,3R)", 200, seed=7, noise=0.0)[0]
    noisy = grasp.grasp_task("3R-(3R,3R,3R)", 200, seed=7, noise=0.05)[0]
    d, a = [], []
    for ee in clean:
        for p, q in zip(clean[ee], noisy[ee]):
            d += list(np.array(dq.translation(q)) - np.array(dq.translation(p)))
            e = dq.qmul(q[:4], dq.qconj(p[:4]))
            a.append(2 * math.atan2(math.sqrt(e[1] ** 2 + e[2] ** 2 + e[3] ** 2), abs(e[0])))
    assert np.std(d) == pytest.approx(0.05, rel=0.1)
    # the angle of a rotation by a normal of sigma about a random axis: |N(0, sigma)|
    assert np.sqrt(np.mean(np.square(a))) == pytest.approx(0.05 / 5, rel=0.15)


def test_the_generating_hand_passes_near_the_extended_finger_singularity():
    """At the open hand the finger's flexion axes are parallel and in the finger's
    plane: the human hand itself is near singular there (issue 30)."""
    poses, joints, _ = grasp.grasp_task("3R-(3R,3R,3R)", 9, seed=1)
    c = criteria(parse("3R-(4R,4R,4R)"), joints, poses)
    assert c["smallest_singular_value"] < 1e-2


def test_cli_writes_the_task_and_the_hand(tmp_path, capsys):
    out = tmp_path / "g.json"
    code, cap = run_cli(["task", "3R-(3R,3R,3R)", "-m", "12", "--grasp", "--seed", "3",
                         "--noise", "0.01", "-o", str(out)], capsys)
    assert code == 0, cap.err
    task = json.loads(out.read_text())
    assert task["topology"] == "3R-(3R,3R,3R)" and len(task["end_effectors"]["E1"]) == 12
    assert "--noise 0.01" in task["source"] and "index, middle, thumb" in cap.out
    assert task["units"] == "cm"                  # the exports scale it to metres
    hand = json.loads((tmp_path / "g.mechanism.json").read_text())
    assert hand["topology"] == "3R-(4R,4R,4R)" and len(hand["solutions"][0]["joints"]) == 15


@pytest.mark.parametrize("argv, words", [
    (["task", "3R-(3R,3R,3R)", "--noise", "0.1"], "--noise: only with --grasp"),
    (["task", "R-(R,R,R,R,R,R)", "--grasp", "-m", "9"], "6 fingers"),
    (["task", "3R-(3R,3R,3R)", "--grasp", "--smooth"], "do not apply"),
    (["task", "3R-(3R,3R,3R)", "--grasp", "--noise", "-1"], "--noise"),
    (["task", "3R-(3R,3R,3R", "--grasp"], "column"),
])
def test_cli_errors(tmp_path, capsys, argv, words):
    code, cap = run_cli(argv + ["-o", str(tmp_path / "t.json")], capsys)
    assert code == 2 and words in cap.err and "Traceback" not in cap.err
    assert not (tmp_path / "t.json").exists()
