"""Solutions that move a body alike combine (solver/combine.py): the combinations are
solutions by plain 4x4 matrices, the product structure of Table 5 and of two separate
RR dyads is recovered from some of its members, nothing else gets in, and the result
depends only on the starts."""

import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest

from treesynth_cas import compile, solve
from treesynth_cas.cli import main
from treesynth_cas.solver import starts as st
from treesynth_cas.solver.combine import Combiner, bodies
from treesynth_cas.solver.identity import canonical, same_mechanism
from treesynth_cas.solver.problem import Problem, prepare
from treesynth_cas.task import builtin_task, feasible_task

_spec = importlib.util.spec_from_file_location("helpers", Path(__file__).with_name("helpers.py"))
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)


def everything(system, poses, seed):
    return solve(system, poses, starts=160, jobs=1, seed=seed, combine=False)


def _combiner(system, poses):
    prepared, _ = prepare(system, "oriented")
    scale = st.BOX_FRACTION * st.task_scale(poses)
    return Combiner(prepared, Problem(prepared, prepared.task_vector(poses)), scale)


def _in(sols, system, sol):
    return any(same_mechanism(canonical(system, s.x), canonical(system, sol.x), 10.0) for s in sols)


@pytest.fixture(scope="module")
def table5():
    t = builtin_task()
    s = compile(t.topology)
    return s, t.poses, everything(s, t.poses, 0)


def test_bodies_name_what_hangs_below_each():
    s = compile("RR-(RR,R,R)")
    got = {b.name: b.branches for b in bodies(s.topology)}
    assert got == {"after R1": (("R2", "R3", "R4", "R5", "R6"),),
                   "after R2": (("R3", "R4"), ("R5",), ("R6",)),
                   "after R3": (("R4",),)}
    base = bodies(compile("(RR,RR)").topology)[0]
    assert base.path == () and base.branches == (("R1", "R2"), ("R3", "R4"))


def test_table5_is_a_product_and_the_rest_follows_from_four(table5):
    """The 8 solutions are 2 motions of the wrist's last body x 2 wrists x 2 fingers RR:
    from one wrist-finger pair and its opposite in each class the other four follow."""
    s, poses, full = table5
    assert len(full) == 8
    comb = _combiner(s, poses)
    after_r2 = [b.name for b in comb.bodies].index("after R2")
    motions = [comb._item(sol, canonical(s, sol.x)).motions[after_r2] for sol in full.solutions]
    classes = []
    for i, m in enumerate(motions):
        for c in classes:
            if np.abs(motions[c[0]] - m).max() < 1e-8:
                c.append(i)
                break
        else:
            classes.append([i])
    assert sorted(len(c) for c in classes) == [4, 4]
    keys = {i: comb._item(sol, canonical(s, sol.x)).joints for i, sol in enumerate(full.solutions)}

    def opposite(i, j):
        return all(np.abs(keys[i][n] - keys[j][n]).max() > 1e-6 for n in ("R1", "R3"))
    seeds = []
    for c in classes:
        a = c[0]
        b = next(j for j in c[1:] if opposite(a, j))
        seeds += [full.solutions[a], full.solutions[b]]
    for n, sol in enumerate(seeds):
        sol.first_start = n
    new = comb.closure(seeds, [canonical(s, x.x) for x in seeds])
    assert len(new) == 4
    for sol in new:
        assert sol.hits == 0 and sol.combined and sol.residual <= 1e-10
        assert sol.jacobian_condition < 1e12
        assert helpers.reaches(s, poses, sol)
        assert _in(full.solutions, s, sol) and not _in(seeds, s, sol)


@pytest.mark.parametrize("seed", [3, 5, 8])
def test_two_separate_dyads_give_four_from_two(seed):
    """(RR,RR) from the base: two RR dyads through 3 poses, each with 2 solutions
    (Bennett linkages): 4 mechanisms, and two that share no dyad give the other two."""
    s = compile("(RR,RR)")
    _, poses = feasible_task(s, seed=seed)
    full = everything(s, poses, seed)
    assert len(full) == 4
    a = full.solutions[0]
    comb = _combiner(s, poses)
    ka = comb._item(a, canonical(s, a.x)).joints
    b = next(x for x in full.solutions[1:]
             if all(np.abs(comb._item(x, canonical(s, x.x)).joints[n] - ka[n]).max() > 1e-6 for n in ("R1", "R3")))
    a.first_start, b.first_start = 0, 1
    new = comb.closure([a, b], [canonical(s, a.x), canonical(s, b.x)])
    assert len(new) == 2
    for sol in new:
        assert helpers.reaches(s, poses, sol) and _in(full.solutions, s, sol)
        assert {src.first_start for _, src in sol.combined} == {0, 1}


def test_what_only_looks_alike_is_refused(table5):
    """With a tolerance that takes every body's motion for every other's, every way of
    putting parts together is tried: only the 8 true solutions come out, each verified."""
    s, poses, full = table5
    few = full.solutions[:3]
    comb = _combiner(s, poses)
    comb.tolerance = 1e9
    new = comb.closure(few, [canonical(s, x.x) for x in few])
    assert len(comb._checked) > len(new)      # tried and refused
    for sol in new:
        assert helpers.reaches(s, poses, sol) and _in(full.solutions, s, sol)


def test_a_run_with_combinations_is_the_same_on_one_process_and_two():
    t = builtin_task()
    s = compile(t.topology)
    # the combinations alone (a root's parts solved again would give most of them first)
    one = solve(s, t.poses, starts=9, jobs=1, seed=1, partners=False)
    two = solve(s, t.poses, starts=9, jobs=2, seed=1, partners=False)
    assert any(sol.combined for sol in one.solutions)
    assert [(x.first_start, x.hits) for x in one.solutions] == \
        [(x.first_start, x.hits) for x in two.solutions]
    assert np.array_equal(np.array([x.x for x in one.solutions]),
                          np.array([x.x for x in two.solutions]))
    assert sum(x.hits for x in one.solutions) == one.converged
    without = solve(s, t.poses, starts=9, jobs=1, seed=1, combine=False, partners=False)
    assert len(without) < len(one)
    assert all(_in(one.solutions, s, x) for x in without.solutions)
    for sol in one.solutions:
        assert helpers.reaches(s, t.poses, sol)


def test_the_cli_says_what_a_combination_is_made_of(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main(["solve", "--starts", "9", "--seed", "1", "--jobs", "1", "--no-partners", "-o",
                 str(out)]) == 0
    text = capsys.readouterr().out
    data = json.loads(out.read_text())
    made = [(n, sol["combined"]) for n, sol in enumerate(data["solutions"], start=1)
            if "combined" in sol]
    assert made
    for n, parts in made:
        assert data["solutions"][n - 1]["hits"] == 0
        assert sorted(j for p in parts for j in p["joints"]) == ["R1", "R2", "R3", "R4", "R5", "R6"]
        assert all(1 <= p["solution"] <= len(data["solutions"]) and p["solution"] != n
                   for p in parts)
        line = next(ln for ln in text.splitlines() if ln.startswith(f"solution {n}:"))
        assert "made of solution" in line and "'s R" in line
    assert main(["solve", "--starts", "9", "--seed", "1", "--jobs", "1", "--no-combine",
                 "--no-partners", "-o", str(out)]) == 0
    assert not any("combined" in sol for sol in json.loads(out.read_text())["solutions"])


def test_what_a_run_shows_as_it_goes_is_what_it_returns():
    """The combinations made as results arrive (progress, checkpoints, --until-distinct)
    and those made afresh at the end are the same set; a start that reaches a
    combination does not count it twice."""
    t = builtin_task()
    s = compile(t.topology)
    seen = []
    out = solve(s, t.poses, starts=40, jobs=1, seed=2,
                progress=lambda col: seen.append(len(col.found)))
    assert len(out) == 8 and seen[-1] == 8
    assert seen == sorted(seen)
    keys = [canonical(s, x.x) for x in out.solutions]
    assert all(not same_mechanism(a, b, 10.0) for i, a in enumerate(keys) for b in keys[i + 1:])
    assert sum(x.hits for x in out.solutions) == out.converged


def _assert_references_hold(solutions, key):
    """Each combination names the solutions whose joints it took, and each part's other
    root the solution whose part it solved again (the same joints, or all the others,
    by their screws)."""
    def joints(sol):        # each joint's numbers: lines and values
        return {j["name"]: np.concatenate([np.ravel(sc[k]) for sc in j["screws"]
                                           for k in ("s", "s0", "values") if k in sc])
                for j in sol["joints"]}
    made = [sol for sol in solutions if key in sol]
    for sol in made:
        for part in sol["combined"] if key == "combined" else [sol["partner"]]:
            src = joints(solutions[part["solution"] - 1])
            same = part["joints"] if key == "combined" else \
                [j for j in joints(sol) if j not in part["joints"]]
            assert all(np.abs(src[j] - joints(sol)[j]).max() < 1e-9 for j in same)
    return made


@pytest.mark.parametrize("key, extra", [("combined", ["--no-partners"]), ("partner", [])])
def test_rank_keeps_the_numbers_a_combination_names(key, extra, tmp_path, capsys):
    """`treesynth rank` reorders a file: its references still hold."""
    path = tmp_path / "s.json"
    assert main(["solve", "--starts", "9", "--seed", "1", "--jobs", "1", "-o", str(path),
                 *extra]) == 0
    before = json.loads(path.read_text())["solutions"]
    assert main(["rank", str(path), "--by", "clearance", "--in-place"]) == 0
    after = json.loads(path.read_text())["solutions"]
    capsys.readouterr()
    made = _assert_references_hold(after, key)
    assert made and len(made) == sum(key in sol for sol in before)


@pytest.mark.parametrize("sort", ["travel", "singularity", "clearance"])
@pytest.mark.parametrize("key, extra", [("combined", ["--no-partners"]), ("partner", [])])
def test_solve_sort_keeps_the_numbers_a_combination_names(sort, key, extra, tmp_path, capsys):
    """`treesynth solve --sort` writes its file in the new order: each reference holds
    there, and the file names the same solutions as the text."""
    path = tmp_path / "s.json"
    assert main(["solve", "--starts", "9", "--seed", "1", "--jobs", "1", "-o", str(path),
                 "--sort", sort, *extra]) == 0
    text = capsys.readouterr().out
    solutions = json.loads(path.read_text())["solutions"]
    made = _assert_references_hold(solutions, key)
    assert made
    for n, sol in enumerate(solutions, start=1):
        line = next(ln for ln in text.splitlines() if ln.startswith(f"solution {n}:"))
        if key == "combined" and key in sol:
            assert [int(w) for w in re.findall(r"solution (\d+)'s", line)] == \
                [p["solution"] for p in sol["combined"]]
        elif key == "partner" and key in sol:
            assert f"solution {sol['partner']['solution']} with its" in line
