"""Does the path onto the last stage's curve C pay after a walk? (issue 13, goal 4)

For seeded random feasible hand tasks and start indices, one `staged` start each is run
to its root of positions 1..26 (its own first tries of the last stage as the method
makes them); then ATTEMPTS further attempts, each from a fresh fit of position 27 at a
walk along the solution set, as the method's attempts are made.  For each attempt both
ways are measured from the same fit: the path onto C (one rotational row left out, the
rows cycled through the candidates) and, where it arrives, the sweep of C both ways and
Newton from its brackets; and Levenberg-Marquardt from the fit, as today.  Per attempt:
CPU seconds of each part, whether C was reached, the roots each way (verified as a
solve verifies them; distinct per start by canonical keys).

Writes benchmarks/results/hand_onto_c.json.
    python benchmarks/bench_hand_onto_c.py [--tasks 0,1] [--starts 0] [--attempts 20]
                                           [--out hand_onto_c]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _common import HAND, header, ints, write_results

import treesynth_cas.solver as ms  # noqa: E402
import treesynth_cas.solver.staged as staged  # noqa: E402
from treesynth_cas import compile  # noqa: E402
from treesynth_cas.solver.lm import levenberg_marquardt  # noqa: E402
from treesynth_cas.solver.identity import canonical, normal_form, same_mechanism  # noqa: E402
from treesynth_cas.solver.starts import BOX_FRACTION, initial_point, task_scale  # noqa: E402
from treesynth_cas.solver.verify import verified  # noqa: E402
from treesynth_cas.solver.worker import StartRunner  # noqa: E402
from treesynth_cas.task import feasible_task  # noqa: E402

def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", type=ints, default=[0, 1])
    ap.add_argument("--starts", type=ints, default=[0])
    ap.add_argument("--attempts", type=int, default=20)
    ap.add_argument("--out", default="hand_onto_c")
    args = ap.parse_args()
    system, _ = ms.prepare(compile(HAND, 27), "staged")
    runs = []
    for seed in args.tasks:
        _, poses = feasible_task(system, seed=seed)
        scale = BOX_FRACTION * task_scale(poses)
        runner = StartRunner(system, system.task_vector(poses), "staged", seed, scale)
        problem = runner.problem
        st = problem.memo("stages", lambda: staged.Stages(problem.system, problem.task))
        st.final = None                      # the stages and the first tries only
        for i in args.starts:
            c0 = time.process_time()
            first = st.run(initial_point(system, seed, i, scale))
            stages_cpu = time.process_time() - c0
            x = st.last_point
            run = {"task_seed": seed, "start": i, "stages_cpu": round(stages_cpu, 1),
                   "positions_reached": int(st.last_run["positions_reached"]),
                   "first_tries_roots": len(first), "attempts": []}
            keys = {"C": [], "LM": []}

            def count(way, candidates):
                new = 0
                for xs, r in candidates:
                    v = verified(problem, xs, r)
                    if v is None:
                        continue
                    k = canonical(system, normal_form(system, v[0]))
                    if not any(same_mechanism(k, o, scale) for o in keys[way]):
                        keys[way].append(k)
                        new += 1
                return new

            if x is None or run["positions_reached"] < 26:
                runs.append(run)
                print(run, flush=True)
                continue
            rng = np.random.default_rng(1000 * seed + i)
            omits = st.rotation_rows()
            lm = lambda y: levenberg_marquardt(problem, y, max_iter=staged.FINAL_ITERATIONS)  # noqa: E731
            for a in range(args.attempts):
                c = time.process_time()
                y = st.fit(st.walk(x, st.m - 1, rng), st.m, rng)[0]
                fit_cpu = time.process_time() - c
                omit = omits[a % len(omits)]
                c = time.process_time()
                z = st.track(y, st.m, omit=omit)
                path_cpu = time.process_time() - c
                sweep_cpu, c_roots, c_new = 0.0, 0, 0
                if z is not None:
                    c = time.process_time()
                    found = []
                    for direction in (1, -1):
                        brackets, _ = st.sweep(z, omit, direction)
                        for w in brackets:
                            xs, r = st.newton(w)
                            if np.max(np.abs(r)) <= 1e-10:
                                found.append((xs, r))
                    sweep_cpu = time.process_time() - c
                    c_roots, c_new = len(found), count("C", found)
                c = time.process_time()
                xs, r = lm(y)
                lm_cpu = time.process_time() - c
                e = float(np.max(np.abs(r))) if np.all(np.isfinite(r)) else float("inf")
                lm_new = count("LM", [(xs, r)]) if e <= 1e-9 else 0
                run["attempts"].append({
                    "fit_cpu": round(fit_cpu, 2), "omit": int(omit), "path_cpu": round(path_cpu, 2),
                    "reached_C": z is not None, "sweep_cpu": round(sweep_cpu, 2),
                    "C_roots": c_roots, "C_new": c_new, "lm_cpu": round(lm_cpu, 2),
                    "lm_residual": float(f"{e:.2g}"), "lm_new": lm_new})
                print(seed, i, run["attempts"][-1], flush=True)
            run["C_distinct"], run["LM_distinct"] = len(keys["C"]), len(keys["LM"])
            both = list(keys["C"])
            for k in keys["LM"]:
                if not any(same_mechanism(k, o, scale) for o in both):
                    both.append(k)
            run["union_distinct"] = len(both)
            runs.append(run)
            print({k: v for k, v in run.items() if k != "attempts"}, flush=True)
    att = [a for r in runs for a in r["attempts"]]
    summary = {
        "attempts": len(att),
        "reached_C": sum(a["reached_C"] for a in att),
        "C_distinct": sum(r.get("C_distinct", 0) for r in runs),
        "LM_distinct": sum(r.get("LM_distinct", 0) for r in runs),
        "cpu_fit": round(sum(a["fit_cpu"] for a in att), 1),
        "cpu_path": round(sum(a["path_cpu"] for a in att), 1),
        "cpu_sweep": round(sum(a["sweep_cpu"] for a in att), 1),
        "cpu_lm": round(sum(a["lm_cpu"] for a in att), 1)}
    result = header(f"the hand's last stage: path onto C and its sweep against LM, from the "
                    f"same {args.attempts} fits a start")
    result.update({"summary": summary, "runs": runs})
    write_results(args.out, result)
    print(summary)


if __name__ == "__main__":
    main()
