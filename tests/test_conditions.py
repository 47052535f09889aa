"""Motion conditions (issue 30): margins on designs whose answer is known, the designs
that meet them listed first by `solve`, the conditions of a task file, their errors."""

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from treesynth_cas import parse
from treesynth_cas.cli import main
from treesynth_cas.conditions import ConditionError, explain, failed, from_dict, make, margins
from treesynth_cas.criteria import criteria

_spec = importlib.util.spec_from_file_location("helpers", Path(__file__).with_name("helpers.py"))
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)


def _r(name, point, values):
    s = np.array([0.0, 0.0, 1.0])
    return {"name": name, "type": "R",
            "screws": [{"kind": "R", "s": list(s), "s0": list(np.cross(point, s)),
                        "values": values}]}


def _two_r():
    """A planar 2R: R1 turns 0 -> 0.3 -> 0.8, R2 0 -> -0.1 (by 2 pi - 0.1) -> 0.5; links 1."""
    joints = [_r("R1", np.zeros(3), [0.3, 0.8]),
              _r("R2", np.array([1.0, 0, 0]), [2 * math.pi - 0.1, 0.5])]
    P = np.array([1.0, 0, 0, 0, 0, 1.0, 0, 0])        # the tip at (2, 0, 0)
    return joints, {"E1": [P, P, P]}


def test_margins_are_known_answers():
    joints, poses = _two_r()
    c = criteria(parse("2R"), joints, poses)
    cond = make([("all", -30, 60), ("R2", -10, 10)], max_step=0.55, link_length=(0.5, 2),
                joints=["R1", "R2"])
    m = margins(cond, joints, c, 1.0)
    # R1 reaches 0.8 rad = 45.8 deg (60 - 45.8), R2 -0.1 rad = -5.7 deg and 0.5 = 28.6 deg
    assert m["range all"]["margin"] == pytest.approx(min(60 - math.degrees(0.8),
                                                         60 - math.degrees(0.5),
                                                         30 - math.degrees(0.1)))
    assert m["range R2"] == {"margin": pytest.approx(10 - math.degrees(0.5)), "joint": "R2",
                             "unit": " deg"}
    # the largest step is R2's 0.6 (from -0.1 to 0.5 the short way), at position 3
    assert m["max step"]["margin"] == pytest.approx(0.55 - 0.6)
    assert m["max step"]["joint"] == "R2" and m["max step"]["position"] == 3
    assert failed(m) == {"range R2": pytest.approx(math.degrees(0.5) - 10),
                         "max step": pytest.approx(0.05)}
    assert explain(m) == ["range R2 by 18.6 deg (joint R2)",
                          "max step by 0.05 rad (joint R2, position 3)"]
    assert m["link length"]["margin"] == pytest.approx(0.5)      # the one link is 1 long


@pytest.mark.parametrize("data, words", [
    ({"joint_ranges": [["R9", -10, 10]]}, "joint range 1: no joint R9"),
    ({"joint_ranges": [["R1", 10, 20]]}, "must hold 0"),
    ({"joint_ranges": [["R1", "a", 20]]}, "the lowest value must be a finite number"),
    ({"max_step": -1}, "max step: the largest step must be above 0"),
    ({"min_sigma": True}, "must be a finite number"),
    ({"link_length": [2, 1]}, "0 <= shortest <= longest"),
    ({"frob": 1}, "conditions: no key 'frob'"),
])
def test_bad_conditions_are_named(data, words):
    with pytest.raises(ConditionError, match=words):
        from_dict(data, ["R1", "R2"], "t.json: ")


def _rr_task(tmp_path, capsys):
    task = tmp_path / "rr.json"
    assert main(["task", "RR", "--seed", "3", "-o", str(task)]) == 0
    capsys.readouterr()
    return task


def test_solve_lists_the_designs_that_meet_the_conditions_first(tmp_path, capsys):
    """Table 5's designs with a longest link allowed between theirs: those within come
    first, the others say what they fail and by how much, and the file records the
    conditions, each design's margins and whether it meets them."""
    free = tmp_path / "free.json"
    argv = ["solve", "--starts", "64", "--jobs", "1", "--seed", "2"]
    assert main(argv + ["--criteria", "-o", str(free)]) == 0
    links = sorted(s["criteria"]["largest_link"] for s in json.loads(free.read_text())["solutions"])
    k = next(i for i in range(1, len(links)) if links[i] - links[i - 1] > 1e-3)
    limit = round((links[k - 1] + links[k]) / 2, 6)
    out = tmp_path / "sols.json"
    capsys.readouterr()
    assert main(argv + ["--link-length", "0", str(limit), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["conditions"] == {"link_length": [0.0, limit], "met_by": k}
    sols = data["solutions"]
    assert [s["meets"] for s in sols] == [True] * k + [False] * (len(links) - k)
    for s in sols:
        assert s["meets"] == (s["criteria"]["largest_link"] <= limit)
        c = s["criteria"]
        assert s["margins"]["link length"]["margin"] == pytest.approx(
            min(c["shortest_link"], limit - c["largest_link"]))
    assert (f"motion conditions (links in [0, {limit:g}]): {k} of {len(links)} design(s) "
            "meet them") in text
    assert text.count("  meets the motion conditions") == k
    worst = max(s["criteria"]["largest_link"] for s in sols) - limit
    assert f"  FAILS link length by {worst:.3g}" in text


def test_a_task_files_conditions_and_the_command_lines(tmp_path, capsys):
    """The task file's conditions hold for solve; the command line's replace those of
    the same kind and add joint ranges."""
    task = _rr_task(tmp_path, capsys)
    data = json.loads(task.read_text())
    data["conditions"] = {"max_step": 100.0, "joint_ranges": [["R1", -360, 360]]}
    task.write_text(json.dumps(data))
    out = tmp_path / "sols.json"
    assert main(["solve", str(task), "--starts", "64", "--jobs", "1", "--joint-range", "R2",
                 "-1", "1", "-o", str(out)]) == 0
    cond = json.loads(out.read_text())["conditions"]
    assert cond["max_step"] == 100.0
    assert cond["joint_ranges"] == [["R1", -360.0, 360.0], ["R2", -1.0, 1.0]]
    capsys.readouterr()


@pytest.mark.parametrize("argv, words", [
    (["--joint-range", "R9", "-1", "1"], "joint range 1: no joint R9"),
    (["--joint-range", "R1", "x", "1"], "--joint-range R1: 'x' is not a number"),
    (["--joint-range", "R1", "5", "10"], "must hold 0"),
    (["--link-length", "2", "1"], "0 <= shortest <= longest"),
    (["--max-step", "0"], "a step above 0"),
    (["--min-sigma", "nan"], "a singular value above 0"),
])
def test_bad_conditions_on_the_command_line_are_one_line(argv, words, tmp_path, capsys):
    code, out = helpers.run_cli(["solve", "--starts", "2"] + argv, capsys)
    assert code == 2 and words in out.err and "Traceback" not in out.err, out.err
    assert len(out.err.strip().splitlines()) == 1


def test_what_combinations_name_holds_after_the_conditions_reorder(tmp_path, capsys):
    """Table 5 with a condition that splits its designs: the file's references (made of,
    partner) still name the right solutions."""
    spec = importlib.util.spec_from_file_location(
        "test_combine", Path(__file__).with_name("test_combine.py"))
    tc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tc)
    out = tmp_path / "s.json"
    argv = ["solve", "--starts", "9", "--seed", "1", "--jobs", "1", "-o", str(out)]
    assert main(argv + ["--criteria"]) == 0
    links = sorted(s["criteria"]["largest_link"] for s in json.loads(out.read_text())["solutions"])
    assert main(argv + ["--link-length", "0", str(links[len(links) // 2])]) == 0
    capsys.readouterr()
    sols = json.loads(out.read_text())["solutions"]
    assert any(s["meets"] for s in sols) and not all(s["meets"] for s in sols)
    meets = [s["meets"] for s in sols]
    assert meets == sorted(meets, reverse=True)
    assert tc._assert_references_hold(sols, "combined") or tc._assert_references_hold(sols, "partner")


def test_a_tolerance_keeps_the_designs_that_reach_every_pose_within_it(tmp_path, capsys):
    """More positions than m: --tolerance D lists first the designs whose worst position
    error is at most D (a smooth task's own mechanism, at rounding), each other one with by
    how much it misses and at which end-effector; at m, a design reaches every pose."""
    task = tmp_path / "dense.json"
    assert main(["task", "RR-(RR,R,R)", "-m", "9", "--smooth", "--seed", "2", "-o", str(task)]) == 0
    out = tmp_path / "s.json"
    assert main(["solve", str(task), "--starts", "16", "--jobs", "1", "--tolerance", "1e-6",
                 "-o", str(out)]) == 0
    text = capsys.readouterr().out
    data = json.loads(out.read_text())
    sols = data["solutions"]
    assert sols[0]["meets"] and sols[0]["errors"]["all"]["position_worst"] < 1e-9
    for s in sols:
        worst = max(e["position_worst"] for ee, e in s["errors"].items() if ee != "all")
        assert s["margins"]["tolerance"]["margin"] == pytest.approx(1e-6 - worst)
        assert s["meets"] == (worst <= 1e-6)
    assert data["conditions"]["tolerance"] == 1e-6
    assert "every pose within 1e-06" in text and "  FAILS tolerance by " in text
    m = margins(make(tolerance=0.1), [], {}, 1.0)
    assert m == {"tolerance": {"margin": 0.1}}


@pytest.mark.parametrize("optimize,margin", [("error", -0.2), ("travel", 0.1), ("sigma", 0.1),
                                             ("size", 0.1)])
def test_the_tolerance_is_the_budget_the_objective_had(optimize, margin):
    """--tolerance alone: every pose within it (the worst); with --optimize travel, sigma or
    size, the RMS position error they were optimised within -- a design at its budget
    meets it (it failed by its worst pose's excess before)."""
    errors = {"all": {"position_rms": 0.2, "position_worst": 0.5},
              "E1": {"position_rms": 0.2, "position_worst": 0.5}}
    m = margins(make(tolerance=0.3, optimize=optimize), [], {}, 1.0, errors)
    assert m["tolerance"]["margin"] == pytest.approx(margin)
    assert make(tolerance=0.3, optimize=optimize).describe().count("every pose within") == (
        optimize == "error")
