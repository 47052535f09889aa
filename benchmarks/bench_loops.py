"""Topologies with kinematic loops (issue 33): `treesynth analyze` of a tree with two loops
against `treesynth analyze` of the tree they become, as the user runs it (whole processes,
start-up and imports included), and inside one process the loops' own analysis against the
tree's counts; then `treesynth solve` of Fig. 2's Sarrus linkage inside a tree.

    python benchmarks/bench_loops.py [RUNS]

The goal (issue 33): the analysis with two loops at most 2x the time of the tree without
them.  Writes benchmarks/results/loops.json.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import CLI, header, write_results  # noqa: E402

RUNS = int(sys.argv[1]) if len(sys.argv) > 1 else 9
GRAPH = "R-[3R|3R]-(RR,R-[RR|RR])"
GRAPH_CONSTRAINTS = ["parallel R2 R3 R4", "parallel R5 R6 R7", "parallel R11 R12 R13 R14"]
TREE = "RP-(RR,3R)"                     # what GRAPH becomes
TREE_CONSTRAINTS = ["parallel R6 R7"]   # its dyad's, as the tree names them


def argv(topology, constraints) -> list:
    out = ["analyze", topology]
    for c in constraints:
        out += ["--constraint", c]
    return out


def run(args, cwd=None) -> float:
    t0 = time.perf_counter()
    p = subprocess.run(args, capture_output=True, text=True, cwd=cwd)
    if p.returncode:
        raise SystemExit(p.stderr[-800:])
    return time.perf_counter() - t0


def spread(v) -> dict:
    return {"median": round(statistics.median(v), 3), "min": round(min(v), 3),
            "max": round(max(v), 3), "n": len(v)}


def main() -> None:
    result = header("kinematic loops: analysis with two loops against the tree they become")
    graph, tree, floor = [], [], []
    run(CLI + argv(GRAPH, GRAPH_CONSTRAINTS)), run(CLI + argv(TREE, TREE_CONSTRAINTS))
    for i in range(RUNS):           # interleaved, so that the machine's drift falls on both
        graph.append(run(CLI + argv(GRAPH, GRAPH_CONSTRAINTS)))
        tree.append(run(CLI + argv(TREE, TREE_CONSTRAINTS)))
        floor.append(run([sys.executable, "-c", "import casadi, numpy"]))
    ratio = [g / t for g, t in zip(graph, tree)]
    result["analyze"] = {"graph": GRAPH, "graph_constraints": GRAPH_CONSTRAINTS, "tree": TREE,
                         "tree_constraints": TREE_CONSTRAINTS, "graph_s": spread(graph),
                         "tree_s": spread(tree), "graph_over_tree": spread(ratio),
                         "floor_import_casadi_numpy_s": spread(floor)}
    print(result["analyze"], flush=True)

    # in one process: the loops' analysis (sympy closures and ranks) against the counts
    from treesynth_cas import constraints as cons
    from treesynth_cas.analysis import analyze
    from treesynth_cas.loops import parse_graph, reduce
    from treesynth_cas.loops.reduce import tree_plan
    loops, counts = [], []
    for i in range(RUNS):
        g = parse_graph(GRAPH)
        plan = cons.resolve([cons.parse(c, "c") for c in GRAPH_CONSTRAINTS], g)
        t0 = time.perf_counter()
        r = reduce(g, plan)
        loops.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        analyze(r.topology, tree_plan(r, plan))
        counts.append(time.perf_counter() - t0)
    result["in_process"] = {"loops_s": spread(loops), "tree_counts_s": spread(counts)}
    print(result["in_process"], flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        task = ["task", "R-[3R|3R]-(RR,R)", "-m", "3", "-o", "t.json", "--constraint",
                "parallel R2 R3 R4", "--constraint", "parallel R5 R6 R7"]
        run(CLI + task, tmp)
        run(CLI + ["solve", "t.json", "--starts", "2", "--jobs", "1"], tmp)   # its C built
        times = [run(CLI + ["solve", "t.json", "--starts", "16", "--jobs", "1", "-o", "s.json"],
                     tmp) for _ in range(3)]
        import json
        n = len(json.loads((Path(tmp) / "s.json").read_text())["solutions"])
        result["sarrus_solve"] = {"topology": "R-[3R|3R]-(RR,R)", "positions": 3,
                                  "starts": 16, "designs": n, "wall_s": spread(times)}
    print(result["sarrus_solve"], flush=True)
    write_results("loops", result)


if __name__ == "__main__":
    main()
