"""What every benchmark shares: one thread for the numerics, the machine line, and
writing its results file whole (a temporary file renamed into place)."""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

RESULTS = Path(__file__).resolve().parent / "results"
REPO = RESULTS.parent.parent
HAND = "3R-(4R,4R,5R,5R,5R)"
CLI = [sys.executable, "-m", "treesynth_cas.cli"]


def ints(text: str) -> list:
    """``"1,2,5"`` -> [1, 2, 5] (a command-line list of seeds or starts)."""
    return [int(v) for v in text.split(",")]


def children_cpu() -> float:
    """CPU seconds of the finished child processes (and theirs): a whole `treesynth` run."""
    u = resource.getrusage(resource.RUSAGE_CHILDREN)
    return u.ru_utime + u.ru_stime


def two_versions(old: str, new: str, prefix: str, warm: list):
    """Two commits of the code side by side, each exported from git into a temporary
    folder with its own cache and bytecode, warmed by running ``warm`` (lists of CLI
    arguments) once, untimed: ({name: rev}, {name: env}, an empty folder to run in)."""
    tmp = Path(tempfile.mkdtemp(prefix=prefix))
    versions = {"old": old, "new": new}
    base = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env = {}
    for name, rev in versions.items():
        where = tmp / name
        where.mkdir(parents=True)
        archive = subprocess.run(["git", "-C", str(REPO), "archive", rev], capture_output=True,
                                 check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(where)], input=archive, check=True)
        env[name] = dict(base, PYTHONPATH=str(where), TREESYNTH_CACHE=str(tmp / f"c-{name}"),
                         PYTHONPYCACHEPREFIX=str(tmp / f"pyc-{name}"))
    run = tmp / "run"           # an empty folder: `python -m` puts it first on sys.path
    run.mkdir()
    for name in versions:
        for args in warm:
            subprocess.run(CLI + args, env=env[name], cwd=run, capture_output=True)
    return versions, env, run


def header(title: str) -> dict:
    return {"benchmark": title,
            "machine": f"{platform.machine()} {platform.python_implementation()} "
                       f"{platform.python_version()}, {os.cpu_count()} cores",
            "date": time.strftime("%Y-%m-%d")}


def write_results(name: str, result: dict) -> None:
    path = RESULTS / f"{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    tmp.replace(path)
    print(json.dumps(result, indent=2))
