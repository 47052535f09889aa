"""The paper's tables are what the derivation must reproduce; the printed values
are typed here as the paper prints them and compared with what the code derives.
Where they differ (T in Table 2, PRR and PRP in Table 4) the test says which
value the derivation gives and why."""

from fractions import Fraction

import pytest
import sympy as sp

from treesynth_cas import analyze
from treesynth_cas.counts import INF, chain_counts, edge_vectors, fmt

inf = INF


def F(text):
    """A value as Table 2 prints it: '1 4/5' -> 9/5, 'inf' -> oo."""
    if text == "inf":
        return inf
    whole, _, frac = text.partition(" ")
    if "/" in whole:
        return sp.Rational(Fraction(whole))
    return sp.Integer(int(whole)) + (sp.Rational(Fraction(frac)) if frac else 0)


# Table 2 as printed: linkage, nj, ns, d, m, mR, mT, L
TABLE_2 = [
    ("P", 1, 2, 3, "2", "1", "2", "R3"),
    ("R", 1, 4, 6, "1 4/5", "2", "3", "SE(3)"),
    ("H", 1, 5, 6, "2", "2", "3 1/2", "SE(3)"),
    ("C", 2, 4, 6, "2", "2", "5", "SE(3)"),
    ("E", 3, 2, 6, "1 2/3", "2", "inf", "SE(3)"),
    ("S", 3, 3, 6, "2", "inf", "inf", "SE(3)"),
    ("PP", 2, 2, 3, "3", "1", "3", "R3"),
    ("RP", 2, 6, 6, "2 1/2", "2", "7", "SE(3)"),
    ("RR", 2, 8, 6, "3", "5", "9", "SE(3)"),
    ("PPR", 3, 6, 6, "3", "2", "inf", "SE(3)"),
    ("PRP", 3, 8, 6, "3 2/3", "2", "inf", "SE(3)"),
    ("PRR", 3, 10, 6, "4 1/3", "5", "inf", "SE(3)"),
    ("RRR", 3, 12, 6, "5", "inf", "inf", "SE(3)"),
]
TABLE_2_T = ("T", 2, 5, 6, "2 1/4", "5", "6", "SE(3)")


@pytest.mark.parametrize("row", TABLE_2, ids=[r[0] for r in TABLE_2])
def test_table_2(row):
    chain, nj, ns, d, m, mR, mT, L = row
    c = chain_counts(chain)
    assert (c.nj, c.ns, c.d, c.L) == (nj, ns, d, L)
    assert (c.m, c.mR, c.mT) == (F(m), F(mR), F(mT))


def test_table_2_T_row_is_a_printing_error():
    """No joint with two intersecting axes gives the printed T row (nj 2, ns 5,
    m 2 1/4, mR 5, mT 6).  The Hooke joint has a centre (3) and two perpendicular
    axes (2 + 1): ns 6, and two rotation directions (3 rotational parameters)."""
    printed = TABLE_2_T
    c = chain_counts("T")
    assert (c.nj, c.d, c.L) == (printed[1], printed[3], printed[7])
    assert c.ns == 6 != printed[2]
    assert (c.nRs, c.nRj) == (3, 2)
    assert (c.m, c.mR, c.mT) == (sp.Rational(5, 2), 4, 7)
    assert (c.m, c.mR, c.mT) != (F(printed[4]), F(printed[5]), F(printed[6]))


def test_table_4_pr_r_p():
    a = analyze("PR-(R,P)")
    assert (a.counts.m, a.counts.mR, a.counts.mT) == (sp.Rational(5, 2), 2, 7)
    assert a.solvable
    sub = {s.topology: s.counts for s in a.subgraphs if s.root == "base"}
    # Table 4 prints PRR m = 3 and PRP m = 3 1/2, against Table 2's own 4 1/3 and 3 2/3;
    # Eq. 30 with PRR (ns 10, nj 3) and PRP (ns 8, nj 3) gives Table 2's values.
    assert sub["PRR"].m == sp.Rational(13, 3) != 3
    assert sub["PRP"].m == sp.Rational(11, 3) != sp.Rational(7, 2)
    assert (sub["PRR"].mR, sub["PRR"].mT) == (5, inf)
    assert (sub["PRP"].mR, sub["PRP"].mT) == (2, inf)
    # scenario 2 of Section 6.4: only mR = 2 of the positions may carry rotations
    assert a.scenario == 2 and a.positions_with_rotation == 2


def test_section_9_2_two_pr_chains():
    """Re-rooted at either tip, PR-(R,P) splits into two PR chains of m = 5/2 each."""
    a = analyze("PR-(R,P)")
    chains = {(s.root, s.end_effectors): s for s in a.subgraphs if s.root != "base"}
    assert chains[("E1", ("E2",))].topology == "RP"      # Eq. 62: S_P(d)^-1 S_R(theta)
    assert chains[("E2", ("E1",))].topology == "PR"
    assert chains[("E1", ("E2",))].counts.m == chains[("E2", ("E1",))].counts.m == sp.Rational(5, 2)
    assert chains[("E2", ("base",))].topology == "PRP"    # Eq. 63: the common joints, from E2


HAND = "3R-(4R,4R,5R,5R,5R)"

# Table 3 as printed: subgraph, b, r, m, nf = nx
TABLE_3 = [
    ("3R-(4R,4R,5R,5R,5R)", 5, 26, 27, 780),
    ("3R-(4R,5R,5R,5R)", 4, 22, 45, 1056),
    ("3R-(4R,4R,5R,5R)", 4, 21, 29, 672),
    ("3R-(4R,5R,5R)", 3, 17, 69, 1224),
    ("3R-(4R,4R,5R)", 3, 16, 33, 576),
    ("3R-(4R,4R)", 2, 11, 45, 528),
]


@pytest.fixture(scope="module")
def hand():
    return analyze(HAND)


def test_hand_eqs_49_to_53(hand):
    D = edge_vectors(hand.topology)
    assert D["De_j"] == [3, 4, 4, 5, 5, 5]                 # Eq. 49
    assert D["De_s"] == [12, 16, 16, 20, 20, 20]
    assert D["Dn_ee"] == [6] * 5 and D["Dn_c"] == [0] * 5  # Eq. 50
    assert hand.counts.m == 27                             # Eq. 51
    assert D["DeR_j"] == [3, 4, 4, 5, 5, 5]                # Eq. 52
    assert D["DeR_s"] == [6, 8, 8, 10, 10, 10]
    assert D["DnR_ee"] == [3] * 5
    assert hand.per_edge.mR == sp.Rational(-41, 11)        # Eq. 53
    # The ranks of the rotation map say more: the 26 rotations fill SO(3)^5 (nRj 15),
    # no rotational parameter is identifiable (nRs 0), Eq. 43 is 0/0 = inf.  Both
    # values lie outside Q+, so every position may carry any rotation either way.
    assert (hand.counts.nRs, hand.counts.nRj, hand.counts.mR) == (0, 15, inf)


def test_hand_eqs_56_to_60(hand):
    t = hand.topology
    sg = t.subgraph(["E1", "E2"])                          # Eq. 56
    assert sg.edges == ("e1", "e2", "e3")                  # Eq. 57
    assert sg.vertices == ("V1", "V2", "V3", "V4")         # Eq. 58
    s6 = next(s for s in hand.subgraphs if s.root == "base" and s.end_effectors == ("E1", "E2"))
    assert s6.counts.m == 45                               # Eq. 59
    assert s6.per_edge.mR == sp.Rational(-17, 5)           # Eq. 60
    assert s6.counts.mR == inf


def test_hand_table_3(hand):
    assert hand.solvable and hand.counts.m == 27
    found = {}
    for s in [None] + hand.separately_solvable:
        if s is None:
            found[str(hand.topology)] = (hand.topology.b, hand.counts)
        elif s.root == "base":
            found[s.topology] = (s.b, s.counts)
    for text, b, r, m, nx in TABLE_3:
        got_b, c = found[text]
        # Table 3's column "r" counts the (revolute) joint freedoms of the subgraph,
        # which is nj here; the redundancy of Eq. 22 is 0 for every row.
        assert (got_b, c.nj, c.m, c.nx(), c.nf()) == (b, r, m, nx, nx)
        assert c.r == 0
    assert set(found) == {row[0] for row in TABLE_3}        # nothing else from the base


def test_hand_rerooting_finds_a_subgraph_table_3_lacks(hand):
    extra = [s for s in hand.separately_solvable if s.root != "base"]
    assert [(s.root, s.end_effectors, s.topology, s.counts.m, s.counts.nx()) for s in extra] == [
        ("E1", ("E2", "E3", "E4", "E5"), "4R-(4R,5R,5R,5R)", 93, 2208)]
    # the five fingers without the wrist, rooted at a fingertip: m 93 >= 27, no obstacle
    assert all(s.counts.m >= hand.counts.m for s in hand.separately_solvable)


def test_small_hand_of_section_9_3():
    a = analyze("RR-(RR,R,R)")
    assert a.solvable and a.counts.m == 3
    assert a.counts.nx() == a.counts.nf() == 36
    assert a.scenario == 1
    # the two one-joint fingers form an RR chain rooted at either tip: m 3 = m, exactly determined
    rr = [s for s in a.separately_solvable if s.topology == "RR"]
    assert rr and all(s.counts.m == 3 for s in rr)


@pytest.mark.parametrize("text,rank_ns,edge_ns", [("P-(PP,PP)", 5, 6), ("PP-(P,P)", 6, 6),
                                                  ("RR-(RR,R,R)", 24, 24)])
def test_ranks_against_per_edge_sums(text, rank_ns, edge_ns):
    a = analyze(text)
    assert (a.counts.ns, a.per_edge.ns) == (rank_ns, edge_ns)
    if rank_ns != edge_ns:
        assert any("the ranks decide" in m for m in a.messages)


def test_edges_failing_eqs_25_26_get_substitutes():
    a = analyze("4P-(R,R)")
    e1 = a.edges[0]
    assert (e1.eq25, e1.eq26, e1.redundancy, e1.substitute) == (False, False, 1, "PP")
    assert not a.solvable
    assert any("must be substituted" in m for m in a.messages)
    seven = analyze("7R").edges[0]
    assert (seven.eq25, seven.redundancy, seven.substitute) == (False, 1, None)
    assert "no substitute" in seven.message
    assert analyze("3PR").edges[0].substitute == "PPR"


def test_unsolvable_tree_names_the_subgraph():
    a = analyze("(RR,R)")
    assert not a.solvable
    assert any("subgraph R " in m and "Definition 8.3, 2" in m for m in a.messages)


def test_json_shape(hand):
    d = hand.to_dict()
    assert set(d["counts"]) >= {"ns", "nj", "d", "dR", "dT", "nRs", "nRj", "m", "mR", "mT"}
    assert d["counts"]["m"] == "27" and d["counts"]["mR"] == "inf"
    assert d["per_edge"]["mR"] == "-41/11"
    assert d["solvable"] is True
    keys = {"root", "end_effectors", "topology", "b", "r", "m", "mR", "mT", "nf", "nx",
            "separately_solvable"}
    assert all(keys <= set(s) for s in d["subgraphs"])
    assert len(d["subgraphs"]) == 6 * (2 ** 5 - 2)     # every rooting: b (2^b - 2) + the base's
    assert fmt(sp.Rational(5, 2)) == "5/2"
