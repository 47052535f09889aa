"""The starts' random streams (solver/starts.py)."""

import numpy as np
import pytest

from treesynth_cas import compile
from treesynth_cas.solver.starts import StartStream, initial_point, start_stream


def test_a_start_draws_the_same_numbers_wherever_it_runs():
    a, b = start_stream(3, 7), start_stream(3, 7)
    assert a.normal(size=5).tolist() == b.normal(size=5).tolist()
    assert a.uniform(-2.0, 2.0, 3).tolist() == b.uniform(-2.0, 2.0, 3).tolist()
    assert a.normal() == b.normal() and a.uniform(0, 1) == b.uniform(0, 1)
    # another start, another seed, or the same text by another route: new numbers
    firsts = {tuple(start_stream(s, i).normal(size=3)) for s, i in [(3, 7), (3, 8), (4, 7)]}
    assert len(firsts) == 3
    assert StartStream("treesynth-start/3/7").normal(size=5).tolist() == \
        start_stream(3, 7).normal(size=5).tolist()


def test_the_draws_have_the_shapes_and_ranges_numpy_gives():
    s = start_stream(0, 0)
    u = s.uniform(-0.5, 0.5, 2000)
    assert u.shape == (2000,) and u.min() >= -0.5 and u.max() < 0.5
    assert abs(u.mean()) < 0.03 and u.std() == pytest.approx(1 / np.sqrt(12), rel=0.05)
    g = s.normal(size=4000)
    assert g.shape == (4000,) and abs(g.mean()) < 0.05 and g.std() == pytest.approx(1, rel=0.05)


@pytest.mark.parametrize("topology", ["RR-(RR,R,R)", "TS", "CH-(E,S)"])
def test_initial_points_are_valid_mechanisms_of_their_start(topology):
    s = compile(topology, 4) if topology == "CH-(E,S)" else compile(topology)
    x = initial_point(s, 1, 0, 0.5)
    assert x.shape == (s.layout.n_x,) and np.all(np.isfinite(x))
    assert np.array_equal(x, initial_point(s, 1, 0, 0.5))
    assert not np.array_equal(x, initial_point(s, 1, 1, 0.5))
    # every joint's own rows (unit directions, lines) hold at the drawn point
    for name, (u, _) in s.joints_of(x).items():
        for key in ("s", "n"):
            if key in u:
                assert np.linalg.norm(u[key]) == pytest.approx(1.0, abs=1e-12)
        if "s0" in u:
            assert abs(float(np.dot(u["s"], u["s0"]))) < 1e-12
