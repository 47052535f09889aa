"""The 26-joint hand from nothing (issue 6): what each strategy achieves.

For 5 seeded random feasible tasks of 3R-(4R,4R,5R,5R,5R) at m = 27 (832 unknowns),
from random starts only:

* ``staged`` (treesynth solve --method staged): position by position through
  underdetermined systems, the last stage by a sweep of the curve left when one
  rotational row is left out, Levenberg-Marquardt (sparse) where that finds nothing;
  the multistart on ``--jobs`` processes with a time budget per task,
  stopping at the first verified solution; plus one start traced alone (how many
  positions it reached, its final residual, its time) and, from its root of positions
  1..26, more attempts at the last stage (how many reach a root, seconds each);
* ``oriented``, ``continuation``, ``lm``: one process, a shorter budget each.

Also the condition number of the square Jacobian at each task's generating
mechanism, and the staged method against the default on the paper's Table 5 task
(all 8 distinct solutions, 3 seeds, one process).

Writes benchmarks/results/hand.json.
    python benchmarks/bench_hand.py [--budget 600] [--other-budget 30] [--jobs 2] [--attempts 20]
"""

from __future__ import annotations

import argparse
import statistics
import time

from _common import header, write_results

import numpy as np  # noqa: E402

import treesynth_cas.solver as ms  # noqa: E402
from treesynth_cas.solver.starts import BOX_FRACTION, initial_point, task_scale  # noqa: E402
from treesynth_cas.solver.worker import StartRunner  # noqa: E402
from treesynth_cas import compile  # noqa: E402
from treesynth_cas.task import builtin_task, feasible_task  # noqa: E402

HAND = "3R-(4R,4R,5R,5R,5R)"
OTHERS = ("oriented", "continuation", "lm")


def multistart(system, poses, method, budget, jobs):
    """Time to the first verified solution of a multistart with a time budget."""
    t0, first = time.perf_counter(), []

    def progress(col):
        if col.found and not first:
            first.append(time.perf_counter() - t0)

    out = ms.solve(system, poses, starts=10 ** 6, time_limit=budget, until_distinct=1,
                   jobs=jobs, method=method, chunk=1, progress=progress)
    return {"starts": out.starts, "converged": out.converged,
            "seconds": round(time.perf_counter() - t0, 1),
            "first_solution_seconds": round(first[0], 1) if first else None}


def attempt(solver, system, scale, method, budget, seed):
    t0, tries, solved_at = time.perf_counter(), 0, None
    while time.perf_counter() - t0 < budget:
        x0 = initial_point(system, seed, tries, scale)
        tries += 1
        x, r = solver.method(solver.problem, x0)[0]
        if np.all(np.isfinite(r)) and np.max(np.abs(r)) <= 1e-10:
            solved_at = time.perf_counter() - t0
            break
    return {"starts": tries, "seconds": round(time.perf_counter() - t0, 1),
            "first_solution_seconds": solved_at}


def traced_start(system, task, scale, seed, attempts):
    """One start alone; then ``attempts`` more last-stage attempts (fresh fits of the
    last position, Levenberg-Marquardt) from its root of positions 1..m-1."""
    solver = StartRunner(system, task, "staged", seed, scale)
    t0 = time.perf_counter()
    found = solver.method(solver.problem, initial_point(system, seed, 0, scale))
    best = min((float(np.max(np.abs(r))) for _, r in found), default=float("inf"))
    stages = solver.problem.memo("stages", None)
    out = {"positions_reached": stages.last_run["positions_reached"],
           "roots_found": int(stages.last_run["roots"]),
           "last_stage_attempts": stages.last_run["final_attempts"],
           "seconds": round(time.perf_counter() - t0, 1),
           "final_max_residual": float(f"{best:.3g}") if np.isfinite(best) else None}
    if stages.last_point is not None and attempts:
        rng, ends, t1 = np.random.default_rng(seed), [], time.perf_counter()
        for _ in range(attempts):
            _, r = stages.final_attempt(stages.last_point, rng)
            ends.append(float(np.max(np.abs(r))) if np.all(np.isfinite(r)) else np.inf)
        out["more_attempts"] = {
            "attempts": attempts, "reached_a_root": sum(e <= 1e-9 for e in ends),
            "seconds_per_attempt": round((time.perf_counter() - t1) / attempts, 2),
            "median_final_max_residual": float(f"{statistics.median(ends):.3g}")}
    return out


def table5(seeds=range(3)):
    task = builtin_task()
    system = compile(task.topology)
    rows = {}
    for method in ("oriented", "staged"):
        runs = [ms.solve(system, task, starts=512, jobs=1, seed=s, until_distinct=8, method=method)
                for s in seeds]
        rows[method] = {"seeds": len(runs), "found_all_8_every_time": all(len(o) >= 8 for o in runs),
                        "median_starts": statistics.median(o.starts for o in runs),
                        "median_cpu_seconds": round(statistics.median(o.cpu_seconds for o in runs), 2),
                        "converged_fraction": round(sum(o.converged for o in runs)
                                                    / sum(o.starts for o in runs), 3)}
    rows["staged_slower_by"] = round(rows["staged"]["median_cpu_seconds"]
                                     / rows["oriented"]["median_cpu_seconds"], 1)
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=float, default=600.0, help="seconds per task, staged")
    ap.add_argument("--other-budget", type=float, default=30.0,
                    help="seconds per task for each other method")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--attempts", type=int, default=20,
                    help="last-stage attempts from the traced start's position m-1 root")
    ap.add_argument("--seeds", type=int, nargs="*", default=list(range(5)), help="task seeds")
    ap.add_argument("--name", default="hand", help="results file name (benchmarks/results/NAME.json)")
    ap.add_argument("--staged-only", action="store_true",
                    help="only the staged multistart (no traced start, other methods, Table 5)")
    args = ap.parse_args()
    s = compile(HAND)
    c, _ = ms.prepare(s, "staged")
    tasks = []
    methods = () if args.staged_only else OTHERS
    for seed in args.seeds:
        x, poses = feasible_task(c, seed=seed)
        task = c.task_vector(poses)
        sv = np.linalg.svd(np.asarray(c.jacobian(x, task)[1].full()), compute_uv=False)
        scale = BOX_FRACTION * task_scale(poses)
        row = {"seed": seed, "condition_at_generating_mechanism": float(f"{sv[0] / sv[-1]:.3g}"),
               "staged": multistart(c, poses, "staged", args.budget, args.jobs)}
        if not args.staged_only:
            row["staged_one_start"] = traced_start(c, task, scale, seed, args.attempts)
        for method in methods:
            solver = StartRunner(c, task, method, seed, scale)
            row[method] = attempt(solver, c, scale, method, args.other_budget, seed)
        tasks.append(row)
        print(row, flush=True)
    solved = {m: sum(t[m]["first_solution_seconds"] is not None for t in tasks) / len(tasks)
              for m in ("staged",) + methods}
    result = {**header(f"{HAND} at m = 27 from random starts only: staged {args.budget:.0f} s per "
                       f"task on {args.jobs} processes"
                       + ("" if args.staged_only else f", the others {args.other_budget:.0f} s per "
                          "task in one process")),
              "tasks": tasks,
              "solved_fraction": solved,
              "goals": {"every_task_within_seconds": 600, "first_solution_within_seconds": 120}}
    if not args.staged_only:
        result["table5_until_all_8"] = table5()
    write_results(args.name, result)


if __name__ == "__main__":
    main()
