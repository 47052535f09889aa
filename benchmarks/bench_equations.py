"""Design equations and generated C (issue 4): build time, C size, compile time,
and residual + Jacobian evaluation time of the same system four ways, in one run:

  mx        the DesignSystem as built (MX graph with mapped SX kernels), CasADi VM
  sx        the same expanded to one SX graph (every map unrolled): the SX virtual machine
  external  the generated C loaded with casadi.external, called from Python
  c         the generated C called in a loop from C (raw call, no Python)

Writes benchmarks/results/equations.json.   python benchmarks/bench_equations.py
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from _common import header, write_results

import numpy as np  # noqa: E402

from treesynth_cas import load  # noqa: E402
from treesynth_cas.cbuild import compiler_command, engine_object  # noqa: E402
from treesynth_cas.codegen import DEFAULT_CFLAGS, generate  # noqa: E402
from treesynth_cas.counts import clear_caches  # noqa: E402
from treesynth_cas.equations import compile  # noqa: E402
from treesynth_cas.task import feasible_task  # noqa: E402

CASES = [("RR-(RR,R,R)", 3), ("3R-(4R,4R,5R,5R,5R)", 27)]

C_LOOP = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "%(name)s.h"
int main(int argc, char **argv) {
  long n = atol(argv[1]);
  static double x[%(nx)d], task[%(nt)d];
  FILE *f = fopen(argv[2], "r");
  for (int i = 0; i < %(nx)d; i++) if (fscanf(f, "%%lf", &x[i]) != 1) return 2;
  for (int i = 0; i < %(nt)d; i++) if (fscanf(f, "%%lf", &task[i]) != 1) return 2;
  fclose(f);
  casadi_int a, r, iw, w;
  %(name)s_jacobian_work(&a, &r, &iw, &w);
  const double **arg = malloc(a * sizeof *arg); double **res = malloc(r * sizeof *res);
  casadi_int *iwork = malloc((iw + 1) * sizeof *iwork); double *work = malloc((w + 1) * sizeof *work);
  const casadi_int *sp = %(name)s_jacobian_sparsity_out(1);
  double *rv = malloc(%(nr)d * sizeof *rv), *J = malloc(sp[2 + sp[1]] * sizeof *J);
  arg[0] = x; arg[1] = task; res[0] = rv; res[1] = J;
  struct timespec t0, t1;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  for (long i = 0; i < n; i++) %(name)s_jacobian(arg, res, iwork, work, 0);
  clock_gettime(CLOCK_MONOTONIC, &t1);
  printf("%%.9f %%.17g\n", ((t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec)) / n, rv[0]);
  return 0;
}
"""


def per_call(f, *args, seconds=0.5):
    f(*args)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        f(*args)
        n += 1
    return (time.perf_counter() - t0) / n


def case(text, m, work: Path):
    clear_caches()
    t0 = time.perf_counter()
    s = compile(text, m)
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    s.expand()
    t_expand = time.perf_counter() - t0
    build = generate(s, work / s.name, force=True)
    man = build.manifest
    # the old path in the same run: the loop compiled with the system, in one step
    one = work / f"{s.name}-one-step"
    one.mkdir()
    for f in (f"{s.name}.c", f"{s.name}.h", "lm.c"):
        shutil.copyfile(work / s.name / f, one / f)
    t0 = time.perf_counter()
    subprocess.run(compiler_command(s.name), cwd=one, check=True, capture_output=True)
    t_one_step = time.perf_counter() - t0
    x, poses = feasible_task(s, seed=1)
    task = s.task_vector(poses)
    x = x + 1e-3
    sx = s.expand()
    ext = load(work / s.name)
    times = {"mx": per_call(s.jacobian, x, task), "sx": per_call(sx.jacobian, x, task),
             "external": per_call(ext.jacobian, x, task)}
    data = work / "xt.txt"
    data.write_text(" ".join(repr(float(v)) for v in np.concatenate([x, task])))
    src = work / "loop.c"
    src.write_text(C_LOOP % {"name": s.name, "nx": len(x), "nt": len(task), "nr": s.shape[0]})
    exe = work / "loop"
    subprocess.run(["cc", *DEFAULT_CFLAGS, f"-I{work / s.name}", str(src), str(work / s.name / f"{s.name}.c"),
                    "-o", str(exe), "-lm"], check=True)
    n = max(10, int(0.5 / max(times["external"], 1e-6)))
    out = subprocess.run([str(exe), str(n), str(data)], capture_output=True, text=True, check=True)
    t_c, r0 = out.stdout.split()
    times["c"] = float(t_c)
    assert abs(float(r0) - float(np.asarray(s.residual(x, task)).ravel()[0])) < 1e-12
    J = s.jacobian.sparsity_out(1)
    return {
        "topology": text, "m": s.m, "x": s.layout.n_x, "J": list(J.shape), "J_nnz": J.nnz(),
        "J_density": round(J.nnz() / (J.shape[0] * J.shape[1]), 4),
        "build_seconds": round(t_build, 3), "expand_seconds": round(t_expand, 3),
        "c_bytes": man["c_bytes"], "compile_seconds": man["seconds"]["compile"],
        "compile_seconds_one_step": round(t_one_step, 3), "cflags": list(DEFAULT_CFLAGS),
        "residual_jacobian_seconds": {k: float(f"{v:.3g}") for k, v in times.items()},
        "ratio_to_raw_c": {k: round(v / times["c"], 1) for k, v in times.items()},
    }


def main():
    with tempfile.TemporaryDirectory() as d:
        os.environ["TREESYNTH_CACHE"] = str(Path(d) / "cache")
        t0 = time.perf_counter()
        engine_object()                 # the C loop's object, once (every build links it)
        t_loop = time.perf_counter() - t0
        results = [case(text, m, Path(d)) for text, m in CASES]
    out = {**header("design equations: build, C size, compile, residual+Jacobian per call, "
                    "one thread"), "cases": results, "loop_object_seconds": round(t_loop, 3),
           "compile_note": "compile_seconds: the system's C linked with the loop's object "
                           "(cached, made once: loop_object_seconds); compile_seconds_one_step: "
                           "the manifest's one-step command (the loop compiled with it), the "
                           "build before 2026-12-17, timed in the same run",
           "goals_for_the_hand": {"build_seconds": 1.0, "c_bytes": 1_000_000,
                                  "compile_seconds": 10.0, "residual_jacobian_seconds_c": 1e-3}}
    write_results("equations", out)


if __name__ == "__main__":
    main()
