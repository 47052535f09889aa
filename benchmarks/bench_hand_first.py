"""The hand: how long a user waits for the first verified solution, two versions side by side
(issue 13, goal 4).

Both versions are exported from git into a temporary folder, each with its own cache and
bytecode (_common.two_versions, as bench_hand_ab.py); for each task seed, `treesynth task` writes a seeded
random feasible hand task and each version runs

    treesynth solve TASK --until-distinct 1 --jobs 2 --seed 1 --time-limit LIMIT

on it, one after the other, the order of the two alternating from task to task: the whole
process's wall seconds (start-up, loading the compiled system, the starts, writing the file:
what the user waits) and CPU seconds, whether it found a solution, the starts it finished.

    python benchmarks/bench_hand_first.py OLD_REV NEW_REV SEEDS [LIMIT [NAME]]   # e.g. 84d4e5a HEAD 16,17 300

Writes benchmarks/results/NAME.json, hand_first.json by default (and prints each run as it
ends).  The same commit twice measures one version on new tasks, each run twice: the spread
of the machine beside that of the tasks.
"""
import json
import statistics
import subprocess
import sys
import time

from _common import CLI, HAND, children_cpu, header, two_versions, write_results


def main(old: str, new: str, seeds: list, limit: str = "300", results: str = "hand_first"):
    versions, env, run = two_versions(old, new, "bench-hand-first-",
                                      [["solve", "--starts", "1", "--time-limit", "5"],
                                       ["compile", HAND]])
    cli = CLI
    rows = []
    for n, seed in enumerate(seeds):
        task = run / f"hand{seed}.json"
        subprocess.run(cli + ["task", HAND, "--seed", str(seed), "-o", str(task)],
                       env=env["new"], cwd=run, check=True, capture_output=True)
        for name in (list(versions) if n % 2 == 0 else list(versions)[::-1]):
            out = run / f"out-{name}-{seed}.json"
            c0, t0 = children_cpu(), time.perf_counter()
            p = subprocess.run(cli + ["solve", str(task), "--until-distinct", "1", "--jobs", "2",
                                      "--seed", "1", "--time-limit", limit, "-o", str(out)],
                               env=env[name], cwd=run, capture_output=True, text=True)
            cpu, wall = children_cpu() - c0, time.perf_counter() - t0
            data = json.loads(out.read_text()) if out.exists() else {}
            search = data.get("search", {})
            rows.append({"version": name, "task_seed": seed, "wall": round(wall, 1),
                         "process_cpu": round(cpu, 1),
                         "solutions": len(data.get("solutions", [])),
                         "starts": search.get("starts"), "stopped": search.get("stopped"),
                         "rc": p.returncode})
            print(json.dumps(rows[-1]), flush=True)
    totals = {}
    for name in versions:
        mine = [r for r in rows if r["version"] == name]
        # a task without a solution within the limit waits at least the limit
        waits = [r["wall"] if r["solutions"] else float("inf") for r in mine]
        finite = [w for w in waits if w != float("inf")]
        totals[name] = {"tasks": len(mine), "solved": len(finite),
                        "wall_median": round(statistics.median(waits), 1),
                        "wall_min": min(finite) if finite else None,
                        "wall_max": max(waits) if max(waits) != float("inf") else None,
                        "cpu_median": round(statistics.median(r["process_cpu"] for r in mine), 1)}
    per_task = [o["wall"] / w["wall"] for o, w in
                zip(sorted((r for r in rows if r["version"] == "old"), key=lambda r: r["task_seed"]),
                    sorted((r for r in rows if r["version"] == "new"), key=lambda r: r["task_seed"]))
                if o["solutions"] and w["solutions"]]
    result = header(f"the hand, seconds to the first solution (treesynth solve --until-distinct 1 "
                    f"--jobs 2 --time-limit {limit}, the whole process), {old} against {new}")
    result.update({"versions": versions, "runs": rows, "totals": totals,
                   "old_over_new_per_task": {
                       "median": round(statistics.median(per_task), 2) if per_task else None,
                       "min": round(min(per_task), 2) if per_task else None,
                       "max": round(max(per_task), 2) if per_task else None}})
    write_results(results, result)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], [int(v) for v in sys.argv[3].split(",")], *sys.argv[4:6])
