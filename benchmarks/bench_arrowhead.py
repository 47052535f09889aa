"""The staged method's minimum-norm step, MUMPS on the KKT system against the arrowhead
(solver/arrowhead.py), stage by stage on the hand (issue 13, goal 4).

At a point near the generating mechanism of a seeded random feasible hand task, for
stages k = 2 .. 26: the median time of one step by each, the two calls alternating 15
times (so the machine's drift hits both), and their largest relative difference.  At such
a benign point MUMPS is faster on the first stages; along the staged method's real paths
it is not (docs/hand.md), and the method takes the arrowhead at every stage.

Writes benchmarks/results/arrowhead.json.   python benchmarks/bench_arrowhead.py
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from _common import header, write_results

import treesynth_cas.solver as ms  # noqa: E402
from treesynth_cas import compile  # noqa: E402
from treesynth_cas.solver.arrowhead import ArrowheadSolver  # noqa: E402
from treesynth_cas.solver.sparse import min_norm_solver  # noqa: E402
from treesynth_cas.solver.staged import Stages  # noqa: E402
from treesynth_cas.task import feasible_task  # noqa: E402

HAND = "3R-(4R,4R,5R,5R,5R)"
STAGES = (2, 4, 6, 8, 10, 13, 16, 20, 23, 26)
REPEATS = 15


def main():
    s, _ = ms.prepare(compile(HAND), "staged")
    x, poses = feasible_task(s, seed=1)
    task = s.task_vector(poses)
    st, L = Stages(s, task), s.layout
    rng = np.random.default_rng(0)
    rows_out = []
    for k in STAGES:
        rows, cols = st.active(k)
        arrow = ArrowheadSolver.make(st.sparsity, rows, cols, L.x_position, L.r_position)
        kkt = min_norm_solver(st.sparsity, rows, cols)
        xp = x + 1e-3 * rng.standard_normal(len(x))
        r, J = s.jacobian(xp, task)
        r, nz = np.asarray(r).ravel(), np.array(J.nonzeros())
        ref, got = np.asarray(kkt(J, r)).ravel(), arrow(nz, r)
        tk, ta = [], []
        for _ in range(REPEATS):
            t = time.perf_counter()
            kkt(J, r)
            tk.append(time.perf_counter() - t)
            t = time.perf_counter()
            arrow(nz, r)
            ta.append(time.perf_counter() - t)
        structural = int(np.count_nonzero(np.asarray(L.x_position)[cols] == 0))
        row = {"k": k, "rows": len(rows), "unknowns": len(cols), "structural": structural,
               "mumps_ms": round(1e3 * statistics.median(tk), 2),
               "arrowhead_ms": round(1e3 * statistics.median(ta), 2),
               "relative_difference": float(np.abs(got - ref).max() / np.abs(ref).max())}
        rows_out.append(row)
        print(row, flush=True)
    result = header(f"the minimum-norm step of the hand's stages, MUMPS (KKT) against the "
                    f"arrowhead, median of {REPEATS} alternating calls")
    result["stages"] = rows_out
    write_results("arrowhead", result)


if __name__ == "__main__":
    main()
