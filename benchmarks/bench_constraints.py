"""Rows for a `direction` constraint, measured (issue 15: "choose by measurement").

The planar Burmester problem (RR, both axes along z, m = 5), two ways of writing
``direction R z``, each giving a square 20 x 20 system:

* ``plane``: s . a = 0, s . b = 0 with (a, b) normal to z -- unchanged by turning the
  line over, beside the joint's own |s|^2 = 1 (the package's first version);
* ``fixed`` (the package's since 2026-12-16): s - z = 0 (three rows, replacing
  |s|^2 = 1) -- the line's sign fixed, and the normal form leaves it.

For each of SEEDS random planar tasks, the same STARTS random starts (``initial_point``,
moved onto each variant's constraints) through the default local method (``oriented``):
how many converge (max |r| <= 1e-8, the local tolerance before Newton's polish), how many distinct Burmester pairs (fixed and moving
pivot) they give, the Jacobian's condition at the roots, and the time per start.  Each
variant is compiled into its own cache folder.

Writes benchmarks/results/constraints.json.   python benchmarks/bench_constraints.py [SEEDS]
"""

from __future__ import annotations

import math
import os
import statistics
import sys
import tempfile
import time

from _common import header, write_results

import numpy as np  # noqa: E402

import treesynth_cas.constraints as cons  # noqa: E402
from treesynth_cas import dualquat as dq  # noqa: E402
from treesynth_cas.equations import compile  # noqa: E402
from treesynth_cas.solver import prepare  # noqa: E402
from treesynth_cas.solver.lm import oriented  # noqa: E402
from treesynth_cas.solver.problem import Problem  # noqa: E402
from treesynth_cas.solver.starts import BOX_FRACTION, initial_point, task_scale  # noqa: E402

STARTS = 200
FIXED_ROWS = cons.rows


def plane_rows(plan, axis_of, aux):
    """The package's rows with each given direction written s.a = s.b = 0 instead."""
    out, drop = FIXED_ROWS(plan, axis_of, aux)
    out = [(n, e) for n, e in out if ".s-v[" not in n]
    for members, v in plan.parallel:
        if v is not None:
            a = np.cross(v, np.eye(3)[int(np.argmin(np.abs(v)))])
            a /= np.linalg.norm(a)
            b = np.cross(v, a)
            for j in members:
                s = axis_of(j)[0]
                out += [(f"{j}.s.a", dq.dot(s, a)), (f"{j}.s.b", dq.dot(s, b))]
                drop.discard((j, "unit"))
    return out, drop


def planar_task(seed):
    rng = np.random.default_rng(seed)
    poses = []
    for _ in range(5):
        phi = rng.uniform(-1.5, 1.5)
        q = [math.cos(phi / 2), 0.0, 0.0, math.sin(phi / 2)]
        poses.append(np.array(dq.from_rotation_translation(q, [*rng.uniform(-1, 1, 2), 0.0])))
    return {"E1": poses}


def pivots(system, x):
    out = []
    for j in ("R1", "R2"):
        u = system.joints_of(x)[j][0]
        s, s0 = np.asarray(u["s"]), np.asarray(u["s0"])
        out += list((np.cross(s, s0) / (s @ s))[:2])
    return np.array(out)


def run(variant, seeds):
    cons.rows = plane_rows if variant == "plane" else FIXED_ROWS
    os.environ["TREESYNTH_CACHE"] = tempfile.mkdtemp(prefix=f"bench-constraints-{variant}-")
    system = compile("RR", constraints=["direction R1 0 0 1", "direction R2 0 0 1"])
    assert system.square, system.shape
    compiled, _ = prepare(system, "oriented")
    per_seed = []
    for seed in seeds:
        poses = planar_task(seed)
        task = compiled.task_vector(poses)
        problem = Problem(compiled, task)
        scale = BOX_FRACTION * task_scale(poses)
        found, conds, converged = [], [], 0
        t0 = time.process_time()
        for i in range(STARTS):
            (x, r), = oriented(problem, initial_point(compiled, 0, i, scale))
            if np.all(np.isfinite(r)) and np.max(np.abs(r)) <= 1e-8:
                converged += 1
                z = pivots(compiled, x)
                if not any(np.linalg.norm(z - w) < 1e-6 for w in found):
                    found.append(z)
                    conds.append(float(np.linalg.cond(np.asarray(compiled.jacobian(x, task)[1].full()))))
        per_seed.append({"seed": seed, "converged": converged, "distinct": len(found),
                         "ms_per_start": round(1e3 * (time.process_time() - t0) / STARTS, 2),
                         "condition_median": round(statistics.median(conds), 1) if conds else None})
    cons.rows = FIXED_ROWS
    return per_seed


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    seeds = list(range(1, n + 1))
    out = header(f"planar Burmester (RR, direction z twice, m = 5): direction rows s.a, s.b "
                 f"against s - v, {len(seeds)} tasks x {STARTS} starts, oriented")
    out["starts"] = STARTS
    for variant in ("plane", "fixed"):
        rows = run(variant, seeds)
        out[variant] = {"per_seed": rows,
                        "converged_total": sum(r["converged"] for r in rows),
                        "distinct_total": sum(r["distinct"] for r in rows),
                        "converged_fraction_min": min(r["converged"] for r in rows) / STARTS,
                        "ms_per_start_median": statistics.median(r["ms_per_start"] for r in rows)}
    write_results("constraints", out)
    for variant in ("plane", "fixed"):
        v = out[variant]
        print(variant, v["converged_total"], v["distinct_total"], v["converged_fraction_min"],
              v["ms_per_start_median"])


if __name__ == "__main__":
    main()
