"""A root's parts solved again with the rest held (treesynth_cas/solver/partners.py)."""

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from treesynth_cas import compile, solve
from treesynth_cas.cli import main
from treesynth_cas.counts import tree_counts
from treesynth_cas.solver.partners import PartSolver, conditions, parts
from treesynth_cas.solver.problem import Problem, prepare
from treesynth_cas.solver.starts import BOX_FRACTION, task_scale
from treesynth_cas.solver.worker import StartRunner
from treesynth_cas.task import builtin_task, feasible_task
from treesynth_cas.topology import parse

_spec = importlib.util.spec_from_file_location("helpers", Path(__file__).with_name("helpers.py"))
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)
needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")


def _chain_m(part, t) -> int:
    """The m a part's joints take as a serial chain of their own (Eq. 42, by the rank
    engine): the second derivation of whether a part is exactly determined."""
    types = "".join(j.type for j in t.joints if j.name in part)
    return tree_counts(parse(types)).m


@pytest.mark.parametrize("topology", ["RR-(RR,R,R)", "R-(RR,RR,R)", "RR-(RR,RR)",
                                      "3R-(3R,3R,3R)"])
def test_a_part_is_tried_where_its_own_chain_takes_the_trees_m(topology):
    """The parts tried are the chains of at least two joints, exactly determined once the
    rest is held: as many conditions as unknowns, which for a serial part (a finger,
    or the wrist below fingers that fix its last body) is its chain's own m (Eq. 42)
    being the tree's.  The RR dyads of Table 5's tree at 3 positions are; an RR at 5
    positions (RR-(RR,RR)) and a 3R at 9 (3R-(3R,3R,3R)) are overdetermined."""
    s, _ = prepare(compile(topology), "oriented")
    tried = {p for p, _ in parts(s)}
    chains = [tuple(j.name for j in e.joints) for e in s.topology.edges if len(e.joints) >= 2]
    for chain in chains:
        exact = _chain_m(chain, s.topology) == s.m
        n = sum(len(s.layout.columns(j)) for j in chain)
        below = None if chain in [tuple(j.name for j in e.joints) for e in s.topology.edges
                                  if e.tail != s.topology.root] else \
            {j.name for j in s.topology.joints if j.name not in chain}
        assert (conditions(s, chain, below) == n) == exact, chain
        assert (chain in tried) == exact, chain
    assert all(m.sum() <= s.layout.n_x // 2 for _, m in parts(s))


@needs_cc
def test_the_loop_on_a_part_holds_the_rest_and_is_the_loop_when_all_is_free():
    """c/lm.c on a mask of the unknowns moves those alone, bit for bit; with every
    unknown free it takes the same steps as the loop itself."""
    t = builtin_task()
    s, _ = prepare(compile(t.topology), "oriented")
    task = s.task_vector(t.poses)
    P = Problem(s, task)
    x0 = np.random.default_rng(4).normal(size=s.layout.n_x)
    (slot, mask), _ = parts(s)
    status, x, info = P.clm(task, x0, 60, 1e-9, None, 0.0, mask)
    assert info[0] > 0 and np.array_equal(x[mask == 0], x0[mask == 0])
    assert not np.array_equal(x[mask > 0], x0[mask > 0])
    whole = P.clm(task, x0, 60, 1e-9)
    every = P.clm(task, x0, 60, 1e-9, None, 0.0, np.ones(s.layout.n_x))
    assert whole[0] == every[0] and np.array_equal(whole[1], every[1])
    np.testing.assert_array_equal(whole[2], every[2])


@needs_cc
def test_a_finger_solved_again_is_its_bennett_partner():
    """Perez & McCarthy (2003): an RR dyad through 3 poses has two solutions whose four
    axes form a Bennett linkage.  Held at a Table 5 root, the finger R3 R4 (whose base,
    the wrist's last body, is held) solved again gives the other one: in the reference
    position the loop R3-R4-R4'-R3' has equal opposite lengths and twists."""
    t = builtin_task()
    s, _ = prepare(compile(t.topology), "oriented")
    task, scale = s.task_vector(t.poses), BOX_FRACTION * task_scale(t.poses)
    runner = StartRunner(s, task, "oriented", 0, scale, partners=False)
    i, sols = next(r for r in (runner(i) for i in range(30)) if r[1])
    x, _, _, key = sols[0]
    found = PartSolver(runner.problem, 0, scale)(x, key)
    finger = [y for names, y, _ in found if names == ("R3", "R4")]
    assert finger, "no other root of the finger in PART_TRIES tries"
    y = finger[0]
    L = s.layout

    def line(v, joint):
        at = {name: (start, size) for name, start, size in L.block(joint).structural}
        return [v[at[k][0]:at[k][0] + 3] for k in ("s", "s0")]
    helpers.assert_bennett(line(x, "R3"), line(x, "R4"), line(y, "R3"), line(y, "R4"),
                           ratio=False)
    # the rest of the mechanism is the root's, bit for bit
    held = np.ones(L.n_x, dtype=bool)
    held[L.columns("R3") + L.columns("R4")] = False
    assert np.array_equal(x[held], y[held])


@pytest.mark.parametrize("seed", [3, 4])
def test_a_parts_root_counts_no_hit_and_says_where_it_came_from(seed, tmp_path):
    """A part's other root is a solution of the start that found its root (the same
    wherever the start runs), with hits 0 until a start reaches it itself; the file
    names the solution and joints it came from.  --no-partners finds none."""
    t = builtin_task()
    s = compile(t.topology)
    out = solve(s, t, starts=8, jobs=1, seed=seed)
    assert sum(x.hits for x in out.solutions) == out.converged
    from_parts = [x for x in out.solutions if out.partner_of(x)]
    assert from_parts and all(x.hits == 0 for x in from_parts)
    data = out.to_dict()
    for sol, entry in zip(out.solutions, data["solutions"]):
        if out.partner_of(sol):
            names, n = out.partner_of(sol)
            assert entry["partner"] == {"joints": list(names), "solution": n}
            src = out.solutions[n - 1]
            same = [j for j in s.layout.blocks if j.joint not in names]
            for b in same:
                for _, start, size in b.structural:
                    np.testing.assert_allclose(sol.x[start:start + size],
                                               src.x[start:start + size], atol=1e-9)
    two = solve(s, t, starts=8, jobs=2, seed=seed)
    key = lambda o: sorted((round(x.offset(s), 6), x.hits, bool(o.partner_of(x)))
                           for x in o.solutions)
    assert key(out) == key(two)
    plain = solve(s, t, starts=8, jobs=1, seed=seed, partners=False)
    assert not any(x.partner for x in plain.solutions)
    path = tmp_path / "s.json"
    assert main(["solve", "--starts", "8", "--seed", str(seed), "--jobs", "1", "-o",
                 str(path)]) == 0
    assert any("partner" in sol for sol in json.loads(path.read_text())["solutions"])
    assert main(["solve", "--starts", "8", "--seed", str(seed), "--jobs", "1", "--no-partners",
                 "-o", str(path)]) == 0
    assert not any("partner" in sol for sol in json.loads(path.read_text())["solutions"])


def test_the_cli_says_which_part_was_solved_again(capsys):
    assert main(["solve", "--starts", "6", "--seed", "3", "--jobs", "1"]) == 0
    text = capsys.readouterr().out
    assert "solved again (the rest held)" in text


def test_parts_are_not_tried_on_a_tree_with_design_constraints():
    from treesynth_cas.solver.partners import applicable
    s, _ = prepare(compile("RR-(RR,R,R)", 3, constraints=["parallel R3 R4"]), "oriented")
    x, poses = feasible_task(s, seed=2)
    assert not applicable(Problem(s, s.task_vector(poses)), "oriented")
    s, _ = prepare(compile("RR-(RR,R,R)"), "oriented")
    assert applicable(Problem(s, s.task_vector(poses)), "oriented")
    assert not applicable(Problem(s, s.task_vector(poses)), "staged")


@needs_cc
def test_a_start_gives_the_same_whatever_the_process_met_before():
    """A process keeps what a mechanism's parts gave (their draws depend on the seed and
    the mechanism, not the start): a start that reaches a root met before gives the same
    solutions as the same start in a fresh process, to rounding."""
    t = builtin_task()
    s, _ = prepare(compile(t.topology), "oriented")
    task, scale = s.task_vector(t.poses), BOX_FRACTION * task_scale(t.poses)
    busy = StartRunner(s, task, "oriented", 5, scale)
    results = [busy(i) for i in range(12)]
    assert len(busy._partner_memo) < sum(len(r) for _, r in results)   # roots met again
    for i, got in results[6:]:
        _, fresh = StartRunner(s, task, "oriented", 5, scale)(i)
        assert len(got) == len(fresh)
        for a, b in zip(got, fresh):
            np.testing.assert_allclose(a[0], b[0], atol=1e-9)
            assert (len(a) == 5) == (len(b) == 5)
