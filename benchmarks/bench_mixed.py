"""Mixed tasks against pose tasks of the same size (issue 32), in one script.

    python benchmarks/bench_mixed.py [TASKS] [STARTS] [BIG]

* RR-(RR,R,R): on TASKS random mechanisms (seeds 0..TASKS-1), the 3-pose task they reach and
  the 2-pose + 1-velocity task (`feasible_mixed_task`), each solved with STARTS starts on
  one process: CPU seconds, distinct verified solutions, whether the generator is among
  them, the mixed run's CPU time over the pose run's, and each run's CPU time until its
  last distinct solution appeared.
* 3R-(3R,3R,3R): 3 poses, each with a twist and an acceleration of every fingertip (3 + 3 + 3
  = m), BIG tasks (seeds 0..BIG-1): distinct verified solutions per CPU-second.
* The whole `treesynth solve` process on one mixed task of each, next to `treesynth solve`
  on the pose task of the same size.

Writes benchmarks/results/mixed.json.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# first: the package sets one BLAS thread before numpy loads, as it does for the command.
# With numpy imported before it, OpenBLAS's idle threads spun on the other core and this
# script's CPU seconds were 1.6x the solver's own (docs/mixed.md)
import treesynth_cas  # noqa: F401,I001
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import CLI, children_cpu, header, write_results  # noqa: E402

from treesynth_cas.equations import compile  # noqa: E402
from treesynth_cas.equations.mixed import compile_mixed  # noqa: E402
from treesynth_cas.equations.rates import feasible_mixed_task  # noqa: E402
from treesynth_cas.solver import solve  # noqa: E402
from treesynth_cas.solver.identity import canonical, same_mechanism  # noqa: E402
from treesynth_cas.task import Task, feasible_task, task_scale  # noqa: E402

TASKS = int(sys.argv[1]) if len(sys.argv) > 1 else 20
STARTS = int(sys.argv[2]) if len(sys.argv) > 2 else 64
BIG = int(sys.argv[3]) if len(sys.argv) > 3 else 8


def spread(v) -> dict:
    return {"median": round(statistics.median(v), 3), "min": round(min(v), 3),
            "max": round(max(v), 3), "n": len(v)}


def timed(run):
    """(Solutions, CPU seconds of the run, CPU seconds until its last distinct solution
    appeared): the run's progress is read as its starts' results arrive."""
    seen = []
    c0 = time.process_time()
    out = run(lambda col: seen.append((time.process_time() - c0, len(col.found))))
    cpu = time.process_time() - c0
    last = next((t for t, n in seen if n >= len(out)), cpu)
    return out, cpu, last


def mixed_run(topology, m, V, A, seed, starts):
    pose_system = compile(topology, m)
    x, poses, rates, qd, qdd = feasible_mixed_task(pose_system, V, A, seed=seed)
    s = compile_mixed(topology, m, rates.velocity_positions, rates.acceleration_positions)
    xg = np.concatenate([x] + [qd[k] for k in rates.velocity_positions]
                        + [qdd[k] for k in rates.acceleration_positions])
    solve(s, Task(topology, poses, rates=rates), starts=2, jobs=1, seed=seed)   # its C built
    out, cpu, last = timed(lambda progress: solve(s, Task(topology, poses, rates=rates),
                                                  starts=starts, jobs=1, seed=seed,
                                                  progress=progress))
    key = canonical(s, xg)
    found = any(same_mechanism(key, canonical(s, sol.x), task_scale(poses)) for sol in out.solutions)
    return cpu, len(out), found, last


def pose_run(topology, m, seed, starts):
    s = compile(topology, m)
    x, poses = feasible_task(s, seed=seed)
    solve(s, Task(topology, poses), starts=2, jobs=1, seed=seed)
    out, cpu, last = timed(lambda progress: solve(s, Task(topology, poses), starts=starts,
                                                  jobs=1, seed=seed, progress=progress))
    return cpu, len(out), last


def process(args, cwd) -> tuple:
    c0, t0 = children_cpu(), time.perf_counter()
    p = subprocess.run(CLI + args, cwd=cwd, capture_output=True, text=True)
    if p.returncode:
        raise SystemExit(p.stderr[-500:])
    return round(time.perf_counter() - t0, 2), round(children_cpu() - c0, 2)


def main() -> None:
    result = header("mixed tasks (poses, velocities, accelerations) against pose tasks")
    rows = []
    for seed in range(TASKS):
        pc, pn, pl = pose_run("RR-(RR,R,R)", 3, seed, STARTS)
        mc, mn, found, ml = mixed_run("RR-(RR,R,R)", 2, 1, 0, seed, STARTS)
        rows.append({"seed": seed, "pose_cpu_s": round(pc, 3), "pose_distinct": pn,
                     "mixed_cpu_s": round(mc, 3), "mixed_distinct": mn, "generator": found,
                     "mixed_over_pose": round(mc / pc, 2),
                     # the goal read as written: every distinct solution the mixed run
                     # finds is known within the pose run's whole CPU time
                     "mixed_cpu_to_last_s": round(ml, 3), "pose_cpu_to_last_s": round(pl, 3),
                     "all_found_within_pose_run": ml <= pc})
        print(rows[-1], flush=True)
    result["RR-(RR,R,R)"] = {
        "starts": STARTS, "tasks": rows,
        "pose_cpu_s": spread([r["pose_cpu_s"] for r in rows]),
        "mixed_cpu_s": spread([r["mixed_cpu_s"] for r in rows]),
        "mixed_over_pose": spread([r["mixed_over_pose"] for r in rows]),
        "mixed_distinct": spread([r["mixed_distinct"] for r in rows]),
        "mixed_cpu_to_last_s": spread([r["mixed_cpu_to_last_s"] for r in rows]),
        "pose_cpu_to_last_s": spread([r["pose_cpu_to_last_s"] for r in rows]),
        "all_found_within_pose_run": sum(r["all_found_within_pose_run"] for r in rows),
        "whole_run_within_pose_run": sum(r["mixed_over_pose"] <= 1 for r in rows),
        "generator_found": sum(r["generator"] for r in rows)}
    hand = []
    for seed in range(BIG):
        mc, mn, found, _last = mixed_run("3R-(3R,3R,3R)", 3, 3, 3, seed, STARTS)
        hand.append({"seed": seed, "cpu_s": round(mc, 2), "distinct": mn, "generator": found,
                     "per_cpu_s": round(mn / mc, 2)})
        print(hand[-1], flush=True)
    result["3R-(3R,3R,3R) 3+3+3"] = {"starts": STARTS, "tasks": hand,
                                     "per_cpu_s": spread([h["per_cpu_s"] for h in hand])}
    with tempfile.TemporaryDirectory() as tmp:
        for name, mixed, pose in (
                ("RR-(RR,R,R)", ["task", "RR-(RR,R,R)", "--velocities", "1", "-o", "m.json"],
                 ["task", "RR-(RR,R,R)", "-m", "3", "-o", "p.json"]),
                ("3R-(3R,3R,3R)", ["task", "3R-(3R,3R,3R)", "--velocities", "3",
                                   "--accelerations", "3", "-o", "m.json"],
                 ["task", "3R-(3R,3R,3R)", "-m", "9", "-o", "p.json"])):
            process(mixed, tmp), process(pose, tmp)
            for f in ("m.json", "p.json"):          # once untimed: the C of each is built
                process(["solve", f, "--starts", "2", "--jobs", "1"], tmp)
            runs = {f: process(["solve", f, "--starts", str(STARTS), "--jobs", "1", "-o",
                                f"s_{f}"], tmp) for f in ("m.json", "p.json")}
            found = {f: len(json.loads((Path(tmp) / f"s_{f}").read_text())["solutions"])
                     for f in ("m.json", "p.json")}
            result[f"treesynth solve, {name}"] = {
                "mixed": {"wall_s": runs["m.json"][0], "cpu_s": runs["m.json"][1],
                          "distinct": found["m.json"]},
                "poses at m": {"wall_s": runs["p.json"][0], "cpu_s": runs["p.json"][1],
                               "distinct": found["p.json"]}}
            print(name, result[f"treesynth solve, {name}"], flush=True)
    write_results("mixed", result)


if __name__ == "__main__":
    main()
