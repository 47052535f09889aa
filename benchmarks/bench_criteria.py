"""Time to compute the criteria (issue 12): the 8 Table 5 solutions, and one hand
solution (the generating mechanism of a seeded feasible task, an exact solution),
16 samples between successive positions, in one run.

Writes benchmarks/results/criteria.json.   python benchmarks/bench_criteria.py
"""

from __future__ import annotations

import statistics
import time

from _common import header, write_results

from treesynth_cas import compile  # noqa: E402
from treesynth_cas.criteria import criteria  # noqa: E402
from treesynth_cas.solver import solve  # noqa: E402
from treesynth_cas.task import builtin_task, feasible_task  # noqa: E402


def main():
    task = builtin_task()
    system = compile(task.topology)
    out = solve(system, task, starts=64, jobs=1)
    per = []
    for sol in out.solutions:
        t0 = time.perf_counter()
        criteria(system.topology, system.mechanism(sol.x), task.poses)
        per.append(time.perf_counter() - t0)
    hand = compile("3R-(4R,4R,5R,5R,5R)")
    x, poses = feasible_task(hand, seed=0)
    t0 = time.perf_counter()
    c = criteria(hand.topology, hand.mechanism(x), poses)
    t_hand = time.perf_counter() - t0
    write_results("criteria", {
        **header("criteria of the solutions (link lengths, travel, singular values and "
                 "clearance along the motion, 16 samples per step)"),
        "table5": {"solutions": len(per), "total_seconds": round(sum(per), 3),
                   "median_seconds": round(statistics.median(per), 4),
                   "max_seconds": round(max(per), 4)},
        "hand_one_solution": {"positions": hand.m, "seconds": round(t_hand, 3),
                              "smallest_singular_value": c["smallest_singular_value"],
                              "clearance": c["clearance"]}})


if __name__ == "__main__":
    main()
