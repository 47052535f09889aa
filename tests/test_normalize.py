"""Gauges removed: trees whose unknowns carry freedoms that move no end-effector compile,
at their own m, to square systems whose roots are isolated; no point that misses an
exactly solvable task is ever a solution."""

import importlib.util
import itertools
from pathlib import Path

import numpy as np
import pytest

from treesynth_cas import compile, solve
from treesynth_cas.counts import tree_counts
from treesynth_cas.equations import _layout, gauge_of
from treesynth_cas.task import feasible_task
from treesynth_cas.solver.identity import canonical, normal_form
from treesynth_cas.topology import parse

_spec = importlib.util.spec_from_file_location("helpers", Path(__file__).with_name("helpers.py"))
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)

# (topology, what its gauge is): each found by the rank scan below
GAUGED = [("PP", "only the plane of the two slides is structural"),
          ("P-(PP,PP)", "a prismatic run across a branching"),
          ("TS", "the Hooke joint's frame: the spherical joint after it absorbs it"),
          ("ST", "the same, the other way round"),
          ("CE", "the cylindrical axis slides across the planar joint's plane"),
          ("EE", "a slide along the line both planes share, in the joint values at every "
                 "position: one row a position"),
          ("SS", "the link between the centres turns about their line, at every position"),
          ("ES", "a turn about the plane's normal through the centre, at every position"),
          ("SE", "the same, the other way round")]


def _gauge_by_rank(topology: str):
    """(m, gauge) from the layout and the rank-derived counts: unknowns minus
    constraints minus ns + (m - 1) nj; None if m is not an integer."""
    t = parse(topology)
    c = tree_counts(t)
    if not (c.m.is_finite and c.m.is_integer and c.m >= 2):
        return None
    m = int(c.m)
    return m, gauge_of(_layout(t, m), c)[0]


def test_the_rank_scan_finds_the_gauged_two_joint_chains():
    """Every pair of joint types: those with a gauge at their m are the ones listed
    here or in REMAINING (known: a gauge in the joint values, or an E joint's)."""
    gauged = set()
    for a, b in itertools.product("RPHCTES", repeat=2):
        got = _gauge_by_rank(a + b)
        if got and got[1] > 0:
            gauged.add(a + b)
    assert {"PP", "TS", "ST", "SS"} <= gauged
    assert not gauged & {a + b for a in "RHC" for b in "RHC"}       # lines alone: none
    # compiled, every one of them is square (SS, ES, SE, whose gauge is a circle in the
    # joint values, by a row on the spherical joint's rotation quaternion: docs/equations.md)
    wide = {t for t in gauged if not compile(t).square}
    assert not wide, sorted(wide)


@pytest.mark.parametrize("topology,why", GAUGED)
def test_a_gauge_is_removed(topology, why):
    m, gauge = _gauge_by_rank(topology)
    assert gauge > 0, why
    s = compile(topology)
    assert s.m == m and s.square and s.gauge == 0
    assert sum(name.startswith("gauge") for name in s.layout.r_names) == gauge   # one row each
    # a random mechanism, written on the normalization, reaches its own task and is an
    # isolated root: the rows are met by every gauge orbit tried, and they are independent
    x, poses = feasible_task(s, seed=7)
    r, J = s.jacobian(x, s.task_vector(poses))
    assert np.max(np.abs(np.asarray(r))) < 1e-10
    assert np.linalg.cond(np.asarray(J.full())) < 1e10


@pytest.mark.parametrize("topology", ["PP", "P-(PP,PP)", "TS", "CE", "EE", "SS", "ES", "SE"])
def test_gauged_trees_solve_from_random_tasks(topology):
    """Square, every solution verified and isolated, and each reaches the task by the
    forward kinematics (an independent evaluation of the poses)."""
    s = compile(topology)
    for seed in (1, 2):
        x, poses = feasible_task(s, seed=seed)
        out = solve(s, poses, starts=48, jobs=1, seed=seed)
        assert len(out) >= 1 and not out.approximate
        for sol in out.solutions:
            assert sol.residual <= 1e-10 and sol.jacobian_condition < 1e12
            Q = np.asarray(s.fk(sol.x))
            for i, ee in enumerate(s.layout.end_effectors):
                P1 = poses[ee][0]
                for k in range(1, s.m):
                    from treesynth_cas import dualquat as dq
                    reached = np.array(dq.dqmul(Q[:, i * (s.m - 1) + k - 1], P1))
                    target = poses[ee][k]
                    assert min(np.abs(reached - target).max(),
                               np.abs(reached + target).max()) < 1e-8


@pytest.mark.parametrize("topology", ["SS", "ES", "SE"])
def test_a_turn_in_the_joint_values_leaves_one_root_per_mechanism(topology):
    """SS, ES, SE: the body between the two joints turns freely (a circle in the joint values
    at every position), removed by one row a position on the spherical joint's rotation.
    Each solution reaches every pose by plain 4x4 matrices of its primitive screws; the
    generating mechanism is among them; no mechanism is listed twice (its centres and
    normal differ from every other's)."""
    s = compile(topology)
    assert s.square and s.gauge == 0
    x, poses = feasible_task(s, seed=4)
    out = solve(s, poses, starts=48, jobs=1, seed=4)
    assert out.solutions and not out.approximate
    target = {ee: [helpers.dq_matrix(P) for P in np.asarray(ps)] for ee, ps in poses.items()}
    ee = s.layout.end_effectors[0]
    for sol in out.solutions:
        joints = s.mechanism(sol.x)
        for k in range(1, s.m):
            M = np.eye(4)
            for j in joints:
                for sc in j["screws"]:
                    M = M @ helpers.primitive_matrix(sc, sc["values"][k - 1])
            np.testing.assert_allclose(M, target[ee][k] @ np.linalg.inv(target[ee][0]),
                                       atol=1e-9)
    key = canonical(s, normal_form(s, x))
    assert min(np.abs(canonical(s, sol.x) - key).max() for sol in out.solutions) < 1e-9
    ns = s.layout.n_structural
    u = [normal_form(s, sol.x)[:ns] for sol in out.solutions]
    assert all(np.abs(a - b).max() > 1e-6 for i, a in enumerate(u) for b in u[i + 1:])


@pytest.mark.parametrize("topology,square", [("SE-(RR,RR)", True), ("SS-(C,RR)", True),
                                             ("SS-(R,T)", False)])
def test_a_turn_in_a_tree_is_removed_only_where_it_isolates_the_roots(topology, square):
    """In a tree the same rows make SE-(RR,RR) and SS-(C,RR) square with isolated roots;
    SS-(R,T)'s design rows are dependent at its m = 5 (56 rows of rank 54 at a random
    feasible point; `analyze` calls it degenerate there), so the rows would make a square
    system whose roots are never isolated: it stays wide."""
    s = compile(topology)
    assert s.square == square
    x, poses = feasible_task(s, seed=3)
    r, J = s.jacobian(x, s.task_vector(poses))
    assert np.max(np.abs(np.asarray(r))) < 1e-10
    if square:
        assert s.gauge == 0 and np.linalg.cond(np.asarray(J.full())) < 1e8
    else:
        assert s.gauge == s.m - 1


@pytest.mark.parametrize("topology", ["TS", "ST", "P-(PP,PP)", "CE"])
def test_a_task_is_made_for_every_seed(topology):
    """`treesynth task TS` failed on 4 seeds of 30 (the walk along the Hooke joint's frame
    to its gauge rows was lost on every draw): the mechanism is now put on the gauge rows
    before its poses are taken, and every seed gives a task its mechanism reaches."""
    s = compile(topology)
    for seed in range(1, 31):
        x, poses = feasible_task(s, seed=seed)
        assert np.max(np.abs(np.asarray(s.residual(x, s.task_vector(poses))))) < 1e-10


def test_no_point_off_an_exact_task_is_a_solution():
    """A wide system at its own m (a gauge left: SS compiled without its rows keeps the
    turn in its joint values) is solved exactly or not at all: never a least-squares point
    called a solution."""
    from treesynth_cas.equations import compile as compile_equations
    s = compile_equations("SS", normalization=[])
    assert s.exact and not s.square
    _, poses = feasible_task(s, seed=1)
    out = solve(s, poses, starts=24, jobs=1, seed=1)
    assert not out.approximate
    assert all(sol.residual <= 1e-10 for sol in out.solutions)
