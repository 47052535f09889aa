"""Multistart on the paper's Table 5 task (issue 5), compile cached, in one run:

* per method (oriented, lm, ipopt, continuation): time per start and fraction of
  starts that converge;
* starts, CPU seconds and wall seconds until all distinct solutions are found,
  median over seeds, with jobs = 1 and jobs = 2 for the default method;
* throughput of jobs = 2 against jobs = 1 on the same starts;
* the box the initial axes are drawn in (BOX_FRACTION) against convergence (plain lm).

Writes benchmarks/results/solve.json.   python benchmarks/bench_solve.py
"""

from __future__ import annotations

import statistics
import time

from _common import header, write_results

import treesynth_cas.solver as ms  # noqa: E402
import treesynth_cas.solver.starts as starts_module  # noqa: E402
from treesynth_cas import compile  # noqa: E402
from treesynth_cas.task import builtin_task  # noqa: E402

SEEDS = range(10)
ALL = 8


def main():
    task = builtin_task()
    system = compile(task.topology)
    ms.solve(system, task, starts=8, jobs=1)          # compile into the cache once

    methods = {}
    for method, starts in (("oriented", 512), ("lm", 512), ("ipopt", 48), ("continuation", 32)):
        out = ms.solve(system, task, starts=starts, jobs=1, method=method)
        methods[method] = {"starts": out.starts, "converged_fraction": round(out.converged / out.starts, 3),
                           "seconds_per_start": round(out.cpu_seconds / out.starts, 5),
                           "converged_per_cpu_second": round(out.converged / out.cpu_seconds, 1),
                           "distinct": len(out)}

    until = {}
    for method, jobs, seeds in (("oriented", 1, SEEDS), ("oriented", 2, SEEDS), ("lm", 1, SEEDS),
                                ("continuation", 1, range(3))):
        rows = []
        for seed in seeds:
            out = ms.solve(system, task, starts=4096, jobs=jobs, seed=seed, until_distinct=ALL,
                           method=method)
            rows.append((out.starts, out.cpu_seconds, out.seconds, len(out)))
        until[f"{method}_jobs_{jobs}"] = {
            "seeds": len(rows), "found_all_every_time": all(r[3] >= ALL for r in rows),
            "median_starts": statistics.median(r[0] for r in rows),
            "median_cpu_seconds": round(statistics.median(r[1] for r in rows), 3),
            "median_wall_seconds": round(statistics.median(r[2] for r in rows), 3),
            "max_wall_seconds": round(max(r[2] for r in rows), 3)}

    through = {}
    for jobs in (1, 2):
        t0 = time.perf_counter()
        out = ms.solve(system, task, starts=1024, jobs=jobs, seed=99)
        through[jobs] = (time.perf_counter() - t0, len(out))
    speedup = through[1][0] / through[2][0]

    box = {}
    keep = starts_module.BOX_FRACTION
    try:
        for frac in (0.1, 0.25, 0.5, 1.0):
            starts_module.BOX_FRACTION = frac
            out = ms.solve(system, task, starts=256, jobs=1, seed=5, method="lm")
            box[str(frac)] = round(out.converged / out.starts, 3)
    finally:
        starts_module.BOX_FRACTION = keep

    result = {
        **header("treesynth solve on the Table 5 task (RR-(RR,R,R), m 3), compile cached"),
        "methods": methods,
        "until_all_distinct": until,
        "throughput_1024_starts": {"jobs_1_seconds": round(through[1][0], 3),
                                   "jobs_2_seconds": round(through[2][0], 3),
                                   "speedup": round(speedup, 2)},
        "box_fraction_converged": box,
        "anchor": "paper authors' C program on this machine: 11 % converge, median 128 starts "
                  "and 4.5 CPU-s to see all 8 (issue 5)",
        "goals": {"cpu_seconds_to_all_8": 0.5, "wall_seconds_jobs_2": 0.5, "speedup_jobs_2": 1.8},
    }
    write_results("solve", result)


if __name__ == "__main__":
    main()
