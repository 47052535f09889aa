"""MINPACK's gradient test in the multistart solves (``solver.lm.GTOL``), against the
same solves without it, in one process (issue 13).

GTOL was chosen on other tasks (docs/speed.md: the smallest cosine between r and a
column of J seen along 640 converging starts); here, on seeded random feasible tasks
none of that choice saw (seeds 21 and up) and on the Table 5 task, each task is solved
with the same starts (``solve(..., starts=N, jobs=1, seed=0)``: a start depends only on
its index) four times, without, with, with, without GTOL (this machine's speed drifts by
2x within minutes: the order cancels a steady drift, and CPU seconds are summed per side).  Per
task: the C loop's iterations (the work, deterministic), the solver's CPU seconds, converged starts, distinct verified solutions, and
the solutions the run without the test found and the run with it did not (a start it
stopped that would have converged) -- the cost of the test, against its gain in time.

Writes benchmarks/results/gtol.json.   python benchmarks/bench_gtol.py
"""

from __future__ import annotations

import statistics

import numpy as np
from _common import header, write_results

import treesynth_cas.solver as ms  # noqa: E402
import treesynth_cas.solver.lm as lm  # noqa: E402
from treesynth_cas import compile  # noqa: E402
from treesynth_cas.solver.native import CompiledLM  # noqa: E402
from treesynth_cas.task import builtin_task, feasible_task  # noqa: E402

# (tree, task seeds, starts per solve); None: the built-in Table 5 task
CASES = (("RR-(RR,R,R)", (None, 21, 22, 23), 200),
         ("R-(RR,RR,R)", (21, 22, 23), 150),
         ("3R-(3R,3R)", (21, 22, 23), 80),
         ("3R-(3R,3R,3R)", (21, 22, 23, 24, 25, 26), 80))


def _same(a, b) -> bool:
    return a.shape == b.shape and float(np.max(np.abs(a - b))) < 1e-6


# the C loop's own count of its iterations (info[0]): the work, free of this machine's
# drift in speed, which makes CPU seconds of equal work differ by 10-50 % minutes apart
_iterations = [0]
_call = CompiledLM.__call__


def _counted(self, *args, **kwargs):
    status, x, info = _call(self, *args, **kwargs)
    _iterations[0] += int(info[0])
    return status, x, info


CompiledLM.__call__ = _counted


def run(system, poses, starts: int, gtol: float) -> dict:
    lm.GTOL = gtol
    _iterations[0] = 0
    out = ms.solve(system, poses, starts=starts, jobs=1, seed=0)
    return {"cpu_seconds": out.cpu_seconds, "converged": out.converged,
            "solutions": [s.x for s in out.solutions], "iterations": _iterations[0]}


def main():
    chosen = lm.GTOL
    rows = []
    for text, seeds, starts in CASES:
        system = compile(text)
        for seed in seeds:
            poses = builtin_task().poses if seed is None else feasible_task(system, seed=seed)[1]
            a1, b1, b2, a2 = (run(system, poses, starts, g) for g in (0.0, chosen, chosen, 0.0))
            without, with_ = a1, b1
            without["cpu_seconds"] = a1["cpu_seconds"] + a2["cpu_seconds"]
            with_["cpu_seconds"] = b1["cpu_seconds"] + b2["cpu_seconds"]
            lost = sum(not any(_same(x, y) for y in with_["solutions"]) for x in without["solutions"])
            gained = sum(not any(_same(y, x) for x in without["solutions"])
                         for y in with_["solutions"])
            row = {"topology": text, "task": "Table 5" if seed is None else f"seed {seed}",
                   "starts": starts,
                   "cpu_seconds_two_solves": [round(without["cpu_seconds"], 3),
                                              round(with_["cpu_seconds"], 3)],
                   "lm_iterations": [without["iterations"], with_["iterations"]],
                   "converged": [without["converged"], with_["converged"]],
                   "distinct": [len(without["solutions"]), len(with_["solutions"])],
                   "lost": lost, "gained": gained,
                   "speedup": round(without["cpu_seconds"] / with_["cpu_seconds"], 3),
                   "iterations_saved": round(1 - with_["iterations"] / without["iterations"], 3)}
            rows.append(row)
            print(row, flush=True)
    lm.GTOL = chosen
    per_tree = {}
    for text, _, _ in CASES:
        mine = [r for r in rows if r["topology"] == text]
        per_tree[text] = {
            "speedup_median": round(statistics.median(r["speedup"] for r in mine), 3),
            "speedup_min": min(r["speedup"] for r in mine),
            "speedup_max": max(r["speedup"] for r in mine),
            "distinct_per_cpu_second": [
                round(2 * sum(r["distinct"][i] for r in mine)
                      / sum(r["cpu_seconds_two_solves"][i] for r in mine), 3)
                for i in (0, 1)],
            "iterations_saved": round(1 - sum(r["lm_iterations"][1] for r in mine)
                                      / sum(r["lm_iterations"][0] for r in mine), 3),
            "lost": sum(r["lost"] for r in mine), "gained": sum(r["gained"] for r in mine)}
    out = {**header("the multistart solves without and with MINPACK's gradient test "
                    f"(GTOL = {chosen:g}), the same starts, one process"),
           "gtol": chosen, "tasks": rows, "per_tree": per_tree,
           "note": "cpu_seconds, converged, distinct: [without, with]; lost: solutions the "
                   "run without the test found and the run with it did not"}
    write_results("gtol", out)


if __name__ == "__main__":
    main()
