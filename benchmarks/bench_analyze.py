"""Full analysis of the paper's hand (issue 3): rank-derived counts for every
subgraph of every rooting, on one core, from a cold cache.

Baseline, run in the same process: the same rank engine applied to every one of
the b (2^b - 2) + (2^b - 2) subgraphs separately, with no reuse of a mechanism
(terminal set) or of a chain already counted.  Writes benchmarks/results/analyze.json.

    python benchmarks/bench_analyze.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import time

from _common import header, write_results

from treesynth_cas import parse  # noqa: E402
from treesynth_cas.counts import analyze, clear_caches  # noqa: E402
from treesynth_cas.ranks import rank_counts  # noqa: E402

HAND = "3R-(4R,4R,5R,5R,5R)"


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
    }
    write_results("analyze", result)


if __name__ == "__main__":
    main()
