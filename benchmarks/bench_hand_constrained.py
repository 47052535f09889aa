"""The anthropomorphic hand with its design constraints, solved as a user runs it (issue 15).

``3R-(4R,4R,5R,5R,5R)`` with its wrist axes concurrent and, in every finger, three parallel
flexion axes after an abduction axis perpendicular to them (c = 64, m = 11).  For each task
seed: ``treesynth task HAND --constraint ... --seed S`` (a random hand of that kind), then
``treesynth solve TASK --jobs JOBS -o OUT`` as a new process, which solves the carrier
``S-(RE,RE,RRE,RRE,RRE)`` and places each root on the hand.  Recorded: the process's CPU and
wall seconds, its distinct solutions, the starts to the first; then every written solution
checked here, outside the package, by plain 4x4 matrices (Rodrigues' formula, each pose
P_k P_1^-1 against the product of the path's joints) and against every constraint read
from the task file (parallel: |s_A x s_B|, perpendicular: |s_A . s_B|, concurrent: the
distance of each axis from the point nearest all of them), and each planar run's two links
(the distances between consecutive flexion axes).

    python benchmarks/bench_hand_constrained.py [SEEDS] [JOBS] [hand|finger|anatomical]

Writes benchmarks/results/hand_constrained.json (finger_constrained.json: the 5R finger alone,
``5R`` with ``perpendicular R2 R3``, ``parallel R3 R4 R5``, m = 10; anatomical_constrained.json:
the hand on tasks that ``anatomical_hand_task.py`` writes without the package, a palm and
fingers of human proportions, each design then judged as a hand designer would: every joint
within +-100 degrees, capsules of 2 % of the task's size apart, :func:`designer`).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import CLI, HAND, children_cpu, header, ints, write_results
from anatomical_hand_task import hand_task, turn

CONSTRAINTS = ["concurrent R1 R2 R3",
               "perpendicular R4 R5", "parallel R5 R6 R7",
               "perpendicular R8 R9", "parallel R9 R10 R11",
               "perpendicular R13 R14", "parallel R14 R15 R16",
               "perpendicular R18 R19", "parallel R19 R20 R21",
               "perpendicular R23 R24", "parallel R24 R25 R26"]
PATHS = [(1, 2, 3, 4, 5, 6, 7), (1, 2, 3, 8, 9, 10, 11), (1, 2, 3, 12, 13, 14, 15, 16),
         (1, 2, 3, 17, 18, 19, 20, 21), (1, 2, 3, 22, 23, 24, 25, 26)]
# one such finger alone: a free axis, the abduction axis, three parallel flexion axes (m = 10)
TREES = {"hand": (HAND, CONSTRAINTS, PATHS), "anatomical": (HAND, CONSTRAINTS, PATHS),
         "finger": ("5R", ["perpendicular R2 R3", "parallel R3 R4 R5"], [(1, 2, 3, 4, 5)])}


def rodrigues(s, s0, angle):
    """4x4 rotation about the line (s, s0) of a solutions file (Plücker: s0 = p x s)."""
    s, s0 = np.asarray(s, float), np.asarray(s0, float)
    return turn(s, np.cross(s, s0) / (s @ s), angle)


def pose_matrix(q):
    w, v, d = q[0], np.asarray(q[1:4]), np.asarray(q[4:])
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    M = np.eye(4)
    M[:3, :3] = np.eye(3) + 2 * w * K + 2 * K @ K
    M[:3, 3] = 2 * (-d[0] * v + w * d[1:] - np.cross(d[1:], v))
    return M


def check(sol, task, paths) -> dict:
    """Worst pose error, worst constraint error and the flexion links of one solution."""
    lines = {j["name"]: j["screws"][0] for j in sol["joints"]}
    assert all(len(j["screws"]) == 1 and j["type"] == "R" for j in sol["joints"])
    pose_err = 0.0
    for e, path in enumerate(paths, start=1):
        P = [pose_matrix(q) for q in task["end_effectors"][f"E{e}"]]
        for k in range(1, len(P)):
            M = np.eye(4)
            for j in path:
                sc = lines[f"R{j}"]
                M = M @ rodrigues(sc["s"], sc["s0"], sc["values"][k - 1])
            pose_err = max(pose_err, float(np.abs(M - P[k] @ np.linalg.inv(P[0])).max()))
    unit = {n: np.asarray(sc["s"], float) / np.linalg.norm(sc["s"]) for n, sc in lines.items()}
    foot = {n: np.cross(unit[n], np.asarray(lines[n]["s0"], float) / np.linalg.norm(lines[n]["s"]))
            for n in lines}
    cons_err, links = 0.0, []
    for c in task["constraints"]:
        js = c["joints"]
        if c["kind"] == "parallel":
            cons_err = max(cons_err, max(np.linalg.norm(np.cross(unit[js[0]], unit[j])) for j in js))
            links.append([float(np.linalg.norm(np.cross(unit[js[0]], foot[b] - foot[a])))
                          for a, b in zip(js, js[1:])])
        elif c["kind"] == "perpendicular":
            cons_err = max(cons_err, abs(float(unit[js[0]] @ unit[js[1]])))
        elif c["kind"] == "concurrent":
            A = sum(np.eye(3) - np.outer(unit[j], unit[j]) for j in js)
            b = sum((np.eye(3) - np.outer(unit[j], unit[j])) @ foot[j] for j in js)
            p = np.linalg.solve(A, b)
            cons_err = max(cons_err, max(float(np.linalg.norm(np.cross(unit[j], p - foot[j])))
                                         for j in js))
    return {"pose_error": pose_err, "constraint_error": cons_err, "links": links}


def designer(data: dict, task_file: Path) -> dict:
    """How the written designs do as a hand designer judges them (issue 30): every joint
    within +-100 degrees of its position-1 value along the motion, capsules of 2 % of the
    task's size apart; per condition the designs that meet it and the shortfalls of those
    that do not (the package's criteria and conditions)."""
    from treesynth_cas.conditions import failed, make, margins
    from treesynth_cas.criteria import criteria
    from treesynth_cas.task import load_task, task_size
    from treesynth_cas.topology import parse
    task = load_task(task_file)
    topology, size = parse(data["topology"]), task_size(task.poses)
    cond = make(joint_ranges=[("all", -100.0, 100.0)], link_radius=0.02 * size)
    fails = []
    for sol in data["solutions"]:
        crit = criteria(topology, sol["joints"], task.poses)
        fails.append(failed(margins(cond, sol["joints"], crit, size)))
    out = {"designs": len(fails), "meet_both": sum(not f for f in fails)}
    for key in ("range all", "link radius"):
        short = sorted(f[key] for f in fails if key in f)
        out[key] = {"meet": len(fails) - len(short),
                    "shortfall": [round(short[0], 4), round(short[len(short) // 2], 4),
                                  round(short[-1], 4)] if short else None}
    return out


def main(seeds: list, jobs: int, tree: str):
    topology, constraints, paths = TREES[tree]
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-hand-constrained-") as tmp:
        run = Path(tmp)
        flags = [a for c in constraints for a in ("--constraint", c)]
        for seed in seeds:
            task_file, out = run / f"hand{seed}.json", run / f"out{seed}.json"
            if tree == "anatomical":            # written by a script that is not the package
                task_file.write_text(json.dumps(hand_task(seed)))
            else:
                subprocess.run(CLI + ["task", topology, "--seed", str(seed), "-o", str(task_file)]
                               + flags, check=True, capture_output=True)
            c0, t0 = children_cpu(), time.perf_counter()
            p = subprocess.run(CLI + ["solve", str(task_file), "--jobs", str(jobs), "-o", str(out)],
                               capture_output=True, text=True)
            cpu, wall = children_cpu() - c0, time.perf_counter() - t0
            data = json.loads(out.read_text())
            task = json.loads(task_file.read_text())
            task["constraints"] = [c if isinstance(c, dict) else
                                   {"kind": c.split()[0], "joints": c.split()[1:]}
                                   for c in task["constraints"]]
            checks = [check(s, task, paths) for s in data["solutions"]]
            links = [v for c in checks for group in c["links"] for v in group]
            search = data["search"]
            rows.append({
                "task_seed": seed, "rc": p.returncode, "process_cpu": round(cpu, 1),
                "wall": round(wall, 1), "solver_cpu": search["cpu_seconds"],
                "starts": search["starts"], "converged": search["converged"],
                "solutions": len(data["solutions"]),
                "carrier": data.get("carrier", {}).get("topology"),
                "shape": data.get("carrier", {}).get("shape"),
                "worst_pose_error": max((c["pose_error"] for c in checks), default=None),
                "worst_constraint_error": max((c["constraint_error"] for c in checks), default=None),
                "flexion_links": [round(min(links), 3), round(max(links), 3)] if links else None,
                "solutions_per_cpu_minute": round(60 * len(data["solutions"]) / cpu, 2),
                **({"designer": designer(data, task_file)} if tree == "anatomical" else {})})
            print(json.dumps(rows[-1]), flush=True)
    found = [r["solutions"] for r in rows]
    result = header(f"{topology} with its constraints, treesynth solve TASK --jobs {jobs} "
                    "(256 starts)")
    result.update({"constraints": constraints, "runs": rows,
                   "solutions": {"median": float(np.median(found)), "min": min(found),
                                 "max": max(found)},
                   "process_cpu": {"median": float(np.median([r["process_cpu"] for r in rows])),
                                   "max": max(r["process_cpu"] for r in rows)},
                   "worst_pose_error": max(r["worst_pose_error"] or 0 for r in rows),
                   "worst_constraint_error": max(r["worst_constraint_error"] or 0 for r in rows)})
    write_results(f"{tree}_constrained", result)


if __name__ == "__main__":
    main(ints(sys.argv[1]) if len(sys.argv) > 1 else [1, 2, 3, 4, 5, 6],
         int(sys.argv[2]) if len(sys.argv) > 2 else 2,
         sys.argv[3] if len(sys.argv) > 3 else "hand")
