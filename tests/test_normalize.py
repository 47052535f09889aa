"""Gauges removed: trees whose unknowns carry freedoms that move no end-effector compile,
at their own m, to square systems whose roots are isolated; no point that misses an
exactly solvable task is ever a solution."""

import itertools

import numpy as np
import pytest

from treesynth_cas import compile, solve
from treesynth_cas.counts import tree_counts
from treesynth_cas.equations import _layout, gauge_of
from treesynth_cas.task import feasible_task
from treesynth_cas.topology import parse

# (topology, what its gauge is): each found by the rank scan below
GAUGED = [("PP", "only the plane of the two slides is structural"),
          ("P-(PP,PP)", "a prismatic run across a branching"),
          ("TS", "the Hooke joint's frame: the spherical joint after it absorbs it"),
          ("ST", "the same, the other way round"),
          ("CE", "the cylindrical axis slides across the planar joint's plane"),
          ("EE", "a slide along the line both planes share, in the joint values at every "
                 "position: one row a position")]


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
    # compiled, every one of them is square but the three whose gauge is a circle in the
    # joint values (docs/equations.md): no row removes those alone
    wide = {t for t in gauged if not compile(t).square}
    assert wide == {"SS", "ES", "SE"}, sorted(gauged)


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


@pytest.mark.parametrize("topology", ["PP", "P-(PP,PP)", "TS", "CE", "EE"])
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
    """A wide system at its own m (a gauge left: SS keeps one in its joint values) is
    solved exactly or not at all: never a least-squares point called a solution."""
    s = compile("SS")
    assert s.exact and not s.square
    _, poses = feasible_task(s, seed=1)
    out = solve(s, poses, starts=24, jobs=1, seed=1)
    assert not out.approximate
    assert all(sol.residual <= 1e-10 for sol in out.solutions)
