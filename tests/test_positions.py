"""A system read by positions (solver/positions.py): the blocks and products read from the
library's nonzeros are CasADi's own DM Jacobian, sliced and multiplied."""

import numpy as np
import pytest

from treesynth_cas import compile
from treesynth_cas.solver import prepare
from treesynth_cas.solver.positions import Positions
from treesynth_cas.solver.sparse import matvec
from treesynth_cas.solver.starts import initial_point
from treesynth_cas.task import feasible_task


@pytest.mark.parametrize("topology, m", [("RR-(RR,R,R)", 3), ("3R-(4R,5R)", 9)])
def test_blocks_and_products_from_the_nonzeros_are_the_dm_s(topology, m):
    s, _ = prepare(compile(topology, m), "staged")         # with its generated library
    _, poses = feasible_task(s, seed=2)
    task = s.task_vector(poses)
    p = Positions(s, task)
    assert p.native is not None
    x = initial_point(s, 3, 0, 0.5)
    r, J = s.jacobian(x, task)
    r, Jd = np.asarray(r).ravel(), np.asarray(J.full())
    assert np.array_equal(p.residual(x), r)
    for k in range(2, m + 1):
        rows, cols = p.block(k)[:2]
        rk, B = p.block_rj(x, k)
        assert np.array_equal(rk, r[rows]) and np.array_equal(B, Jd[np.ix_(rows, cols)])
    v = np.random.default_rng(1).normal(size=len(x))
    nz = p.jacobian(x, task)[1]
    assert np.allclose(p.times(nz, v), matvec(J, v), rtol=1e-13, atol=1e-13)
    assert np.allclose(p.times(J, v), Jd @ v, rtol=1e-13, atol=1e-13)


def test_a_system_without_a_library_is_read_through_casadi():
    s = compile("RR-(RR,R,R)", 3)
    _, poses = feasible_task(s, seed=2)
    task = s.task_vector(poses)
    p = Positions(s, task)
    p.native = None                      # as a system loaded without its library
    x = initial_point(s, 3, 0, 0.5)
    r, J = s.jacobian(x, task)
    rows, cols = p.block(2)[:2]
    rk, B = p.block_rj(x, 2)
    assert np.array_equal(B, np.asarray(J.full())[np.ix_(rows, cols)])
    assert np.array_equal(p.residual(x), np.asarray(r).ravel())
