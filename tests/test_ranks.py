import numpy as np
import pytest

from treesynth_cas import parse
from treesynth_cas.ranks import PRIME, Jet, rank_counts, rank_mod


def test_rank_mod_small():
    assert rank_mod(np.array([[1, 2], [2, 4]])) == 1
    assert rank_mod(np.array([[1, 2], [3, 4]])) == 2
    assert rank_mod(np.array([[PRIME, 0], [0, 1]])) == 1    # p == 0 in GF(p)


def test_jet_arithmetic_is_exact_mod_p():
    K, n = 3, 2
    a = np.zeros((K, 1 + n), dtype=np.int64)
    a[:, 0], a[:, 1] = [2, 5, 7], 1
    x = Jet(a)
    y = (x * x + 3 * x + 1) / (x + 1)
    # value and derivative of (x^2 + 3x + 1)/(x + 1) at x = 2: 11/3 and (2x+3)(x+1) - (x^2+3x+1) / (x+1)^2 = 10/9
    inv3, inv9 = pow(3, PRIME - 2, PRIME), pow(9, PRIME - 2, PRIME)
    assert y.a[0, 0] == 11 * inv3 % PRIME
    assert y.a[0, 1] == 10 * inv9 % PRIME
    assert y.a[0, 2] == 0
    assert 0 * x == 0 and (x * 1) is x and (x + 0) is x


@pytest.mark.parametrize("text,ns,nj,nRs,nRj", [
    ("P-(PP,PP)", 5, 5, 0, 0),      # per-edge sums say ns 6: the P directions meet across edges
    ("PPPP", 0, 3, 0, 0),           # an idle slide: nj is the rank, 3
    ("PPPPR", 2, 4, 2, 1),          # slides absorb the position of the R axis
    ("RR-(RR,R,R)", 24, 6, 12, 6),
])
def test_ranks_of_whole_trees(text, ns, nj, nRs, nRj):
    c = rank_counts(parse(text))
    assert (c.ns, c.nj, c.nRs, c.nRj) == (ns, nj, nRs, nRj)


def test_rank_is_independent_of_the_random_point():
    t = parse("PR-(R,P)")
    found = {(c.ns, c.nj, c.nRs, c.nRj) for c in (rank_counts(t, seed=s) for s in (1, 2, 3))}
    assert found == {(12, 4, 4, 2)}


def test_ranks_do_not_depend_on_the_rooting():
    t = parse("RR-(RR,R,R)")
    for ee in ("E1", "E2", "E3"):
        c = rank_counts(t.reroot(ee).topology)
        assert (c.ns, c.nj, c.nRs, c.nRj) == (24, 6, 12, 6)
