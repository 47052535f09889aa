"""Approximate synthesis, two versions of the code side by side (issue 30, part 1).

For each tree and task seed, `treesynth task TREE -m M --seed S --smooth` writes a
consistent dense task (a random mechanism's own poses at M > m frames, its joints moving
smoothly, so an exact fit exists) and its generating mechanism; each version runs `treesynth solve TASK --starts N --jobs 2 --seed 1`
on it as a user would, one after the other.  Checked with this checkout's code on every
written design: whether the generating mechanism is among them (canonical keys, 1e-6) and
where, the worst |s| - 1 and the worst row of the joints' own equations (a line is a line),
the best RMS position error; and the process's CPU seconds.

    python benchmarks/bench_approximate.py OLD_REV NEW_REV "RR-(RR,R,R)":9,"3R-(3R,3R,3R)":27 SEEDS STARTS

Writes benchmarks/results/approximate.json (and prints each run as it ends).
"""
import json
import subprocess
import sys
import time

import numpy as np
from _common import CLI, children_cpu, header, ints, two_versions, write_results


def check(task_path, mech_path, out_path) -> dict:
    """What a written solutions file holds, judged by this checkout's code."""
    from treesynth_cas import compile
    from treesynth_cas.solutions_file import solution_x
    from treesynth_cas.solver.approximate import pose_errors
    from treesynth_cas.solver.identity import canonical, same_mechanism
    from treesynth_cas.task import load_task
    task = load_task(task_path)
    s = compile(task.topology, task.m)
    gen = solution_x(s, json.loads(mech_path.read_text())["solutions"][0], "generator")
    key = canonical(s, gen)
    data = json.loads(out_path.read_text()) if out_path.exists() else {"solutions": []}
    nd, t = s.layout.n_design, s.task_vector(task.poses)
    found_at, worst_s, worst_row, best = None, 0.0, 0.0, None
    for n, sol in enumerate(data["solutions"], start=1):
        x = _x(s, sol)
        r = np.abs(np.asarray(s.residual(x, t)).ravel())
        worst_row = max(worst_row, float(np.max(r[nd:], initial=0.0)))
        worst_s = max([worst_s] + [abs(float(np.linalg.norm(sc["s"])) - 1) for j in sol["joints"]
                                   for sc in j["screws"]])
        e = pose_errors(s, x, task.poses)["all"]["position_rms"]
        best = e if best is None else min(best, e)
        if found_at is None and same_mechanism(key, canonical(s, x), 1e-6):
            found_at = n
    return {"designs": len(data["solutions"]), "generator_found_at": found_at,
            "worst_unit_error": worst_s, "worst_line_row": worst_row, "best_position_rms": best}


def _x(system, sol):
    """x of a written design as it stands (a degenerate axis included: the code before
    wrote s = 0, which the solutions file's reader now refuses)."""
    by_name = {j["name"]: j for j in sol["joints"]}
    return system.x_from_mechanism([by_name[b.joint] for b in system.layout.blocks])


def main(old: str, new: str, trees: list, seeds: list, starts: str):
    versions, env, run = two_versions(old, new, "bench-approximate-",
                                      [["solve", "--starts", "2", "--jobs", "1"]])
    rows = []
    for tree, M in trees:
        for seed in seeds:
            task = run / f"t-{len(rows)}.json"
            subprocess.run(CLI + ["task", tree, "-m", str(M), "--seed", str(seed), "--smooth",
                                  "-o", str(task)],
                           env=env["new"], cwd=run, check=True, capture_output=True)
            mech = task.with_name(task.stem + ".mechanism.json")
            for name in versions:
                out = run / f"out-{name}-{len(rows)}.json"
                c0, t0 = children_cpu(), time.perf_counter()
                p = subprocess.run(CLI + ["solve", str(task), "--starts", starts, "--jobs", "2",
                                          "--seed", "1", "-o", str(out)], env=env[name],
                                   cwd=run, capture_output=True, text=True)
                cpu, wall = children_cpu() - c0, time.perf_counter() - t0
                row = {"version": name, "tree": tree, "frames": M, "task_seed": seed,
                       "process_cpu": round(cpu, 1), "wall": round(wall, 1), "rc": p.returncode,
                       **check(task, mech, out)}
                rows.append(row)
                print(json.dumps(row), flush=True)
    summary = {}
    for name in versions:
        mine = [r for r in rows if r["version"] == name]
        summary[name] = {
            "generator_found": sum(r["generator_found_at"] is not None for r in mine),
            "generator_first": sum(r["generator_found_at"] == 1 for r in mine),
            "tasks": len(mine),
            "worst_unit_error": max(r["worst_unit_error"] for r in mine),
            "worst_line_row": max(r["worst_line_row"] for r in mine),
            "cpu_median": float(np.median([r["process_cpu"] for r in mine])),
            "cpu_max": max(r["process_cpu"] for r in mine)}
    result = header(f"consistent dense tasks, treesynth solve --starts {starts} --jobs 2, "
                    f"{old} against {new}")
    result.update({"versions": versions, "runs": rows, "summary": summary})
    write_results("approximate", result)


if __name__ == "__main__":
    trees = [(t.rsplit(":", 1)[0], int(t.rsplit(":", 1)[1])) for t in sys.argv[3].split(";")]
    main(sys.argv[1], sys.argv[2], trees, ints(sys.argv[4]), sys.argv[5])
