"""The motion conditions' trade-off inside the fit (issue 30): what a margin costs in error.

For each seed, ``treesynth task TREE -m FRAMES --grasp --seed S`` (the API's
:func:`treesynth_cas.grasp.grasp_task`: a human hand closing a grasp, with noise) is fitted
from one start by the error fit, then, from the same start, with each condition asked:
``--min-sigma`` at 2, 4 and 8 times the error fit's own margin, ``--link-radius`` at 1, 2 and
3 % of the task's size, ``--optimize sigma --tolerance`` at 1.5 and 2 times its RMS error.
Every design is judged by the package's criteria along the whole motion (refined between
samples); recorded: the RMS position error over the error fit's, the margin reached over
the one asked, whether it is met, and the CPU seconds of the conditioned fit.  One process
per (seed, condition), two at a time.

    python benchmarks/bench_tradeoff.py [SEEDS] [TREE] [FRAMES]

Writes benchmarks/results/tradeoff.json and docs/tradeoff.png (needs the [plot] extra).
"""

from __future__ import annotations

import json
import multiprocessing
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
CONDITIONS = [("min_sigma", 2.0), ("min_sigma", 4.0), ("min_sigma", 8.0),
              ("link_radius", 0.01), ("link_radius", 0.02), ("link_radius", 0.03),
              ("optimize_sigma", 1.5), ("optimize_sigma", 2.0)]


def _fit(tree: str, frames: int, seed: int, cond=None):
    from treesynth_cas import compile, grasp
    from treesynth_cas.solver import solve
    poses = grasp.grasp_task(tree, frames, seed=seed)[0]
    s = compile(tree, frames)
    t = time.process_time()
    out = solve(s, poses, starts=1, jobs=1, seed=0, method="fit", conditions=cond)
    return s, poses, out.solutions[0] if out.solutions else None, time.process_time() - t


def _judge(s, poses, sol) -> dict:
    from treesynth_cas.criteria import criteria
    from treesynth_cas.solver.approximate import pose_errors
    c = criteria(s.topology, s.mechanism(sol.x), poses)
    return {"rms": pose_errors(s, sol.x, poses)["all"]["position_rms"],
            "sigma": c["smallest_singular_value"], "clearance": c["clearance"]}


def run_one(job) -> dict:
    tree, frames, seed, (kind, factor) = job
    from treesynth_cas.conditions import make
    from treesynth_cas.task import task_size
    s, poses, plain, _ = _fit(tree, frames, seed)
    base = _judge(s, poses, plain)
    size = task_size(poses)
    if kind == "min_sigma":
        asked, cond = factor * base["sigma"], make(min_sigma=factor * base["sigma"])
    elif kind == "link_radius":
        asked, cond = 2 * factor * size, make(link_radius=factor * size)
    else:
        asked, cond = None, make(tolerance=factor * base["rms"], optimize="sigma")
    _, _, sol, cpu = _fit(tree, frames, seed, cond)
    out = {"seed": seed, "condition": kind, "factor": factor, "cpu_s": round(cpu, 2),
           "error_fit": base, "size": size}
    if sol is None:
        return {**out, "design": None, "met": False}
    got = _judge(s, poses, sol)
    reached = got["sigma"] if kind != "link_radius" else (got["clearance"] or float("inf"))
    met = (reached >= asked if asked is not None else got["rms"] <= 1.001 * factor * base["rms"]
           and got["sigma"] > base["sigma"])
    return {**out, "design": got, "asked": asked, "reached": reached, "met": bool(met),
            "error_ratio": got["rms"] / base["rms"]}


def _plot(rows: list, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    for ax, kind, xlabel in ((axes[0], "min_sigma", "sigma asked / error fit's sigma"),
                             (axes[1], "link_radius", "radius asked (% of the task's size)"),
                             (axes[2], "optimize_sigma", "tolerance / error fit's RMS")):
        for met, colour, label in ((True, "tab:green", "met"), (False, "tab:red", "not met")):
            pts = [(r["factor"] * (100 if kind == "link_radius" else 1), r["error_ratio"])
                   for r in rows if r["condition"] == kind and r.get("design") and
                   r["met"] == met]
            if pts:
                ax.scatter(*zip(*pts), c=colour, label=label, s=22, alpha=0.75)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("RMS error / error fit's")
        ax.axhline(1.0, color="grey", lw=0.6)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title("--min-sigma", fontsize=10)
    axes[1].set_title("--link-radius", fontsize=10)
    axes[2].set_title("--optimize sigma --tolerance", fontsize=10)
    fig.suptitle("What a margin costs: 10-frame RR-(RR,R,R) grasps, one start each", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv) -> None:
    seeds = [int(a) for a in argv[0].split(",")] if argv else list(range(1, 9))
    tree = argv[1] if len(argv) > 1 else "RR-(RR,R,R)"
    frames = int(argv[2]) if len(argv) > 2 else 10
    jobs = [(tree, frames, seed, c) for seed in seeds for c in CONDITIONS]
    start = time.time()
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        rows = pool.map(run_one, jobs, chunksize=1)
    summary = {}
    for kind, factor in CONDITIONS:
        these = [r for r in rows if r["condition"] == kind and r["factor"] == factor]
        ratios = sorted(r["error_ratio"] for r in these if r.get("design"))
        cpus = sorted(r["cpu_s"] for r in these)
        summary[f"{kind} {factor:g}"] = {
            "met": sum(r["met"] for r in these), "of": len(these),
            "error_ratio": {"min": ratios[0], "median": ratios[len(ratios) // 2],
                            "max": ratios[-1]} if ratios else None,
            "cpu_s": {"min": cpus[0], "median": cpus[len(cpus) // 2], "max": cpus[-1]}}
    out = {"benchmark": "the motion conditions' trade-off inside the fit",
           "machine": f"{platform.machine()} CPython {platform.python_version()}, 2 cores",
           "date": time.strftime("%Y-%m-%d"), "tree": tree, "frames": frames, "seeds": seeds,
           "wall_s": round(time.time() - start, 1), "summary": summary, "runs": rows}
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "tradeoff.json").write_text(json.dumps(out, indent=1) + "\n")
    try:
        _plot(rows, HERE.parent / "docs" / "tradeoff.png")
    except ImportError:
        print("matplotlib missing: no picture", file=sys.stderr)
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
