"""The minimum-norm step along the arrowhead (solver/arrowhead.py) against numpy's
least-squares solution of the same wide system, on trees with and without design
constraints, with a rank-deficient position block; rows that do not split are refused."""

import numpy as np
import pytest

from treesynth_cas import compile
from treesynth_cas.solver.arrowhead import ArrowheadSolver
from treesynth_cas.solver.starts import initial_point
from treesynth_cas.task import feasible_task

FINGER = ["perpendicular R2 R3", "parallel R3 R4 R5", "through R3 1.0 0 0",
          "through R4 1.4 0 0.1", "through R5 1.7 0 0.25"]


def _stage(s, k, seed=1):
    x, poses = feasible_task(s, seed=seed)
    r, J = s.jacobian(initial_point(s, 0, seed, 0.3), s.task_vector(poses))
    L = s.layout
    rows = np.flatnonzero(np.asarray(L.r_position) <= k)
    cols = np.flatnonzero(np.asarray(L.x_position) <= k)
    return np.asarray(r).ravel(), J, rows, cols


def _min_norm(A, b):
    return np.linalg.lstsq(A, b, rcond=None)[0]       # the minimum-norm solution, wide A


@pytest.mark.parametrize("topology, m, constraints, k", [
    ("3R-(4R,5R)", 9, None, 2), ("3R-(4R,5R)", 9, None, 6), ("3R-(4R,5R)", 9, None, 9),
    ("RR-(RR,R,R)", 3, None, 3), ("5R", None, FINGER, 7), ("SS", None, None, 7),
])
def test_the_step_is_the_minimum_norm_solution(topology, m, constraints, k):
    s = compile(topology, m, constraints=constraints) if constraints else compile(topology, m)
    r, J, rows, cols = _stage(s, k)
    L = s.layout
    solve = ArrowheadSolver.make(J.sparsity(), rows, cols, L.x_position, L.r_position)
    assert solve is not None
    A = np.asarray(J.full())[np.ix_(rows, cols)]
    ref = _min_norm(A, -r[rows])
    # the two agree to the conditioning of A (far from a root it reaches 1e8 here)
    tol = 1e-15 * np.linalg.cond(A) * 100
    for J_as in (J, np.array(J.nonzeros())):            # a DM, or its nonzeros
        dx = solve(J_as, r)
        assert np.abs(A @ dx + r[rows]).max() <= 1e-9 * max(1.0, np.abs(r).max())
        assert np.abs(dx - ref).max() <= tol * np.abs(ref).max()


def test_a_rank_deficient_position_block_gives_its_rows_to_the_structure():
    """Position 2's values enter its rows through a matrix of rank 1 less than its
    columns: the missing direction is met by the structural unknowns."""
    s = compile("3R-(4R,5R)", 9)
    r, J, rows, cols = _stage(s, 3)
    L = s.layout
    A = np.asarray(J.full())[np.ix_(rows, cols)]
    xk, rk = np.asarray(L.x_position)[cols], np.asarray(L.r_position)[rows]
    q2, r2 = np.flatnonzero(xk == 2), np.flatnonzero(rk == 2)
    A[np.ix_(r2, q2[1:2])] = A[np.ix_(r2, q2[:1])]      # two equal columns
    import casadi as ca
    Jd = np.asarray(J.full())
    Jd[np.ix_(rows, cols)] = A
    Jm = ca.DM(J.sparsity(), Jd[tuple(np.asarray(v) for v in J.sparsity().get_triplet())])
    solve = ArrowheadSolver.make(J.sparsity(), rows, cols, L.x_position, L.r_position)
    dx = solve(Jm, r)
    ref = _min_norm(A, -r[rows])
    assert np.abs(A @ dx + r[rows]).max() <= 1e-9 * np.abs(r).max()
    assert np.abs(dx - ref).max() <= 1e-7 * np.abs(ref).max()


def test_rows_that_read_two_positions_are_refused():
    s = compile("3R-(4R,5R)", 9)
    _, J, rows, cols = _stage(s, 4)
    L = s.layout
    r_position = np.array(L.r_position)
    r_position[rows[r_position[rows] == 3][:1]] = 2     # one row of position 3 called 2's
    assert ArrowheadSolver.make(J.sparsity(), rows, cols, L.x_position, r_position) is None


def test_the_step_falls_back_to_mumps_where_the_rows_do_not_split():
    from treesynth_cas.solver.arrowhead import MinNormStep
    s = compile("3R-(4R,5R)", 9)
    r, J, rows, cols = _stage(s, 4)
    L = s.layout
    r_position = np.array(L.r_position)
    r_position[rows[r_position[rows] == 3][:1]] = 2
    step = MinNormStep(J.sparsity(), rows, cols, L.x_position, r_position)
    assert step.arrow is None and not step.nonzeros
    A = np.asarray(J.full())[np.ix_(rows, cols)]
    ref = _min_norm(A, -r[rows])
    for J_as in (J, np.array(J.nonzeros())):
        assert np.abs(step(J_as, r) - ref).max() <= 1e-8 * np.abs(ref).max()


@pytest.mark.parametrize("topology, m, k", [("3R-(4R,5R)", 9, 5), ("RR-(RR,R,R)", 3, 3)])
def test_the_qr_and_the_svd_of_the_blocks_give_one_step(topology, m, k, monkeypatch):
    """Full-rank blocks go by their QR factorisation; forced onto the SVDs (QR_TOL above
    every diagonal ratio) the step is the same."""
    import treesynth_cas.solver.arrowhead as ah
    s = compile(topology, m)
    r, J, rows, cols = _stage(s, k)
    L = s.layout
    solve = ArrowheadSolver.make(J.sparsity(), rows, cols, L.x_position, L.r_position)
    by_qr = solve(J, r)
    monkeypatch.setattr(ah, "QR_TOL", 2.0)
    by_svd = solve(J, r)
    assert np.abs(by_qr - by_svd).max() <= 1e-9 * np.abs(by_svd).max()


def test_a_row_left_out_of_the_last_position_is_still_split():
    """The last stage leaves one rotational row out: its position has fewer rows than the
    others, and the step is still the minimum-norm solution of the rows kept."""
    s = compile("3R-(4R,5R)", 9)
    r, J, rows, cols = _stage(s, 9)
    L = s.layout
    rk = np.asarray(L.r_position)[rows]
    rows = np.delete(rows, np.flatnonzero(rk == 9)[2])
    solve = ArrowheadSolver.make(J.sparsity(), rows, cols, L.x_position, L.r_position)
    assert solve is not None and len(solve.groups) == 2
    A = np.asarray(J.full())[np.ix_(rows, cols)]
    dx, ref = solve(J, r), _min_norm(A, -r[rows])
    assert np.abs(A @ dx + r[rows]).max() <= 1e-9 * max(1.0, np.abs(r).max())
    assert np.abs(dx - ref).max() <= 1e-15 * np.linalg.cond(A) * 100 * np.abs(ref).max()


def test_a_factored_jacobian_gives_the_minimum_norm_step_of_every_right_hand_side():
    """The chord corrector keeps one factorisation for several residuals: each solve is
    the minimum-norm solution for its own right-hand side, as a fresh step is."""
    from treesynth_cas.solver.arrowhead import MinNormStep
    s = compile("3R-(4R,5R)", 9)
    r, J, rows, cols = _stage(s, 6)
    L = s.layout
    A = np.asarray(J.full())[np.ix_(rows, cols)]
    tol = 1e-15 * np.linalg.cond(A) * 100
    for make in (ArrowheadSolver.make, MinNormStep):
        solve = make(J.sparsity(), rows, cols, L.x_position, L.r_position)
        step = solve.factor(np.array(J.nonzeros()))
        for rhs in (r, np.random.default_rng(1).normal(size=len(r))):
            ref = _min_norm(A, -rhs[rows])
            dx = step(rhs)
            assert np.abs(dx - ref).max() <= tol * np.abs(ref).max()
            assert np.abs(dx - solve(J, rhs)).max() <= 1e-12 * np.abs(ref).max()
