"""How `treesynth solve` stops when asked (issue 11), measured as a user runs it: whole
processes on the built-in Table 5 task, each a fresh `python -m treesynth_cas.cli solve`.

* Ctrl-C (SIGINT to the process group) at a random moment after the first solution was
  written, for every method with --jobs 1 and 2: seconds from the signal to the exit,
  and whether every solution in the file before the signal is in the file after;
* --time-limit 2 for the slow methods: how far the solver's own seconds, and the whole
  process, run past the limit;
* a worker killed (SIGKILL) during --jobs 2: the run's wall time against an undisturbed
  run of the same starts, and whether it found the same solutions as often.

Writes benchmarks/results/interrupt.json.   python benchmarks/bench_interrupt.py [REPEATS]
"""

from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import header, write_results

from treesynth_cas.solver import METHODS  # noqa: E402


def _start(folder: Path, *args):
    out = folder / "sols.json"
    if out.exists():
        out.unlink()
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "treesynth_cas.cli", "solve", *args, "-o",
                             str(out)], cwd=folder, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    return proc, out, t0


def _wait_for(out: Path, proc, limit=300.0):
    t0 = time.perf_counter()
    while not out.exists():
        if proc.poll() is not None or time.perf_counter() - t0 > limit:
            raise RuntimeError(f"no solution written: {proc.communicate()[1][-500:]}")
        time.sleep(0.02)


def _lines(data):
    return [np.concatenate([np.r_[sc["s"], sc["s0"]] for j in s["joints"] for sc in j["screws"]])
            for s in data["solutions"]]


def _kept(before, after) -> bool:
    return all(any(np.max(np.abs(a - b)) < 1e-6 for b in _lines(after)) for a in _lines(before))


def _children(pid):
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(d.name))
            except (OSError, ValueError, IndexError):
                pass
    return out


def ctrl_c(folder, repeats, rng):
    rows = {}
    for method in METHODS:
        for jobs in (1, 2):
            stops, kept, codes = [], [], []
            for _ in range(repeats):
                proc, out, _ = _start(folder, "--method", method, "--jobs", str(jobs),
                                      "--starts", "1000000")
                _wait_for(out, proc)
                time.sleep(float(rng.uniform(0.05, 1.5)))
                before = json.loads(out.read_text())
                t0 = time.perf_counter()
                os.killpg(proc.pid, signal.SIGINT)
                proc.communicate(timeout=120)
                stops.append(time.perf_counter() - t0)
                kept.append(_kept(before, json.loads(out.read_text())))
                codes.append(proc.returncode)
            rows[f"{method}_jobs_{jobs}"] = {
                "repeats": repeats, "median_seconds_to_exit": round(statistics.median(stops), 3),
                "max_seconds_to_exit": round(max(stops), 3), "all_kept": all(kept),
                "exit_statuses": sorted(set(codes))}
            print(method, jobs, rows[f"{method}_jobs_{jobs}"], flush=True)
    return rows


def time_limit(folder, repeats):
    rows = {}
    for method, jobs in (("continuation", 1), ("continuation", 2), ("ipopt", 1), ("staged", 1),
                         ("staged", 2)):
        over, wall = [], []
        for _ in range(repeats):
            proc, out, t0 = _start(folder, "--method", method, "--jobs", str(jobs), "--starts",
                                   "1000000", "--time-limit", "2")
            proc.communicate(timeout=300)
            wall.append(time.perf_counter() - t0)
            over.append(json.loads(out.read_text())["search"]["seconds"] - 2.0)
        rows[f"{method}_jobs_{jobs}"] = {
            "repeats": repeats, "median_solver_seconds_past_limit": round(statistics.median(over), 3),
            "max_solver_seconds_past_limit": round(max(over), 3),
            "median_process_seconds": round(statistics.median(wall), 3)}
        print(method, jobs, rows[f"{method}_jobs_{jobs}"], flush=True)
    return rows


def worker_killed(folder, repeats):
    plain, killed, same = [], [], []
    for _ in range(repeats):
        proc, out, t0 = _start(folder, "--jobs", "2", "--starts", "600", "--seed", "3")
        proc.communicate(timeout=300)
        plain.append(time.perf_counter() - t0)
        reference = json.loads(out.read_text())
        proc, out, t0 = _start(folder, "--jobs", "2", "--starts", "600", "--seed", "3")
        _wait_for(out, proc)
        os.kill(_children(proc.pid)[0], signal.SIGKILL)
        proc.communicate(timeout=300)
        killed.append(time.perf_counter() - t0)
        after = json.loads(out.read_text())
        same.append(after["search"]["starts"] == 600 and
                    sorted(s["hits"] for s in after["solutions"]) ==
                    sorted(s["hits"] for s in reference["solutions"]))
    return {"repeats": repeats, "undisturbed_median_seconds": round(statistics.median(plain), 3),
            "worker_killed_median_seconds": round(statistics.median(killed), 3),
            "worker_killed_max_seconds": round(max(killed), 3),
            "same_solutions_and_hits_every_time": all(same)}


def main():
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    rng = np.random.default_rng(11)
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        subprocess.run([sys.executable, "-m", "treesynth_cas.cli", "solve", "--starts", "4",
                        "--jobs", "1"], cwd=folder, capture_output=True)   # the cache, once
        result = {**header("treesynth solve interrupted, Table 5 task, whole processes"),
                  "ctrl_c_after_the_first_solution": ctrl_c(folder, repeats, rng),
                  "time_limit_2_s": time_limit(folder, max(2, repeats // 2)),
                  "worker_sigkill_600_starts": worker_killed(folder, max(2, repeats // 2))}
    write_results("interrupt", result)


if __name__ == "__main__":
    main()
