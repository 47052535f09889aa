import importlib.util
from pathlib import Path

import numpy as np
import pytest

from treesynth_cas import compile
from treesynth_cas.task import feasible_task

_spec = importlib.util.spec_from_file_location("helpers", Path(__file__).with_name("helpers.py"))
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)


@pytest.fixture(scope="module")
def small_hand():
    return compile("RR-(RR,R,R)")


def test_small_hand_is_square_at_m_3(small_hand):
    s = small_hand
    assert s.m == 3 and s.shape == (48, 48) and s.square
    assert s.name == "treesynth_RRoRRcRcRx_m3"


def test_layout_names(small_hand):
    L = small_hand.layout
    assert L.x_names[:6] == ["R1.s[0]", "R1.s[1]", "R1.s[2]", "R1.s0[0]", "R1.s0[1]", "R1.s0[2]"]
    assert L.x_names[36:38] == ["R1.q2", "R2.q2"] and L.x_names[-1] == "R6.q3"
    assert L.task_names[:2] == ["E1.P1[0]", "E1.P1[1]"] and L.task_names[-1] == "E3.P3[7]"
    assert L.r_names[0] == "E1.k2.x" and L.r_names[-1] == "R6.c1"
    assert len(L.x_names) == L.n_x == 48 and len(L.r_names) == 48 and len(L.task_names) == 72


def test_table_6_residual_and_newton(small_hand, table5, table6):
    s = small_hand
    task = s.task_vector(helpers.table5_poses(table5))
    x0 = helpers.table6_x(s, table6)
    r0 = s.max_residual(x0, task)
    assert 1e-3 < r0 < 5e-2               # what 3 printed decimals give
    x, history = helpers.newton(s, x0, task)
    assert history[-1] <= 1e-12 and len(history) <= 6
    assert history[1] < history[0] ** 1.5  # quadratic convergence from the printed values
    d = x - x0
    names = s.layout.x_names
    pick = lambda key: np.array([i for i, n in enumerate(names) if key in n])
    angles = (d[pick(".q")] + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(d[pick(".s[")]).max() < 5e-3     # within rounding of the printed values
    assert np.abs(d[pick(".s0[")]).max() < 5e-2
    assert np.abs(angles).max() < 5e-3


# topologies whose derived m is an integer: the square Jacobian at a random
# mechanism must have full rank (a numerical confirmation of the count)
SQUARE = ["P", "H", "C", "RR", "CC", "RRT", "RR-(RR,R,R)", "RR-(R,R)", "R-(RR,RR,R)",
          "3R-(4R,4R,5R,5R,5R)"]
OVER = [("R", 3), ("RP", 3), ("PR-(R,P)", 3), ("PRR", 5), ("E", 2), ("T", 3), ("RRS", 4)]


@pytest.mark.parametrize("text", SQUARE)
def test_random_feasible_task_confirms_the_count(text):
    s = compile(text)
    assert s.square
    for seed in (1, 2):
        x, poses = feasible_task(s, seed=seed, scale=1.0)
        task = s.task_vector(poses)
        assert s.max_residual(x, task) <= 1e-12
        J = np.asarray(s.jacobian(x, task)[1].full())
        sv = np.linalg.svd(J, compute_uv=False)
        assert sv[-1] / sv[0] > 1e-11, f"{text}: singular square Jacobian (cond {sv[0] / sv[-1]:.1e})"


@pytest.mark.parametrize("text,m", OVER)
def test_random_feasible_task_at_other_m(text, m):
    s = compile(text, m)
    x, poses = feasible_task(s, seed=3)
    assert s.max_residual(x, s.task_vector(poses)) <= 1e-12


@pytest.mark.parametrize("text,gauge", [("PP", 2), ("P-(PP,PP)", 5), ("RR-(RR,R,R)", 0), ("E", None)])
def test_gauge_of_prismatic_runs(text, gauge):
    """The rank says only the span of consecutive slides is structural (Table 2: PP
    has ns 2): per-joint unknowns leave the directions free to turn inside it, so
    without its normalization the system is wide by the gauge; with it (the default at
    the tree's own m) square and of full rank."""
    from treesynth_cas.equations import compile as compile_with
    m = 2 if text == "E" else None
    plain = compile_with(text, m, normalization=[])
    if gauge is None:
        assert plain.gauge == 0
        return
    assert plain.gauge == gauge and plain.square == (gauge == 0)
    x, poses = feasible_task(plain, seed=1)
    J = np.asarray(plain.jacobian(x, plain.task_vector(poses))[1].full())
    assert np.linalg.matrix_rank(J, tol=1e-9) == J.shape[1] - gauge
    s = compile(text, m)
    assert s.gauge == 0 and s.square and len(s.layout.normalization) == gauge
    x, poses = feasible_task(s, seed=1)
    J = np.asarray(s.jacobian(x, s.task_vector(poses))[1].full())
    assert np.linalg.matrix_rank(J, tol=1e-9) == J.shape[1]


def test_spherical_joint_is_degenerate_at_its_count():
    """Eq. 30 gives m = 2 for S, but one relative displacement fixes the centre only
    up to the rotation axis (Section 6.3): the square system is singular, and the
    analysis says so from the exact rank."""
    from treesynth_cas import analyze
    s = compile("S")
    x, poses = feasible_task(s, seed=1)
    J = np.asarray(s.jacobian(x, s.task_vector(poses))[1].full())
    assert s.square and np.linalg.matrix_rank(J, tol=1e-9) == J.shape[0] - 1
    assert any("degenerate at m = 2" in msg for msg in analyze("S").messages)


@pytest.mark.parametrize("text,m", [("RR-(RR,R,R)", None), ("PR-(R,P)", 3), ("E-(R,P)", 3),
                                    ("HC", 3), ("S-(T,R)", 3)])
def test_jacobian_matches_finite_differences(text, m):
    s = compile(text, m)
    x, poses = feasible_task(s, seed=5)
    task = s.task_vector(poses)
    x = x + 0.05 * np.random.default_rng(0).normal(size=x.shape)
    J = np.asarray(s.jacobian(x, task)[1].full())
    h = 1e-6
    for i in range(len(x)):
        e = np.zeros_like(x)
        e[i] = h
        fd = (np.asarray(s.residual(x + e, task)) - np.asarray(s.residual(x - e, task))).ravel() / (2 * h)
        assert np.allclose(J[:, i], fd, atol=1e-7), s.layout.x_names[i]


def test_residual_is_sign_invariant(small_hand):
    s = small_hand
    x, poses = feasible_task(s, seed=7)
    flipped = {ee: [-p if k % 2 else p for k, p in enumerate(ps)] for ee, ps in poses.items()}
    assert s.max_residual(x, s.task_vector(flipped)) <= 1e-12


def test_mechanism_round_trip(small_hand):
    s = compile("E-(C,H)", 3)
    x, _ = feasible_task(s, seed=8)
    joints = s.mechanism(x)
    assert [sc["kind"] for sc in joints[0]["screws"]] == ["P", "P", "R"]
    assert [sc["kind"] for sc in joints[1]["screws"]] == ["R", "P"]
    assert "pitch" in joints[2]["screws"][0]
    x2 = s.x_from_mechanism(joints)
    assert np.abs(np.asarray(s.fk(x)) - np.asarray(s.fk(x2))).max() < 1e-12


def test_kernels_shared_by_path_type():
    s = compile("3R-(4R,4R,5R,5R,5R)")
    assert s.shape == (832, 832) and s.gauge == 0
    from treesynth_cas.equations import _layout
    from treesynth_cas.equations.kernels import _kernels
    ks = _kernels(s.topology, _layout(s.topology, 27))
    assert len({id(k.jac) for k in ks}) == 2       # 3R+4R and 3R+5R paths


def test_expanded_sx_agrees(small_hand):
    s = small_hand
    x, poses = feasible_task(s, seed=9)
    task = s.task_vector(poses)
    e = s.expand()
    r1, J1 = s.jacobian(x + 0.1, task)
    r2, J2 = e.jacobian(x + 0.1, task)
    assert np.abs(np.asarray(r1) - np.asarray(r2)).max() < 1e-12
    assert np.abs((J1 - J2).full()).max() < 1e-12


def test_positions_must_be_given_when_m_is_fractional():
    with pytest.raises(ValueError, match="9/5"):
        compile("R")
    with pytest.raises(ValueError, match="at least 2"):
        compile("RR", 1)
