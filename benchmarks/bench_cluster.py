"""Where the starts run: serial, the process pool, threads and a Dask cluster (issue 14).

One run of this script, this machine, one executor after the other:

1. **Table 5** (``RR-(RR,R,R)``, m 3): the same 400 starts (seed 1) serially, on the
   process pool (2 processes), on a thread pool (2 threads), and on a 2-worker
   ``LocalCluster`` (processes, one thread each; started, and warmed by one untimed run,
   before the timing: a user's cluster is up before the run).  Per executor, over
   ``--repeats`` runs: wall seconds, the run's CPU seconds (this process and its workers),
   starts per wall second and per CPU second; the solution sets must be equal.
2. **The Dask overhead per task**: chunks of no starts through the same cluster (the
   round trip of a task: client -> scheduler -> worker -> client), and chunks of 1, 8 and
   32 Table 5 starts, seconds per task beyond the starts' own time; from these, how many
   workers one client can feed (below).
3. **The hand** (``3R-(4R,4R,5R,5R,5R)``, m 27), ``--hand-tasks`` random feasible tasks
   (seeds 1, 2, ...), each solved with the process pool (2 processes) and with a 2-worker
   Dask cluster, the same seed and starts, until 3 distinct solutions or ``--hand-budget``
   seconds: seconds to the first and to the third verified solution.

Writes benchmarks/results/cluster.json.
    python benchmarks/bench_cluster.py [--repeats 3] [--hand-tasks 2] [--hand-budget 420]
                                       [--hand-only]
"""

from __future__ import annotations

import argparse
import statistics
import time
from concurrent.futures import ThreadPoolExecutor

from _common import header, write_results


from treesynth_cas import compile, solve  # noqa: E402
from treesynth_cas.codegen import portable  # noqa: E402
from treesynth_cas.solver import prepare  # noqa: E402
from treesynth_cas.solver.starts import BOX_FRACTION, task_scale  # noqa: E402
from treesynth_cas.solver.worker import RunSpec, run_chunk  # noqa: E402
from treesynth_cas.task import builtin_task, feasible_task  # noqa: E402

HAND = "3R-(4R,4R,5R,5R,5R)"


def _cluster(workers=2):
    import distributed
    cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", silence_logs=50)
    return distributed.Client(cluster), cluster


def _row(outs, starts):
    wall = [o.seconds for o in outs]
    cpu = [o.cpu_seconds for o in outs]
    return {"wall_seconds": {"median": round(statistics.median(wall), 3),
                             "min": round(min(wall), 3), "max": round(max(wall), 3)},
            "cpu_seconds": {"median": round(statistics.median(cpu), 3),
                            "min": round(min(cpu), 3), "max": round(max(cpu), 3)},
            "starts_per_wall_second": round(starts / statistics.median(wall), 1),
            "starts_per_cpu_second": round(starts / statistics.median(cpu), 1),
            "distinct": len(outs[0]), "converged": outs[0].converged}


def table5(client, starts, repeats):
    t = builtin_task()
    system, _ = prepare(compile(t.topology), "oriented")
    runs = {"serial": lambda: solve(system, t, starts=starts, jobs=1, seed=1),
            "process pool (2)": lambda: solve(system, t, starts=starts, jobs=2, seed=1),
            "thread pool (2)": None,
            "Dask LocalCluster (2 workers)": lambda: solve(system, t, starts=starts, seed=1,
                                                           executor=client)}
    solve(system, t, starts=16, seed=1, executor=client)        # warm: workers build once
    out = {}
    with ThreadPoolExecutor(2) as threads:
        runs["thread pool (2)"] = lambda: solve(system, t, starts=starts, seed=1, executor=threads)
        results = {k: [] for k in runs}
        for _ in range(repeats):            # interleaved: the machine's drift hits all alike
            for k, run in runs.items():
                results[k].append(run())
    ref = sorted((s.first_start, s.hits) for s in results["serial"][0].solutions)
    for k, outs in results.items():
        assert all(sorted((s.first_start, s.hits) for s in o.solutions) == ref for o in outs), k
        out[k] = _row(outs, starts)
    base = out["serial"]["starts_per_cpu_second"]
    for k in out:
        out[k]["cpu_cost_over_serial"] = round(base / out[k]["starts_per_cpu_second"], 2)
    return out


def task_overhead(client, repeats=40):
    """Seconds per Dask task beyond its starts' own time, for chunks of 0, 1, 8, 32 starts."""
    t = builtin_task()
    system, _ = prepare(compile(t.topology), "oriented")
    payload = portable(system)
    spec = RunSpec.make(payload["key"], system.task_vector(t.poses), "oriented", 1,
                        BOX_FRACTION * task_scale(t.poses))
    pf = client.scatter(payload, broadcast=True, hash=False)
    client.submit(run_chunk, pf, spec, [0], pure=False).result()        # built, warm
    rows = {}
    for size in (0, 1, 8, 32):
        over, inside = [], []
        for r in range(repeats if size < 32 else repeats // 4):
            chunk = list(range(1000 + r * size, 1000 + (r + 1) * size))
            t0 = time.perf_counter()
            _, _, seconds, _ = client.submit(run_chunk, pf, spec, chunk, pure=False).result()
            total = time.perf_counter() - t0
            over.append(total - seconds)
            inside.append(seconds)
        rows[str(size)] = {"round_trip_beyond_the_starts_ms": round(1e3 * statistics.median(over), 2),
                           "worst_ms": round(1e3 * max(over), 2),
                           "starts_ms_per_start": (round(1e3 * statistics.median(inside) / size, 2)
                                                   if size else None)}
    # throughput, not latency: many empty tasks in flight at once, as a run on many
    # workers keeps them; what the client and scheduler get through per second
    bursts = []
    for _ in range(3):
        t0 = time.perf_counter()
        futs = [client.submit(run_chunk, pf, spec, [], pure=False) for _ in range(400)]
        client.gather(futs)
        bursts.append(400 / (time.perf_counter() - t0))
    rows["tasks_per_second_400_in_flight"] = {"median": round(statistics.median(bursts), 1),
                                              "min": round(min(bursts), 1)}
    return rows


def hand(tasks, budget):
    system, _ = prepare(compile(HAND), "staged")
    client, cluster = _cluster(2)
    rows = []
    try:
        solve(system, feasible_task(system, seed=99)[1], starts=1, seed=0, time_limit=5,
              executor=client)          # the workers load the hand's library once
        for seed in range(1, tasks + 1):
            _, poses = feasible_task(system, seed=seed)
            row = {"seed": seed}
            for name, options in (("process pool (2)", {"jobs": 2}),
                                  ("Dask LocalCluster (2 workers)", {"executor": client})):
                t0, times = time.perf_counter(), []

                def progress(col, times=times, t0=t0):
                    while len(times) < len(col.found):
                        times.append(round(time.perf_counter() - t0, 1))
                out = solve(system, poses, starts=10 ** 6, seed=seed, until_distinct=3,
                            time_limit=budget, progress=progress, chunk=1, **options)
                row[name] = {"first_solution_seconds": times[0] if times else None,
                             "third_solution_seconds": times[2] if len(times) > 2 else None,
                             "distinct": len(out), "starts_finished": out.starts,
                             "seconds": round(out.seconds, 1),
                             "cpu_seconds": round(out.cpu_seconds, 1), "notes": out.notes}
                print(seed, name, row[name], flush=True)
            rows.append(row)
    finally:
        client.close()
        cluster.close()
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--hand-tasks", type=int, default=2)
    ap.add_argument("--hand-budget", type=float, default=420.0)
    ap.add_argument("--hand-only", action="store_true",
                    help="only part 3; parts 1 and 2 are kept from the results file")
    args = ap.parse_args()
    if args.hand_only:
        import json
        from _common import RESULTS
        result = json.loads((RESULTS / "cluster.json").read_text())
        result["hand"] = {"budget_seconds": args.hand_budget, "until_distinct": 3,
                          "date": time.strftime("%Y-%m-%d"),
                          "tasks": hand(args.hand_tasks, args.hand_budget)}
        write_results("cluster", result)
        return
    client, cluster = _cluster(2)
    try:
        t5 = table5(client, args.starts, args.repeats)
        over = task_overhead(client)
    finally:
        client.close()
        cluster.close()
    result = header("where the starts run: serial, process pool, threads, Dask LocalCluster")
    result["table5"] = {"starts": args.starts, "repeats": args.repeats, "executors": t5}
    result["dask_task_overhead"] = over
    rate = over["tasks_per_second_400_in_flight"]["min"]
    result["implied"] = {
        "what": "N workers each finish a task every T seconds (a chunk of CHUNK_SECONDS = "
                "0.25 s on Table 5, one start of about 100 s on the hand); one client and "
                "scheduler get through R tasks a second (the slowest of 3 bursts), so they "
                "keep at most R * T workers busy; the round trip of one task (its latency, "
                "hidden while 2 tasks per worker are in flight) does not limit it",
        "tasks_per_second": rate,
        "workers_kept_busy_table5": int(rate * 0.25),
        "workers_kept_busy_hand": int(rate * 100),
    }
    if args.hand_tasks:
        result["hand"] = {"budget_seconds": args.hand_budget, "until_distinct": 3,
                          "tasks": hand(args.hand_tasks, args.hand_budget)}
    write_results("cluster", result)


if __name__ == "__main__":
    main()
