import numpy as np
import pytest

from treesynth_cas.solver.tracking import blend, follow


def newton(f, df):
    def correct(x, s):
        for it in range(6):
            e = f(x, s)
            if abs(e) < 1e-12:
                return x, it
            x = x - e / df(x, s)
        return None, it
    return correct


def test_follow_reaches_the_end_of_a_regular_path():
    x, s = follow(np.array(1.0), newton(lambda x, s: x * x - 1 - s, lambda x, s: 2 * x),
                  step=0.05, max_step=0.2)
    assert s == 1.0 and x == pytest.approx(np.sqrt(2), abs=1e-12)


def test_follow_stops_at_a_fold():
    # x^2 = 1 - 2 s: the two real roots meet at s = 1/2
    x, s = follow(np.array(1.0), newton(lambda x, s: x * x - 1 + 2 * s, lambda x, s: 2 * x),
                  step=0.05, max_step=0.2)
    assert 0.45 < s < 0.5 + 1e-9


def test_follow_goes_round_the_fold_on_a_complex_path():
    gamma = 0.5
    t = lambda s: s + 1j * gamma * s * (1 - s)
    x, s = follow(np.array(1.0 + 0j), newton(lambda x, s: x * x - 1 + 2 * t(s), lambda x, s: 2 * x),
                  step=0.05, max_step=0.2)
    assert s == 1.0 and abs(x * x + 1) < 1e-10 and abs(x.real) < 1e-10   # +-i: no real root


def test_blend_keeps_unit_dual_quaternions_and_the_nearer_sign():
    rng = np.random.default_rng(0)
    from treesynth_cas import dualquat as dq
    A = np.array([dq.from_rotation_translation(q / np.linalg.norm(q), rng.normal(size=3))
                  for q in rng.normal(size=(4, 4))])
    B = np.array([dq.from_rotation_translation(q / np.linalg.norm(q), rng.normal(size=3))
                  for q in rng.normal(size=(4, 4))])
    for t in (0.0, 0.3, 1.0, 0.4 + 0.3j):      # unit and orthogonal without conjugation
        P = blend(A, B, t)
        assert np.allclose(np.sum(P[:, :4] * P[:, :4], axis=1), 1)
        assert np.allclose(np.sum(P[:, :4] * P[:, 4:], axis=1), 0, atol=1e-14)
    assert np.allclose(blend(A, B, 0.0), A)
    end = blend(A, B, 1.0)
    assert np.allclose(np.abs(np.sum(end * B, axis=1)), np.sum(B * B, axis=1))
    assert np.all(np.sum(end[:, :4] * A[:, :4], axis=1) >= 0)
