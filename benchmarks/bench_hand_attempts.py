"""How many of the last stage's attempts reach a root, attempt by attempt (issue 13, goal 4).

For seeded random feasible hand tasks and start indices, one `staged` start each with
FINAL_TRIES set to ATTEMPTS: the residual each attempt ends at, the verified roots and how
many are distinct, the CPU seconds.  It chose FINAL_TRIES (solver/staged.py) on bench_hand's
tasks 0-4, so that the method is measured on others (bench_hand_ab.py).

Writes benchmarks/results/hand_attempts.json.
    python benchmarks/bench_hand_attempts.py [--tasks 0,3] [--starts 0,1] [--attempts 30]
"""

from __future__ import annotations

import argparse
import time

from _common import HAND, header, ints, write_results

import treesynth_cas.solver as ms  # noqa: E402
import treesynth_cas.solver.staged as staged  # noqa: E402
from treesynth_cas import compile  # noqa: E402
from treesynth_cas.solver.identity import canonical, normal_form, same_mechanism  # noqa: E402
from treesynth_cas.solver.starts import BOX_FRACTION, initial_point, task_scale  # noqa: E402
from treesynth_cas.solver.worker import StartRunner  # noqa: E402
from treesynth_cas.task import feasible_task  # noqa: E402

def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", type=ints, default=[0, 3])
    ap.add_argument("--starts", type=ints, default=[0, 1])
    ap.add_argument("--attempts", type=int, default=30)
    args = ap.parse_args()
    staged.FINAL_TRIES = args.attempts
    system, _ = ms.prepare(compile(HAND, 27), "staged")
    runs = []
    for seed in args.tasks:
        _, poses = feasible_task(system, seed=seed)
        scale = BOX_FRACTION * task_scale(poses)
        runner = StartRunner(system, system.task_vector(poses), "staged", seed, scale)
        for i in args.starts:
            c0 = time.process_time()
            found = runner.candidates(initial_point(system, seed, i, scale))
            report = runner.problem.memo("stages", None).last_run
            keys = []
            for x, _, _ in found:
                k = canonical(system, normal_form(system, x))
                if not any(same_mechanism(k, o, scale) for o in keys):
                    keys.append(k)
            residuals = [float(f"{e:.2g}") for e in report["attempt_residuals"]]
            runs.append({"task_seed": seed, "start": i, "positions_reached": int(report["positions_reached"]),
                         "cpu_seconds": round(time.process_time() - c0, 1),
                         "verified": len(found), "distinct": len(keys),
                         "root_attempts": [j for j, e in enumerate(residuals) if e <= 1e-9],
                         "attempt_residuals": residuals})
            print(runs[-1], flush=True)
    attempts = sum(len(r["attempt_residuals"]) for r in runs)
    roots = sum(len(r["root_attempts"]) for r in runs)
    result = header(f"the hand's last-stage attempts, {args.attempts} a start")
    result.update({"runs": runs, "attempts": attempts, "roots": roots,
                   "distinct": sum(r["distinct"] for r in runs),
                   "attempts_a_root": round(attempts / max(roots, 1), 1)})
    write_results("hand_attempts", result)


if __name__ == "__main__":
    main()
