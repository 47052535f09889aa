"""Time to compute the criteria (issue 12; made fast under issue 13), as a user runs it:
`treesynth rank FILE --by clearance` on the 8 Table 5 solutions and on the generating
mechanisms of hand tasks, the whole process, this code against BASELINE (the code before
the criteria were computed for all samples at once and the commands on a solutions file
loaded the system from the cache), interleaved, each version with its own cache warmed
by a solve and its own compiled bytecode; and the criteria of one solution in this process.
The two versions must give the same criteria (to 1e-9 relative).

Writes benchmarks/results/criteria.json.   python benchmarks/bench_criteria.py [HAND_TASKS]
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import header, write_results

from treesynth_cas import compile  # noqa: E402
from treesynth_cas.criteria import criteria  # noqa: E402
from treesynth_cas.task import builtin_task, load_task  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
BASELINE = "95b6c8d"
HAND = "3R-(4R,4R,5R,5R,5R)"
REPEATS = 3


def _env(root: Path, name: str, tree: Path = None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.update(TREESYNTH_CACHE=str(root / f"cache-{name}"),
               PYTHONPYCACHEPREFIX=str(root / f"pyc-{name}"))
    if tree is not None:
        env["PYTHONPATH"] = str(tree)
    return env


def _run(argv: list, env: dict, cwd: Path) -> tuple:
    """(wall s, CPU s of the process) of one command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "treesynth_cas.cli", *argv], env=env, cwd=cwd,
                         capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode:
        raise SystemExit(f"{argv}: {res.stderr}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _criteria_of(path: Path) -> list:
    return [s["criteria"] for s in json.loads(path.read_text())["solutions"]]


# what issue 30 changed by design (twists at the end-effector, the task's own size, the
# shortest turn, the motion sampled again between samples, the links of nearly parallel
# axes laid out as phalanges, each end-effector's clearance refined where its own samples
# are least): not compared with the baseline
CHANGED = {"joint_travel", "smallest_singular_value", "smallest_singular_value_at",
           "clearance", "clearance_at", "largest_link", "shortest_link", "total_link_length"}


def _differences(a: list, b: list) -> list:
    """Where the criteria both versions define alike disagree (beyond 1e-9 relative): the
    paths of the keys, e.g. ``3.per_end_effector.E1.at``; [] where they agree."""
    out = []

    def walk(x, y, path):
        if isinstance(x, dict) and isinstance(y, dict):
            for k in x:
                if k in y and k not in CHANGED:
                    walk(x[k], y[k], f"{path}.{k}")
        elif isinstance(x, float) and isinstance(y, float):
            if abs(x - y) > 1e-9 * max(1.0, abs(x)):
                out.append(path)
        elif x != y:
            out.append(path)
    if len(a) != len(b):
        return ["the number of solutions"]
    key = lambda c: (c["largest_offset"], c["largest_link"])  # noqa: E731
    for n, (x, y) in enumerate(zip(sorted(a, key=key), sorted(b, key=key))):
        walk(x, y, str(n))
    return out


def main(hand_tasks: int = 4):
    root = Path(tempfile.mkdtemp(prefix="bench-criteria-"))
    old = root / "old"
    old.mkdir()
    archive = subprocess.run(["git", "-C", str(REPO), "archive", BASELINE], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(old)], input=archive, check=True)
    work = root / "work"
    work.mkdir()
    now_env, old_env = _env(root, "now"), _env(root, "old", old)

    # the inputs, made by this code: the Table 5 solutions, hand tasks with their mechanisms
    files = [("Table 5, 8 solutions", work / "t5.json", None)]
    _run(["solve", "--starts", "64", "--jobs", "1", "--seed", "1", "-o", str(files[0][1])],
         now_env, work)
    for seed in range(1, hand_tasks + 1):
        task = work / f"hand{seed}.json"
        _run(["task", HAND, "--seed", str(seed), "-o", str(task)], now_env, work)
        files.append((f"hand seed {seed}, 1 solution", work / f"hand{seed}.mechanism.json", task))
    # as after a solve: the compiled hand in each version's cache (one start, one second)
    for env in (now_env, old_env):
        _run(["solve", str(files[1][2]), "--starts", "1", "--time-limit", "1", "--jobs", "1",
              "-o", str(work / "warm.json")], env, work)

    rows = []
    for label, path, task in files:
        extra = ["--task", str(task)] if task else []
        out = {v: work / f"{path.stem}-{v}.json" for v in ("now", "old")}
        for v, env in (("now", now_env), ("old", old_env)):      # untimed: caches, bytecode
            _run(["rank", str(path), *extra, "--by", "clearance", "-o", str(out[v])], env, work)
        differ = _differences(_criteria_of(out["now"]), _criteria_of(out["old"]))
        times = {"now": [], "old": []}
        for _ in range(REPEATS):
            for v, env in (("old", old_env), ("now", now_env)):
                times[v].append(_run(["rank", str(path), *extra, "--by", "clearance", "-o",
                                      str(out[v])], env, work))
        med = {v: (statistics.median(w for w, _ in t), statistics.median(c for _, c in t))
               for v, t in times.items()}
        rows.append({"input": label, "same_criteria": not differ, "differences": differ,
                     "process_wall_s": {v: round(m[0], 3) for v, m in med.items()},
                     "process_cpu_s": {v: round(m[1], 3) for v, m in med.items()},
                     "cpu_ratio_old_over_now": round(med["old"][1] / med["now"][1], 2),
                     "cpu_s_all_repeats": {v: [round(c, 3) for _, c in t]
                                           for v, t in times.items()}})
        print(rows[-1], flush=True)

    # the criteria alone, in this process (this code)
    t5 = builtin_task()
    system = compile(t5.topology)
    per = []
    for sol in json.loads(files[0][1].read_text())["solutions"]:
        t0 = time.perf_counter()
        criteria(system.topology, sol["joints"], t5.poses)
        per.append(time.perf_counter() - t0)
    hand = compile(HAND)
    hand_task = load_task(files[1][2])
    sol = json.loads(files[1][1].read_text())["solutions"][0]
    t0 = time.perf_counter()
    c = criteria(hand.topology, sol["joints"], hand_task.poses)
    t_hand = time.perf_counter() - t0
    hand_rows = [r for r in rows if r["input"].startswith("hand")]
    write_results("criteria", {
        **header("criteria of the solutions (link lengths, travel, singular values and "
                 "clearance along the motion, 16 samples per step): `treesynth rank` as a "
                 f"process, this code against {BASELINE}, and the criteria alone"),
        "rank_processes": rows,
        "hand_cpu_ratio": {"median": statistics.median(r["cpu_ratio_old_over_now"]
                                                        for r in hand_rows),
                           "min": min(r["cpu_ratio_old_over_now"] for r in hand_rows),
                           "max": max(r["cpu_ratio_old_over_now"] for r in hand_rows)},
        "criteria_alone": {
            "table5": {"solutions": len(per), "median_seconds": round(statistics.median(per), 4),
                       "max_seconds": round(max(per), 4)},
            "hand_one_solution": {"positions": hand.m, "seconds": round(t_hand, 3),
                                  "smallest_singular_value": c["smallest_singular_value"],
                                  "clearance": c["clearance"]}}})


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))
