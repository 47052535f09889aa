"""What every benchmark shares: one thread for the numerics, the machine line, and
writing its results file whole (a temporary file renamed into place)."""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

RESULTS = Path(__file__).resolve().parent / "results"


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
