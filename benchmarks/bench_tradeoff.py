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
    python benchmarks/bench_tradeoff.py plot      # the picture again from the results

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
    """Error against margin, per design: the singularity margin (``--min-sigma`` and
    ``--optimize sigma``) and the clearance (``--link-radius``), each over the error fit's;
    filled where the condition is met, hollow where not."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    colours = {1.5: "tab:purple", 2.0: "tab:blue", 4.0: "tab:orange", 8.0: "tab:red",
               0.01: "tab:blue", 0.02: "tab:orange", 0.03: "tab:red"}
    for r in rows:
        if not r.get("design"):
            continue
        base, got = r["error_fit"], r["design"]
        x = r["error_ratio"]
        colour = colours.get(r["factor"], "grey")
        face = colour if r["met"] else "none"
        if r["condition"] == "link_radius":
            y = (got["clearance"] or 0.0) / r["size"] * 100
            right.scatter(x, max(y, 1e-4), marker="o", s=30, edgecolors=colour, facecolors=face)
        else:
            y = got["sigma"] / base["sigma"]
            left.scatter(x, y, marker="o" if r["condition"] == "min_sigma" else "^", s=30,
                         edgecolors=colour, facecolors=face)
    for factor in (2.0, 4.0, 8.0):
        left.axhline(factor, color=colours[factor], lw=0.7, ls="--")
    for radius in (0.01, 0.02, 0.03):
        right.axhline(2 * radius * 100, color=colours[radius], lw=0.7, ls="--")
    handles = [plt.Line2D([], [], marker="o", ls="", color=colours[f], label=f"--min-sigma {f:g}x")
               for f in (2.0, 4.0, 8.0)] + \
        [plt.Line2D([], [], marker="^", ls="", color=colours[f],
                    label=f"--optimize sigma, tolerance {f:g}x") for f in (1.5, 2.0)] + \
        [plt.Line2D([], [], marker="o", ls="", mfc="none", color="grey", label="not met")]
    left.legend(handles=handles, fontsize=7, loc="upper right")
    left.set_yscale("log")
    left.set_xlabel("RMS position error / the error fit's")
    left.set_ylabel("sigma along the motion / the error fit's")
    left.set_title("singularity margin (dashed: asked)", fontsize=10)
    right.legend(handles=[plt.Line2D([], [], marker="o", ls="", color=colours[f],
                                     label=f"--link-radius {f:.0%} of the size")
                          for f in (0.01, 0.02, 0.03)] +
                 [plt.Line2D([], [], marker="o", ls="", mfc="none", color="grey",
                             label="not met")], fontsize=7, loc="lower right")
    right.set_yscale("log")
    right.set_xlabel("RMS position error / the error fit's")
    right.set_ylabel("clearance along the motion (% of the task's size)")
    right.set_title("capsules apart (dashed: 2 r asked)", fontsize=10)
    for ax in (left, right):
        ax.axvline(1.0, color="grey", lw=0.6)
        ax.grid(alpha=0.3)
    fig.suptitle("What a margin costs: 10-frame RR-(RR,R,R) human grasps, one start each "
                 "(benchmarks/bench_tradeoff.py)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv) -> None:
    if argv[:1] == ["plot"]:                # the picture again from the results file
        data = json.loads((HERE / "results" / "tradeoff.json").read_text())
        _plot(data["runs"], HERE.parent / "docs" / "tradeoff.png")
        return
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
