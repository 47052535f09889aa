"""Where one `staged` start of the hand spends its time (issue 13, goal 4: measure first).

One start of ``3R-(4R,4R,5R,5R,5R)`` at m = 27 on a seeded random feasible task, in this
process under cProfile: seconds in each part of the staged method (fitting a new position,
tracking the stage's homotopy, walking along the solution set, the last-stage sweep, the
final Levenberg-Marquardt), in the evaluation of residual and Jacobian, in the sparse linear
solves (MUMPS/QR through CasADi) and in numpy, with the start's own report.

Writes benchmarks/results/hand_profile.json.   python benchmarks/profile_hand.py [--seed 1]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import tempfile
from pathlib import Path
import pstats
import time

from _common import header, write_results

import treesynth_cas.solver as ms  # noqa: E402
from treesynth_cas.solver.starts import BOX_FRACTION, initial_point, task_scale  # noqa: E402
from treesynth_cas.solver.worker import StartRunner  # noqa: E402
from treesynth_cas import compile  # noqa: E402
from treesynth_cas.task import feasible_task  # noqa: E402

HAND = "3R-(4R,4R,5R,5R,5R)"

# (part, how to find its functions in the profile: file and function name)
PARTS = {
    "stages: fit a new position": ("staged.py", "fit"),
    "stages: track the homotopy": ("staged.py", "track"),
    "last stage: walk": ("staged.py", "walk"),
    "last stage: sweep": ("staged.py", "sweep"),
    "last stage: attempts (walk, fit, LM)": ("staged.py", "final_attempt"),
    "Levenberg-Marquardt (the C loop)": ("lm.py", "levenberg_marquardt"),
    "Newton polish and verification": ("verify.py", "verified"),
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    system = compile(HAND, 27)
    system, _ = ms.prepare(system, "staged")
    _, poses = feasible_task(system, seed=args.seed)
    task = system.task_vector(poses)
    scale = BOX_FRACTION * task_scale(poses)
    solver = StartRunner(system, task, "staged", args.seed, scale)
    x0 = initial_point(system, args.seed, 0, scale)
    prof = cProfile.Profile()
    t0, c0 = time.perf_counter(), time.process_time()
    prof.enable()
    found = solver.candidates(x0)
    prof.disable()
    prof.dump_stats(str(Path(tempfile.gettempdir()) / "hand_profile.pstats"))   # kept, to read
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    stats = pstats.Stats(prof).stats        # (file, line, name) -> (cc, nc, tt, ct, callers)
    parts = {}
    for part, (fname, func) in PARTS.items():
        parts[part] = round(sum(v[3] for k, v in stats.items()
                                if k[0].endswith(fname) and k[2] == func), 2)
    calls = {}
    for (fname, _, func), v in stats.items():
        if "Function_call" in func or func == "__call__" and "casadi" in fname:
            calls["CasADi Function calls (residual, Jacobian, linear solves)"] = round(
                calls.get("CasADi Function calls (residual, Jacobian, linear solves)", 0) + v[2], 2)
    numpy_time = sum(v[2] for k, v in stats.items() if "numpy" in k[0])
    top = sorted(((v[2], f"{k[0].rsplit('/', 1)[-1]}:{k[2]}") for k, v in stats.items()),
                 reverse=True)[:15]
    result = header(f"one staged start of the hand under cProfile, task seed {args.seed}")
    result.update({
        "wall_seconds": round(wall, 1), "cpu_seconds": round(cpu, 1),
        "solutions": len(found),
        "report": json.loads(json.dumps(getattr(solver.problem.memo("stages", None), "last_run", None),
                                        default=lambda o: o.item() if hasattr(o, "item") else str(o))),
        "cumulative_seconds_by_part": parts, **calls,
        "numpy_own_seconds": round(numpy_time, 2),
        "top_own_time": [{"seconds": round(t, 2), "function": f} for t, f in top],
        "note": "cumulative times overlap (an attempt contains a walk, a fit and an LM); "
                "cProfile adds its own overhead to Python-heavy parts",
    })
    write_results("hand_profile", result)


if __name__ == "__main__":
    main()
