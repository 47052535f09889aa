"""How the cost of a solution grows with the tree (issue 13, goals 3 and 5).

A family from the paper's Table 5 tree to the hand, each at its rank-derived m
(Eq. 42): for each tree, TASKS seeded random feasible tasks (``feasible_task``,
seeds 1..TASKS, never the tasks of the other benchmarks), each solved by the
default method on ``--jobs`` processes within a time budget that grows with the
tree.  Per task: starts, converged starts, distinct verified solutions, CPU
seconds of all processes, seconds to the first verified solution; per tree:
CPU seconds per converged start (a start that gave a verified solution; for the small
trees most are repeats of their few distinct solutions, and a staged start can give
several) and per distinct verified solution
(median over tasks, and the worst task) against the number of unknowns.  ``3R-(3R,3R,3R)`` is goal 3 (at least 5
distinct verified solutions per CPU-second).

Writes benchmarks/results/scaling.json and docs/scaling.png (with matplotlib).
    python benchmarks/bench_scaling.py [--tasks 3] [--jobs 2] [--budget-scale 1.0]
                                       [--only TREE ...]   (the other trees' rows are kept)
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

from _common import header, write_results

import treesynth_cas.solver as ms  # noqa: E402
from treesynth_cas import compile  # noqa: E402
from treesynth_cas.counts import tree_counts  # noqa: E402
from treesynth_cas.task import feasible_task  # noqa: E402
from treesynth_cas.topology import parse  # noqa: E402

# (tree, time budget per task in seconds): the staged trees' budgets hold a few of their
# starts (60 and 120 s held none of the mid trees' until 2026-12-17: those rows said only
# "at least")
FAMILY = (("RR-(RR,R,R)", 10), ("3R-(3R,3R,3R)", 30), ("3R-(4R,4R,5R)", 180),
          ("3R-(4R,4R,5R,5R)", 240), ("3R-(4R,4R,5R,5R,5R)", 300))


def _finite(v):
    return round(v, 3) if math.isfinite(v) else None


def one_task(system, seed, budget, jobs):
    _, poses = feasible_task(system, seed=seed)
    t0, first = time.perf_counter(), []

    def progress(col):
        if col.found and not first:
            first.append(time.perf_counter() - t0)

    out = ms.solve(system, poses, starts=10 ** 6, time_limit=budget, jobs=jobs, seed=seed,
                   progress=progress)
    return {"seed": seed, "starts": out.starts, "converged": out.converged, "distinct": len(out),
            "cpu_seconds": round(out.cpu_seconds, 2), "seconds": round(out.seconds, 1),
            "first_solution_seconds": round(first[0], 2) if first else None,
            "method": out.method}


def draw(rows, path: Path):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import matplotlib.ticker  # noqa: F401
    except ImportError:
        return
    fig, ax = plt.subplots(figsize=(6, 4))
    def series(what, key):
        pts = [(r["unknowns"], r[what][key]) for r in rows if r[what][key] is not None]
        return [p[0] for p in pts], [p[1] for p in pts]
    ax.loglog(*series("cpu_seconds_per_verified_root", "median"), "o-",
              label="per converged start (median over tasks)")
    ax.loglog(*series("cpu_seconds_per_solution", "median"), "s--",
              label="per distinct solution (median)")
    ax.loglog(*series("cpu_seconds_per_verified_root", "worst"), "v:",
              label="per converged start, worst task")
    # a tree where some task found nothing: its cost is at least the CPU time spent
    # on the tasks divided by the solutions found (or by 1 if none)
    low = [(r["unknowns"], sum(t["cpu_seconds"] for t in r["tasks"]) /
            max(1, sum(t["converged"] for t in r["tasks"])))
           for r in rows if r["cpu_seconds_per_verified_root"]["median"] is None]
    if low:
        ax.loglog([p[0] for p in low], [p[1] for p in low], "k^", markersize=8,
                  label="at least (a task found nothing in its budget)")
        for r in rows:
            if r["cpu_seconds_per_verified_root"]["median"] is None:
                y = [p[1] for p in low if p[0] == r["unknowns"]][0]
                ax.annotate(f"{r['topology']}\nm = {r['m']}", (r["unknowns"], y), fontsize=7,
                            textcoords="offset points", xytext=(-78, -6))
    large = 0
    for r in sorted(rows, key=lambda r: r["unknowns"]):
        y = r["cpu_seconds_per_verified_root"]["median"]
        if y is None:
            continue
        name = f"{r['topology']}, m = {r['m']}"
        if r["unknowns"] > 400:
            # the large trees sit close together at the top right: their names stacked in
            # the empty lower right, each with a line to its point
            ax.annotate(name, (r["unknowns"], y), fontsize=7, xycoords="data",
                        textcoords="axes fraction", xytext=(0.97, 0.28 + 0.07 * large),
                        ha="right", va="center",
                        arrowprops=dict(arrowstyle="-", lw=0.5, color="0.5", relpos=(1, 0.5)))
            large += 1
        else:
            ax.annotate(name, (r["unknowns"], y), fontsize=7, textcoords="offset points",
                        xytext=(4, -10), ha="left", va="top")
    ax.set_xlabel("unknowns (x)")
    ax.set_ylabel("CPU seconds")
    ax.set_title("Cost of a solution against the size of the tree", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--budget-scale", type=float, default=1.0)
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--replot", action="store_true", help="draw the picture of the last results")
    args = ap.parse_args()
    if args.replot:
        import json
        from _common import RESULTS
        rows = json.loads((RESULTS / "scaling.json").read_text())["trees"]
        draw(rows, Path(__file__).resolve().parent.parent / "docs" / "scaling.png")
        return
    rows = []
    for text, budget in FAMILY:
        if args.only and text not in args.only:
            continue
        m = int(tree_counts(parse(text)).m)
        system = compile(text, m)
        ms.prepare(system, ms.default_method(system))       # the build is not timed
        budget = budget * args.budget_scale
        tasks = [one_task(system, seed, budget, args.jobs) for seed in range(1, args.tasks + 1)]
        # a task with no solution in its budget costs at least the whole budget
        per = [t["cpu_seconds"] / t["distinct"] if t["distinct"] else float("inf") for t in tasks]
        per_root = [t["cpu_seconds"] / t["converged"] if t["converged"] else float("inf")
                    for t in tasks]
        total = sum(t["distinct"] for t in tasks)
        rows.append({"topology": text, "m": m, "unknowns": system.layout.n_x,
                     "date": time.strftime("%Y-%m-%d"),
                     "budget_seconds": budget, "tasks": tasks,
                     "distinct_per_cpu_second": round(total / sum(t["cpu_seconds"]
                                                                  for t in tasks), 3),
                     # None: some task found nothing in its budget (at least the budget)
                     "cpu_seconds_per_solution": {
                         "median": _finite(statistics.median(per)),
                         "worst": _finite(max(per)), "best": _finite(min(per))},
                     "cpu_seconds_per_verified_root": {
                         "median": _finite(statistics.median(per_root)),
                         "worst": _finite(max(per_root)), "best": _finite(min(per_root))},
                     "tasks_without_solution": sum(not t["distinct"] for t in tasks)})
        print(rows[-1], flush=True)
    if args.only:            # the other trees keep their last rows (each row has its date)
        import json
        from _common import RESULTS
        old = json.loads((RESULTS / "scaling.json").read_text())["trees"]
        new = {r["topology"]: r for r in rows}
        rows = [new.pop(r["topology"], r) for r in old] + list(new.values())
    result = header(f"cost per distinct verified solution against tree size, {args.tasks} random "
                    f"feasible tasks per tree, default method, jobs {args.jobs}")
    result["trees"] = rows
    result["goal_3"] = {"tree": "3R-(3R,3R,3R)", "distinct_per_cpu_second_at_least": 5}
    write_results("scaling", result)
    draw(rows, Path(__file__).resolve().parent.parent / "docs" / "scaling.png")


if __name__ == "__main__":
    main()
