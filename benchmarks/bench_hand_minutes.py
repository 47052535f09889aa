"""The hand as a user runs it for a while: time to the first solution, solutions at the end
(issue 13, goal 4: the first solution, every task solved within 5 minutes, 10 distinct
solutions of one task within 10 minutes).

For each task seed, `treesynth task` writes a seeded random feasible hand task and
`treesynth solve TASK --time-limit T --jobs 2 --seed 1 -o OUT` runs on it; the output file is
watched (the run writes it as soon as it has a solution, then as more come), so the wall
second it first holds a solution is the time to the first solution, start-up included.

    python benchmarks/bench_hand_minutes.py SEEDS SECONDS      # e.g. 15 600

Writes benchmarks/results/hand_minutes.json (and prints each run as it ends).
"""
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import CLI, HAND, children_cpu, header, write_results


def _solutions(path: Path) -> int:
    try:
        return len(json.loads(path.read_text()).get("solutions", []))
    except (OSError, ValueError):
        return 0


def main(seeds: list, seconds: float):
    tmp = Path(tempfile.mkdtemp(prefix="bench-hand-minutes-"))
    cli = CLI
    rows = []
    for seed in seeds:
        task, out = tmp / f"hand{seed}.json", tmp / f"out{seed}.json"
        subprocess.run(cli + ["task", HAND, "--seed", str(seed), "-o", str(task)],
                       cwd=tmp, check=True, capture_output=True)
        c0, t0 = children_cpu(), time.perf_counter()
        p = subprocess.Popen(cli + ["solve", str(task), "--time-limit", str(seconds), "--jobs", "2",
                                    "--seed", "1", "-o", str(out)],
                             cwd=tmp, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        first, counts = None, []
        while p.poll() is None:
            time.sleep(0.5)
            n = _solutions(out)
            if n and (not counts or n > counts[-1][1]):
                counts.append((round(time.perf_counter() - t0, 1), n))
                first = first or counts[-1][0]
        wall, cpu = time.perf_counter() - t0, children_cpu() - c0
        data = json.loads(out.read_text()) if out.exists() else {}
        search = data.get("search", {})
        rows.append({"task_seed": seed, "time_limit": seconds, "wall": round(wall, 1),
                     "process_cpu": round(cpu, 1), "first_solution_wall": first,
                     "solutions": len(data.get("solutions", [])), "starts": search.get("starts"),
                     "solutions_over_time": counts, "rc": p.returncode})
        print(json.dumps(rows[-1]), flush=True)
    result = header(f"the hand, treesynth solve --time-limit {seconds:g} --jobs 2")
    result["runs"] = rows
    write_results("hand_minutes", result)


if __name__ == "__main__":
    main([int(v) for v in sys.argv[1].split(",")], float(sys.argv[2]))
