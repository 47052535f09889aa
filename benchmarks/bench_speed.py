"""The Table 5 run as a user runs it, against the code before issue 13, in one run (issue 13).

For each seed, one after the other in this script (so that the machine's speed,
which varies by 2x over a day here, is the same for all), in an order that turns with
the seed:

* floor: ``python -c "import casadi, numpy"``;
* before: ``treesynth solve --until-distinct 8 --jobs 1 --seed S -o F`` of commit
  BASELINE (the code when issue 13 was opened), exported into a temporary folder
  and run from there with its own cache;
* now: the same command with this checkout;
* uncombined: this checkout with ``--no-combine`` (no solutions made of others' parts,
  solver/combine.py): what the combinations give, apart from everything else;
* unpartnered: this checkout with ``--no-partners`` (no part of a root solved again with
  the rest held, solver/partners.py): what the parts' other roots give.

Both tools run with a warm cache (one untimed run each first), as a user's second
run does, and with their bytecode compiled (each into its own PYTHONPYCACHEPREFIX,
written by that first run), as ``pip install`` leaves an installed package: this
machine's shell sets PYTHONDONTWRITEBYTECODE=1, under which every run compiled the
package's sources again (about 0.1 CPU-s before 2026-12-16's figures).  Per run: the whole process's CPU seconds (user + system, start-up and
imports included) and wall seconds, and the solver's own ``cpu_seconds`` from the
solutions file.  Reported: median, min, max and the ratios of the medians.

Writes benchmarks/results/speed.json.   python benchmarks/bench_speed.py [SEEDS]
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import header, write_results

REPO = Path(__file__).resolve().parent.parent
BASELINE = "08b04ff"          # the code when issue 13 was opened (after issue 11's last fix)


def _children_cpu() -> float:
    u = resource.getrusage(resource.RUSAGE_CHILDREN)
    return u.ru_utime + u.ru_stime


def timed(cmd, env, cwd) -> tuple:
    c0, t0 = _children_cpu(), time.perf_counter()
    subprocess.run(cmd, env=env, cwd=cwd, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return _children_cpu() - c0, time.perf_counter() - t0


def export_baseline(where: Path) -> Path:
    archive = subprocess.run(["git", "-C", str(REPO), "archive", BASELINE], check=True,
                             capture_output=True).stdout
    where.mkdir(parents=True)
    subprocess.run(["tar", "-x", "-C", str(where)], input=archive, check=True)
    return where


def stats(values) -> dict:
    return {"median": round(statistics.median(values), 3), "min": round(min(values), 3),
            "max": round(max(values), 3)}


def main(seeds=range(1, 21)):
    tmp = Path(tempfile.mkdtemp(prefix="bench-speed-"))
    old = export_baseline(tmp / "before")
    py = sys.executable
    base = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    envs = {name: dict(base, PYTHONPATH=str(where), TREESYNTH_CACHE=str(tmp / f"c-{name}"),
                       PYTHONPYCACHEPREFIX=str(tmp / f"pyc-{name}"))
            for name, where in (("before", old), ("now", REPO))}
    out = tmp / "out.json"

    def solve(seed, *extra):
        return [py, "-m", "treesynth_cas.cli", "solve", "--until-distinct", "8", "--jobs", "1",
                "--seed", str(seed), "-o", str(out), *extra]

    # every process starts in an empty folder: ``python -m`` puts the working directory
    # first on sys.path, so started in this checkout both would run this code
    cwd = tmp / "run"
    cwd.mkdir()
    for name, env in envs.items():          # compile into each cache, untimed
        where = subprocess.run([py, "-c", "import treesynth_cas; print(treesynth_cas.__file__)"],
                               env=env, cwd=cwd, check=True, capture_output=True, text=True)
        root = old if name == "before" else REPO
        if not Path(where.stdout.strip()).resolve().is_relative_to(root.resolve()):
            raise SystemExit(f"{name}: imported {where.stdout.strip()}, not the code in {root}")
        subprocess.run(solve(0), env=env, cwd=cwd, check=True, capture_output=True)
    rows = {"floor": [], "before": [], "now": [], "uncombined": [], "unpartnered": []}
    runs = [("floor", envs["now"], None), ("before", envs["before"], ()), ("now", envs["now"], ()),
            ("uncombined", envs["now"], ("--no-combine",)),
            ("unpartnered", envs["now"], ("--no-partners",))]
    for n, seed in enumerate(seeds):
        # the order turns with the seed: a process run just after another one is not
        # always the same one (the machine's caches and clock favour some places)
        for name, env, extra in runs[n % len(runs):] + runs[:n % len(runs)]:
            if extra is None:
                rows[name].append((*timed([py, "-c", "import casadi, numpy"], env, cwd), None,
                                   None))
                continue
            cpu, wall = timed(solve(seed, *extra), env, cwd)
            data = json.loads(out.read_text())
            rows[name].append((cpu, wall, data["search"]["cpu_seconds"], len(data["solutions"]),
                               data["search"]["starts"]))
    result = header("Table 5, treesynth solve --until-distinct 8 --jobs 1, whole process, "
                    f"against commit {BASELINE} and the import floor, one run")
    result["seeds"] = list(seeds)
    summary = {}
    for name, r in rows.items():
        summary[name] = {"process_cpu_seconds": stats([v[0] for v in r]),
                         "process_wall_seconds": stats([v[1] for v in r])}
        if name != "floor":
            summary[name]["solver_cpu_seconds"] = stats([v[2] for v in r])
            summary[name]["found_all_8_every_time"] = all(v[3] == 8 for v in r)
            summary[name]["starts"] = stats([v[4] for v in r])
    med = {k: summary[k]["process_cpu_seconds"]["median"] for k in rows}
    solver = {k: summary[k]["solver_cpu_seconds"]["median"]
              for k in ("before", "now", "uncombined", "unpartnered")}
    result["summary"] = summary
    result["ratios"] = {
        "process_now_over_floor": round(med["now"] / med["floor"], 2),
        "process_before_over_floor": round(med["before"] / med["floor"], 2),
        "process_before_over_now": round(med["before"] / med["now"], 2),
        "solver_before_over_now": round(solver["before"] / solver["now"], 2),
        "solver_before_over_now_per_seed": stats([b[2] / n[2] for b, n in zip(rows["before"],
                                                                                rows["now"])]),
        "solver_uncombined_over_now": round(solver["uncombined"] / solver["now"], 2),
        "process_uncombined_over_now": round(med["uncombined"] / med["now"], 2),
        "solver_unpartnered_over_now": round(solver["unpartnered"] / solver["now"], 2),
        "solver_unpartnered_over_now_per_seed": stats([u[2] / n[2] for u, n in zip(
            rows["unpartnered"], rows["now"])]),
        "process_unpartnered_over_now": round(med["unpartnered"] / med["now"], 2),
    }
    result["goals"] = {"process_over_floor_at_most": 1.5, "solver_before_over_now_at_least": 5.0}
    result["per_run"] = {k: [[round(x, 3) if isinstance(x, float) else x for x in v] for v in r]
                         for k, r in rows.items()}
    write_results("speed", result)


if __name__ == "__main__":
    main(range(1, int(sys.argv[1]) + 1) if len(sys.argv) > 1 else range(1, 21))
