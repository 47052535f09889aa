"""The C Levenberg-Marquardt loop against an earlier version of itself, start by start.

For each system (the Table 5 task; a random feasible ``3R-(3R,3R,3R)`` task), the
generated code of the system is built twice, once with ``c/lm.c`` as it is in this
checkout and once with ``c/lm.c`` of commit BASELINE (the loop at stop 17, before the
second round of issue 13), with the flags of the manifest.  The same starts (seed 1)
run through both libraries one after the other, start by start, so that the machine's
drift hits both alike: the orientation stage (rotation rows), then all rows, as the
default method ``oriented`` does.  Per build: milliseconds per start, iterations per
start, starts that converged; the ratio of the times.

Writes benchmarks/results/lm.json.   python benchmarks/bench_lm.py [--passes 3]
"""

from __future__ import annotations

import argparse
import ctypes
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import header, write_results

import treesynth_cas.solver as ms  # noqa: E402
from treesynth_cas.solver.problem import Problem  # noqa: E402
from treesynth_cas.solver.starts import BOX_FRACTION, initial_point, task_scale  # noqa: E402
from treesynth_cas import compile  # noqa: E402
from treesynth_cas.codegen import LM_SOURCE  # noqa: E402
from treesynth_cas.task import builtin_task, feasible_task  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
BASELINE = "a283bd7"      # stop 17: the loop before the second round (--baseline REV: another)
_DBL = ctypes.POINTER(ctypes.c_double)


class Build:
    """One build of a system's library with one version of lm.c, its NAME_lm callable
    whatever that version's signature (the state argument came with the second round)."""

    def __init__(self, system, lm_source: str, where: Path, label: str):
        self.label = label
        (where / "lm.c").write_text(lm_source)
        gen = Path(system.library).with_suffix(".c")
        command = ["cc", "-O1", "-fPIC", "-shared", f"-DTS_NAME={system.name}", str(gen),
                   "lm.c", "-o", "lib.so", "-lm"]
        subprocess.run(command, cwd=where, check=True, capture_output=True)
        self.fn = getattr(ctypes.CDLL(str(where / "lib.so")), f"{system.name}_lm")
        self.state = "double *state" in lm_source
        self.gtol = "double gtol" in lm_source          # (came 2026-12-17; 0 = off)
        self.fn.argtypes = [_DBL, _DBL, ctypes.c_longlong, ctypes.c_double] + \
            ([ctypes.c_double] if self.gtol else []) + [_DBL, _DBL] + ([_DBL] if self.state else [])
        self.fn.restype = ctypes.c_int

    def __call__(self, task, x0, max_iter, tol, weights=None):
        x, info = np.array(x0, dtype=float), np.zeros(4)
        args = [task.ctypes.data_as(_DBL), x.ctypes.data_as(_DBL), max_iter, tol] + \
            ([0.0] if self.gtol else []) + [
                None if weights is None else weights.ctypes.data_as(_DBL),
                info.ctypes.data_as(_DBL)] + ([None] if self.state else [])
        return self.fn(*args), x, info


def compare(system, poses, starts: int, passes: int, tmp: Path) -> dict:
    system, _ = ms.prepare(system, "oriented")
    task = system.task_vector(poses)
    scale = BOX_FRACTION * task_scale(poses)
    weights = Problem(system, task).rotation_weights
    old = None
    for where in ("treesynth_cas/solver/c/lm.c", "treesynth_cas/c/lm.c"):   # moved at a523dcf
        got = subprocess.run(["git", "-C", str(REPO), "show", f"{BASELINE}:{where}"],
                             capture_output=True, text=True)
        if got.returncode == 0:
            old = got.stdout
            break
    builds = []
    for label, source in ((f"lm.c of {BASELINE}", old), ("lm.c now", LM_SOURCE.read_text())):
        d = tmp / f"{system.name}-{len(builds)}"
        d.mkdir()
        builds.append(Build(system, source, d, label))
    x0s = [initial_point(system, 1, i, scale) for i in range(starts)]
    seconds, iterations, converged = (np.zeros(len(builds)) for _ in range(3))
    for _ in range(passes):
        for x0 in x0s:
            for b, build in enumerate(builds):
                t = time.perf_counter()
                status, x, info = build(task, x0, 500, 1e-9, weights)
                its = info[0]
                if status == 0:
                    status, x, info = build(task, x, 500, 1e-9)
                    its += info[0]
                    converged[b] += status == 0
                seconds[b] += time.perf_counter() - t
                iterations[b] += its
    runs = starts * passes
    return {"topology": str(system.topology), "m": system.m, "unknowns": system.layout.n_x,
            "starts": starts, "passes": passes,
            "builds": [{"build": build.label, "ms_per_start": round(1e3 * seconds[b] / runs, 2),
                        "iterations_per_start": round(iterations[b] / runs, 1),
                        "converged_per_pass": int(converged[b] // passes)}
                       for b, build in enumerate(builds)],
            "old_over_new_time": round(seconds[0] / seconds[1], 2)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--passes", type=int, default=3)
    ap.add_argument("--baseline", default=BASELINE, help="the commit whose lm.c to compare with")
    args = ap.parse_args()
    globals()["BASELINE"] = args.baseline
    table5 = builtin_task()
    mid = compile("3R-(3R,3R,3R)")
    _, mid_poses = feasible_task(mid, seed=5)
    with tempfile.TemporaryDirectory(prefix="bench-lm-") as tmp:
        rows = [compare(compile(table5.topology), table5.poses, 200, args.passes, Path(tmp)),
                compare(mid, mid_poses, 40, 1, Path(tmp))]
    result = header(f"c/lm.c now against lm.c of {BASELINE}, the same starts interleaved")
    result["systems"] = rows
    write_results("lm", result)


if __name__ == "__main__":
    main()
