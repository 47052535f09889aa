"""The hand's staged starts, two versions of the code side by side (issue 13, goal 4).

Both versions are exported from git into a temporary folder, each with its own cache and
bytecode; for each task seed, `treesynth task` writes a seeded random feasible hand task and
each version runs `treesynth solve TASK --starts N --jobs 2 --seed 1` on it, one after the
other: the process's CPU seconds and wall seconds, the solutions and starts.

    python benchmarks/bench_hand_ab.py OLD_REV NEW_REV SEEDS STARTS   # e.g. 0d14e65 0cc5cac 1,2 4

Writes benchmarks/results/hand_ab.json (and prints each run as it ends).
"""
import json
import subprocess
import sys
import time

from _common import CLI, HAND, children_cpu, header, two_versions, write_results


def main(old: str, new: str, seeds: list, starts: str):
    versions, env, run = two_versions(old, new, "bench-hand-ab-",
                                      [["solve", "--starts", "1", "--time-limit", "5"]])
    cli = CLI
    rows = []
    for seed in seeds:
        task = run / f"hand{seed}.json"
        subprocess.run(cli + ["task", HAND, "--seed", str(seed), "-o", str(task)],
                       env=env["new"], cwd=run, check=True, capture_output=True)
        for name in versions:
            out = run / f"out-{name}-{seed}.json"
            c0, t0 = children_cpu(), time.perf_counter()
            p = subprocess.run(cli + ["solve", str(task), "--starts", starts, "--jobs", "2",
                                      "--seed", "1", "--time-limit", "1500", "-o", str(out)],
                               env=env[name], cwd=run, capture_output=True, text=True)
            cpu, wall = children_cpu() - c0, time.perf_counter() - t0
            data = json.loads(out.read_text()) if out.exists() else {}
            search = data.get("search", {})
            rows.append({"version": name, "task_seed": seed, "process_cpu": round(cpu, 1),
                         "wall": round(wall, 1), "solutions": len(data.get("solutions", [])),
                         "starts": search.get("starts"), "stopped": search.get("stopped"),
                         "rc": p.returncode})
            print(json.dumps(rows[-1]), flush=True)
    totals = {}
    for name in versions:
        mine = [r for r in rows if r["version"] == name]
        cpu, found = sum(r["process_cpu"] for r in mine), sum(r["solutions"] for r in mine)
        n = sum(r["starts"] or 0 for r in mine)
        totals[name] = {"cpu": round(cpu, 1), "solutions": found, "starts": n,
                        "solutions_per_cpu_minute": round(60 * found / cpu, 3),
                        "cpu_per_start": round(cpu / max(n, 1), 1)}
    result = header(f"the hand, treesynth solve --starts {starts} --jobs 2, {old} against {new}")
    result.update({"versions": versions, "runs": rows, "totals": totals})
    write_results("hand_ab", result)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], [int(v) for v in sys.argv[3].split(",")], sys.argv[4])
