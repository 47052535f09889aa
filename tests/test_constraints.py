"""Design constraints between joint axes (issue 15): the data, the counts by exact rank
against a floating-point second derivation, and two classical problems solved with
them -- the planar and the spherical Burmester problems -- against independent
computations of their centre points."""

import importlib.util
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from treesynth_cas import constraints as C
from treesynth_cas import dualquat as dq
from treesynth_cas.analysis import analyze
from treesynth_cas.counts import tree_counts
from treesynth_cas.equations import compile
from treesynth_cas.files import TreesynthWarning
from treesynth_cas.ranks import rank_counts
from treesynth_cas.solver import solve
from treesynth_cas.task import feasible_task
from treesynth_cas.topology import parse

_spec = importlib.util.spec_from_file_location("helpers", Path(__file__).with_name("helpers.py"))
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)


def plan(topology, *texts):
    return C.resolve([C.parse(t, f"--constraint {i + 1}") for i, t in enumerate(texts)],
                     parse(topology))


# -- the data and its errors ----------------------------------------------------------------

@pytest.mark.parametrize("text, kind, joints, numbers", [
    ("parallel R4 R5 R6", "parallel", ("R4", "R5", "R6"), {}),
    ("direction R1 0 0 1", "direction", ("R1",), {"vector": (0.0, 0.0, 1.0)}),
    ("through R2 0.5 0 0", "through", ("R2",), {"point": (0.5, 0.0, 0.0)}),
    ("distance R3 R4 0.04", "distance", ("R3", "R4"), {"value": 0.04}),
    ("angle R1, R2, 30", "angle", ("R1", "R2"), {"value": 30.0}),
    ("line R1 1 2 3 0 0 1", "line", ("R1",), {"point": (1.0, 2.0, 3.0), "vector": (0.0, 0.0, 1.0)}),
])
def test_constraints_are_read_from_text_and_written_back(text, kind, joints, numbers):
    c = C.parse(text)
    assert (c.kind, c.joints) == (kind, joints)
    for key, v in numbers.items():
        assert getattr(c, key) == v
    assert C.from_dict(c.to_dict(), "file") == c
    assert C.parse(c.text) == c


@pytest.mark.parametrize("texts, where, says", [
    (["parallel R3 R9"], "--constraint 1", "has no joint R9 (its joints: R1, R2, R3"),
    (["frob R1"], "--constraint 1", "unknown kind 'frob'"),
    (["parallel R1"], "--constraint 1", "parallel takes at least 2 joint(s), not 1"),
    (["direction R1 0 0"], "--constraint 1", "then vector(3): 3 number(s)"),
    (["direction R1 0 0 0"], "--constraint 1", "the vector is zero"),
    (["angle R1 R2 200"], "--constraint 1", "between 0 and 180 degrees"),
    (["distance R1 R2 -1"], "--constraint 1", "cannot be negative"),
    (["parallel R1 R1"], "--constraint 1", "names joint R1 twice"),
    (["parallel R1 R2", "parallel R2 R1"], "--constraint 2", "repeats constraint 'parallel R1 R2'"),
    (["direction R1 0 0 1", "direction R1 1 0 0"], "--constraint 2", "contradicts"),
    (["parallel R1 R2", "perpendicular R1 R2"], "--constraint 2", "are parallel"),
    (["parallel R3 R4", "intersect R3 R4"], "--constraint 2", "parallel axes do not meet"),
    (["through R1 0 0 0", "through R1 1 0 0"], "--constraint 2", "write 'line J"),
])
def test_a_bad_constraint_is_one_message_that_names_it(texts, where, says):
    with pytest.raises(C.ConstraintError) as err:
        plan("RR-(RR,R,R)", *texts)
    assert where in str(err.value) and says in str(err.value)


@pytest.mark.parametrize("topology, text, says", [
    ("TS", "parallel T1 S1", "universal (Hooke) joint, which has no single axis"),
    ("PRR", "through P1 0 0 0", "prismatic joint: it has a direction but no axis line"),
    ("PRR", "intersect P1 R2", "takes joints with a line (R, H, C)"),
    ("RE", "through E2 0 0 0", "planar joint: it has a direction but no axis line"),
    ("RE", "concurrent R1 E2", "takes joints with a line (R, H, C)"),
])
def test_a_constraint_needs_joints_with_the_axis_it_speaks_of(topology, text, says):
    with pytest.raises(C.ConstraintError, match=r"\(--constraint 1\)") as err:
        plan(topology, text)
    assert says in str(err.value)


# contradictions the statements do not show by themselves: no axes satisfy the equations
@pytest.mark.parametrize("topology, texts, culprit, partners", [
    ("RR", ["angle R1 R2 30", "angle R1 R2 45"], 2, [1]),
    ("RR", ["perpendicular R1 R2", "angle R1 R2 45"], 2, [1]),
    ("RR", ["intersect R1 R2", "distance R1 R2 1"], 2, [1]),
    ("RR", ["distance R1 R2 1", "distance R1 R2 2"], 2, [1]),
    ("RR", ["through R1 0 0 0", "through R2 0 0 0", "distance R1 R2 1"], 3, [1, 2]),
    ("RR", ["concurrent R1 R2", "distance R1 R2 1"], 2, [1]),
    ("RRR", ["angle R1 R2 30", "angle R2 R3 30", "angle R1 R3 80"], 3, [1, 2]),
    ("RRR", ["distance R1 R2 1", "parallel R2 R3", "perpendicular R1 R3", "direction R1 0 0 1",
             "angle R1 R2 20"], 5, [3, 2]),
    ("RR-(RR,R,R)", ["parallel R3 R4", "angle R5 R6 10", "direction R1 0 0 1",
                     "perpendicular R5 R6"], 4, [2]),
])
def test_a_contradiction_is_found_by_the_equations_and_named(topology, texts, culprit, partners):
    """The first constraint that leaves the equations without a real solution is named,
    with the fewest earlier ones it cannot hold with (constraints on other joints aside)."""
    with pytest.raises(C.ConstraintError) as err:
        plan(topology, *texts)
    msg = str(err.value)
    assert msg.startswith(f"constraint '{texts[culprit - 1]}' (--constraint {culprit}): "
                          "contradicts "), msg
    named = [int(n) for n in re.findall(r"\(--constraint (\d+)\)", msg)[1:]]
    assert sorted(named) == sorted(partners), msg
    assert "no axes satisfy them together" in msg


@pytest.mark.parametrize("topology, texts, implied, by", [
    ("RRR", ["perpendicular R1 R2", "parallel R2 R3", "perpendicular R1 R3"], 3, [1, 2]),
    ("RRR", ["parallel R1 R2", "parallel R2 R3", "parallel R1 R3"], 3, [1, 2]),
    ("RRR", ["direction R1 0 0 1", "direction R2 0 1 0", "direction R3 1 0 0",
             "perpendicular R2 R3"], 4, [2, 3]),
    ("RRR", ["through R1 0 0 0", "through R2 0 0 0", "intersect R1 R2"], 3, [1, 2]),
    ("RRR", ["concurrent R1 R2 R3", "intersect R1 R3"], 2, [1]),
    ("RR", ["direction R1 0 0 1", "direction R2 1 0 0", "perpendicular R1 R2"], 3, [1, 2]),
    ("RR", ["line R1 0 0 0 0 0 1", "line R2 1 0 0 0 1 0", "distance R1 R2 1"], 3, [1, 2]),
    ("RR", ["line R1 0 0 0 0 0 1", "line R2 1 0 0 0 1 0", "angle R1 R2 90"], 3, [1, 2]),
])
def test_a_redundant_constraint_is_named_and_dropped(topology, texts, implied, by):
    """A constraint that those before it already imply changes no rank: one warning that
    names it (and, found by rank, the fewest that imply it); it is dropped, so the
    equations stay square and the counts are those without it."""
    with pytest.warns(TreesynthWarning) as caught:
        p = plan(topology, *texts)
    (w,) = [str(x.message) for x in caught]
    assert w.startswith(f"constraint '{texts[implied - 1]}' (--constraint {implied}): follows "
                        "from "), w
    assert w.endswith("it is dropped")
    if by is not None:
        assert sorted(int(n) for n in re.findall(r"\(--constraint (\d+)\)", w)[1:]) == by, w
    assert len(p.items) == len(texts) - 1
    others = [t for i, t in enumerate(texts, start=1) if i != implied]
    assert analyze(topology, p).counts.m == analyze(topology, plan(topology, *others)).counts.m


def test_consistent_constraints_say_nothing(recwarn):
    p = plan("RR-(RR,R,R)", "distance R1 R2 0.5", "angle R1 R2 30", "perpendicular R3 R4",
             "through R5 1 2 3", "direction R6 0 1 0", "intersect R5 R6", "distance R3 R4 2",
             "angle R1 R3 60")
    assert len(p.items) == 8 and not recwarn.list


def test_constraints_the_placements_cannot_hold_together_are_refused():
    """Intersections that close a cycle (a triangle, or axes through one point) have no
    placement here: refused, naming the one that closes it, not counted wrong."""
    with pytest.raises(C.ConstraintError, match=r"'intersect R3 R1' \(--constraint 3\): the counts"):
        plan("RRR", "intersect R1 R2", "intersect R2 R3", "intersect R3 R1")
    assert plan("RRR", "perpendicular R1 R2", "perpendicular R2 R3", "perpendicular R1 R3")


def test_special_numbers_are_other_kinds():
    p = plan("RRR", "angle R1 R2 90", "angle R2 R3 180", "concurrent R1 R3")
    assert [c.kind for c in p.items] == ["perpendicular", "parallel", "intersect"]
    assert plan("RR", "distance R1 R2 0").items[0].kind == "intersect"


# -- counts: exact ranks against floating-point ranks of the compiled equations ------------

def float_ranks(topology, constraints, K):
    """(rank of the design rows on the constrained set, the joint-value columns' share)
    of the compiled equations at K + 1 positions at a random constrained mechanism: the
    rank of [design rows; constraint rows] minus that of the constraint rows (the
    structural ones and a joint's own rows at each position, E's n . t = 0), by SVD."""
    s = compile(topology, K + 1, constraints=constraints)
    x, poses = feasible_task(s, seed=3)
    J = np.asarray(s.jacobian(x, s.task_vector(poses))[1].full())
    pos = np.asarray(s.layout.r_position)
    design = pos > 0
    design &= np.array([".c" not in n.split(".k")[-1] for n in s.layout.r_names])
    structural = ~design

    def rank(A):
        sv = np.linalg.svd(A, compute_uv=False)
        return int(np.sum(sv > 1e-9 * sv[0])) if sv.size else 0
    return rank(J) - rank(J[structural]), rank(J[design][:, s.layout.n_structural:])


@pytest.mark.parametrize("topology, constraints", [
    ("RR", ["direction R1 0 0 1", "direction R2 0 0 1"]),
    ("RR", ["through R1 0 0 0", "through R2 0 0 0"]),
    ("RR", ["perpendicular R1 R2"]),
    ("RR", ["intersect R1 R2"]),
    ("RR", ["angle R1 R2 30"]),
    ("RR", ["distance R1 R2 0.3"]),
    ("RR", ["line R1 0 0 0 1 1 0"]),
    ("RRR", ["parallel R2 R3", "perpendicular R1 R2"]),
    ("RRR", ["concurrent R1 R2 R3"]),
    ("RRR", ["parallel R1 R2", "distance R1 R2 0.2"]),
    ("PRR", ["direction P1 0 0 1", "parallel R2 R3"]),
    ("RE", ["direction E2 0 0 1"]),
    ("RRE", ["perpendicular R1 E3", "parallel R2 E3"]),
    ("RR-(RR,R,R)", ["parallel R3 R4", "intersect R5 R6"]),
    ("R-(RR,RR)", ["concurrent R2 R4", "direction R1 0 1 0"]),
])
def test_counts_with_constraints_match_floating_point_ranks(topology, constraints):
    t = parse(topology)
    p = C.resolve([C.parse(c) for c in constraints], t)
    exact = rank_counts(t, plan=p)
    K = exact.configurations
    design_rank, _ = float_ranks(topology, constraints, K)
    assert design_rank == exact.ns + K * exact.nj
    c = tree_counts(t, p)
    assert c.c == rank_counts(t).ns - exact.ns
    assert c.c > 0


@pytest.mark.parametrize("topology, constraints, m, L", [
    ("RR", ["direction R1 0 0 1", "direction R2 0 0 1"], 5, "SE(2)"),   # Burmester
    ("RR", ["through R1 0 0 0", "through R2 0 0 0"], 5, "SO(3)"),       # spherical Burmester
    ("RRR", ["direction R1 0 0 1", "parallel R1 R2 R3"], "inf", "SE(2)"),  # fills its plane
])
def test_constraints_shrink_the_locus_space_and_set_m(topology, constraints, m, L):
    a = analyze(topology, plan(topology, *constraints))
    assert str(a.counts.m) == str(m) if m != "inf" else not a.counts.m.is_finite
    d = json.loads(json.dumps(a.to_dict()))
    assert d["counts"]["c"] == a.counts.c and len(d["constraints"]) == len(constraints)
    assert a.counts.L == L
    assert any(f"locus space {L}" in msg for msg in a.messages)


def test_the_equations_are_square_where_the_counts_say_so():
    for topology, constraints in [("RR", ["direction R1 0 0 1", "direction R2 0 0 1"]),
                                  ("RR", ["through R1 0 0 0", "through R2 0 0 0"]),
                                  ("RRR-(RR,RR)", ["concurrent R1 R2 R3", "parallel R4 R5"])]:
        s = compile(topology, None if topology == "RR" else 4, constraints=constraints)
        x, poses = feasible_task(s, seed=0)
        J = np.asarray(s.jacobian(x, s.task_vector(poses))[1].full())
        assert s.max_residual(x, s.task_vector(poses)) < 1e-12
        assert np.linalg.matrix_rank(J) == J.shape[0]
        if topology == "RR":
            assert s.square


# -- the planar Burmester problem ----------------------------------------------------------

def planar_task(seed, n=5):
    rng = np.random.default_rng(seed)
    poses = []
    for _ in range(n):
        phi = rng.uniform(-1.5, 1.5)
        q = [math.cos(phi / 2), 0.0, 0.0, math.sin(phi / 2)]
        poses.append(np.array(dq.from_rotation_translation(q, [*rng.uniform(-1, 1, 2), 0.0])))
    return {"E1": poses}


def planar_displacements(poses):
    """(R_k, t_k) of D_1k = P_k P_1^-1 as 2 x 2 rotations and 2-vectors."""
    out = []
    for P in poses["E1"][1:]:
        D = dq.dqmul(P, dq.dqconj(poses["E1"][0]))
        phi = 2 * math.atan2(D[3], D[0])
        t = dq.translation(D)
        out.append((np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]]),
                    np.array(t[:2])))
    return out


def _newton_all(F, J, z, iterations=50):
    """Newton from every row of z at once (square systems; a singular Jacobian, which
    random points never meet exactly, is nudged by 1e-12)."""
    eye = 1e-12 * np.eye(z.shape[1])
    for _ in range(iterations):
        z = z - np.linalg.solve(J(z) + eye, F(z)[..., None])[..., 0]
        z[~np.all(np.isfinite(z), axis=1)] = 0.0
    return z


def _distinct(z, ok, tol=1e-6):
    found = []
    for w in z[ok]:
        if not any(np.linalg.norm(w - v) < tol * (1 + np.linalg.norm(w)) for v in found):
            found.append(w)
    return found


def centre_points(poses, starts=4000, seed=0):
    """Every (a, b) with |R_k b + t_k - a| = |b - a| for k = 2..5 (the centre-point
    equations of the five-position planar dyad), by Newton from many random points
    spread over a large box: plain numpy, no treesynth code."""
    Ds = planar_displacements(poses)
    R = np.array([d[0] for d in Ds])
    t = np.array([d[1] for d in Ds])

    def F(z):
        a, b = z[:, None, :2], z[:, None, 2:]
        m = np.einsum("kij,nj->nki", R, z[:, 2:]) + t[None] - a
        return np.sum(m ** 2, axis=2) - np.sum((b - a) ** 2, axis=2)

    def J(z):
        a, b = z[:, None, :2], z[:, None, 2:]
        m = np.einsum("kij,nj->nki", R, z[:, 2:]) + t[None] - a
        da = -2 * m + 2 * (b - a)
        db = 2 * np.einsum("kji,nkj->nki", R, m) - 2 * (b - a)
        return np.concatenate([da, db], axis=2)
    rng = np.random.default_rng(seed)
    z = rng.uniform(-1, 1, (starts, 4)) * rng.choice([1.0, 5.0, 50.0], (starts, 1))
    z = _newton_all(F, J, z)
    ok = np.all(np.isfinite(z), axis=1) & (np.max(np.abs(F(z)), axis=1) < 1e-9)
    return _distinct(z, ok)


def foot(s, s0):
    s, s0 = np.asarray(s, float), np.asarray(s0, float)
    return np.cross(s, s0) / (s @ s)


@pytest.fixture(scope="module")
def burmester():
    return compile("RR", constraints=["direction R1 0 0 1", "direction R2 0 0 1"])


@pytest.mark.parametrize("seed", [3, 4])
def test_planar_rr_dyads_are_the_burmester_pairs(burmester, seed):
    """Planar RR (both axes along z), five planar poses: m = 5, at most 4 real
    solutions (Burmester), and each is a pair of Burmester points (fixed pivot, moving
    pivot at the first pose) of the independent centre-point computation, all of them
    found within ten times the task's size (seeds 1-6: 2, 2, 4, 4, 4, 2; seed 3's fourth
    pair, its moving pivot 57 task sizes away, is found too, but not asserted)."""
    assert burmester.m == 5 and burmester.square
    poses = planar_task(seed)
    out = solve(burmester, poses, starts=200, seed=0, jobs=1)
    ours = []
    for sol in out.solutions:
        (u1, _), (u2, _) = (burmester.joints_of(sol.x)[j] for j in ("R1", "R2"))
        assert abs(abs(u1["s"][2]) - 1) < 1e-9 and abs(abs(u2["s"][2]) - 1) < 1e-9
        ours.append(np.concatenate([foot(u1["s"], u1["s0"])[:2], foot(u2["s"], u2["s0"])[:2]]))
    theirs = centre_points(poses)
    assert 1 <= len(ours) <= 4 and len(theirs) <= 4
    for z in ours:
        assert min(np.linalg.norm(z - w) for w in theirs) < 1e-7
    # the starts are drawn near the task (a box a quarter of its size): every pair within
    # ten times its size must be found; one far away (seed 3: 57) may be missed
    for w in theirs:
        if np.max(np.abs(w)) < 10:
            assert min(np.linalg.norm(z - w) for z in ours) < 1e-7, (w, ours)


# -- the spherical Burmester problem -------------------------------------------------------

def spherical_task(seed, n=5):
    rng = np.random.default_rng(seed)
    poses = []
    for _ in range(n):
        q = rng.normal(size=4)
        poses.append(np.array(dq.from_rotation_translation(q / np.linalg.norm(q), [0, 0, 0])))
    return {"E1": poses}


def cone_axes(poses, starts=3000, seed=0):
    """Every pair of unit axes (a, b), up to sign, with (R_k b) . a = b . a for k = 2..5
    (the fixed and moving axes of a spherical RR dyad at five orientations), by Newton
    on the six equations with |a| = |b| = 1: plain numpy, no treesynth code."""
    Rs = []
    for P in poses["E1"][1:]:
        D = dq.dqmul(P, dq.dqconj(poses["E1"][0]))
        w, x, y, z = D[:4]
        Rs.append(np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]))
    R = np.array(Rs)

    def F(z):
        a, b = z[:, :3], z[:, 3:]
        Rb = np.einsum("kij,nj->nki", R, b)
        return np.concatenate([np.einsum("nki,ni->nk", Rb, a) - np.sum(a * b, 1)[:, None],
                               np.sum(a * a, 1)[:, None] - 1, np.sum(b * b, 1)[:, None] - 1], 1)

    def J(z):
        a, b = z[:, :3], z[:, 3:]
        Rb = np.einsum("kij,nj->nki", R, b)
        RTa = np.einsum("kji,nj->nki", R, a)
        top = np.concatenate([Rb - b[:, None], RTa - a[:, None]], axis=2)
        zero = np.zeros_like(a)
        return np.concatenate([top, np.concatenate([2 * a, zero], 1)[:, None],
                               np.concatenate([zero, 2 * b], 1)[:, None]], axis=1)
    rng = np.random.default_rng(seed)
    z = _newton_all(F, J, rng.normal(size=(starts, 6)))
    ok = np.all(np.isfinite(z), axis=1) & (np.max(np.abs(F(z)), axis=1) < 1e-9)
    ia = np.argmax(np.abs(z[:, :3]), axis=1)
    ib = np.argmax(np.abs(z[:, 3:]), axis=1)
    n = np.arange(len(z))
    z = np.concatenate([z[:, :3] * np.sign(z[n, ia])[:, None],
                        z[:, 3:] * np.sign(z[n, 3 + ib])[:, None]], axis=1)
    return _distinct(z, ok)


@pytest.fixture(scope="module")
def spherical():
    return compile("RR", constraints=["through R1 0 0 0", "through R2 0 0 0"])


@pytest.mark.parametrize("seed", [3])
def test_spherical_rr_dyads_are_the_cone_axes(spherical, seed):
    """Spherical RR (both axes through the origin), five orientations: m = 5 (derived:
    (ns 8 - c 4) / (d 3 - nj 2) + 1), and the solutions are exactly the pairs of axes of
    the independent computation (on six random tasks, seeds 1-6: 2, 2, 4, 2, 2, 2 real
    pairs, 2026-12-16)."""
    assert spherical.m == 5 and spherical.square
    poses = spherical_task(seed)
    out = solve(spherical, poses, starts=300, seed=0, jobs=1)
    ours = []
    for sol in out.solutions:
        (u1, _), (u2, _) = (spherical.joints_of(sol.x)[j] for j in ("R1", "R2"))
        a, b = np.asarray(u1["s"]), np.asarray(u2["s"])
        assert np.linalg.norm(u1["s0"]) < 1e-9 and np.linalg.norm(u2["s0"]) < 1e-9
        ours.append(np.concatenate([a * np.sign(a[np.argmax(np.abs(a))]),
                                    b * np.sign(b[np.argmax(np.abs(b))])]))
    theirs = cone_axes(poses)
    assert len(ours) >= 1
    assert len(ours) == len(theirs), (ours, theirs)      # directions are bounded: all found
    for z in ours:
        assert min(np.linalg.norm(z - w) for w in theirs) < 1e-7


# -- an anthropomorphic finger -----------------------------------------------------------------

FINGER = ["perpendicular R2 R3", "parallel R3 R4 R5", "through R3 1.0 0 0",
          "through R4 1.4 0 0.1", "through R5 1.7 0 0.25"]


def test_a_finger_with_parallel_flexion_axes_is_solved():
    """A 5R finger: a free axis, an abduction axis perpendicular to three parallel flexion
    axes, each flexion axis through a given point (what would move nothing otherwise:
    a planar 3R reaches every planar motion wherever its axes are).  m = 10 by rank
    (ns 20 - c 11 = 9 = (m - 1)(6 - 5)); the solutions reach every pose by plain 4x4
    matrices and hold every constraint.  (Seeds 1-8, 256 starts each, 2026-12-17: 6, 10,
    72, 21, 78, 30, 44, 44 solutions, the generating mechanism among them every time.)"""
    finger = compile("5R", constraints=FINGER)
    assert finger.m == 10 and finger.square
    _, poses = feasible_task(finger, seed=3)
    out = solve(finger, poses, starts=48, seed=0, jobs=1)
    assert out.solutions
    P = [helpers.dq_matrix(q) for q in np.asarray(poses["E1"])]
    for sol in out.solutions:
        J = {j["name"]: j["screws"][0] for j in finger.mechanism(sol.x)}
        for k in range(1, 10):
            M = np.eye(4)
            for name in ("R1", "R2", "R3", "R4", "R5"):
                M = M @ helpers.revolute(J[name]["s"], J[name]["s0"], J[name]["values"][k - 1])
            np.testing.assert_allclose(M, P[k] @ np.linalg.inv(P[0]), atol=1e-9)
        s = {n: np.asarray(J[n]["s"]) for n in J}
        assert abs(s["R2"] @ s["R3"]) < 1e-12
        assert max(np.linalg.norm(np.cross(s["R3"], s[n])) for n in ("R4", "R5")) < 1e-12
        for n, point in (("R3", (1.0, 0, 0)), ("R4", (1.4, 0, 0.1)), ("R5", (1.7, 0, 0.25))):
            np.testing.assert_allclose(np.cross(point, s[n]), J[n]["s0"], atol=1e-12)


def test_a_planar_pair_with_its_normal_given_is_solved():
    """RE with the planar pair's normal along z (c = 2: m = (6 - 2) / (6 - 4) + 1 = 3):
    every solution reaches every pose by plain 4x4 matrices (the R, then the E's two
    slides and its rotation) and keeps the normal where it was put."""
    s = compile("RE", constraints=["direction E2 0 0 1"])
    assert s.m == 3 and s.square
    _, poses = feasible_task(s, seed=2)
    out = solve(s, poses, starts=32, seed=0, jobs=1)
    assert out.solutions
    for sol in out.solutions:
        normal = {j["name"]: j["screws"] for j in s.mechanism(sol.x)}["E2"][2]["s"]
        np.testing.assert_allclose(normal, [0, 0, 1], atol=1e-12)
        assert helpers.reaches(s, poses, sol)


# -- the command line and task files -------------------------------------------------------

_run = helpers.run_cli


@pytest.mark.parametrize("argv, words", [
    (["analyze", "RR", "--constraint", "parallel R1 R9"], "(--constraint 1): RR has no joint R9"),
    (["analyze", "RR", "--constraint", "parallel R1 R2", "--constraint", "angle R1 R2 10"],
     "'angle R1 R2 10' (--constraint 2): R1 and R2 are parallel"),
    (["analyze", "TS", "--constraint", "direction T1 0 0 1"], "has no single axis"),
    (["task", "RR", "--constraint", "frob R1", "-o", "never.json"], "unknown kind 'frob'"),
    (["compile", "RR", "--constraint", "through R1 0 0", "-o", "never"], "point(3)"),
    (["solve", "--constraint", "direction R7 0 0 1"], "RR-(RR,R,R) has no joint R7"),
])
def test_a_bad_constraint_on_the_command_line_is_one_line_and_exit_2(argv, words, capsys,
                                                                      tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out = _run(argv, capsys)
    assert code == 2 and words in out.err and "Traceback" not in out.err, out.err
    assert len(out.err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", [["analyze", "RR"], ["solve", "RR-(RR,R,R)", "TASK"],
                                     ["task", "RR", "-o", "never.json"]])
@pytest.mark.parametrize("texts, words", [
    (["angle R1 R2 30", "angle R1 R2 45"], "'angle R1 R2 45' (--constraint 2): contradicts "
     "'angle R1 R2 30' (--constraint 1): no axes satisfy them together"),
    (["perpendicular R1 R2", "angle R1 R2 45"], "contradicts 'perpendicular R1 R2'"),
    (["intersect R1 R2", "distance R1 R2 1"], "contradicts 'intersect R1 R2'"),
    (["through R1 0 0 0", "through R2 0 0 0", "distance R1 R2 1"],
     "'distance R1 R2 1' (--constraint 3): contradicts"),
    (["angle R1 R2 30", "distance R1 R2 1e300"],
     "distance R1 R2 1e300': value 1e+300 is beyond the bound of 1e+06"),
    (["direction R1 1e200 0 0"], "vector 1e+200 is beyond the bound of 1e+06"),
])
def test_contradictions_and_unbounded_numbers_are_one_line_and_exit_2(
        command, texts, words, capsys, tmp_path, monkeypatch):
    """On every command: one line, exit 2, nothing written (a distance of 1e300 had
    raised LinAlgError with LAPACK's lines on stdout; a direction of 1e200 overflowed)."""
    monkeypatch.chdir(tmp_path)
    if "TASK" in command:
        assert _run(["task", "RR-(RR,R,R)", "-o", str(tmp_path / "t.json")], capsys)[0] == 0
        command = [str(tmp_path / "t.json") if a == "TASK" else a for a in command]
    before = sorted(tmp_path.iterdir())
    argv = command + [a for t in texts for a in ("--constraint", t)]
    code, out = _run(argv, capsys)
    assert code == 2 and words in out.err and "Traceback" not in out.err, out.err
    assert len(out.err.strip().splitlines()) == 1 and out.out == ""
    assert sorted(tmp_path.iterdir()) == before


def test_a_redundant_constraint_is_a_warning_on_the_command_line(capsys, tmp_path):
    code, out = _run(["analyze", "RRR", "--constraint", "parallel R1 R2", "--constraint",
                      "parallel R2 R3", "--constraint", "parallel R1 R3"], capsys)
    assert code == 0
    assert out.err == ("treesynth analyze: warning: constraint 'parallel R1 R3' (--constraint 3): "
                       "follows from 'parallel R1 R2' (--constraint 1) and 'parallel R2 R3' "
                       "(--constraint 2) (it changes no rank: the constraints before it already "
                       "make it hold); it is dropped\n")
    code, again = _run(["analyze", "RRR", "--constraint", "parallel R1 R2", "--constraint",
                        "parallel R2 R3"], capsys)
    assert again.out == out.out


@pytest.mark.parametrize("entry, words", [
    ({"kind": "direction", "joints": ["R1"], "vector": ["1", 0, 0]}, "vector must be a number, not \"1\""),
    ({"kind": "direction", "joints": ["R1"], "vector": [True, 0, 0]}, "vector must be a number, not true"),
    ({"kind": "distance", "joints": ["R1", "R2"], "value": "0.5"}, "value must be a number"),
    ({"kind": "distance", "joints": ["R1", "R2"], "value": 2e6}, "beyond the bound of 1e+06"),
    ({"kind": "through", "joint": "R1", "joints": ["R2"], "point": [0, 0, 0]},
     "both 'joint' and 'joints'; give one of them"),
])
def test_a_task_files_constraint_numbers_are_json_numbers_within_bounds(entry, words, capsys,
                                                                       tmp_path):
    from treesynth_cas.constraints.spec import MAX_NUMBER
    from treesynth_cas.task import MAX_COORDINATE
    assert MAX_NUMBER == MAX_COORDINATE
    task = tmp_path / "t.json"
    assert _run(["task", "RR", "--seed", "1", "-o", str(task)], capsys)[0] == 0
    data = json.loads(task.read_text())
    data["constraints"] = [entry]
    task.write_text(json.dumps(data))
    code, out = _run(["solve", str(task), "--starts", "2"], capsys)
    assert code == 2 and f"{task} constraints[0]: " in out.err and words in out.err, out.err
    assert len(out.err.strip().splitlines()) == 1


def test_a_task_file_carries_its_constraints_to_solve_and_check(capsys, tmp_path):
    task = tmp_path / "planar.json"
    code, out = _run(["task", "RR", "--constraint", "direction R1 0 0 1", "--constraint",
                      "direction R2 0 0 1", "--seed", "5", "-o", str(task)], capsys)
    assert code == 0, out.err
    data = json.loads(task.read_text())
    assert data["constraints"] == [{"kind": "direction", "joints": ["R1"], "vector": [0, 0, 1]},
                                   {"kind": "direction", "joints": ["R2"], "vector": [0, 0, 1]}]
    sols = tmp_path / "sols.json"
    code, out = _run(["solve", str(task), "--starts", "60", "-o", str(sols)], capsys)
    assert code == 0, out.err
    written = json.loads(sols.read_text())
    assert written["task"]["constraints"] == data["constraints"] and written["solutions"]
    for sol in written["solutions"]:
        for joint in sol["joints"]:
            assert abs(abs(joint["screws"][0]["s"][2]) - 1) < 1e-9
    code, out = _run(["check", "RR", str(task), str(sols)], capsys)
    assert code == 0 and "verified" in out.out


def test_a_task_that_leaves_a_constrained_locus_space_is_refused(capsys, tmp_path):
    task = tmp_path / "spatial.json"
    assert _run(["task", "RR", "-m", "5", "--seed", "1", "-o", str(task)], capsys)[0] == 0
    data = json.loads(task.read_text())
    data["constraints"] = ["direction R1 0 0 1", "direction R2 0 0 1"]
    task.write_text(json.dumps(data))
    code, out = _run(["solve", str(task), "--starts", "5"], capsys)
    assert code == 2 and "Traceback" not in out.err
    assert "E1, pose 2: the design constraints make the locus space of its path SE(2)" in out.err


def test_a_bad_constraint_in_a_task_file_names_the_file_and_the_entry(capsys, tmp_path):
    task = tmp_path / "bad.json"
    assert _run(["task", "RR", "--seed", "1", "-o", str(task)], capsys)[0] == 0
    data = json.loads(task.read_text())
    data["constraints"] = [{"kind": "direction", "joints": ["R1"], "vector": [0, 0]}]
    task.write_text(json.dumps(data))
    code, out = _run(["solve", str(task), "--starts", "5"], capsys)
    assert code == 2 and f"{task} constraints[0]: 'vector' must be a list of 3 numbers" in out.err


def test_four_parallel_revolutes_are_redundant_and_the_counts_say_so():
    """Four parallel axes span a planar motion of 3 (dim $ = 4 with the abduction axis,
    against 5 freedoms: Eq. 25 fails); three are not."""
    a = analyze("5R", plan("5R", "perpendicular R1 R2", "parallel R2 R3 R4 R5"))
    assert not a.solvable and not a.edges[0].finite and a.edges[0].screw_surface_dim == 4
    assert any("Eq. 25 fails with its constraints" in m for m in a.messages)
    b = analyze("5R", plan("5R", "perpendicular R2 R3", "parallel R3 R4 R5"))
    assert b.edges[0].finite and b.solvable and str(b.counts.m) == "10"
    assert str(analyze("4R", plan("4R", "perpendicular R1 R2", "parallel R2 R3 R4")).counts.m) == "7/2"


def test_what_moves_nothing_is_named(capsys, tmp_path):
    """A 5R finger whose three flexion axes are parallel reaches every planar motion
    whatever their positions: its system is wide by those 6 numbers, and the warning names
    them; SS's gauge is in its joint values (a turn about the line through both centres)."""
    finger = ["perpendicular R2 R3", "parallel R3 R4 R5"]
    s = compile("5R", constraints=finger)
    assert s.shape[1] - s.shape[0] == 6
    assert s.layout.undetermined == [["R3", 2], ["R4", 2], ["R5", 2]]
    assert compile("SS", normalization=[]).layout.undetermined == [["S1.q", 6], ["S2.q", 6]]
    # (solve takes the finger through its carrier, tests/test_carrier.py; with R3 at a given
    # distance from R2 the run is no longer free, and the tree is solved as it stands)
    task = tmp_path / "finger.json"
    finger.append("distance R2 R3 0.5")
    argv = ["task", "5R", "-o", str(task)] + [a for c in finger for a in ("--constraint", c)]
    assert _run(argv, capsys)[0] == 0
    code, out = _run(["solve", str(task), "--starts", "2", "--jobs", "1"], capsys)
    assert code == 0
    assert "moving nothing: R3 (1), R4 (2), R5 (2) -- fix structural ones with constraints" in out.err


# -- random sets of constraints: a plan, or one message ------------------------------------

def test_random_constraint_sets_give_a_plan_or_one_message():
    """Any set of well-formed constraints on RRR (kinds, joints and numbers drawn at
    random, contradictions and redundancies among them by chance): a plan whose
    constraints the equations can hold, or a ConstraintError; never another exception."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    joints = st.sampled_from(["R1", "R2", "R3"])
    number = st.sampled_from([0, 0.5, 1, 2, -1, 30, 45, 60, 90, 120, 180])
    pair = st.lists(joints, min_size=2, max_size=2, unique=True)
    text = st.one_of(
        st.builds(lambda k, j: f"{k} {' '.join(j)}",
                  st.sampled_from(["parallel", "perpendicular", "intersect", "concurrent"]), pair),
        st.builds(lambda j, v: f"direction {j} {v[0]} {v[1]} {v[2]}", joints,
                  st.sampled_from([(0, 0, 1), (1, 0, 0), (0, 1, 0), (1, 1, 0)])),
        st.builds(lambda j, p: f"through {j} {p[0]} {p[1]} {p[2]}", joints,
                  st.sampled_from([(0, 0, 0), (1, 0, 0), (0, 2, 0)])),
        st.builds(lambda j, d: f"distance {' '.join(j)} {abs(d)}", pair, number),
        st.builds(lambda j, a: f"angle {' '.join(j)} {abs(a) % 181}", pair, number))

    @given(st.lists(text, min_size=1, max_size=4))
    @settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    def check(texts):
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TreesynthWarning)
            try:
                p = plan("RRR", *texts)
            except C.ConstraintError as err:
                assert str(err).startswith(("constraint '", "--constraint ")), str(err)
                return
        assert p.items
    check()
