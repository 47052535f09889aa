"""Topologies with kinematic loops (Section 5.1, issue 33: treesynth_cas/loops/): the
grammar and its errors, the joints' numbering, each loop's class, mobility and substitute
against classical answers (Sarrus -> P, planar and spherical four-bars, the generic spatial
4R rigid and Bennett's moving), and every loop of up to six R and P joints' mobility
against an independent numpy computation at a random configuration of the loop."""

import itertools
import json
import random

import numpy as np
import pytest
import sympy as sp

from treesynth_cas import constraints as cons
from treesynth_cas import topology as topo
from treesynth_cas.cli import main
from treesynth_cas.loops import analyze_loop, parse_graph, reduce
from treesynth_cas.parse import TopologyError


def _analysis(text, *constraints, loop=0):
    g = parse_graph(text)
    plan = cons.resolve([cons.parse(c, f"c{i}") for i, c in enumerate(constraints)], g) \
        if constraints else None
    return reduce(g, plan), g


# -- the grammar ----------------------------------------------------------------------

@pytest.mark.parametrize("text, loops, joints", [
    ("R-[3R|3R]-(RR,R)", [["R2 R3 R4", "R5 R6 R7"]], 10),
    ("[RR|RR]", [["R1 R2", "R3 R4"]], 4),
    ("RR-[RRR|RR]", [["R3 R4 R5", "R6 R7"]], 7),
    ("R-([RR|RR]-R,R)", [["R2 R3", "R4 R5"]], 7),
    ("[RR|PR]-[R|RR]-R", [["R1 R2", "P3 R4"], ["R5", "R6 R7"]], 8)])
def test_joints_are_numbered_depth_first_a_loop_s_first_path_first(text, loops, joints):
    g = parse_graph(text)
    assert len(g.joints) == joints
    assert [[" ".join(j.name for j in p) for p in lp.paths] for lp in g.loops] == loops


@pytest.mark.parametrize("text, column, words", [
    ("[RR]", 1, "a loop has two paths between the same two bodies, '[A|B]'; this one has 1"),
    ("R-[RR|R|R]", 9, "this one has 3"),
    ("[|RR]", 2, "an empty path in a loop"),
    ("[RR|]", 5, "an empty path in a loop"),
    ("R|R", 2, "'|' outside a loop"),
    ("R-(R|R)", 5, "'|' outside a loop"),
    ("[RR|RR", 7, "a loop's '[' is not closed"),
    ("RR]", 3, "']' without a matching '['"),
    ("R[RR|RR]", 2, "a loop is joined to the chain before it by '-'"),
    ("R-[RX|RR]", 5, "unknown joint letter 'X'")])
def test_a_malformed_loop_is_one_positioned_error(text, column, words):
    with pytest.raises(TopologyError) as info:
        parse_graph(text)
    assert info.value.column == column and words in str(info.value), str(info.value)


def test_a_tree_command_refuses_a_loop_at_its_column():
    with pytest.raises(TopologyError) as info:
        topo.parse("R-[3R|3R]-(RR,R)")
    assert info.value.column == 3 and "kinematic loop" in str(info.value)


# -- classical loops --------------------------------------------------------------------

SARRUS = ("parallel R1 R2 R3", "parallel R4 R5 R6")


@pytest.mark.parametrize("text, constraints, kind, dims, inter, mobility, substitute", [
    # Sarrus: two planar 3R in planes that are not parallel; they meet in one translation
    ("[3R|3R]", SARRUS, "exceptional", (3, 3), 1, 1, "P"),
    # a planar four-bar: both dyads se(2); Eq. 21 with lambda = 3 gives its 1
    ("[RR|RR]", ("parallel R1 R2 R3 R4",), "trivial", (3, 3), 3, 1, "RR"),
    # a spherical four-bar: so(3) about the common point
    ("[RR|RR]", ("concurrent R1 R2 R3 R4",), "trivial", (3, 3), 3, 1, "RR"),
    # the generic spatial 4R: rigid, CKG -2
    ("[RR|RR]", (), "trivial", (6, 6), 6, 0, "RR"),
    # two planes of slides meet in a line
    ("[PP|PP]", (), "exceptional", (2, 2), 1, 1, "P"),
    ("[PPP|PP]", (), "trivial", (3, 2), 2, 2, "PP"),
    # a planar joint against two slides: the slides' plane meets the planar's in one line
    ("[E|PP]", (), "exceptional", (3, 2), 1, 1, "P"),
    # two planar joints: the slide along both planes; a spherical against a planar joint:
    # the rotation about the line through the centre along the plane's normal
    ("[E|E]", (), "exceptional", (3, 3), 1, 1, "P"),
    ("[S|E]", (), "exceptional", (3, 3), 1, 1, "R"),
    # a group as the dominant path moves as the group, whatever the other's redundancy
    ("[CE|PP]", (), "trivial", (6, 2), 2, 2, "PP"),
    # the algebras share translations that RP cannot make alone: rigid, the bodies merge
    ("[RP|E]", (), "partitioned", (4, 3), 2, 0, ""),
    ("[R|R]", (), "partitioned", (1, 1), 0, 0, ""),
    ("[P|R]", (), "partitioned", (1, 1), 0, 0, "")])
def test_classical_loops(text, constraints, kind, dims, inter, mobility, substitute):
    r, _ = _analysis(text, *constraints)
    a = r.loops[0]
    assert (a.kind, a.dims, a.intersection, a.mobility, a.substitute) == \
        (kind, dims, inter, mobility, substitute), a


def test_the_generic_spatial_4r_is_rigid_by_eq_21_too():
    a = _analysis("[RR|RR]")[0].loops[0]
    assert a.ckg == -2 and a.mobility == 0 and "rigid" in a.why


def _bennett_lines(a, b, alpha, beta):
    """The joint lines of a closed 4R (Denavit-Hartenberg, link lengths a, b, a, b and
    twists alpha, beta, alpha, beta as (cos, sin), joint angles 0, pi, 0, pi), exact, as
    the loop [R1 R2 | R3 R4] from the base: path 2 is joints 4 then 3."""
    def Rz(c):
        return sp.Matrix([[c, 0, 0, 0], [0, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])

    def link(length, cs):
        c, s = cs
        return sp.Matrix([[1, 0, 0, length], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])
    T, frames = sp.eye(4), []
    for i, (length, cs) in enumerate([(a, alpha), (b, beta), (a, alpha), (b, beta)]):
        frames.append(T)
        T = T * Rz(1 if i % 2 == 0 else -1) * link(length, cs)
    assert T == sp.eye(4)                               # closed
    tw = [tuple(F[:3, 2]) + tuple(F[:3, 3].cross(F[:3, 2])) for F in frames]
    return {"R1": [tw[0]], "R2": [tw[1]], "R3": [tw[3]], "R4": [tw[2]]}


def test_a_bennett_4r_moves_and_is_named_paradoxical():
    """Bennett's condition a / sin(alpha) = b / sin(beta) (3 / (3/5) = 4 / (4/5)): the loop
    moves with one freedom where Eq. 21 gives -2; the same angles with b = 5 are rigid."""
    g = parse_graph("[RR|RR]")
    third, fourth = (sp.Rational(4, 5), sp.Rational(3, 5)), (sp.Rational(3, 5), sp.Rational(4, 5))
    a = analyze_loop(g.loops[0], lines=_bennett_lines(3, 4, third, fourth))
    assert (a.kind, a.mobility, a.ckg) == ("paradoxical", 1, -2), a
    assert "no general rule" in a.why
    rigid = analyze_loop(g.loops[0], lines=_bennett_lines(3, 5, third, fourth))
    assert (rigid.kind, rigid.mobility) == ("trivial", 0)
    assert reduce(g, lines=_bennett_lines(3, 4, third, fourth)).topology is None


def test_the_tree_a_graph_becomes_and_what_its_joints_stand_for():
    r, _ = _analysis("R-[3R|3R]-(RR,R)", "parallel R2 R3 R4", "parallel R5 R6 R7")
    assert str(r.topology) == "RP-(RR,R)"
    assert r.joint_map == {"R1": "R1", "P2": "L1", "R3": "R8", "R4": "R9", "R5": "R10"}
    r, _ = _analysis("[R|R]-RR")
    assert str(r.topology) == "RR" and r.joint_map == {"R1": "R3", "R2": "R4"}


def test_a_constraint_across_a_loop_s_boundary_is_refused():
    g = parse_graph("R-[RR|RR]")
    plan = cons.resolve([cons.parse("parallel R1 R2", "--constraint 1")], g)
    with pytest.raises(cons.ConstraintError, match="inside L1 .* and outside it"):
        reduce(g, plan)


# -- every small loop against numpy ---------------------------------------------------------

def _exp(kind, s, p, q):
    """4x4 motion of an R (about the line through p along s) or a P (along s) by q."""
    T = np.eye(4)
    if kind == "P":
        T[:3, 3] = q * s
        return T
    K = np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]])
    R = np.eye(3) + np.sin(q) * K + (1 - np.cos(q)) * K @ K
    T[:3, :3], T[:3, 3] = R, p - R @ p
    return T


def _numpy_mobility(paths, rng) -> int:
    """The loop's freedoms less the rank of its closure map's Jacobian (central differences)
    at a random configuration reached from the assembled one along the loop's motion:
    random lines, then steps along the Jacobian's null space, each corrected back onto
    T_path1(q) = T_path2(q) by Gauss-Newton."""
    joints = [(k, (lambda v: v / np.linalg.norm(v))(rng.normal(size=3)), rng.normal(size=3))
              for k in "".join(paths)]
    n1, n = len(paths[0]), len(joints)

    def F(q):
        T1, T2 = np.eye(4), np.eye(4)
        for i, (k, s, p) in enumerate(joints):
            if i < n1:
                T1 = T1 @ _exp(k, s, p, q[i])
            else:
                T2 = T2 @ _exp(k, s, p, q[i])
        return (T1 - T2)[:3].ravel()

    def jac(q, h=1e-6):
        return np.array([(F(q + h * e) - F(q - h * e)) / (2 * h) for e in np.eye(n)]).T

    def rank(M):
        s = np.linalg.svd(M, compute_uv=False)
        return int(np.sum(s > 1e-6 * max(1.0, s[0])))
    q = np.zeros(n)
    for _ in range(5):
        J = jac(q)
        _, s, vt = np.linalg.svd(J)
        null = vt[rank(J):]
        if not len(null):
            break
        q = q + 0.3 * null.T @ rng.normal(size=len(null))
        for _ in range(30):
            r = F(q)
            if np.linalg.norm(r) < 1e-12:
                break
            q = q - np.linalg.lstsq(jac(q), r, rcond=None)[0]
        assert np.linalg.norm(F(q)) < 1e-9
    return n - rank(jac(q))


def _small_loops():
    out = []
    for n1, n2 in [(1, 1), (1, 2), (2, 2), (1, 3)]:
        for a in itertools.product("RP", repeat=n1):
            for b in itertools.product("RP", repeat=n2):
                out.append(("".join(a), "".join(b)))
    rng = random.Random(33)
    for _ in range(16):
        n1 = rng.randint(2, 4)
        n2 = rng.randint(max(1, 5 - n1), 6 - n1)
        out.append(("".join(rng.choice("RP") for _ in range(n1)),
                    "".join(rng.choice("RP") for _ in range(n2))))
    return out


@pytest.mark.parametrize("paths", _small_loops(), ids="|".join)
def test_a_loop_s_mobility_matches_numpy_at_a_random_configuration(paths):
    a = _analysis(f"[{paths[0]}|{paths[1]}]")[0].loops[0]
    assert a.mobility == _numpy_mobility(paths, np.random.default_rng(len(paths[0]) * 7 + 1)), a


# -- the commands -----------------------------------------------------------------------------

def test_parse_shows_the_graph_its_loops_and_the_tree(capsys):
    assert main(["parse", "R-[3R|3R]-(RR,R)"]) == 0
    out = capsys.readouterr().out
    assert "path 1 R2 R3 R4 | path 2 R5 R6 R7" in out and "the tree it becomes  4R-(RR,R)" in out
    assert "reduced path matrix" in out


def test_analyze_prints_every_loop_then_the_counts_of_its_tree(capsys):
    argv = ["analyze", "R-[3R|3R]-(RR,R)", "--constraint", "parallel R2 R3 R4",
            "--constraint", "parallel R5 R6 R7"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "exceptional: path algebras of dimension 3 and 3, intersection 1; mobility 1" in out
    assert "substitute: P" in out and "RP-(RR,R): solvable" in out
    assert main(argv + ["--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    (lp,) = data["loops"]
    assert (lp["class"], lp["intersection_dimension"], lp["mobility"], lp["substitute"]) == \
        ("exceptional", 1, 1, "P")
    assert data["tree"] == "RP-(RR,R)" and data["counts"]


def test_analyze_names_a_loop_it_cannot_reduce(capsys, monkeypatch):
    import importlib
    red = importlib.import_module("treesynth_cas.loops.reduce")
    real = red.analyze_loop

    def bennett(loop, plan=None, lines=None):
        return real(loop, plan, lines=_bennett_lines(3, 4, (sp.Rational(4, 5), sp.Rational(3, 5)),
                                                     (sp.Rational(3, 5), sp.Rational(4, 5))))
    monkeypatch.setattr(red, "analyze_loop", bennett)
    assert main(["analyze", "[RR|RR]"]) == 0
    out = capsys.readouterr().out
    assert "paradoxical" in out and "no tree: L1 [RR|RR] is paradoxical" in out


# -- synthesis through the loops ----------------------------------------------------------------

def _line_motion(joint, q):
    """numpy 4x4 of a solutions-format R or P joint at value q (s0 = p x s)."""
    (sc,) = joint["screws"]
    s = np.asarray(sc["s"], float)
    p = np.cross(s, np.asarray(sc.get("s0", [0, 0, 0]), float)) / (s @ s)
    return _exp(sc["kind"], s / np.linalg.norm(s), p, q)


def _chain(joints, k):
    T = np.eye(4)
    for j in joints:
        T = T @ _line_motion(j, 0.0 if k == 0 else j["screws"][0]["values"][k - 1])
    return T


def _solve_file(tmp_path, capsys, topology, m, constraints=(), seed=2, starts="16"):
    t, s = tmp_path / "t.json", tmp_path / "s.json"
    argv = ["task", topology, "-o", str(t), "--seed", str(seed)] + (["-m", str(m)] if m else [])
    for c in constraints:
        argv += ["--constraint", c]
    assert main(argv) == 0
    assert main(["solve", str(t), "--starts", starts, "--jobs", "1", "-o", str(s)]) == 0
    capsys.readouterr()
    return json.loads(t.read_text()), json.loads(s.read_text())


def test_sarrus_end_to_end_inside_a_tree(tmp_path, capsys):
    """Fig. 2: R-[3R|3R]-(RR,R) with parallel axes in each branch is solved as RP-(RR,R);
    each design's two 3R branches are planar in planes that are not parallel, and each
    moves its platform along one line (the P's) at every position; the written graph
    reaches every task pose through its first branch (numpy, not the package's kinematics)."""
    from treesynth_cas.dualquat import quat_from_matrix  # noqa: F401 (the task's convention)
    from treesynth_cas.task import load_task
    task, sols = _solve_file(tmp_path, capsys, "R-[3R|3R]-(RR,R)", 3, SARRUS_TREE)
    assert sols["tree"]["topology"] == "RP-(RR,R)" and sols["loops"][0]["substitute"] == "P"
    assert len(sols["solutions"]) >= 4
    poses = load_task(tmp_path / "t.json").poses
    for sol in sols["solutions"]:
        J = {j["name"]: j for j in sol["joints"]}
        a, b = [J[f"R{i}"] for i in (2, 3, 4)], [J[f"R{i}"] for i in (5, 6, 7)]
        na, nb = (np.asarray(x[0]["screws"][0]["s"]) for x in (a, b))
        for branch in (a, b):
            assert all(np.allclose(np.cross(j["screws"][0]["s"], branch[0]["screws"][0]["s"]), 0,
                                   atol=1e-9) for j in branch)
        assert np.linalg.norm(np.cross(na, nb)) > 0.1                # not one plane
        moves = []
        for k in range(3):
            Ta, Tb = _chain(a, k), _chain(b, k)
            assert np.allclose(Ta, Tb, atol=1e-9)                        # closed
            assert np.allclose(Ta[:3, :3], np.eye(3), atol=1e-9)         # a translation
            moves.append(Ta[:3, 3])
        line = np.array(moves[1:])
        assert np.linalg.matrix_rank(line, tol=1e-8) <= 1               # along one line
        assert abs(line[0] @ na) < 1e-8 and abs(line[0] @ nb) < 1e-8    # in both planes
        # every end-effector, through the first branch, reaches its task poses
        for ee, path in (("E1", ["R1", "R2", "R3", "R4", "R8", "R9"]),
                         ("E2", ["R1", "R2", "R3", "R4", "R10"])):
            P1 = _dq_matrix(poses[ee][0])
            for k in range(3):
                assert np.allclose(_chain([J[n] for n in path], k) @ P1,
                                   _dq_matrix(poses[ee][k]), atol=1e-8)
        assert all(lp["closure"] < 1e-10 and lp["family"] for lp in sol["loops"])


SARRUS_TREE = ("parallel R2 R3 R4", "parallel R5 R6 R7")


def _dq_matrix(Q):
    """4x4 of a unit dual quaternion (w, x, y, z; dual part), numpy."""
    w, x, y, z = Q[:4]
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    d = np.asarray(Q[4:], float)
    # t = 2 d conj(r): the vector part of the quaternion product
    rw, rv = Q[0], -np.asarray(Q[1:4], float)
    t = 2 * (d[0] * rv + rw * d[1:] + np.cross(d[1:], rv))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _axis(j):
    sc = j["screws"][0]
    s = np.asarray(sc["s"], float)
    return s, np.cross(s, np.asarray(sc["s0"], float))


def _normal(j1, j2):
    """(distance, angle) between two joint lines: their common normal and twist."""
    (s1, p1), (s2, p2) = _axis(j1), _axis(j2)
    c = np.cross(s1, s2)
    return abs((p2 - p1) @ c) / np.linalg.norm(c), np.arcsin(min(1.0, np.linalg.norm(c)))


def test_two_rr_dyads_through_three_poses_make_a_bennett_linkage(tmp_path, capsys):
    """[RR|RR] through 3 spatial poses: the tree is RR (2 solutions); the removed path is
    the other dyad, and the four lines close a 4R that moves (rank 3 of its closure
    equations, numpy) and meets Bennett's conditions: opposite sides and twists equal,
    a / sin(alpha) the same for both pairs."""
    _, sols = _solve_file(tmp_path, capsys, "[RR|RR]", None, seed=4)
    assert len(sols["solutions"]) == 2
    for sol in sols["solutions"]:
        J = [sol["joints"][i] for i in (0, 1, 3, 2)]           # around the loop: R1 R2 R4 R3
        sides = [_normal(J[i], J[(i + 1) % 4]) for i in range(4)]
        (a1, t1), (a2, t2), (a3, t3), (a4, t4) = sides
        assert np.isclose(a1, a3, rtol=1e-6) and np.isclose(a2, a4, rtol=1e-6)
        assert np.isclose(t1, t3, atol=1e-7) and np.isclose(t2, t4, atol=1e-7)
        assert np.isclose(a1 / np.sin(t1), a2 / np.sin(t2), rtol=1e-6)
        tw = [np.concatenate([s, np.cross(p, s)]) for s, p in map(_axis, sol["joints"])]
        M = np.array([tw[0], tw[1], -tw[2], -tw[3]]).T
        assert np.linalg.matrix_rank(M, tol=1e-8) == 3                 # it moves


def _burmester_circle_points(frames, grid=41):
    """The moving-plane points whose five positions lie on one circle (Burmester), found
    by numpy alone: a grid of starts, Newton on the two conditions that positions 4 and 5
    lie on the circle through positions 1-3, merged."""
    def positions(z):
        return [R @ z + t for R, t in frames]

    def F(z):
        P = positions(z)
        A = np.array([[2 * (P[1] - P[0]) @ e for e in np.eye(2)],
                      [2 * (P[2] - P[0]) @ e for e in np.eye(2)]])
        b = np.array([P[1] @ P[1] - P[0] @ P[0], P[2] @ P[2] - P[0] @ P[0]])
        try:
            c = np.linalg.solve(A, b)
        except np.linalg.LinAlgError:
            return np.array([1e3, 1e3])
        r2 = (P[0] - c) @ (P[0] - c)
        return np.array([(P[3] - c) @ (P[3] - c) - r2, (P[4] - c) @ (P[4] - c) - r2])
    found = []
    for x in np.linspace(-4, 4, grid):
        for y in np.linspace(-4, 4, grid):
            z = np.array([x, y])
            for _ in range(40):
                f = F(z)
                h = 1e-7
                Jm = np.array([(F(z + h * e) - f) / h for e in np.eye(2)]).T
                try:
                    step = np.linalg.solve(Jm, f)
                except np.linalg.LinAlgError:
                    break
                z = z - step
                if np.linalg.norm(step) < 1e-13 or np.linalg.norm(z) > 1e3:
                    break
            if np.linalg.norm(F(z)) < 1e-9 and np.linalg.norm(z) < 1e3 and \
                    not any(np.linalg.norm(z - w) < 1e-6 for w in found):
                found.append(z)
    return found


def test_a_planar_four_bar_through_five_poses_is_two_burmester_dyads(tmp_path, capsys):
    """[RR|RR], every axis along z, 5 planar positions: every design's two dyads have
    their moving pivots among the Burmester circle points that numpy finds on its own
    (the positions of each on a circle about its fixed pivot), and the two differ."""
    cs = ("parallel R1 R2 R3 R4", "direction R1 0 0 1")
    task, sols = _solve_file(tmp_path, capsys, "[RR|RR]", None, cs, seed=5, starts="32")
    from treesynth_cas.task import load_task
    poses = load_task(tmp_path / "t.json").poses["E1"]
    # the coupler's planar motion relative to position 1: (R, t) in the plane z = 0
    frames = []
    P1inv = np.linalg.inv(_dq_matrix(poses[0]))
    for P in poses:
        D = _dq_matrix(P) @ P1inv
        frames.append((D[:2, :2], D[:2, 3]))
    circle = _burmester_circle_points(frames)
    assert 1 <= len(circle) <= 4
    assert sols["solutions"]
    for sol in sols["solutions"]:
        J = {j["name"]: j for j in sol["joints"]}
        pivots = []
        for fixed, moving in (("R1", "R2"), ("R3", "R4")):
            p = _axis(J[moving])[1][:2]
            assert any(np.linalg.norm(p - z) < 1e-6 for z in circle), (p, circle)
            c = _axis(J[fixed])[1][:2]
            radii = [np.linalg.norm(R @ p + t - c) for R, t in frames]
            assert np.ptp(radii) < 1e-8
            pivots.append(p)
        assert np.linalg.norm(pivots[0] - pivots[1]) > 1e-6            # two dyads


@pytest.fixture(scope="module")
def sarrus_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("sarrus")
    t, s = d / "t.json", d / "s.json"
    argv = ["task", "R-[3R|3R]-(RR,R)", "-m", "3", "-o", str(t), "--seed", "7"]
    for c in SARRUS_TREE:
        argv += ["--constraint", c]
    assert main(argv) == 0
    assert main(["solve", str(t), "--starts", "6", "--jobs", "1", "-o", str(s)]) == 0
    return d, t, s


def test_check_verifies_a_loop_solution_by_both_paths_and_refuses_a_broken_one(sarrus_files,
                                                                               capsys):
    d, t, s = sarrus_files
    capsys.readouterr()
    assert main(["check", "R-[3R|3R]-(RR,R)", str(t), str(s)]) == 0
    out = capsys.readouterr().out
    assert "NOT verified" not in out and "L1 closed to" in out
    data = json.loads(s.read_text())
    data["solutions"][0]["joints"][5]["screws"][0]["values"][0] += 0.01      # R6 at position 2
    bad = d / "bad.json"
    bad.write_text(json.dumps(data))
    assert main(["check", "R-[3R|3R]-(RR,R)", str(t), str(bad)]) == 1
    assert "solution 1: NOT verified" in capsys.readouterr().out


def test_mjcf_closes_the_loop_with_a_weld_that_holds_in_mujoco(sarrus_files, capsys):
    """The MJCF export: the closing path's end welded to the main path's, its joints passive;
    MuJoCo holds every keyframe for 1000 steps with the loop closed (relative pose of the
    two ends as at qpos 0, to 1e-4) and every tip at its task pose."""
    mujoco = pytest.importorskip("mujoco")
    d, t, s = sarrus_files
    xml = d / "s.xml"
    assert main(["export", str(s), "--format", "mjcf", "-o", str(xml)]) == 0
    text = xml.read_text()
    assert '<weld body1="R4_link" body2="R7_link"' in text and 'name="L1.closing"' in text
    m = mujoco.MjModel.from_xml_path(str(xml))
    data = mujoco.MjData(m)
    assert m.nu == 7 and m.nq == 10 and m.neq == 1       # R5-R7 passive
    a, b = m.body("R4_link").id, m.body("R7_link").id

    def rel():
        Ra = data.xmat[a].reshape(3, 3)
        return np.concatenate([Ra.T @ (data.xpos[b] - data.xpos[a]),
                               (Ra.T @ data.xmat[b].reshape(3, 3)).ravel()])
    mujoco.mj_forward(m, data)
    ref = rel()
    from treesynth_cas.task import load_task
    poses = load_task(t).poses
    for k in range(m.nkey):
        mujoco.mj_resetDataKeyframe(m, data, k)
        mujoco.mj_forward(m, data)
        assert np.abs(rel() - ref).max() < 1e-12
        for _ in range(1000):
            mujoco.mj_step(m, data)
        assert np.abs(rel() - ref).max() < 1e-4
        for ee in ("E1", "E2"):
            want = _dq_matrix(poses[ee][k])[:3, 3]
            assert np.abs(data.site(ee).xpos - want).max() < 1e-3


def test_urdf_says_it_cannot_close_the_loop_and_still_loads(sarrus_files, capsys):
    yourdfpy = pytest.importorskip("yourdfpy")
    d, _, s = sarrus_files
    urdf = d / "s.urdf"
    assert main(["export", str(s), "--format", "urdf", "-o", str(urdf)]) == 0
    assert "URDF cannot close" in urdf.read_text() and "R4 and R7" in urdf.read_text()
    robot = yourdfpy.URDF.load(str(urdf))
    assert "L1.closing" in robot.link_map and len(robot.actuated_joints) == 10
    assert main(["export", str(s), "--format", "dh", "-o", str(d / "s.txt")]) == 2


def test_solve_refuses_by_name_what_it_does_not_take_with_loops(sarrus_files, capsys):
    _, t, _ = sarrus_files
    assert main(["solve", str(t), "--max-step", "0.5", "--starts", "2"]) == 2
    assert "motion conditions is not taken with loops yet" in capsys.readouterr().err
    assert main(["parse", "[RR|RR]", "--root", "E1"]) == 2


@pytest.mark.parametrize("topology, substitute", [("[PP|PP]-RR", "P"), ("R-[S|E]-RR", "R"),
                                                  ("RR-[RRR|RR]", "RR")])
def test_other_loops_solve_end_to_end_and_check(topology, substitute, tmp_path, capsys):
    """Loops whose paths are other joints: two slide pairs (a motion degenerate for each
    PP: its plane is free), a spherical against a planar joint (their common rotation), and
    a trivial loop of unequal paths; every design written checks."""
    task, sols = _solve_file(tmp_path, capsys, topology, 3, seed=1, starts="6")
    (lp,) = sols["loops"]
    assert lp["substitute"] == substitute and sols["solutions"]
    assert main(["check", topology, str(tmp_path / "t.json"), str(tmp_path / "s.json")]) == 0


def test_plot_draws_a_loop_solution_with_the_graph_s_names(sarrus_files, capsys):
    """`plot` of a Sarrus design: its graph's joint names on the axes (R1-R10, the tree's
    own numbering not shown), the closing branch as a path of its own labelled L1.closing,
    task frames at E1 and E2 only; the picture has every path's colour."""
    pytest.importorskip("matplotlib")
    import matplotlib.colors as mc
    from PIL import Image
    from treesynth_cas.palette import path_colour
    d, _, s = sarrus_files
    png = d / "s.png"
    assert main(["plot", str(s), "-o", str(png), "--positions", "1,3"]) == 0
    px = np.asarray(Image.open(png).convert("RGB")).astype(int)
    for i in range(3):                       # E1's, E2's and the closing path's colours
        want = np.array(mc.to_rgb(path_colour(i))) * 255
        assert (np.abs(px - want).max(axis=2) < 12).sum() > 50, i
    from treesynth_cas.cli.linkage_results import _graph_solution, _export_tips
    from treesynth_cas.plot import mechanism_figure
    from types import SimpleNamespace
    args = SimpleNamespace(solutions=str(s), solution=1, task=None)
    data, graph, task, t, named, stands, welds, _ = _graph_solution(args)
    poses = {ee: task.poses[w] for ee, w in stands.items() if w in task.poses}
    tips = _export_tips(graph, named, stands, welds, task)
    poses.update({ee: [tips[ee]] * task.m for ee, w in stands.items() if w not in task.poses})
    fig = mechanism_figure(t, named, poses, "t", [1], None, stands,
                           {ee for ee, w in stands.items() if w in task.poses})
    (ax,) = [a for a in fig.axes if a.name == "3d"]
    texts = {x.get_text().strip() for x in ax.texts}
    assert {f"R{i}" for i in range(1, 11)} | {"E1", "E2", "L1.closing"} <= texts
    assert "E3" not in texts


def test_rank_orders_loop_designs_by_their_bodies_criteria(sarrus_files, capsys):
    """`rank` of a file with loops: each design's criteria on the bodies the export builds
    (the closing branch's links among them); the written order still checks."""
    d, t, s = sarrus_files
    out = d / "ranked.json"
    capsys.readouterr()
    assert main(["rank", str(s), "--by", "clearance", "-o", str(out)]) == 0
    said = capsys.readouterr().out
    assert "ordered by clearance" in said
    data = json.loads(out.read_text())
    clear = [e["criteria"]["clearance"] for e in data["solutions"]]
    assert clear == sorted(clear, reverse=True)
    assert main(["check", "R-[3R|3R]-(RR,R)", str(t), str(out)]) == 0


def test_a_sarrus_chain_at_its_tree_s_own_m_has_finitely_many_trees(tmp_path, capsys):
    """RR-[3R|3R]-R becomes RRPR, whose m is 8: the tree's solutions are finite, and every
    one gets its two Sarrus branches and checks."""
    t, s = tmp_path / "t.json", tmp_path / "s.json"
    assert main(["task", "RR-[3R|3R]-R", "--constraint", "parallel R3 R4 R5", "--constraint",
                 "parallel R6 R7 R8", "-o", str(t), "--seed", "2"]) == 0
    assert json.loads(t.read_text())["end_effectors"]["E1"].__len__() == 8
    assert main(["solve", str(t), "--starts", "8", "--jobs", "1", "-o", str(s)]) == 0
    data = json.loads(s.read_text())
    assert data["tree"]["topology"] == "RRPR" and data["solutions"]
    assert main(["check", "RR-[3R|3R]-R", str(t), str(s)]) == 0


def test_a_signal_while_loops_are_made_keeps_the_designs_made(sarrus_files, tmp_path):
    """SIGINT during `solve` of a loop task: exit 130, one line on stderr, and the file
    whole with the designs made so far, which check."""
    import signal
    import subprocess
    import sys
    import time
    _, t, _ = sarrus_files
    out = tmp_path / "s.json"
    proc = subprocess.Popen([sys.executable, "-m", "treesynth_cas.cli", "solve", str(t),
                             "--starts", "64", "--jobs", "1", "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = proc.stderr.readline()      # the run's warning: the system is loaded, it runs
    assert "warning" in first, first
    time.sleep(1.5)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    stderr = first + stderr
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "stopped by SIGINT" in stderr
    data = json.loads(out.read_text())
    assert len(data["solutions"]) < 64
    assert main(["check", "R-[3R|3R]-(RR,R)", str(t), str(out)]) == 0
