"""The generated library called through ctypes: the same numbers as CasADi's own call."""

import shutil

import numpy as np
import pytest

from treesynth_cas import compile
from treesynth_cas.solver import prepare
from treesynth_cas.solver.lm import levenberg_marquardt
from treesynth_cas.solver.problem import Problem
from treesynth_cas.solver.native import NativeSystem
from treesynth_cas.solver.starts import initial_point
from treesynth_cas.task import feasible_task, random_unit_dq

needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")


@needs_cc
@pytest.mark.parametrize("topology", ["RR-(RR,R,R)", "CS", "CH", "RE"])
def test_native_residual_and_jacobian_are_casadis(topology):
    s, _ = prepare(compile(topology), "lm")
    x, poses = feasible_task(s, seed=3)
    task = s.task_vector(poses)
    native = NativeSystem(s, task)
    y = x + np.random.default_rng(0).normal(scale=0.1, size=len(x))
    r_ref, J_ref = s.jacobian(y, task)
    r, J = native.rj(y)
    np.testing.assert_allclose(r, np.asarray(r_ref).ravel(), rtol=0, atol=1e-13)
    np.testing.assert_allclose(J, np.asarray(J_ref.full()), rtol=0, atol=1e-13)
    np.testing.assert_allclose(native.r(y), r, rtol=0, atol=0)
    r2, _ = native.rj(y + 1)               # fresh arrays: an earlier result is not overwritten
    assert not np.allclose(r2, r)


@needs_cc
def test_the_c_loop_and_its_numpy_twin_reach_the_same_root():
    """c/lm.c and the numpy loop are one algorithm (geodesic acceleration included):
    from the same start they end at the same root of a random feasible task."""
    s, _ = prepare(compile("RR-(R,R)"), "lm")
    x, poses = feasible_task(s, seed=5)
    task = s.task_vector(poses)
    c_loop = Problem(s, task)
    numpy_loop = Problem(s, task, c_loop=False)
    assert c_loop.clm is not None and numpy_loop.clm is None
    start = x + np.random.default_rng(1).normal(scale=0.05, size=len(x))
    xc, rc = levenberg_marquardt(c_loop, start.copy())
    xn, rn = levenberg_marquardt(numpy_loop, start.copy())
    assert np.abs(rc).max() < 1e-9 and np.abs(rn).max() < 1e-9
    np.testing.assert_allclose(xc, xn, atol=1e-6)


@needs_cc
def test_the_c_loop_stops_when_the_cost_no_longer_falls():
    """A task with more positions than m has no exact solution: the loop stalls at a
    least-squares minimum and says so (status 2) long before its iteration budget, at a
    point where the gradient J^T r vanishes against |J^T| |r|."""
    s, _ = prepare(compile("RR", 8), "lm")          # RR: m = 3 by rank
    assert not s.square
    rng = np.random.default_rng(2)
    poses = {ee: [random_unit_dq(rng, 1.0) for _ in range(8)] for ee in s.layout.end_effectors}
    task = s.task_vector(poses)
    solver = Problem(s, task)
    for start in range(3):
        status, x, info = solver.clm(task, initial_point(s, 0, start, 1.0), 5000, 1e-9)
        # stalled (50 steps without progress, or the damping ran away), not the budget
        assert status == 2 and info[0] < 5000
        r, J = solver.native.rj(x)
        assert np.abs(r).max() > 1e-3
        assert np.abs(J.T @ r).max() <= 1e-6 * np.abs(J).max() * np.abs(r).sum()


@needs_cc
def test_the_gradient_cosine_stops_both_loops_at_a_stationary_point():
    """MINPACK's gtol: at a least-squares minimum with r != 0 the cosine between r and
    every column of J vanishes; with gtol the C loop and its numpy twin stop there
    earlier than the stall rule, both, and where they stop the cosine is below gtol."""
    from treesynth_cas.solver.lm import gradient_cosine
    s, _ = prepare(compile("RR", 8), "lm")
    rng = np.random.default_rng(2)
    poses = {ee: [random_unit_dq(rng, 1.0) for _ in range(8)] for ee in s.layout.end_effectors}
    task = s.task_vector(poses)
    c_loop, numpy_loop = Problem(s, task), Problem(s, task, c_loop=False)
    start = initial_point(s, 0, 0, 1.0)
    _, _, plain = c_loop.clm(task, start, 5000, 1e-9)
    status, x, info = c_loop.clm(task, start, 5000, 1e-9, None, 1e-6)
    assert status == 2 and info[0] < plain[0]
    r, J = c_loop.native.rj(x)
    assert gradient_cosine(J, r) <= 1e-6 and np.abs(r).max() > 1e-3
    xn, rn = levenberg_marquardt(numpy_loop, start.copy(), gtol=1e-6)
    _, Jn = numpy_loop.rj(xn)
    assert gradient_cosine(Jn, rn) <= 1e-6
    np.testing.assert_allclose(float(rn @ rn), float(r @ r), rtol=1e-6)


@needs_cc
def test_a_solve_cut_into_calls_takes_the_same_steps(monkeypatch):
    """The C loop hands its state from call to call (so that Ctrl-C and deadlines are
    seen between calls): one iteration a call ends where one call ends, bit for bit."""
    import treesynth_cas.solver.native as native
    s, _ = prepare(compile("RR-(RR,R,R)"), "lm")
    x, poses = feasible_task(s, seed=4)
    task = s.task_vector(poses)
    solver = Problem(s, task)
    start = initial_point(s, 3, 0, 1.0)
    whole = solver.clm(task, start, 300, 1e-9)
    monkeypatch.setattr(native, "CALL_WORK", 1)
    pieces = solver.clm(task, start, 300, 1e-9)
    assert whole[0] == pieces[0] and whole[2][0] == pieces[2][0] > 5
    np.testing.assert_array_equal(whole[1], pieces[1])
