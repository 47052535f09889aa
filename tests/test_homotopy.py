import numpy as np
import pytest

from treesynth_cas import compile
from treesynth_cas import dualquat as dq
from treesynth_cas.solver.homotopy import ComplexSystem, Cx, track
from treesynth_cas.solver.tracking import blend
from treesynth_cas.solver.starts import initial_point
from treesynth_cas.task import feasible_task


def test_cx_is_complex_arithmetic():
    a, b = complex(1.5, -0.25), complex(-0.5, 2.0)
    A, B = Cx(a.real, a.imag), Cx(b.real, b.imag)
    for got, want in [(A + B, a + b), (A - B, a - b), (A * B, a * b), (A / B, a / b), (-A, -a),
                      (2 - A, 2 - a), (3 * A, 3 * a), (A / 4, a / 4), (1 + A, 1 + a)]:
        assert abs(complex(got.re, got.im) - want) < 1e-14


@pytest.mark.parametrize("topology, m", [("RR-(RR,R,R)", None), ("E-(R,S)", 3), ("C-(T,H)", 3),
                                         ("RP-(H,R)", 3)])
def test_complex_equations_extend_the_real_ones_holomorphically(topology, m):
    s = compile(topology, m)
    cs = ComplexSystem(s)
    rng = np.random.default_rng(0)
    x, poses = feasible_task(s, seed=1)
    task = s.task_vector(poses)
    x = x + 0.1 * rng.normal(size=len(x))
    F, J = cs.evaluate(x + 0j, task + 0j)
    r, Jr = s.jacobian(x, task)
    n, N = len(x), len(F)
    Jd = np.asarray(J.full())
    assert np.allclose(F.real, np.asarray(r).ravel(), atol=1e-13) and np.abs(F.imag).max() == 0
    assert np.allclose(Jd[:N, :n], np.asarray(Jr.full()), atol=1e-13)
    assert np.allclose(Jd[:N, n:], -Jd[N:, :n]) and np.allclose(Jd[N:, n:], Jd[:N, :n])
    z = x + 0.05j * rng.normal(size=n)
    T = task + 0.02j * rng.normal(size=len(task))
    F, J = cs.evaluate(z, T)
    Jd = np.asarray(J.full())
    dF = (Jd[:N, :n] + 1j * Jd[N:, :n]) @ (dz := rng.normal(size=n))
    h = 1e-6
    for step, factor in ((h, 1), (1j * h, 1j)):      # the same derivative along 1 and i
        F2, _ = cs.evaluate(z + step * dz, T)
        assert np.abs((F2 - F) / h - factor * dF).max() < 1e-4 * np.abs(dF).max()


def test_a_complex_path_reaches_a_root_of_the_target():
    s = compile("RR", 3)
    cs = ComplexSystem(s)
    _, poses = feasible_task(s, seed=4)
    task = s.task_vector(poses)
    m, target = s.m, task.reshape(1, s.m, 8)
    xA = initial_point(s, 0, 0, 0.5)
    Q = np.asarray(s.fk(xA)).reshape(8, 1, m - 1)
    start = target.copy()
    for k in range(1, m):
        start[0, k] = dq.dqmul(Q[:, 0, k - 1], target[0, 0])

    def task_at(t):
        return blend(start[0], target[0], t)[None].ravel()

    z = track(cs, xA, task_at, 0.7)
    assert z is not None
    F, _ = cs.evaluate(z, task + 0j)
    assert np.abs(F).max() < 1e-9
