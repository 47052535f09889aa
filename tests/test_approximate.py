"""Approximate synthesis (issue 30): more positions than m in the least-squares sense,
every axis kept a line; consistent dense tasks give their mechanism back; the pose errors
on known offsets."""

import json
import math

import numpy as np
import pytest

from treesynth_cas import compile, dualquat as dq
from treesynth_cas.cli import main
from treesynth_cas.solver import solve
from treesynth_cas.solver.approximate import HARD_TOL, pose_errors
from treesynth_cas.solver.identity import canonical, same_mechanism
from treesynth_cas.task import feasible_task, random_unit_dq, task_size


def _lines_are_lines(system, poses, x) -> bool:
    r = np.abs(np.asarray(system.residual(x, system.task_vector(poses))).ravel())
    if np.max(r[system.layout.n_design:], initial=0.0) > HARD_TOL:
        return False
    return all(abs(np.linalg.norm(sc["s"]) - 1) <= 1e-9 and
               (sc["kind"] == "P" or abs(np.dot(sc["s"], sc["s0"])) <= 1e-9)
               for j in system.mechanism(x) for sc in j["screws"])


@pytest.mark.parametrize("topology, M", [("RR", 6), ("3R", 9), ("RR-(RR,R,R)", 8), ("RPR", 8)])
def test_random_poses_give_designs_made_of_lines(topology, M):
    """Poses no design reaches (random): every design written is a mechanism -- unit
    directions, moments perpendicular to them, every joint's and constraint's row at
    rounding -- ordered by how far it is from the poses (the least-squares fit of every
    row alike had shrunk directions to s = 0)."""
    s = compile(topology, M)
    rng = np.random.default_rng(2)
    poses = {ee: [random_unit_dq(rng, 1.0) for _ in range(M)] for ee in s.layout.end_effectors}
    out = solve(s, poses, starts=24, jobs=1, seed=1)
    assert out.approximate and len(out) >= 1
    assert all(_lines_are_lines(s, poses, sol.x) for sol in out.solutions)
    res = [sol.residual for sol in out.solutions]
    assert res == sorted(res)


@pytest.mark.parametrize("topology, M, seed", [("RR-(RR,R,R)", 9, 7), ("RR", 8, 3),
                                               ("3R", 10, 4)])
def test_a_consistent_dense_task_gives_its_mechanism_back(topology, M, seed):
    """A mechanism's own poses at 3m frames and more: it is found again, to rounding, and
    listed first (the closest to the poses)."""
    s = compile(topology, M)
    x0, poses = feasible_task(s, seed=seed)
    out = solve(s, poses, starts=48, jobs=1, seed=1)
    first = out.solutions[0]
    assert same_mechanism(canonical(s, x0), canonical(s, first.x), 1e-8)
    e = pose_errors(s, first.x, poses)["all"]
    assert e["position_worst"] < 1e-8 and e["orientation_worst_degrees"] < 1e-8
    assert _lines_are_lines(s, poses, first.x)


def test_pose_errors_on_known_offsets():
    """A mechanism's own poses, one moved by 0.3 along x and another turned by 10 degrees:
    those errors, there only."""
    s = compile("RR", 5)
    x, poses = feasible_task(s, seed=1)
    moved = [np.array(p) for p in poses["E1"]]
    shift = np.array(dq.from_rotation_translation((1.0, 0, 0, 0), (0.3, 0, 0)))
    moved[2] = np.array(dq.dqmul(shift, moved[2]))
    a = math.radians(10)
    turn = np.array(dq.from_rotation_translation((math.cos(a / 2), 0, 0, math.sin(a / 2)),
                                                 (0, 0, 0)))
    moved[4] = np.array(dq.dqmul(moved[4], turn))    # about the tip's own origin
    e = pose_errors(s, x, {"E1": moved})
    assert e["E1"]["position_worst"] == pytest.approx(0.3)
    assert e["E1"]["position_rms"] == pytest.approx(0.3 / 2)          # one of 4 positions
    assert e["E1"]["position_rms_percent"] == pytest.approx(
        100 * 0.15 / task_size({"E1": moved}))
    assert e["E1"]["orientation_worst_degrees"] == pytest.approx(10)
    assert e["all"] == e["E1"]


def test_the_command_says_how_far_each_design_is(tmp_path, capsys):
    task = tmp_path / "dense.json"
    assert main(["task", "RR-(RR,R,R)", "-m", "9", "--seed", "3", "-o", str(task)]) == 0
    out = tmp_path / "s.json"
    assert main(["solve", str(task), "--starts", "32", "--jobs", "1", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "APPROXIMATE (least squares, every axis kept a line)" in text
    assert "ordered by the largest residual of the poses, the closest first" in text
    data = json.loads(out.read_text())
    errs = [s["errors"]["all"]["position_rms"] for s in data["solutions"]]
    assert errs[0] < 1e-9 and set(data["solutions"][0]["errors"]) == {"E1", "E2", "E3", "all"}
    assert text.count("  off the poses: position RMS ") == len(errs)


def test_the_frames_of_a_subset_are_spread_and_hold_the_first():
    from treesynth_cas.solver.approximate import spread_frames
    assert spread_frames(9, 3) == [0, 4, 8]
    f = spread_frames(12, 9)
    assert len(f) == 9 and f[0] == 0 and f[-1] == 11 and f == sorted(set(f))


# (3R at 12 frames: its 5-frame exact synthesis has many roots, and 32 starts find the
# generator's on some tasks only -- seeds 3 and 1 not, 4 yes: found where they find it)
@pytest.mark.parametrize("topology, M, seed", [("RR-(RR,R,R)", 9, 1), ("RR-(RR,R,R)", 9, 2),
                                               ("3R", 12, 4)])
def test_exact_subsets_lifted_give_a_smooth_tasks_mechanism_back(topology, M, seed):
    """A mechanism moving smoothly through M frames: the exact solutions of m of them,
    lifted to every frame (values in between interpolated, then fitted with the structure
    held) and fitted, hold it, to rounding, wherever the subset's exact synthesis finds
    its root."""
    from treesynth_cas.solver.approximate import from_subsets
    s, sub = compile(topology, M), compile(topology)
    x0, poses = feasible_task(s, seed=seed, smooth=True)
    designs, note, signum = from_subsets(s, sub, poses, starts=32, jobs=1, seed=1)
    assert signum is None
    key = canonical(s, x0)
    found = [d for d in designs if same_mechanism(key, canonical(s, d.x), 1e-8)]
    assert found and pose_errors(s, found[0].x, poses)["all"]["position_worst"] < 1e-9
    assert all(_lines_are_lines(s, poses, d.x) for d in designs)
    assert note.startswith(f"{len(designs)} design(s) from the ")


def test_a_smooth_task_from_the_command_line(tmp_path, capsys):
    task = tmp_path / "smooth.json"
    assert main(["task", "RR-(RR,R,R)", "-m", "9", "--smooth", "--seed", "2", "-o", str(task)]) == 0
    assert "--smooth" in json.loads(task.read_text())["source"]
    out = tmp_path / "s.json"
    assert main(["solve", str(task), "--starts", "16", "--jobs", "1", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "design(s) from the 8 exact solution(s) of the frames 1, 5, 9" in text
    data = json.loads(out.read_text())
    assert data["solutions"][0]["errors"]["all"]["position_worst"] < 1e-9
    assert any("exact solution(s) of the frames" in n for n in data["search"]["notes"])


def test_ctrl_c_in_the_subsets_keeps_what_was_found(tmp_path):
    """A real process, interrupted while it lifts the subsets' roots (after its random
    starts): exit 130, the file whole with the random starts' designs and those fitted."""
    import os
    import signal
    import subprocess
    import sys
    import time
    task = tmp_path / "t.json"
    assert main(["task", "3R-(3R,3R,3R)", "-m", "14", "--smooth", "--seed", "1", "-o",
                 str(task)]) == 0
    out = tmp_path / "s.json"
    proc = subprocess.Popen([sys.executable, "-m", "treesynth_cas.cli", "solve", str(task),
                             "--starts", "4", "--jobs", "1", "-o", str(out)], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 200
    while not _in_subsets(proc.pid):
        assert proc.poll() is None and time.monotonic() < end, proc.communicate()
        time.sleep(0.05)
    # at once: the subsets' phase (its exact solve, then the fits) may take under a second
    os.kill(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "stopped by SIGINT" in stderr
    data = json.loads(out.read_text())
    assert data["search"]["stopped"] == "interrupted" and data["solutions"]


def _in_subsets(pid) -> bool:
    """Whether the process has loaded the m-frame system's library (its subsets)."""
    from pathlib import Path
    try:
        return "_m9-" in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False
