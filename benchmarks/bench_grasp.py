"""Human grasps (issue 30's goal): designs that could be built and driven, per CPU-minute.

For each hand seed, `treesynth task TREE -m FRAMES --grasp --seed S` writes a human hand
(its own size and proportions from the seed) closing a grasp with 0.2 mm noise; then
`treesynth solve TREE TASK --joint-range all -120 120 --max-step 0.3 --time-limit SECONDS
--jobs 2` runs as a user runs it (the whole process timed).  A design counts when it
meets the ranges and steps (the file's margins) and its fingertip RMS position error is
at most 0.7 % of the task's size (~1 mm on a 15 cm hand).  Recorded per hand: the
designs that count, CPU-s per such design, their RMS error (cm and %), smallest
singular value and clearance along the motion; the generating hand's own criteria.

The baseline, in this script and on the same tasks: a plain scipy least-squares fit
(`scipy.optimize.least_squares`, TRF, the package's compiled residual and Jacobian --
analytic), the joints' own rows weighted 1e3 and penalties for the ranges and steps, from
random structures at rest (the fit's own starts), in the task's units: what a designer
would write outside the package.  Its fits counted the same way.

The exact designs of m of the frames (`--exact SEEDS`): the m frames spread over the grasp
(the first among them) solved exactly with the same conditions (256 starts), each design
judged, then taken to every frame -- its axes held, its joint values fitted by the package's
fit program (no bounds: as well as it can) -- and its RMS error and largest step there.

    python benchmarks/bench_grasp.py TREE FRAMES HAND_SEEDS SECONDS BASELINE_SEEDS FITS
    python benchmarks/bench_grasp.py --exact TREE FRAMES HAND_SEEDS

Writes benchmarks/results/grasp.json (a tree of other than three fingers: grasp_Nfingers.json;
--exact: grasp_exact.json).
"""
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import CLI, children_cpu, header, ints, write_results

RANGE, STEP, RMS_PERCENT = 120.0, 0.3, 0.7


def counts(entry) -> bool:
    return bool(entry.get("meets")) and entry["errors"]["all"]["position_rms_percent"] <= RMS_PERCENT


def summary(entries) -> dict:
    good = [e for e in entries if counts(e)]
    rms = [e["errors"]["all"]["position_rms"] for e in good]
    sig = [e["criteria"]["smallest_singular_value"] for e in good]
    clr = [e["criteria"]["clearance"] for e in good]

    def spread(v):
        return {"min": min(v), "median": float(np.median(v)), "max": max(v)} if v else None
    return {"designs": len(entries), "counted": len(good), "rms_cm": spread(rms),
            "rms_percent": spread([e["errors"]["all"]["position_rms_percent"] for e in good]),
            "sigma": spread(sig), "clearance": spread([c for c in clr if c is not None]),
            "failed": _failed(entries)}


def _failed(entries) -> dict:
    out = {}
    for e in entries:
        if counts(e):
            continue
        why = [k for k, v in (e.get("margins") or {}).items() if v["margin"] < 0]
        if e["errors"]["all"]["position_rms_percent"] > RMS_PERCENT:
            why.append("rms")
        for k in why:
            out[k] = out.get(k, 0) + 1
    return out


def hand_criteria(task_path, hand_path) -> dict:
    from treesynth_cas.criteria import criteria
    from treesynth_cas.task import load_task
    task = load_task(task_path)
    hand = json.loads(Path(hand_path).read_text())
    from treesynth_cas.topology import parse
    c = criteria(parse(hand["topology"]), hand["solutions"][0]["joints"], task.poses)
    return {k: c[k] for k in ("largest_step", "largest_range", "smallest_singular_value",
                              "clearance")}


def run_tool(tree, task, out, seconds) -> dict:
    before, t0 = children_cpu(), time.perf_counter()
    p = subprocess.run(CLI + ["solve", tree, str(task), "--joint-range", "all", str(-RANGE),
                              str(RANGE), "--max-step", str(STEP), "--time-limit", str(seconds),
                              "--starts", "100000", "--jobs", "2", "-o", str(out)],
                       capture_output=True, text=True)
    cpu, wall = children_cpu() - before, time.perf_counter() - t0
    data = json.loads(out.read_text())
    s = summary(data["solutions"])
    return {"exit": p.returncode, "wall_s": wall, "cpu_s": cpu, "starts": data["search"]["starts"],
            **s, "cpu_s_per_counted": cpu / s["counted"] if s["counted"] else None}


def baseline(tree, task_path, fits: int, seed: int) -> dict:
    """The scipy fit (the module's docstring), ``fits`` random starts."""
    from scipy.optimize import least_squares
    from treesynth_cas import compile
    from treesynth_cas.conditions import make, margins
    from treesynth_cas.criteria import criteria
    from treesynth_cas.solver.approximate import pose_errors
    from treesynth_cas.solver.fit import at_rest
    from treesynth_cas.solver.fit_program import value_tracks
    from treesynth_cas.solver.problem import prepare
    from treesynth_cas.task import load_task, random_mechanism, task_scale, task_size
    task = load_task(task_path)
    s, _ = prepare(compile(tree, task.m))
    L, t = s.layout, s.task_vector(task.poses)
    nd = L.n_design
    tracks = [idx for _, _, _, idx in value_tracks(L)]
    lim = np.radians(RANGE)
    w = np.ones(s.shape[0])
    w[nd:] = 1e3
    rho = 10.0

    def steps_of(x):
        return np.concatenate([np.concatenate(([x[i[0]]], np.diff(x[i]))) for i in tracks])

    def D():            # d steps / dx
        rows = []
        for i in tracks:
            for k, j in enumerate(i):
                row = np.zeros(L.n_x)
                row[j] = 1.0
                if k:
                    row[i[k - 1]] = -1.0
                rows.append(row)
        return np.array(rows)
    Ds = D()
    allq = np.concatenate(tracks)

    def fun(x):
        r = np.asarray(s.residual(x, t)).ravel() * w
        st = steps_of(x)
        q = x[allq]
        return np.concatenate((r, rho * np.maximum(0, np.abs(st) - STEP),
                               rho * np.maximum(0, np.abs(q) - lim)))

    def jac(x):
        _, J = s.jacobian(x, t)
        J = np.asarray(J.full()) * w[:, None]
        st, q = steps_of(x), x[allq]
        Js = rho * (np.abs(st) > STEP)[:, None] * np.sign(st)[:, None] * Ds
        Jq = np.zeros((len(allq), L.n_x))
        act = np.abs(q) > lim
        Jq[np.arange(len(allq)), allq] = rho * act * np.sign(q)
        return np.vstack((J, Js, Jq))
    cond = make([("all", -RANGE, RANGE)], STEP)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(fits):
        x0 = at_rest(L, random_mechanism(s, rng, 0.25 * task_scale(task.poses)))
        c0 = time.process_time()
        res = least_squares(fun, x0, jac=jac, method="trf", max_nfev=400)
        cpu = time.process_time() - c0
        x = res.x
        e = pose_errors(s, x, task.poses)["all"]
        joints = s.mechanism(x)
        crit = criteria(s.topology, joints, task.poses)
        mg = margins(cond, joints, crit, task_size(task.poses))
        hard = float(np.max(np.abs(np.asarray(s.residual(x, t)).ravel()[nd:])))
        out.append({"cpu_s": cpu, "rms_cm": e["position_rms"], "rms_percent": e["position_rms_percent"],
                    "hard_rows": hard, "meets": all(v["margin"] >= 0 for v in mg.values()),
                    "counted": all(v["margin"] >= 0 for v in mg.values())
                    and e["position_rms_percent"] <= RMS_PERCENT})
    cpu = sum(o["cpu_s"] for o in out)
    n = sum(o["counted"] for o in out)
    return {"fits": out, "cpu_s": cpu, "counted": n, "cpu_s_per_counted": cpu / n if n else None}


def exact_designs(tree, frames, seed, tmp) -> dict:
    from treesynth_cas import compile
    from treesynth_cas.solver.approximate import lift, pose_errors, spread_frames
    from treesynth_cas.solver.fit_program import FitProgram
    from treesynth_cas.task import load_task, task_dict, task_size
    full_path = tmp / f"grasp{seed}.json"
    subprocess.run(CLI + ["task", tree, "-m", str(frames), "--grasp", "--seed", str(seed),
                          "-o", str(full_path)], check=True, capture_output=True)
    task = load_task(full_path)
    sub_m = compile(tree).m
    chosen = spread_frames(frames, sub_m)
    sub_path = tmp / f"grasp{seed}_m.json"
    sub_path.write_text(json.dumps(task_dict(tree, {e: [ps[f] for f in chosen]
                                                    for e, ps in task.poses.items()})))
    out = tmp / f"exact{seed}.json"
    before = children_cpu()
    subprocess.run(CLI + ["solve", tree, str(sub_path), "--joint-range", "all", str(-RANGE),
                          str(RANGE), "--max-step", str(STEP), "--starts", "256", "--jobs", "2",
                          "-o", str(out)], capture_output=True, text=True)
    cpu = children_cpu() - before
    data = json.loads(out.read_text())
    small = compile(tree, sub_m)
    full = compile(tree, frames)
    program = FitProgram(full)
    t, size = full.task_vector(task.poses), task_size(task.poses)
    fitted = []
    for e in data["solutions"]:
        x = lift(small, small.x_from_mechanism(e["joints"]), full, chosen)
        y, _ = program(t, size, x, hold_structure=True)
        err = pose_errors(full, y, task.poses)["all"]
        # on the shortest turn, as the criteria count them
        steps = max(float(np.max(np.abs(np.angle(np.exp(1j * np.diff(np.concatenate(
            ([0.0], y[idx])))))))) for _, _, _, idx in program.tracks)
        fitted.append({"meets": e["meets"], "failed": [k for k, v in e["margins"].items()
                                                       if v["margin"] < 0],
                       "rms_cm_all_frames": err["position_rms"],
                       "worst_cm_all_frames": err["position_worst"], "largest_step": steps})
    rms = [f["rms_cm_all_frames"] for f in fitted]
    return {"seed": seed, "frames": chosen, "cpu_s": cpu, "designs": len(fitted),
            "meet_conditions": sum(f["meets"] for f in fitted),
            "failed": {k: sum(k in f["failed"] for f in fitted)
                       for k in {k for f in fitted for k in f["failed"]}},
            "rms_cm_all_frames": {"min": min(rms), "median": float(np.median(rms)),
                                  "max": max(rms)} if rms else None,
            "largest_step_median": float(np.median([f["largest_step"] for f in fitted]))
            if fitted else None}


def main_exact():
    tree, frames, seeds = sys.argv[2], int(sys.argv[3]), ints(sys.argv[4])
    result = {**header("human grasps: the exact designs of m frames, at every frame"),
              "tree": tree, "frames": frames, "hands": []}
    tmp = Path(tempfile.mkdtemp(prefix="grasp-exact-"))
    for seed in seeds:
        result["hands"].append(exact_designs(tree, frames, seed, tmp))
        print(json.dumps(result["hands"][-1]), flush=True)
        write_results("grasp_exact", result)


def main():
    if sys.argv[1] == "--exact":
        return main_exact()
    tree, frames, seeds, seconds = sys.argv[1], int(sys.argv[2]), ints(sys.argv[3]), float(sys.argv[4])
    base_seeds, fits = ints(sys.argv[5]), int(sys.argv[6])
    result = {**header("human grasps: designs meeting +-120 deg, 0.3 rad steps, RMS <= 0.7 %"),
              "tree": tree, "frames": frames, "seconds": seconds, "hands": []}
    tmp = Path(tempfile.mkdtemp(prefix="grasp-"))
    # the three-finger hand's file, and one per other hand (five fingers: grasp_5fingers)
    from treesynth_cas.topology import parse
    fingers = len(parse(tree).end_effectors)
    name = "grasp" if fingers == 3 else f"grasp_{fingers}fingers"
    for seed in seeds:
        task = tmp / f"grasp{seed}.json"
        subprocess.run(CLI + ["task", tree, "-m", str(frames), "--grasp", "--seed", str(seed),
                              "-o", str(task)], check=True, capture_output=True)
        info = json.loads(task.read_text())["source"]
        entry = {"seed": seed, "task": info, "hand": hand_criteria(task, tmp / f"grasp{seed}.mechanism.json"),
                 "treesynth": run_tool(tree, task, tmp / f"sol{seed}.json", seconds)}
        if seed in base_seeds:
            entry["scipy"] = baseline(tree, task, fits, seed)
        result["hands"].append(entry)
        print(json.dumps(entry), flush=True)
        write_results(name, result)


if __name__ == "__main__":
    main()
