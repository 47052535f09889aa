import re

import numpy as np
import pytest

from treesynth_cas import compile
from treesynth_cas.solver import prepare
from treesynth_cas.solver.problem import Problem
from treesynth_cas.solver.starts import initial_point, task_scale
from treesynth_cas.solver.verify import verified
from treesynth_cas.solver.staged import Stages, staged
from treesynth_cas.task import builtin_task, feasible_task


@pytest.mark.parametrize("topology, m", [("RR-(RR,R,R)", None), ("E-(R,S)", 3), ("C-(T,H)", 3),
                                         ("3R-(4R,4R,5R,5R,5R)", None)])
def test_positions_of_unknowns_and_rows_follow_their_names(topology, m):
    L = compile(topology, m).layout

    def position(name):
        g = re.search(r"\.(?:k|q)(\d+)", name)
        return int(g.group(1)) if g else 0

    assert L.x_position == [position(n) for n in L.x_names]
    assert L.r_position == [position(n) for n in L.r_names]


@pytest.mark.parametrize("topology, m", [("3R-(4R,4R,5R,5R,5R)", None), ("RR-(RR,R,R)", None)])
def test_every_stage_below_m_is_underdetermined(topology, m):
    s = compile(topology, m)
    st = Stages(s, np.zeros(s.layout.n_task))
    for k in range(2, s.m):
        rows, cols = st.active(k)
        assert len(rows) < len(cols)
    rows, cols = st.active(s.m)
    assert len(rows) == len(cols) == s.layout.n_x


@pytest.fixture(scope="module")
def two_fingers():
    """3R-(4R,5R) at 9 positions, a feasible task, its generating mechanism, the stages."""
    c, _ = prepare(compile("3R-(4R,5R)", 9), "staged")
    x, poses = feasible_task(c, seed=2)
    task = c.task_vector(poses)
    return c, x, task, Stages(c, task)


def test_a_stage_reaches_its_positions_and_keeps_the_earlier_ones(two_fingers):
    c, _, task, st = two_fingers
    x = initial_point(c, 0, 0, 0.3)
    rng = np.random.default_rng(0)
    for k in range(2, 6):
        y, _ = st.fit(x, k, rng)
        z = st.track(y, k)
        assert z is not None, k
        r = np.asarray(c.residual(z, task)).ravel()
        assert np.abs(r[np.asarray(c.layout.r_position) <= k]).max() < 1e-9
        assert np.abs(r[np.asarray(c.layout.r_position) == k + 1]).max() > 1e-6
        x = z


def test_a_walk_stays_on_the_solution_set_and_goes_the_distance(two_fingers):
    c, x, task, st = two_fingers
    rows, cols = st.active(5)
    a = st.walk(x, 5, np.random.default_rng(0), length=2.0)
    b = st.walk(x, 5, np.random.default_rng(1), length=2.0)
    r = np.asarray(c.residual(a, task)).ravel()
    assert np.abs(r[rows]).max() < 1e-10
    assert np.abs(r[np.asarray(c.layout.r_position) == 6]).max() > 1e-6  # left position 6
    # unknowns of positions 6..9 stay put; the walk is about as long as asked, and its
    # direction is random
    assert np.array_equal(np.delete(a, cols), np.delete(x, cols))
    assert 1.0 < np.linalg.norm(a - x) <= 2.0 + 1e-9
    assert np.linalg.norm(a - b) > 0.5


# the staged multistart on Table 5 end to end: tests/test_cli.py::test_solve_with_the_staged_method


@pytest.fixture(scope="module")
def table5_start():
    """One staged start on the Table 5 task: (system, task, x0, roots, its report)."""
    t = builtin_task()
    s, _ = prepare(compile(t.topology), "staged")
    task = s.task_vector(t.poses)
    problem = Problem(s, task)
    x0 = initial_point(s, 0, 3, 0.25 * task_scale(t.poses))
    found = staged(problem, x0)
    return s, task, x0, found, dict(problem.memo("stages", None).last_run)


def test_staged_start_reports_how_far_it_went(table5_start):
    s, task, _, found, last_run = table5_start
    assert last_run["positions_reached"] == s.m
    # roots to the local tolerance, which Newton polishes to a verified solution
    assert found and all(np.abs(r).max() < 1e-8 for _, r in found)
    assert all(verified(Problem(s, task), x, r) is not None for x, r in found)
    assert last_run["roots"] == len(found)


def test_a_staged_start_does_not_depend_on_the_clock(table5_start, monkeypatch):
    """(seed, start) alone fixes a start's roots: the same start with a clock that jumps
    an hour at every reading (a very slow or busy machine) gives the same roots, bit for bit."""
    import time as _time
    s, task, x0, first, _ = table5_start
    real, hours = _time.perf_counter, iter(range(1, 10 ** 9))
    monkeypatch.setattr(_time, "perf_counter", lambda: real() + 3600.0 * next(hours))
    again = staged(Problem(s, task), x0)
    assert len(first) == len(again) >= 1
    for (x, r), (y, q) in zip(first, again):
        assert np.array_equal(x, y) and np.array_equal(r, q)


def test_the_last_stage_sweep_brackets_solutions_of_table_5():
    t = builtin_task()
    s, _ = prepare(compile(t.topology), "staged")
    task = s.task_vector(t.poses)
    st = Stages(s, task)
    rng = np.random.default_rng(0)
    solved = tracked = 0
    for start in range(6):          # a start's curves need not all reach a root: a few
        if solved:
            break
        y, _ = st.fit(initial_point(s, 0, start, 0.25 * task_scale(t.poses)), 2, rng)
        x = st.track(y, 2)
        if x is None:
            continue
        for omit in st.rotation_rows()[:3]:
            assert omit in st.active(s.m)[0] and omit not in st.active(s.m, omit)[0]
            y, _ = st.fit(x, s.m, rng)
            z = st.track(y, s.m, omit=omit)
            if z is None:
                continue
            tracked += 1
            r = np.asarray(s.residual(z, task)).ravel()
            assert np.abs(np.delete(r, omit)).max() < 1e-9 and abs(r[omit]) > 1e-8
            for direction in (1, -1):
                brackets, (smallest, _) = st.sweep(z, omit, direction)
                assert smallest <= abs(r[omit])
                solved += sum(np.abs(st.newton(w)[1]).max() < 1e-12 for w in brackets)
    assert tracked and solved >= 1

