"""The conditioned fit (issue 30): more positions than m, every line a line, the joint
ranges and steps held as bounds inside the synthesis, in a frame where the task's units
do not matter."""

import json

import numpy as np
import pytest

from treesynth_cas import compile, grasp
from treesynth_cas.cli import main
from treesynth_cas.conditions import make
from treesynth_cas.solver import solve
from treesynth_cas.solver.approximate import HARD_TOL, pose_errors
from treesynth_cas.solver.fit_program import length_columns, value_tracks
from treesynth_cas.solver.identity import canonical, same_mechanism
from treesynth_cas.task import feasible_task, task_dict


def test_the_unit_frame_scales_lengths_only():
    """Moments and slides are lengths, directions and angles are not."""
    s = compile("RP", 4)
    L = s.layout
    D = length_columns(L)
    names = dict(zip(L.x_names, D))
    assert [k for k, v in names.items() if v and k.startswith("R1")] == \
        [k for k in L.x_names if k.startswith("R1.s0")]
    assert not any(v for k, v in names.items() if k.startswith("R1.s") and ".s0" not in k)
    for joint, i, angle, idx in value_tracks(L):
        assert angle == (joint == "R1") and all(D[idx]) == (joint == "P2")


def _steps(values) -> np.ndarray:
    v = np.concatenate(([0.0], values))
    return np.abs(np.diff(v))


@pytest.mark.parametrize("tree, frames, seed", [("RR-(RR,R,R)", 12, 2), ("RR-(RR,R,R)", 12, 4)])
def test_a_consistent_dense_task_gives_its_mechanism_back(tree, frames, seed):
    """A mechanism of the tree moving smoothly through 4m frames: the fit, from random
    starts at rest, gives it back to rounding (1e-8 asked)."""
    s = compile(tree, frames)
    x, poses = feasible_task(s, seed=seed, smooth=True)
    out = solve(s, poses, starts=8, jobs=1, seed=0, method="fit")
    key = canonical(s, x)
    hits = [sol for sol in out.solutions if same_mechanism(canonical(s, sol.x), key, 1e-6)]
    assert hits and hits[0] is out.solutions[0] and hits[0].residual <= 1e-8


def test_the_conditions_are_held_inside_the_fit():
    """A grasp at 10 frames with ranges of +-25 deg and steps of at most 0.04 rad -- the
    hand itself steps by more: every design the fit writes keeps both, read off its
    joint values by plain differences, and every line is a line."""
    poses = grasp.grasp_task("RR-(RR,R,R)", 10, seed=5)[0]
    s = compile("RR-(RR,R,R)", 10)
    cond = make([("all", -25.0, 25.0)], 0.04)
    out = solve(s, poses, starts=6, jobs=1, seed=0, method="fit", conditions=cond)
    assert len(out) >= 1
    t = s.task_vector(poses)
    for sol in out.solutions:
        r = np.abs(np.asarray(s.residual(sol.x, t)).ravel())
        assert np.max(r[s.layout.n_design:]) <= HARD_TOL
        for j in s.mechanism(sol.x):
            v = np.array(j["screws"][0]["values"])
            assert np.max(np.abs(v)) <= np.radians(25.0) + 1e-9
            assert np.max(_steps(v)) <= 0.04 + 1e-9
    # without them the fit moves further: the bounds were active, not idle
    free = solve(s, poses, starts=6, jobs=1, seed=0, method="fit")
    largest = max(np.max(_steps(j["screws"][0]["values"])) for sol in free.solutions
                  for j in s.mechanism(sol.x))
    assert largest > 0.04


def test_the_fit_does_not_depend_on_the_units():
    """The same grasp in cm and in mm: from the same starts (drawn in a box sized to the
    task) the same designs, their errors the same fraction of the task's size."""
    poses = grasp.grasp_task("RR-(RR,R,R)", 8, seed=2)[0]
    mm = {ee: [np.concatenate((p[:4], 10 * np.asarray(p[4:]))) for p in ps]
          for ee, ps in poses.items()}
    s = compile("RR-(RR,R,R)", 8)
    a = solve(s, poses, starts=3, jobs=1, seed=3, method="fit")
    b = solve(s, mm, starts=3, jobs=1, seed=3, method="fit")
    ea = sorted(pose_errors(s, sol.x, poses)["all"]["position_rms_percent"] for sol in a.solutions)
    eb = sorted(pose_errors(s, sol.x, mm)["all"]["position_rms_percent"] for sol in b.solutions)
    assert len(ea) == len(eb) >= 1
    assert np.allclose(ea, eb, rtol=1e-5, atol=1e-9)


def test_cli_conditions_reach_the_fit(tmp_path, capsys):
    """`treesynth solve` above m with --joint-range and --max-step: method fit, every
    design meets them (they were bounds, not a filter), and the file says so."""
    task = tmp_path / "g.json"
    task.write_text(json.dumps(task_dict("RR-(RR,R,R)", grasp.grasp_task("RR-(RR,R,R)", 9,
                                                                         seed=1)[0])))
    out = tmp_path / "s.json"
    code = main(["solve", str(task), "--starts", "4", "--jobs", "1", "--joint-range", "all",
                 "-30", "30", "--max-step", "0.05", "-o", str(out)])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    data = json.loads(out.read_text())
    assert data["search"]["method"] == "fit" and "method fit" in cap.out
    fitted = [e for e in data["solutions"] if e["hits"]]       # the starts' (not the subsets')
    assert fitted and all(e["meets"] for e in fitted)
    assert data["conditions"]["max_step"] == 0.05


def test_fit_on_a_cluster_is_refused(capsys):
    code = main(["solve", "--method", "fit", "--scheduler", "tcp://127.0.0.1:1", "--starts", "1"])
    err = capsys.readouterr().err
    assert code == 2 and "--method fit runs only in this process" in err


def _travel(system, x) -> float:
    return sum(float(np.sum(_steps(j["screws"][0]["values"]) ** 2)) for j in system.mechanism(x))


def test_optimize_travel_moves_less_within_the_tolerance():
    """--optimize travel: from the same starts, designs whose squared steps sum to less
    than the error fit's, their RMS position error within the tolerance asked (three
    times the error fit's best)."""
    poses = grasp.grasp_task("RR-(RR,R,R)", 10, seed=5)[0]
    s = compile("RR-(RR,R,R)", 10)
    best = solve(s, poses, starts=2, jobs=1, seed=0, method="fit").solutions[0]
    e0 = pose_errors(s, best.x, poses)["all"]["position_rms"]
    tol = 3 * e0
    cond = make(tolerance=tol, optimize="travel")
    least = solve(s, poses, starts=2, jobs=1, seed=0, method="fit", conditions=cond).solutions
    assert least
    x = min(least, key=lambda sol: _travel(s, sol.x)).x
    assert _travel(s, x) < 0.9 * _travel(s, best.x)
    assert pose_errors(s, x, poses)["all"]["position_rms"] <= 1.05 * tol


def test_optimize_travel_needs_a_tolerance(tmp_path, capsys):
    code = main(["solve", "--optimize", "travel", "--starts", "1"])
    err = capsys.readouterr().err
    assert code == 2 and "optimize travel: give the tolerance" in err


def _sigma(system, x, poses) -> float:
    """The smallest singular value along the motion as the judge measures it: numpy,
    from the written design's geometry (criteria), refined between samples."""
    from treesynth_cas.criteria import criteria
    return criteria(system.topology, system.mechanism(x), poses)["smallest_singular_value"]


def test_the_fits_jacobian_is_the_judges(grasp10):
    """The program's end-effector Jacobians (CasADi, derivatives of E = Q_k P_1 in the
    joint values) against the judge's (numpy, the joints' twists moved along the paths
    and taken at the tip): the same smallest singular value along the motion (the
    judge refines between samples, so it is at most the program's)."""
    from treesynth_cas.solver.fit_program import FitProgram
    from treesynth_cas.task import task_size
    s, poses, plain = grasp10
    program = FitProgram(s, sigma=True)
    ours = program.margin(plain.x, s.task_vector(poses), task_size(poses))
    judge = _sigma(s, plain.x, poses)
    assert judge <= ours * (1 + 1e-9) and ours == pytest.approx(judge, rel=0.05)


def test_min_sigma_is_held_inside_the_fit(grasp10):
    """--min-sigma above m: the error fit's design passes closer to a singularity than
    asked; the conditioned fit's keeps the margin along the whole motion (as the judge
    measures it) for a small rise in the error."""
    s, poses, plain = grasp10
    before = _sigma(s, plain.x, poses)
    ask = 4 * before
    out = solve(s, poses, starts=1, jobs=1, seed=0, method="fit",
                conditions=make(min_sigma=ask)).solutions[0]
    assert _sigma(s, out.x, poses) >= ask * (1 - 1e-3)
    e0 = pose_errors(s, plain.x, poses)["all"]["position_rms"]
    assert pose_errors(s, out.x, poses)["all"]["position_rms"] <= 1.5 * e0
    assert out.residual > 0 and np.max(np.abs(np.asarray(
        s.residual(out.x, s.task_vector(poses))).ravel()[s.layout.n_design:])) <= HARD_TOL


def test_optimize_sigma_widens_the_margin_within_the_tolerance(grasp10):
    """--optimize sigma --tolerance: a larger margin than the error fit's, its RMS
    position error within (about) what was allowed."""
    s, poses, plain = grasp10
    e0 = pose_errors(s, plain.x, poses)["all"]["position_rms"]
    out = solve(s, poses, starts=1, jobs=1, seed=0, method="fit",
                conditions=make(tolerance=2 * e0, optimize="sigma")).solutions[0]
    assert _sigma(s, out.x, poses) > 2 * _sigma(s, plain.x, poses)
    assert pose_errors(s, out.x, poses)["all"]["position_rms"] <= 1.3 * 2 * e0


def test_optimize_sigma_needs_a_tolerance(capsys):
    code = main(["solve", "--optimize", "sigma", "--starts", "1"])
    assert code == 2 and "optimize sigma: give the tolerance" in capsys.readouterr().err
