import subprocess
import sys

import numpy as np
import pytest

from treesynth_cas import compile
from treesynth_cas.solver.starts import initial_point
from treesynth_cas.solver.sparse import column_sumsq, damped_solver, matvec, min_norm_solver, plugin
from treesynth_cas.task import feasible_task


@pytest.fixture(scope="module")
def jacobian():
    s = compile("3R-(4R,5R)", 9)
    x, poses = feasible_task(s, seed=3)
    r, J = s.jacobian(initial_point(s, 0, 1, 0.3), s.task_vector(poses))
    return s, np.asarray(r).ravel(), J


def test_plugin_is_mumps_in_the_casadi_wheel():
    assert plugin() == "mumps"


@pytest.mark.parametrize("k", [2, 5, 9])
def test_min_norm_solution_of_the_first_k_positions(jacobian, k):
    s, r, J = jacobian
    rows = np.flatnonzero(np.asarray(s.layout.r_position) <= k)
    cols = np.flatnonzero(np.asarray(s.layout.x_position) <= k)
    A = np.asarray(J.full())[np.ix_(rows, cols)]
    assert A.shape[0] <= A.shape[1]
    dx = np.asarray(min_norm_solver(J.sparsity(), rows, cols)(J, r)).ravel()
    ref = np.linalg.lstsq(A, -r[rows], rcond=None)[0]     # minimum norm for a wide A
    assert np.allclose(dx, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())


def test_damped_step_solves_the_levenberg_marquardt_equations(jacobian):
    _, r, J = jacobian
    A = np.asarray(J.full())
    d = 0.1 + np.random.default_rng(0).uniform(size=A.shape[1])
    dx = np.asarray(damped_solver(J.sparsity())(J, r, d)).ravel()
    ref = np.linalg.solve(A.T @ A + np.diag(d), -A.T @ r)
    assert np.allclose(dx, ref, rtol=1e-7, atol=1e-10)
    assert np.allclose(column_sumsq(J), (A * A).sum(axis=0))
    assert np.allclose(matvec(J, dx), A @ dx)


def test_nothing_reaches_standard_output_when_the_solvers_are_freed():
    code = ("from treesynth_cas.solver.sparse import min_norm_solver\n"
            "import casadi as ca, numpy as np\n"
            "J = ca.DM(np.eye(3)[:2]); f = min_norm_solver(J.sparsity(), [0, 1], [0, 1, 2])\n"
            "print(float(f(J, ca.DM([1, 2]))[0]))\n"
            "del f\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["-1.0"]
