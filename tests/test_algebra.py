import random

import pytest

from treesynth_cas.algebra import bracket, closure, locus_space, placement_twists, screw_surface


def test_bracket_is_se3():
    wx, wy, wz = (1, 0, 0, 0, 0, 0), (0, 1, 0, 0, 0, 0), (0, 0, 1, 0, 0, 0)
    vx, vy, vz = (0, 0, 0, 1, 0, 0), (0, 0, 0, 0, 1, 0), (0, 0, 0, 0, 0, 1)
    assert bracket(wx, wy) == wz
    assert bracket(wx, vy) == vz           # rotations act on translations
    assert bracket(vx, vy) == (0,) * 6     # translations commute
    assert bracket(wy, wx) == tuple(-c for c in wz)


def test_two_skew_lines_close_to_se3():
    # Eq. 14: brackets of two revolute screws on skew lines already give all of se(3);
    # the x axis and a y-parallel line through (0, 0, 1)
    assert len(closure([(1, 0, 0, 0, 0, 0), (0, 1, 0, -1, 0, 0)])) == 6
    # ... while the same direction through (1, 0, 0) meets the x axis: so(3) about that point
    assert len(closure([(1, 0, 0, 0, 0, 0), (0, 1, 0, 0, 0, 1)])) == 3


def test_lines_through_a_point_close_to_so3():
    assert len(closure([(1, 0, 0, 0, 0, 0), (0, 1, 0, 0, 0, 0)])) == 3


@pytest.mark.parametrize("letters,d,dR,dT,name", [
    ("R", 6, 3, 3, "SE(3)"), ("P", 3, 0, 3, "R3"), ("H", 6, 3, 3, "SE(3)"),
    ("C", 6, 3, 3, "SE(3)"), ("T", 6, 3, 3, "SE(3)"), ("E", 6, 3, 3, "SE(3)"),
    ("S", 6, 3, 3, "SE(3)"), ("PP", 3, 0, 3, "R3"), ("PR", 6, 3, 3, "SE(3)"),
])
def test_locus_space_of_table_2(letters, d, dR, dT, name):
    L = locus_space(frozenset(letters))
    assert (L.d, L.dR, L.dT, L.name) == (d, dR, dT, name)


@pytest.mark.parametrize("chain,dim,dim_R3", [
    ("P", 1, 1), ("PP", 2, 2), ("PPP", 3, 3), ("4P", 3, 3), ("RR", 2, 0),
    ("C", 2, 1), ("E", 3, 2), ("S", 3, 0), ("RRRRRRR", 6, 3),
])
def test_screw_surface(chain, dim, dim_R3):
    chain = chain.replace("4P", "PPPP")
    S = screw_surface(chain)
    assert (S.dim, S.dim_R3) == (dim, dim_R3)


def test_constraints_of_the_placements_hold_exactly():
    rng = random.Random(3)
    for _ in range(5):
        (r, p), = [placement_twists("C", rng)]  # C: an R and a P on one line
        assert r[:3] == p[3:]
        a, b = placement_twists("T", rng)      # T: axes meet at right angles
        assert sum(x * y for x, y in zip(a[:3], b[:3])) == 0
        assert sum(x * y for x, y in zip(a[:3], b[3:])) + sum(x * y for x, y in zip(b[:3], a[3:])) == 0
        u, v, n = placement_twists("E", rng)   # E: R normal to the plane of the slides
        assert sum(x * y for x, y in zip(n[:3], u[3:])) == 0 == sum(x * y for x, y in zip(n[:3], v[3:]))
