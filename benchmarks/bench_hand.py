"""The 26-joint hand from nothing (issue 6): what each strategy achieves today.

For 5 seeded random feasible tasks of 3R-(4R,4R,5R,5R,5R) at m = 27 (832 unknowns),
from random starts only, with a time budget per task:

* ``continuation``: parameter continuation from a random mechanism (its own poses)
  to the task, secant predictor, Newton corrector on the sparse Jacobian (CasADi QR);
* ``lm``: Levenberg-Marquardt (the numpy twin of c/lm.c: dense normal equations);
* ``oriented``: the same LM on the rotation rows and joint constraints first, then on all.

Also the condition number of the square Jacobian at each task's generating
mechanism (an exact solution), which is what makes the hand hard.
Writes benchmarks/results/hand.json.   python benchmarks/bench_hand.py [--budget 60]
"""

from __future__ import annotations

import argparse
import time

from _common import header, write_results

import numpy as np  # noqa: E402

import treesynth_cas.multistart as ms  # noqa: E402
from treesynth_cas import compile  # noqa: E402
from treesynth_cas.task import feasible_task  # noqa: E402

HAND = "3R-(4R,4R,5R,5R,5R)"


def attempt(solver, system, scale, method, budget, seed):
    t0, tries, solved_at = time.perf_counter(), 0, None
    while time.perf_counter() - t0 < budget:
        x0 = ms.initial_point(system, seed, tries, scale)
        tries += 1
        if method == "continuation":
            x, r = solver.continuation(x0, time_limit=budget)
        elif method == "oriented":
            x, r = solver.oriented(x0)
        else:
            x, r = solver.levenberg_marquardt(x0)
        if np.all(np.isfinite(r)) and np.max(np.abs(r)) <= 1e-10:
            solved_at = time.perf_counter() - t0
            break
    return {"starts": tries, "seconds": round(time.perf_counter() - t0, 1),
            "first_solution_seconds": solved_at}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=float, default=60.0, help="seconds per task and method")
    args = ap.parse_args()
    s = compile(HAND)
    c, _ = ms.prepare(s, "continuation")
    tasks = []
    for seed in range(5):
        x, poses = feasible_task(s, seed=seed)
        task = c.task_vector(poses)
        J = np.asarray(c.jacobian(x, task)[1].full())
        sv = np.linalg.svd(J, compute_uv=False)
        scale = ms.BOX_FRACTION * ms.task_scale(poses)
        row = {"seed": seed, "condition_at_generating_mechanism": float(f"{sv[0] / sv[-1]:.3g}")}
        for method in ("oriented", "continuation", "lm"):
            solver = ms.LocalSolver(c, task, method, max_iter=200)
            row[method] = attempt(solver, c, scale, method, args.budget, seed)
        tasks.append(row)
        print(row, flush=True)
    result = {**header(f"{HAND} at m = 27 from random starts only, {args.budget:.0f} s per task "
                       "and method, one process"),
              "tasks": tasks,
              "solved_fraction": {m: sum(t[m]["first_solution_seconds"] is not None for t in tasks) / 5
                                  for m in ("oriented", "continuation", "lm")},
              "goals": {"every_task_within_seconds": 600, "first_solution_within_seconds": 120}}
    write_results("hand", result)


if __name__ == "__main__":
    main()
