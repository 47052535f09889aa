"""The commands on a topology with kinematic loops (Section 5.1, issue 33): `parse` and
`analyze` (each loop's two paths, what it is equal to, and the tree it becomes, whose
counts follow), `task` and `solve`; those on its solutions files are in
:mod:`.linkage_results`.  The loop modules (sympy) are
imported only when a text holds a loop: a tree's warm solve imports none of them."""

from __future__ import annotations

import json
import sys

from .common import UsageError


def loop_text(text) -> bool:
    """Does a topology text hold a loop?  (Parsing it raises its own positioned error.)"""
    from ..parse import has_loops, parse_branches
    return isinstance(text, str) and "[" in text and has_loops(parse_branches(text))


def reduced(text: str, given=None, task=None):
    """(graph, plan, Reduction) of a topology with loops."""
    from ..constraints import ConstraintError
    from ..loops import parse_graph, reduce
    from .common import _plan
    g = parse_graph(text)
    plan = _plan(text, given, task)
    try:
        return g, plan, reduce(g, plan)
    except ConstraintError as err:
        raise UsageError(str(err)) from None


def describe_loops(g, r) -> str:
    lines = [f"graph  {g}   ({len(g.joints)} joints, {len(g.loops)} loop(s))",
             "  joints  " + " ".join(j.name for j in g.joints), "", "loops (Section 5.1)"]
    for lp, a in zip(g.loops, r.loops):
        p1, p2 = (" ".join(p) for p in a.paths)
        lines.append(f"  {a.name}  {a.text} at column {lp.column}: path 1 {p1} | path 2 {p2}")
        sub = ("merge its two bodies" if a.kind == "partitioned" else
               f"path {a.dominant + 1} ({a.substitute})" if a.kind == "trivial" else
               a.substitute if a.kind == "exceptional" else "none")
        lines.append(f"      {a.kind}: path algebras of dimension {a.dims[0]} and {a.dims[1]}, "
                     f"intersection {a.intersection}; mobility {a.mobility} (relative "
                     f"{a.relative}; Eq. 21 with lambda = {a.generated}: {a.ckg}); "
                     f"substitute: {sub}")
        lines.append(f"      {a.why}")
    lines.append("")
    if r.topology is None:
        lines.append(f"no tree: {r.why}")
    else:
        lines.append(f"the tree it becomes  {r.topology}")
        lines.append("  " + "  ".join(f"{k}={v}" for k, v in r.joint_map.items()))
    return "\n".join(lines)


def cmd_parse_loops(args) -> int:
    from .design import _describe_topology
    if args.root:
        raise UsageError(f"--root {args.root}: {args.topology} has loops; re-root the tree it "
                         "becomes (`treesynth parse` shows it)")
    g, _, r = reduced(args.topology)
    if args.json:
        out = r.to_dict()
        if r.topology is not None:
            out["tree_detail"] = r.topology.to_dict()
        print(json.dumps(out, indent=2))
        return 0
    print(describe_loops(g, r))
    if r.topology is not None:
        print()
        print(_describe_topology(r.topology))
    return 0


def cmd_analyze_loops(args) -> int:
    from ..analysis import analyze
    from ..loops.reduce import tree_plan
    from .design import _describe_analysis
    if args.velocities or args.accelerations:
        raise UsageError(f"{args.topology}: velocities and accelerations are analysed on trees; "
                         "write the tree its loops become")
    g, plan, r = reduced(args.topology, args.constraint)
    a = None
    if r.topology is not None:
        try:
            a = analyze(r.topology, tree_plan(r, plan))
        except ValueError as err:
            raise UsageError(str(err)) from None
    if args.json:
        out = r.to_dict()
        if a is not None:
            out.update(a.to_dict())
        print(json.dumps(out, indent=2))
        return 0
    print(describe_loops(g, r))
    if a is not None:
        print()
        print(_describe_analysis(a))
    return 0



def cmd_solve_loops(args, task) -> int:
    """`treesynth solve` on a task for a topology with loops: the tree it becomes is
    solved as any tree, then every loop of every solution is made again
    (:mod:`treesynth_cas.loops.synthesis`) and verified by both of its paths."""
    from ..files import FileError, write_json
    from ..loops.reduce import loop_plan, tree_plan
    from ..loops.synthesis import LoopError, close_loops
    from ..solutions_file import solutions_dict
    from ..solver import solve
    from ..task import Task, task_dict, task_scale
    from .common import _system_for
    where = task.file or "the task"
    for flag, name in ((getattr(args, "dask", False) or getattr(args, "scheduler", None)
                        or getattr(args, "scheduler_file", None), "Dask"),
                       (task.conditions is not None or any(
                           getattr(args, k, None) is not None for k in (
                               "joint_range", "max_step", "min_sigma", "optimize",
                               "tolerance", "max_rate", "max_acceleration")),
                        "motion conditions"),
                       (getattr(args, "report", None), "--report")):
        if flag:
            raise UsageError(f"{where}: {task.topology} has loops; {name} is not taken with "
                             "loops yet")
    g, plan, r = reduced(task.topology, args.constraint, task)
    if r.topology is None:
        raise UsageError(f"{where}: {task.topology} becomes no tree: {r.why}")
    tree_task = Task(str(r.topology), task.poses, file=task.file)
    system = _system_for(tree_task, str(r.topology), args.method, tree_plan(r, plan))
    from .. import interrupt
    plans, scale = loop_plan(g, plan), task_scale(task.poses)
    entries, failed, stopped, out = [], [], None, None
    # the run takes its signals itself: one that arrives anywhere (inside Ipopt too, where
    # CasADi swallows the KeyboardInterrupt) is held, stops the next start or path, and
    # the designs made so far are written
    interrupt.seen(clear=True)
    with interrupt.deferred(swallow=True) as late:
        try:
            out = solve(system, tree_task, starts=args.starts, time_limit=args.time_limit,
                        until_distinct=args.until_distinct, jobs=args.jobs, seed=args.seed,
                        method=args.method)
            if out.stopped == "interrupted" or interrupt.seen():
                raise interrupt.Interrupted(getattr(out, "signal", None) or interrupt.seen()
                                            or 2)
            with interrupt.watching():
                for n, sol in enumerate(out.solutions, start=1):
                    interrupt.check()
                    if interrupt.seen():
                        raise interrupt.Interrupted(interrupt.seen())
                    tree_joints = system.mechanism(sol.x)
                    try:
                        joints, closed = close_loops(r, tree_joints, task.m, plans, scale,
                                                     seed=args.seed)
                    except LoopError as err:
                        failed.append(f"tree solution {n}: {err}")
                        continue
                    entries.append({"residual": sol.residual,
                                    "approximate": bool(sol.approximate), "joints": joints,
                                    "loops": [c.to_dict() for c in closed],
                                    "tree_joints": tree_joints})
        except interrupt.Interrupted as err:
            stopped = err.signum
    stopped = stopped or late.signum or interrupt.seen(clear=True)

    print(f"{task.topology}: the tree {r.topology} at {task.m} positions: "
          + (f"{len(out)} solution(s) from {out.starts} starts" if out is not None else
             "stopped before its first solution")
          + f"; {len(entries)} with every loop made again")
    for a in r.loops:
        print(f"  {a.name} {a.text}: {a.kind}"
              + (f", substitute {a.substitute}" if a.kind == "exceptional" else
                 f", dominant path {a.dominant + 1}" if a.kind == "trivial" else ""))
    for line in failed[:5]:
        print(f"  {line}")
    for n, e in enumerate(entries, start=1):
        loops = "; ".join(f"{c['name']} closed to {c['closure']:.1e}"
                          + (" (one member of a family)" if c["family"] else
                             f" ({c['alternatives']} other path(s) close it too)"
                             if c["alternatives"] else "") for c in e["loops"])
        print(f"\nsolution {n}: largest residual {e['residual']:.1e}; {loops}")
        for j in e["joints"]:
            for sc in j["screws"]:
                vals = " ".join(f"{v:8.3f}" for v in sc["values"])
                print(f"  {j['name']:<5} {sc['kind']} s ({', '.join(f'{c:6.3f}' for c in sc['s'])})"
                      f"  s0 ({', '.join(f'{c:7.3f}' for c in sc.get('s0', [0, 0, 0]))})  {vals}")
    if args.output:
        data = solutions_dict(task.topology, task.m, entries)
        data["tree"] = {"topology": str(r.topology), "joint_map": r.joint_map}
        data["loops"] = [a.to_dict() for a in r.loops]
        data["task"] = task_dict(task.topology, task.poses, source=task.source,
                                 **({"constraints": [c.to_dict() for c in plan.items]}
                                    if plan else {}))
        try:
            write_json(args.output, data)
        except FileError as err:
            raise UsageError(str(err)) from None
        print(f"\nwrote {len(entries)} solution(s) to {args.output}")
    if stopped:
        import signal
        print(f"stopped by {signal.Signals(stopped).name} with {len(entries)} design(s) "
              "made; they are above" + (f" and in {args.output}" if args.output else ""),
              file=sys.stderr)
        return 128 + int(stopped)
    return 0 if entries else 1


def cmd_task_loops(args, out, mech) -> int:
    """`treesynth task` for a topology with loops: the poses of a random mechanism of the
    tree it becomes (which its loops, made again, move alike), with the graph's text and
    constraints; the tree's mechanism beside it, with what its joints stand for."""
    from .. import task as tasks
    from ..files import write_json
    from ..loops.reduce import tree_plan
    from ..solutions_file import solutions_dict
    from .common import _loaded
    if args.velocities or args.accelerations or args.smooth:
        raise UsageError(f"{args.topology} has loops: --velocities, --accelerations and "
                         "--smooth are taken on trees")
    g, plan, r = reduced(args.topology, args.constraint)
    if r.topology is None:
        raise UsageError(f"{args.topology} becomes no tree: {r.why}")
    system = _loaded(str(r.topology), args.m, tree_plan(r, plan))
    try:
        x, poses = tasks.feasible_task(system, seed=args.seed, scale=args.scale)
    except ValueError as err:
        raise UsageError(str(err)) from None
    info = {"constraints": [c.to_dict() for c in plan.items]} if plan else {}
    write_json(out, tasks.task_dict(
        args.topology, poses, source=f"treesynth task --seed {args.seed} --scale "
        f"{args.scale}: poses of a random mechanism of the tree {r.topology} its loops "
        f"become, written beside it as {out.stem}.mechanism.json", **info))
    data = solutions_dict(str(r.topology), system.m, [{"joints": system.mechanism(x)}])
    data["joint_map"] = r.joint_map
    write_json(mech, data)
    print(f"wrote {out} ({args.topology}: the tree {r.topology}, {system.m} positions, "
          f"end-effectors {', '.join(system.layout.end_effectors)}) and the tree's mechanism "
          f"{mech}")
    return 0
