"""One BLAS thread while the solver runs (treesynth_cas/blas.py), whatever loaded numpy
first: the package's OPENBLAS_NUM_THREADS is read only when numpy loads, and a script that
imports numpy before it kept numpy's threads, which spun on the cores the starts needed."""

import json
import os
import subprocess
import sys

import pytest

_SCRIPT = """
import json, numpy
import treesynth_cas.blas as blas
from treesynth_cas.equations import compile
from treesynth_cas.solver import solve
from treesynth_cas.task import Task, feasible_task
before = blas.threads()
during = []
s = compile("RR", 3)
x, poses = feasible_task(s, seed=1)
out = solve(s, Task("RR", poses), starts=4, jobs=1, progress=lambda col: during.append(blas.threads()))
print(json.dumps({"before": before, "during": during, "after": blas.threads(), "found": len(out)}))
"""


def test_a_solve_runs_on_one_blas_thread_though_numpy_came_first():
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    env["OPENBLAS_NUM_THREADS"] = "2"          # numpy's threads, as on a machine of 2 cores
    p = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True,
                       env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    got = json.loads(p.stdout.strip().splitlines()[-1])
    if not got["before"]:
        pytest.skip("numpy's BLAS here is no OpenBLAS with a thread setter")
    assert got["before"] == [2] and got["after"] == [2]      # given back as it was
    assert got["during"] and all(t == [1] for t in got["during"]) and got["found"] >= 1
