import numpy as np
import pytest

from treesynth_cas import dualquat as dq
from treesynth_cas import parse
from treesynth_cas.topology import BASE, format_topology

HAND = "3R-(4R,4R,5R,5R,5R)"


def test_hand_matrices_are_eqs_54_55():
    t = parse(HAND)
    T = t.path_matrix()
    assert T.rows == ["e1", "e2", "e3", "e4", "e5", "e6"]
    assert T.columns == ["V3", "V4", "V5", "V6", "V7"]
    eq54 = [[1, 1, 1, 1, 1], [1, 0, 0, 0, 0], [0, 1, 0, 0, 0],
            [0, 0, 1, 0, 0], [0, 0, 0, 1, 0], [0, 0, 0, 0, 1]]
    assert T.data.tolist() == eq54
    B = t.incidence_matrix()
    assert B.rows == ["V2", "V3", "V4", "V5", "V6", "V7"]
    assert B.columns == ["e1", "e2", "e3", "e4", "e5", "e6"]
    eq55 = [[1, 1, 1, 1, 1, 1]] + [[int(j == i) for j in range(6)] for i in range(1, 6)]
    assert B.data.tolist() == eq55


def test_hand_layout_is_fig_4():
    t = parse(HAND)
    assert t.vertices == [f"V{i}" for i in range(1, 8)]
    assert [(e.tail, e.head, e.chain) for e in t.edges] == [
        ("V1", "V2", "3R"), ("V2", "V3", "4R"), ("V2", "V4", "4R"),
        ("V2", "V5", "5R"), ("V2", "V6", "5R"), ("V2", "V7", "5R")]
    assert [ee.vertex for ee in t.end_effectors] == ["V3", "V4", "V5", "V6", "V7"]
    assert len(t.joints) == 26


def test_full_path_matrix():
    t = parse("R-(R-(R,R),PR)")
    T = t.path_matrix(reduced=False)
    assert T.columns == ["V2", "V3", "V4", "V5", "V6"]
    assert T.data.tolist() == [[1, 1, 1, 1, 1], [0, 1, 1, 1, 0], [0, 0, 1, 0, 0],
                               [0, 0, 0, 1, 0], [0, 0, 0, 0, 1]]
    assert t.path_matrix().columns == ["V4", "V5", "V6"]


def test_subgraph_of_eqs_56_58():
    t = parse(HAND)
    sg = t.subgraph(["E1", "E2"])
    assert sg.edges == ("e1", "e2", "e3")                     # Eq. 57
    assert sg.vertices == ("V1", "V2", "V3", "V4")            # Eq. 58
    assert format_topology(sg.topology) == "3R-(4R,4R)"


@pytest.mark.parametrize("text", ["RR-(RR,R,R)", HAND, "PR-(R,P)", "R-(R-(R,R),PR)"])
def test_there_are_2b_minus_2_subgraphs(text):
    t = parse(text)
    subs = t.subgraphs()
    assert len(subs) == 2 ** t.b - 2
    assert len({s.end_effectors for s in subs}) == len(subs)
    for s in subs:
        assert s.topology.b == len(s.end_effectors)
        kept = sum(len(t.edge(e).joints) for e in s.edges)
        assert len(s.topology.joints) == kept


def test_nested_subgraph_contracts():
    t = parse("R-(R-(R,R),PR)")
    s = t.subgraph(["E1", "E3"])
    assert format_topology(s.topology) == "R-(RR,PR)"
    assert [j.origin[0] for j in s.topology.joints] == ["R1", "R2", "R3", "P5", "R6"]


def test_reroot_hand_of_section_9_3_at_E2():
    r = parse("RR-(RR,R,R)").reroot("E2")
    t = r.topology
    # a chain from E2 (R5) to the wrist, then the old base (through R2 R1), E1 and E3
    assert format_topology(t) == "R-(RR,RR,R)"
    assert r.end_effector_origin == {"E1": BASE, "E2": "E1", "E3": "E3"}
    assert r.joint_origin == {"R1": ("R5", True), "R2": ("R2", True), "R3": ("R1", True),
                              "R4": ("R3", False), "R5": ("R4", False), "R6": ("R6", False)}
    paths = {ee.origin: [r.joint_origin[j.name][0] for j in ee.joints] for ee in t.end_effectors}
    assert paths == {BASE: ["R5", "R2", "R1"], "E1": ["R5", "R3", "R4"], "E3": ["R5", "R6"]}


def test_reroot_pr_r_p_gives_two_pr_chains_section_9_2():
    r = parse("PR-(R,P)").reroot("E2")
    assert format_topology(r.topology) == "P-(RP,R)"


def test_reroot_twice_returns_home():
    t = parse("RR-(RR,R,R)")
    r1 = t.reroot("E3")
    base = next(ee.name for ee in r1.topology.end_effectors if ee.origin == BASE)
    back = r1.topology.reroot(base)
    assert sorted(j.origin for j in back.topology.joints) == sorted((j.name, False) for j in t.joints)
    assert back.end_effector_origin.values() and set(back.end_effector_origin.values()) == {"E1", "E2", "E3"}


def test_reroot_errors():
    with pytest.raises(KeyError, match="no end-effector 'E7'"):
        parse("RR-(RR,R,R)").reroot("E7")
    with pytest.raises(ValueError, match="base has 2 edges"):
        parse("(RR,R)").reroot("E1")


def _random_unit_dq(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return np.array(dq.from_rotation_translation(q, rng.normal(size=3)))


def test_reroot_transforms_poses_by_eq_1():
    rng = np.random.default_rng(1)
    poses = {f"E{i}": [_random_unit_dq(rng) for _ in range(3)] for i in (1, 2, 3)}
    r = parse("RR-(RR,R,R)").reroot("E2")
    new = r.transform_poses(poses)
    for name, origin in r.end_effector_origin.items():
        for k in range(3):
            back = np.array(dq.dqmul(poses["E2"][k], new[name][k]))     # P_j P*_i = P_i
            want = np.array([1, 0, 0, 0, 0, 0, 0, 0.]) if origin == BASE else poses[origin][k]
            assert np.allclose(back, want, atol=1e-12)


def test_reroot_twice_transforms_back():
    rng = np.random.default_rng(2)
    t = parse("RR-(RR,R,R)")
    poses = {f"E{i}": [_random_unit_dq(rng) for _ in range(3)] for i in (1, 2, 3)}
    r1 = t.reroot("E3")
    p1 = r1.transform_poses(poses)
    base = next(ee.name for ee in r1.topology.end_effectors if ee.origin == BASE)
    r2 = r1.topology.reroot(base)
    p2 = r2.transform_poses(p1)
    for ee in r2.topology.end_effectors:
        for k in range(3):
            assert np.allclose(p2[ee.name][k] * np.sign(p2[ee.name][k][0] * poses[ee.origin][k][0]),
                               poses[ee.origin][k], atol=1e-12)
