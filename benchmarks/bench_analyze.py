"""Full analysis of the paper's hand (issue 3): rank-derived counts for every
subgraph of every rooting, on one core, from a cold cache.

Baseline, run in the same process: the same rank engine applied to every one of
the b (2^b - 2) + (2^b - 2) subgraphs separately, with no reuse of a mechanism
(terminal set) or of a chain already counted.  And the rank engine itself: the same
analysis with ``ranks.py`` as it was at ENGINE_BASELINE (forward-mode Jets over every
column; now the product rule on each joint's own columns), alternated with this code's,
each in a process of its own.  Writes benchmarks/results/analyze.json.

    python benchmarks/bench_analyze.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import header, write_results

from treesynth_cas import parse  # noqa: E402
from treesynth_cas.analysis import analyze  # noqa: E402
from treesynth_cas.counts import clear_caches  # noqa: E402
from treesynth_cas.ranks import rank_counts  # noqa: E402

HAND = "3R-(4R,4R,5R,5R,5R)"
REPO = Path(__file__).resolve().parents[1]
ENGINE_BASELINE = "95b6c8d"
PROBE = ("import os, time; os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})\n"
         "from treesynth_cas.analysis import analyze\n"
         "t0 = time.perf_counter(); a = analyze('%s')\n"
         "print(time.perf_counter() - t0, a.counts.m, a.solvable)" % HAND)


def engines(repeat: int) -> dict:
    """The analysis in fresh processes, this code's and ENGINE_BASELINE's ranks.py (the rest
    of the package this code's), alternated: seconds each, and whether they agree."""
    root = Path(tempfile.mkdtemp(prefix="bench-analyze-"))
    old = root / "old"
    (old / "treesynth_cas").mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(REPO), "archive", "HEAD", "treesynth_cas",
                              "grammar"], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(old)], input=archive, check=True)
    (old / "treesynth_cas" / "grammar").mkdir(exist_ok=True)
    (old / "treesynth_cas" / "grammar" / "topology.lark").write_bytes(
        (old / "grammar" / "topology.lark").read_bytes())
    (old / "treesynth_cas" / "ranks.py").write_bytes(subprocess.run(
        ["git", "-C", str(REPO), "show", f"{ENGINE_BASELINE}:treesynth_cas/ranks.py"],
        check=True, capture_output=True).stdout)
    out = {"now": [], "before": []}
    process = {"now": [], "before": []}     # `treesynth analyze HAND` as a user runs it
    answers = set()
    for i in range(repeat):
        for which, path in (("before", old), ("now", REPO)):
            env = dict(os.environ, PYTHONPATH=str(path),
                       TREESYNTH_CACHE=str(root / f"{which}-{i}"))      # cold each time
            res = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True,
                                 text=True, check=True, cwd=root)
            seconds, *answer = res.stdout.split()
            out[which].append(round(float(seconds), 3))
            answers.add(tuple(answer))
            env["TREESYNTH_CACHE"] = str(root / f"{which}-{i}-process")
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "treesynth_cas.cli", "analyze", HAND], env=env,
                           capture_output=True, check=True, cwd=root)
            process[which].append(round(time.perf_counter() - t0, 3))
    return {"engine_baseline": ENGINE_BASELINE, "seconds": out,
            "ratio_best": round(min(out["before"]) / min(out["now"]), 2),
            "process_wall_seconds": process,
            "process_ratio_median": round(sorted(process["before"])[repeat // 2]
                                          / sorted(process["now"])[repeat // 2], 2),
            "same_answer": len(answers) == 1}


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def baseline(t):
    n = 0
    for root in [t.root_origin] + [ee.name for ee in t.end_effectors]:
        for sg in t.rooted_subgraphs(root):
            rank_counts(sg.topology)
            n += 1
    return n


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core

    fast = []
    for _ in range(args.repeat):
        clear_caches()
        dt, a = timed(lambda: analyze(HAND))
        fast.append(dt)
    t = parse(HAND)
    dt_base, n_sub = timed(lambda: baseline(t))
    best = min(fast)
    result = {
        **header("treesynth analyze 3R-(4R,4R,5R,5R,5R), cold cache, one core"),
        "analysis_seconds_best": round(best, 3),
        "analysis_seconds_all": [round(x, 3) for x in fast],
        "baseline_seconds": round(dt_base, 3),
        "baseline_subgraphs_ranked": n_sub,
        "speedup_vs_baseline": round(dt_base / best, 1),
        "distinct_mechanisms_ranked": len({s.terminals for s in a.subgraphs}),
        "m": str(a.counts.m), "solvable": a.solvable,
        "goal_seconds": 5.0,
        "rank_engine": engines(args.repeat),
    }
    write_results("analyze", result)


if __name__ == "__main__":
    main()
