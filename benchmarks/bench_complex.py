"""Complex parameter homotopy (treesynth_cas.homotopy): do complex paths, which go round
the folds that stop real ones, end at real mechanisms?

* Table 5 task: from random mechanisms (each reaches its own poses exactly) to the
  target, every pose blended along t(s) = s + i gamma s (1 - s): how many paths
  arrive, how many at a real root, how many distinct real solutions;
* the hand at m = 27: positions 2..26 reached by the staged method (real,
  underdetermined stages), then the last position along complex paths for several
  gammas: do they arrive, and how far from real is the root they reach.

Writes benchmarks/results/complex.json.   python benchmarks/bench_complex.py
"""

from __future__ import annotations

import time

from _common import header, write_results

import numpy as np  # noqa: E402

from treesynth_cas.solver import prepare  # noqa: E402
from treesynth_cas import compile  # noqa: E402
from treesynth_cas import dualquat as dq  # noqa: E402
from treesynth_cas.solver.homotopy import ComplexSystem, track  # noqa: E402
from treesynth_cas.solver.identity import canonical, normal_form, same_mechanism  # noqa: E402
from treesynth_cas.solver.problem import Problem  # noqa: E402
from treesynth_cas.solver.staged import Stages  # noqa: E402
from treesynth_cas.solver.starts import BOX_FRACTION, initial_point, task_scale  # noqa: E402
from treesynth_cas.solver.tracking import blend  # noqa: E402
from treesynth_cas.solver.verify import polish  # noqa: E402
from treesynth_cas.task import builtin_task, feasible_task  # noqa: E402

GAMMA = 0.7


def table5(starts=30):
    t = builtin_task()
    c, _ = prepare(compile(t.topology), "lm")
    task = c.task_vector(t.poses)
    cs = ComplexSystem(c)
    m, n_ee = c.m, len(c.layout.end_effectors)
    target = task.reshape(n_ee, m, 8)
    scale = BOX_FRACTION * task_scale(t.poses)
    problem = Problem(c, task)
    arrived, real, keys, t0 = 0, 0, [], time.perf_counter()
    for i in range(starts):
        xA = initial_point(c, 0, i, scale)
        Q = np.asarray(c.fk(xA)).reshape(8, n_ee, m - 1)
        start = target.copy()
        for e in range(n_ee):
            for k in range(1, m):
                start[e, k] = dq.dqmul(Q[:, e, k - 1], target[e, 0])

        def task_at(tt):
            return np.stack([blend(start[e], target[e], tt) for e in range(n_ee)]).ravel()

        z = track(cs, xA, task_at, GAMMA)
        if z is None:
            continue
        arrived += 1
        if np.abs(z.imag).max() < 1e-6:
            x, r, _ = polish(problem, z.real)
            if np.abs(r).max() <= 1e-10:
                real += 1
                key = canonical(c, normal_form(c, x))
                if not any(same_mechanism(key, k, scale) for k in keys):
                    keys.append(key)
    return {"paths": starts, "arrived": arrived, "at_a_real_mechanism": real,
            "distinct_real": len(keys), "seconds": round(time.perf_counter() - t0, 1),
            "gamma": GAMMA}


def hand(seed=0, gammas=(0.5, 1.0)):
    c, _ = prepare(compile("3R-(4R,4R,5R,5R,5R)"), "staged")
    _, poses = feasible_task(c, seed=seed)
    task = c.task_vector(poses)
    st = Stages(c, task)
    cs = ComplexSystem(c)
    m, rng = c.m, np.random.default_rng(0)
    x = initial_point(c, seed, 0, BOX_FRACTION * task_scale(poses))
    t0 = time.perf_counter()
    for k in range(2, m):
        z = None
        while z is None:
            y, _ = st.fit(x, k, rng)
            z = st.track(y, k)
        x = z
    staged_seconds = time.perf_counter() - t0
    rows = []
    for gamma in gammas:
        y, _ = st.fit(x, m, rng)
        Q = np.asarray(c.fk(y)).reshape(8, st.n_ee, m - 1)
        start = np.array([dq.dqmul(Q[:, i, m - 2], st.target[i, 0]) for i in range(st.n_ee)])
        goal = st.target[:, m - 1]
        real_path = st.track(y, m) is not None

        def task_at(tt):
            T = st.target.astype(complex)
            T[:, m - 1] = blend(start, goal, tt)
            return T.ravel()

        t1 = time.perf_counter()
        z = track(cs, y, task_at, gamma)
        rows.append({"gamma": gamma, "real_path_arrives": real_path, "complex_path_arrives": z is not None,
                     "max_abs_imaginary_part": None if z is None else float(f"{np.abs(z.imag).max():.3g}"),
                     "seconds": round(time.perf_counter() - t1, 1)})
        print(rows[-1], flush=True)
    return {"seed": seed, "positions_2_to_26_seconds": round(staged_seconds, 1), "last_stage": rows}


def main():
    result = {**header("complex parameter homotopy, one process"),
              "table5": table5(), "hand_last_stage": hand()}
    write_results("complex", result)


if __name__ == "__main__":
    main()
