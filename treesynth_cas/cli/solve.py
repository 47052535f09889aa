"""``treesynth solve``: the run, its progress line, its checkpoints, where it runs, its file."""

from __future__ import annotations

import gc
import os
import signal
import sys
import time
import warnings
from pathlib import Path

from .. import interrupt
from .. import topology as topo
from ..files import FileError, TreesynthWarning, warn, write_json
from . import common
from .common import (UsageError, _conditions, _fmt_vec, _load_task, _loaded, _plan, _stdout_to_null,
                     _system_for, _writable)


def _describe_solutions(out) -> str:
    s = out.system
    rate = 100.0 * out.converged / max(out.starts, 1)
    lines = [f"{s.topology}, {s.m} positions: {len(out)} distinct solution(s) from {out.starts} "
             f"starts ({out.converged} converged, {rate:.0f} %), {out.seconds:.2f} s "
             f"({out.cpu_seconds:.2f} CPU-s), method {out.method}"
             + ("" if out.stopped == "starts" else f"; stopped: {out.stopped}"),
             {"compact": "ordered by the largest residual of the poses, the closest first"
                         if out.approximate else "ordered by the largest link offset max |s0|, "
                         "the most compact mechanism first",
              "travel": "ordered by the joint travel, the least first",
              "singularity": "ordered by the smallest singular value along the motion, the "
                             "farthest from a singularity first",
              "clearance": "ordered by the clearance between links along the motion, the "
                           "largest first",
              "size": "ordered by the longest link (common normal), the shortest first",
              "step": "ordered by the largest joint step between neighbouring positions (on "
                      "the shortest turn), the smallest first",
              "speed": "ordered by the fastest joint rate at a velocity position, the slowest "
                       "first"}[getattr(out, "sort", "compact")]
             + ("; APPROXIMATE (least squares, every axis kept a line)" if out.approximate
                else "")]
    if out.carrier:
        runs = out.carrier["runs"]
        lines.append(
            f"solved through the carrier {out.carrier['topology']} ("
            + ", ".join(f"{' '.join(r['joints'])} as {r['as']}" for r in runs)
            + f"; its Jacobian's condition below): each solution stands for a "
            f"{sum(r['free'] for r in runs)}-parameter family, the places of "
            + " and ".join(" ".join(r["joints"]) for r in runs)
            + "'s axes chosen as docs/constraints.md says")
    family = getattr(out, "family", None)
    if family is not None:
        dim = family["dimension"]
        at = family.get("null_space_at_a_design")
        lines.append(
            f"below m: each design reaches every pose exactly, one of a family of "
            f"{dim if dim is not None else at} parameters (unknowns less independent "
            f"equations, Eq. 28 and 29, at {s.m} positions"
            + (f"; the design equations' Jacobian at a design leaves {at}" if at is not None
               else "") + ")")
        if family.get("at_reach_bound"):
            from ..solver.fit_program import REACH
            lines.append(f"{family['at_reach_bound']} of them with a line held at the reach "
                         f"bound ({REACH:g}x the task's farthest point from the base): the "
                         "objective would take it farther; --link-length bounds the links "
                         "instead")
    if getattr(out, "subset_note", None):
        lines.append(f"with {out.subset_note}")
    judged = getattr(out, "judged", None)
    if judged is not None:
        lines.append(out.conditions_text)
    for n, sol in enumerate(out.solutions, start=1):
        cond = (f"{sol.jacobian_condition:.1e}" if sol.jacobian_condition is not None else "n/a")
        how = (f"reached from {sol.hits} start(s)" if sol.hits or not sol.approximate else
               "lifted from an exact solution of the frames' subset")
        if out.sources(sol):
            how = "made of " + " and ".join(
                f"solution {i}'s {' '.join(names)}" for names, i in out.sources(sol))
        elif out.partner_of(sol):
            names, i = out.partner_of(sol)
            how = f"solution {i} with its {' '.join(names)} solved again (the rest held)"
        lines += ["", f"solution {n}: {how}; largest residual "
                      f"{sol.residual:.1e}; Jacobian condition {cond}"]
        errors = getattr(out, "errors", None)
        if errors is not None:
            e = errors[n - 1]["all"]
            lines.append(f"  off the poses: position RMS {e['position_rms']:.3g} "
                         f"({e['position_rms_percent']:.3g} % of the task's size), worst "
                         f"{e['position_worst']:.3g}; orientation RMS "
                         f"{e['orientation_rms_degrees']:.3g} deg, worst "
                         f"{e['orientation_worst_degrees']:.3g} deg")
            rr = errors[n - 1].get("rates", {}).get("all")
            if rr:
                lines.append("  off the rates: worst velocity error "
                             f"{rr['angular_velocity_worst']:.3g} rad and "
                             f"{rr['linear_velocity_worst']:.3g} (length) per time unit"
                             + (f"; worst acceleration error {rr['angular_acceleration_worst']:.3g}"
                                f" and {rr['linear_acceleration_worst']:.3g} per time unit squared"
                                if "angular_acceleration_worst" in rr else ""))
        if judged is not None:
            lines.append("  meets the motion conditions" if not judged[n - 1] else
                         "  FAILS " + "; ".join(judged[n - 1]))
        V = getattr(s.layout, "velocity_positions", [])
        A = getattr(s.layout, "acceleration_positions", [])
        head = "".join(f"{'d' + str(k):>9}" for k in range(2, s.m + 1)) + \
            "".join(f"{'rate' + str(k):>9}" for k in V) + "".join(f"{'acc' + str(k):>9}" for k in A)
        lines.append(f"  {'':<7}{'s':<26}{'s0':<29}{head}   (R, H: dtheta_k in rad; P: d_k)"
                     + ("; rates per time unit" if V else ""))
        for joint in s.mechanism(sol.x):
            for i, sc in enumerate(joint["screws"]):
                label = joint["name"] + (f".{sc['kind']}{i + 1}" if len(joint["screws"]) > 1 else "")
                vals = "".join(f"{v:9.3f}" for v in sc["values"]) + "".join(
                    f"{v:9.3f}" for key in ("rates", "accelerations") for _, v in sc.get(key, []))
                extra = f"  pitch {sc['pitch']:.4f}" if "pitch" in sc else ""
                lines.append(f"  {label:<7}{_fmt_vec(sc['s'], 6)}  {_fmt_vec(sc['s0'], 8)}{vals}{extra}")
    return "\n".join(lines)


class _Progress:
    """A one-line progress bar on a terminal: starts done, converged, distinct, rate,
    workers."""

    def __init__(self, total, stream):
        self.total, self.stream, self.t0, self.last = total, stream, time.perf_counter(), 0.0

    def __call__(self, col):
        now = time.perf_counter()
        if now - self.last < 0.1 and col.done < self.total:
            return
        self.last = now
        rate = col.done / max(now - self.t0, 1e-9)
        width = 24
        filled = int(width * col.done / max(self.total, 1))
        self.stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {col.done}/{self.total} "
                          f"starts, {col.converged} converged, {len(col.found)} distinct, "
                          f"{rate:.0f}/s, {col.workers} worker(s) ")
        self.stream.flush()

    def close(self):
        self.stream.write("\n")


def _fallback_write(asked, data) -> Path | None:
    """Where the results go when the asked file cannot be written at the end: beside it
    under another name, then in the current directory, then in the temporary directory."""
    import tempfile
    name = f"{Path(asked).stem or 'solutions'}.{time.strftime('%Y%m%d-%H%M%S')}.json"
    for folder in (Path(asked).parent, Path.cwd(), Path(tempfile.gettempdir())):
        try:
            write_json(folder / name, data)
            return folder / name
        except FileError:
            continue
    return None


class _Checkpoint:
    """Writes what a run knows when it finds a new solution (at most every
    ``multistart.CHECKPOINT_SECONDS``, the first that long after the start): a process
    killed outright (SIGKILL, power) leaves the file as of a second before it died."""

    def __init__(self, path):
        self.path, self.failed = path, False

    def __call__(self, solutions):
        if self.failed:
            return
        try:
            write_json(self.path, solutions.to_dict())
        except FileError as err:
            self.failed = True
            warnings.warn(TreesynthWarning(f"{err}; will try again at the end"))


CLOSE_SECONDS = 10      # s to close a Dask client (a dead scheduler's does not answer)


def cmd_solve(args) -> int:
    from ..task import builtin_task
    if args.topology and not args.task:
        if args.topology.endswith(".json"):
            args.topology, args.task = None, args.topology
        else:
            raise UsageError("give TOPOLOGY and TASK.json, or a task file alone, or nothing "
                             "(the paper's Table 5 task)")
    if args.output is not None:
        _writable(args.output)          # before the run, not after minutes of it
    if getattr(args, "report", None):
        _writable(args.report)
    if args.task:
        task = _load_task(args.task, args.topology)
    else:
        task = builtin_task()
    from .linkage import cmd_solve_loops, loop_text
    if loop_text(task.topology):
        return cmd_solve_loops(args, task)
    args.conditions = _conditions(args, task)
    client, cluster = _cluster(args)
    try:
        plan = _plan(task.topology, args.constraint, task)
        carried = None if task.rates else _carrier(task, plan, args.method)
        system = _mixed_system(args, task, plan) if task.rates else \
            carried[0] if carried else _system_for(task, task.topology, args.method, plan)
        _below_m(args, system)
        if common.FREEZE:
            gc.freeze()         # the system and the solver's modules too (see console)
        # from here on a signal stops the run, and the results are written and shown
        # whatever arrives meanwhile: the run takes its signals itself, a later one is noted
        with interrupt.deferred(swallow=True) as late:
            status, out, wrote = _solve_and_write(args, system, task, client, carried, plan)
    finally:
        if client is not None:
            with interrupt.deferred(swallow=True):
                try:
                    client.close(timeout=CLOSE_SECONDS)
                    if cluster is not None:
                        cluster.close(timeout=CLOSE_SECONDS)
                except Exception:       # noqa: BLE001 -- a scheduler gone: nothing to close
                    pass
    if out.stopped == "interrupted" or late.signum:
        signum = out.signal or late.signum or signal.SIGINT
        print(f"stopped by {signal.Signals(signum).name}: the solutions found so far are above"
              + (f" and in {wrote}" if wrote else ""), file=sys.stderr)
        return 128 + signum
    if out.stopped == "scheduler lost":
        print(f"stopped: {out.notes[-1] if out.notes else 'the Dask scheduler was lost'}; the "
              "solutions found so far are above" + (f" and in {wrote}" if wrote else ""),
              file=sys.stderr)
        return 1
    if out.stopped == "workers died":
        print("stopped: worker processes kept dying; the solutions found so far are above"
              + (f" and in {wrote}" if wrote else ""), file=sys.stderr)
        return 1
    return status


def _below_m(args, system) -> None:
    """The conditions against where the task is: ``--optimize travel|sigma|size`` needs the
    tolerance it may cost above m, and none below (every design of the family is exact)."""
    from ..conditions import ConditionError, require_budget
    cond = args.conditions
    try:
        require_budget(cond, system.below)
    except ConditionError as err:
        raise UsageError(str(err)) from None
    if args.sort is None:       # below m the family's best by the objective first
        args.sort = ({"travel": "travel", "sigma": "singularity", "size": "size"}.get(
            cond.optimize, "compact") if system.below and cond is not None else "compact")
    if system.below and cond is not None and cond.tolerance is not None:
        warn(f"--tolerance {cond.tolerance:g} is not used below m: every design reaches every "
             "pose exactly")
        cond.tolerance = None


def _cluster(args):
    """(client, cluster or None) of --dask, --scheduler or --scheduler-file, or (None,
    None); the dashboard's address is said once."""
    if not (args.dask or args.scheduler or args.scheduler_file):
        return None, None
    if args.method in ("ipopt", "fit", "fit-continued"):
        raise UsageError(f"--method {args.method} runs only in this process or its process pool (it "
                         "needs the CasADi graph); not with a Dask cluster")
    if args.jobs is not None and not args.dask:
        raise UsageError("--jobs sets the workers of --dask's local cluster; a running "
                         "cluster has the workers that joined it")
    from ..solver.executors.cluster import ClusterError, connect
    try:
        client, cluster = connect(args.scheduler, args.scheduler_file,
                                  args.jobs or os.cpu_count() or 1)
    except ClusterError as err:
        raise UsageError(str(err)) from None
    workers = len(client.scheduler_info(n_workers=-1).get("workers", {}))
    print(f"{'local ' if cluster is not None else ''}Dask cluster: {workers} Dask workers, "
          f"dashboard {client.dashboard_link}", file=sys.stderr)
    return client, cluster


def _carrier(task, plan, method):
    """(the tree's system, the carrier's, the carrier) where the tree has runs whose axes'
    places move nothing (:mod:`treesynth_cas.constraints.carrier`) and the task is at
    the carrier's m; else None."""
    if plan is None:
        return None
    from ..constraints import resolve
    from ..constraints.carrier import carrier
    car = carrier(topo.parse(task.topology), plan)
    if car is None:
        return None
    car_plan = resolve(car.constraints, topo.parse(car.topology))
    loaded = _loaded(car.topology, task.m, car_plan)
    if not loaded.exact:
        return None             # not the tree's m: solved as it stands, in least squares
    carrier_system = _system_for(task, car.topology, method, car_plan,
                                 system=loaded if method != "ipopt" else None)
    rows, cols = carrier_system.shape
    print(f"note: where the axes of {car.describe()} lie moves no end-effector of {task.topology}: "
          f"solving its carrier {car.topology} ({rows} x {cols}), then placing those axes for "
          "each of its roots (docs/constraints.md)", file=sys.stderr)
    return _loaded(task.topology, task.m, plan), carrier_system, car


SUBSET_STARTS = 256     # at most, the exact synthesis of a subset of the frames


def _from_subsets(args, system, task, out, plan) -> None:
    """More positions than the topology's m: the designs that the exact solutions of m of
    the frames give, lifted to every frame and fitted (:func:`~treesynth_cas.solver.
    approximate.from_subsets`), merged into ``out`` (the closest to the poses first)."""
    from ..solver.approximate import from_subsets
    m = common.topology_m(task.topology, plan)
    if getattr(m, "denominator", 1) != 1 or not 2 <= int(m) < task.m:
        return
    sub = _loaded(task.topology, int(m), plan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TreesynthWarning)       # (said once, by the run)
        designs, note, signum = from_subsets(system, sub, task.poses,
                                             starts=min(args.starts, SUBSET_STARTS),
                                             jobs=args.jobs, seed=args.seed, known=out.solutions)
    if signum:                  # stopped there: what the run and the fits found is kept
        out.stopped, out.signal = "interrupted", signum
    out.solutions = sorted(out.solutions + designs, key=lambda s: (s.residual, s.first_start))
    out.notes.append(note)
    out.subset_note = note


def _judge(conditions, data, out, task) -> None:
    """The designs that meet the motion conditions first, each entry with its margins and
    whether it meets them, the conditions and their count in the file; ``out.judged``
    for the text."""
    from ..conditions import explain, failed, judge
    from ..solutions_file import reordered
    from ..task import task_size
    order, ms = judge(conditions, data["solutions"], task_size(task.poses))
    data["solutions"] = reordered(data["solutions"], order)
    out.solutions = [out.solutions[i] for i in order]
    out.judged = []
    for entry, i in zip(data["solutions"], order):
        entry["meets"], entry["margins"] = not failed(ms[i]), ms[i]
        out.judged.append(explain(ms[i]))
    met = sum(not f for f in out.judged)
    data["conditions"] = {**conditions.to_dict(), "met_by": met}
    out.conditions_text = (f"motion conditions ({conditions.describe()}): {met} of "
                           f"{len(out.judged)} design(s) meet them, listed first")


def _solve_and_write(args, system, task, client=None, carried=None, plan=None):
    from ..solver import solve
    progress = _Progress(args.starts, sys.stderr) if sys.stderr.isatty() else None
    options = dict(starts=args.starts, time_limit=args.time_limit,
                   until_distinct=args.until_distinct, jobs=args.jobs, seed=args.seed,
                   method=args.method, progress=progress, combine=args.combine,
                   partners=args.partners, conditions=getattr(args, "conditions", None),
                   checkpoint=_Checkpoint(args.output) if args.output else None, executor=client)
    failure = None
    try:
        if carried:
            from ..solver.carrier import solve_carried
            out = solve_carried(system, carried[1], carried[2], task, **options)
        else:
            out = solve(system, task, **options)
    except Exception as err:    # noqa: BLE001 -- a fault of the code: keep what was found
        if getattr(err, "solutions", None) is None:
            raise
        out, failure = err.solutions, err
    if progress:
        progress.close()
    if out.approximate and failure is None and out.stopped in ("starts", "distinct") \
            and task.rates is None:     # (a mixed task's subsets would be mixed tasks too)
        _from_subsets(args, system, task, out, plan)
    status, wrote = 0, None
    data = out.to_dict()
    if out.approximate:         # how far each design is from each pose (and rate)
        from ..solver.approximate import pose_errors, rate_errors
        for sol, entry in zip(out.solutions, data["solutions"]):
            entry["errors"] = pose_errors(system, sol.x, task.poses)
            if task.rates is not None:
                entry["errors"]["rates"] = rate_errors(system, sol.x, task.poses, task.rates)
    conditions = getattr(args, "conditions", None)
    # the criteria cost more than a small solve (benchmarks/results/criteria.json): on request
    if args.criteria or args.sort != "compact" or conditions:
        from ..criteria import criteria, order
        from ..solutions_file import reordered
        for sol in data["solutions"]:
            sol["criteria"] = criteria(system.topology, sol["joints"], task.poses)
    out.sort = args.sort
    if args.sort != "compact":
        try:
            ranked = order([sol["criteria"] for sol in data["solutions"]], args.sort)
        except ValueError as err:
            raise UsageError(str(err)) from None
        data["solutions"] = reordered(data["solutions"], ranked)
        out.solutions = [out.solutions[i] for i in ranked]
    if conditions:
        _judge(conditions, data, out, task)
    data["search"]["sort"] = args.sort
    if out.approximate:
        out.errors = [entry["errors"] for entry in data["solutions"]]
    if args.output:
        try:
            write_json(args.output, data)
            wrote = args.output
        except FileError as err:
            status = 1
            where = _fallback_write(args.output, data)
            print(f"treesynth solve: {err}; " + (f"the solutions are in {where} instead"
                                                 if where else "the solutions are printed below"),
                  file=sys.stderr)
            wrote = where
    report = _report(args, system, task, data) if getattr(args, "report", None) else None
    try:
        print(_describe_solutions(out))
        if wrote:
            print(f"\nwrote {len(out)} solution(s) to {wrote}")
        if report:
            print(report)
        sys.stdout.flush()
    except BrokenPipeError:     # the reader went away (Ctrl-C kills `| less` too): go on
        _stdout_to_null()
    if failure is not None:
        print(f"treesynth solve: internal error ({type(failure).__name__}: "
              f"{str(failure)[:300]}) stopped the run; the solutions found before it are above"
              + (f" and in {wrote}" if wrote else "") + "; please report it with the task",
              file=sys.stderr)
        status = 1
    return status, out, wrote


def _report(args, system, task, data) -> str:
    """``--report``: the page of the designs found (:mod:`~treesynth_cas.report`), or what
    kept it from being written; the solutions file is written first, whatever happens."""
    from pathlib import Path
    from ..report import write_report
    if not data["solutions"]:
        return f"no designs: {args.report} not written"
    name = Path(task.file).name if task.file else "the built-in task"
    try:
        write_report(args.report, system.topology, system.m, task.poses,
                     [(entry, entry["joints"]) for entry in data["solutions"]],
                     f"{system.topology}: {len(data['solutions'])} design(s) of {name}",
                     task.source, task.units)
    except FileError as err:
        return f"treesynth solve: {err}: the report is not written"
    return f"wrote the report {args.report} ({len(data['solutions'])} designs; open it in a browser)"


def _mixed_system(args, task, plan):
    """A mixed task's system (poses, velocities, accelerations: issue 32), from the cache
    or built: at the topology's m, or above it (least squares); below it (a family) refused."""
    r = task.rates
    where = task.file or "the task"
    system = _loaded(task.topology, task.m, plan, r, where)
    if not system.exact and not system.least_squares:
        V, A = len(r.velocity_positions), len(r.acceleration_positions)
        raise UsageError(f"{where}: {task.m} positions, {V} velocities and {A} accelerations "
                         f"make {system.shape[0]} equations in {system.shape[1]} unknowns, fewer "
                         "than the topology's m: a mixed task is solved at its m, or above it in "
                         "the least-squares sense (`treesynth analyze "
                         f"{task.topology} --velocities {V} --accelerations {A}` says how many "
                         "positions)")
    return system
