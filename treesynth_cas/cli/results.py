"""The commands on a solutions file: check, plot, rank, export."""

from __future__ import annotations

from pathlib import Path

from ..files import warn, write_json
from .common import UsageError, _load_task, _loaded, _plan, _writable


def cmd_check(args) -> int:
    from .linkage import loop_text
    from .linkage_results import cmd_check_loops
    if loop_text(args.topology):
        return cmd_check_loops(args)
    from ..solver.verify import verify
    from ..solutions_file import load_solutions
    from ..task import TaskError
    task = _load_task(args.task, args.topology)
    plan = _plan(task.topology, [], task)
    # (a mixed task's system, with its velocities and accelerations: issue 32)
    system = _loaded(args.topology, task.m, plan, task.rates, task.file)
    try:
        xs = load_solutions(args.solutions, system)
    except TaskError as err:
        raise UsageError(str(err)) from None
    failed = 0
    for n, x in enumerate(xs, start=1):
        v = verify(system, task.poses, x, task.rates)
        failed += not v["verified"]
        cond = v["jacobian_condition"]
        print(f"solution {n}: {'verified' if v['verified'] else 'NOT verified'}: largest residual "
              f"{v['residual']:.2e}, joint constraints {v['constraints']:.2e}, Jacobian condition "
              + (f"{cond:.2e}" if cond is not None else "n/a (not square)")
              + (f", velocity and acceleration rows {v['rates']:.2e}" if v["rates"] is not None
                 else ""))
        worst = max(v["per_position"].items(), key=lambda kv: kv[1])
        for ee in system.layout.end_effectors:
            row = "  ".join(f"P{k} {v['per_position'][(ee, k)]:.1e}" for k in range(2, system.m + 1))
            print(f"  {ee}: {row}")
        if not v["verified"]:
            print(f"  worst: {worst[0][0]} at position {worst[0][1]} ({worst[1]:.2e})")
    print(f"{len(xs) - failed} of {len(xs)} solution(s) verified (residual <= 1e-10, "
          "nonsingular Jacobian)")
    return 0 if failed == 0 else 1


def _solutions_file(path, task_path=None):
    """(data, system, task, xs) of a solutions file: its JSON, the compiled system, the
    task it carries (or ``task_path``'s) and every solution's x."""
    from ..files import read_json
    from ..solutions_file import load_solutions
    from ..task import SOLUTIONS_FORMAT, TaskError, load_task
    data = read_json(path, "solutions file")
    if data.get("format") != SOLUTIONS_FORMAT or not isinstance(data.get("topology"), str):
        raise UsageError(f"{path}: not a solutions file (format {SOLUTIONS_FORMAT!r} with a "
                         "topology)")
    try:
        task = load_task(task_path or path, data["topology"])
    except TaskError as err:
        raise UsageError(f"{err}; give the task with --task") from None
    # a mixed task's own system (issue 32): its solutions' rates are read, and kept
    system = _loaded(task.topology, task.m, _plan(task.topology, [], task), task.rates,
                     task.file or path)
    try:
        xs = load_solutions(path, system)
    except TaskError as err:
        raise UsageError(str(err)) from None
    return data, system, task, xs


# a solution whose largest residual on the task is above this does not reach it (a
# verified one is at 1e-10; the paper's printed Table 6, three decimals, at 2e-2)
REACH_TOL = 1e-6


def _warn_unreached(data, system, task, xs, which=None) -> None:
    """One warning line when solutions (all, or number ``which``) do not reach the task
    they are used with -- another task given with --task, or a file edited by hand --
    with the worst residual and where; approximate (least-squares) ones excepted."""
    import numpy as np


    t = system.task_vector(task.poses, task.rates)
    worst, bad = None, []
    for n, x in enumerate(xs, start=1):
        if which is not None and n != which or data["solutions"][n - 1].get("approximate"):
            continue
        r = np.abs(np.asarray(system.residual(x, t), dtype=float).ravel())
        e = float(np.max(r)) if r.size and np.all(np.isfinite(r)) else float("inf")
        if not e <= REACH_TOL:
            bad.append(n)
            if worst is None or e > worst[1]:
                worst = (n, e, system.layout.r_names[int(np.nanargmax(r))] if
                         np.any(np.isfinite(r)) else "?")
    if bad:
        n, e, row = worst
        what = (f"solution {n} does not" if which is not None else
                f"{len(bad)} of {len(xs)} solution(s) ({', '.join(map(str, bad[:8]))}"
                + (", ..." if len(bad) > 8 else "") + ") do not")
        warn(f"{what} reach the task of {task.file or 'the solutions file'} (largest residual "
             f"{e:.2e}, solution {n}'s row {row}; verified solutions are at 1e-10): the joints "
             "are used as they are")


def _one_solution(args):
    """(system, task, joints) of solution ``args.solution`` of ``args.solutions``."""
    data, system, task, xs = _solutions_file(args.solutions, args.task)
    if not 1 <= args.solution <= len(xs):
        raise UsageError(f"--solution {args.solution}: {args.solutions} has solutions 1 to "
                         f"{len(xs)}")
    _warn_unreached(data, system, task, xs, args.solution)
    return system, task, system.mechanism(xs[args.solution - 1])


def cmd_plot(args) -> int:
    from ..draw import PlotError, picture_format
    from ..plot import animate_mechanism, panel_positions, plot_mechanism
    try:
        picture_format(args.output)
        if args.animate and not args.animate.lower().endswith(".gif"):
            raise PlotError(f"{args.animate}: the motion is written as .gif")
    except PlotError as err:
        raise UsageError(str(err)) from None
    _writable(args.output)
    if args.animate:
        _writable(args.animate)
    from .linkage_results import cmd_plot_loops, solutions_topology
    if solutions_topology(args.solutions):
        return cmd_plot_loops(args)
    system, task, joints = _one_solution(args)
    title = f"{system.topology}, solution {args.solution}"
    try:
        plot_mechanism(system.topology, joints, task.poses, args.output, title, args.positions,
                       task.rates)
        frames = animate_mechanism(system.topology, joints, task.poses, args.animate,
                                   frames_per_step=args.frames_per_step,
                                   title=title) if args.animate else 0
    except PlotError as err:
        raise UsageError(str(err)) from None
    shown = panel_positions(system.m, args.positions)
    print(f"wrote {args.output}: {title} at "
          + (f"its {system.m} task positions" if len(shown) == system.m else
             f"task positions {', '.join(map(str, shown))} of {system.m}")
          + (f"; {args.animate}: the motion, {frames} frames" if args.animate else ""))
    return 0


def cmd_rank(args) -> int:
    from ..criteria import criteria
    from ..task import task_dict
    from .linkage_results import graph_criteria, solutions_topology
    target = args.solutions if args.in_place else args.output
    if target:
        _writable(target)
    if solutions_topology(args.solutions):      # a mechanism with loops (issue 33)
        data, topology = graph_criteria(args)
    else:
        data, system, task, xs = _solutions_file(args.solutions, args.task)
        _warn_unreached(data, system, task, xs)
        for sol, x in zip(data["solutions"], xs):
            sol["criteria"] = criteria(system.topology, system.mechanism(x), task.poses)
        data["task"] = data.get("task") or task_dict(str(system.topology), task.poses)
        topology = str(system.topology)
    return _ranked(args, data, topology, target)


def _ranked(args, data, topology, target) -> int:
    """Order a solutions file whose entries carry their criteria, print the table, and
    write it where asked."""
    from ..criteria import ORDERS, order
    from ..solutions_file import reordered
    try:
        ranked = order([sol["criteria"] for sol in data["solutions"]], args.by)
    except ValueError as err:
        raise UsageError(str(err)) from None
    data["solutions"] = reordered(data["solutions"], ranked)
    data.setdefault("search", {})["sort"] = args.by
    if target:
        write_json(target, data)
    print(f"{topology}: {len(ranked)} solution(s) ordered by {args.by} "
          f"({ORDERS[args.by][0]}, {'largest' if ORDERS[args.by][1] else 'smallest'} first)")
    # a mixed task's designs: their fastest joint rate and acceleration too
    extra = [(k, h) for k, h in (("fastest_rate", "fastest"), ("fastest_acceleration", "fastest acc"))
             if any(k in sol["criteria"] for sol in data["solutions"])]
    print(f"  {'new':>3} {'was':>4} {'max|s0|':>9} {'max a':>9} {'sum a':>9} {'travel':>8} "
          f"{'max step':>9} {'min sigma':>10} {'clearance':>10}"
          + "".join(f" {h:>11}" for _, h in extra))
    for n, i in enumerate(ranked, start=1):
        c = data["solutions"][n - 1]["criteria"]
        clear = "n/a" if c["clearance"] is None else f"{c['clearance']:.4g}"
        print(f"  {n:>3} {i + 1:>4} {c['largest_offset']:9.4g} {c['largest_link']:9.4g} "
              f"{c['total_link_length']:9.4g} {c['joint_travel']:8.4g} {c['largest_step']:9.4g} "
              f"{c['smallest_singular_value']:10.3e} {clear:>10}"
              + "".join(f" {c.get(k, float('nan')):11.4g}" for k, _ in extra))
    print(f"wrote {target}: solution numbers are the 'new' column" if target else
          f"{args.solutions} not rewritten: its numbers are the 'was' column (-o FILE or "
          "--in-place to write this order)")
    return 0


def cmd_report(args) -> int:
    from .linkage_results import cmd_report_loops, solutions_topology
    if solutions_topology(args.solutions):
        return cmd_report_loops(args)
    _writable(args.output)
    data, system, task, xs = _solutions_file(args.solutions, args.task)
    if not xs:
        raise UsageError(f"{args.solutions}: no solutions to report")
    _warn_unreached(data, system, task, xs)
    made = report_file(args.output, data, system, task, xs)
    print(f"wrote {args.output}: {len(xs)} design(s) of {system.topology}, "
          f"{len(made['ks'])} samples of the motion each, "
          f"{Path(args.output).stat().st_size / 1e6:.1f} MB (open it in a browser, offline)")
    return 0


def report_file(path, data, system, task, xs) -> dict:
    """The report of solutions file ``data`` (its solutions ``xs`` on ``task``)."""
    from ..report import write_report
    name = Path(task.file).name if task.file else "the built-in task"
    return write_report(path, system.topology, system.m, task.poses,
                        [(sol, system.mechanism(x)) for sol, x in zip(data["solutions"], xs)],
                        f"{system.topology}: {len(xs)} design(s) of {name}",
                        task.source, task.units)


def cmd_export(args) -> int:
    from ..export.bodies import ExportError
    from ..export.dh import dh_chains, dh_text
    from ..export.mjcf import mjcf_text
    from ..export.urdf import urdf_text
    from ..files import write_bytes
    from ..task import task_size
    from .linkage_results import cmd_export_loops, solutions_topology
    if solutions_topology(args.solutions):
        return cmd_export_loops(args)
    _writable(args.output)
    system, task, joints = _one_solution(args)
    tips = {ee: p[0] for ee, p in task.poses.items()}
    units = args.units or task.units
    notes = []
    bodies = dict(reach=task_size(task.poses), radius=args.link_radius, density=args.density,
                  units=units)
    try:
        if args.format == "dh":
            text = dh_text(dh_chains(system.topology, joints, tips), str(system.topology))
            what = "Denavit-Hartenberg tables (modified convention) of every path"
        elif args.format == "urdf":
            text, what = urdf_text(system.topology, joints, tips, **bodies), "URDF"
        else:
            text = mjcf_text(system.topology, joints, tips, contacts=args.contacts, notes=notes,
                             **bodies)
            what = "MJCF (MuJoCo): an actuator per joint, the task positions as keyframes"
    except ExportError as err:
        raise UsageError(f"--format {args.format}: {err}") from None
    write_bytes(args.output, text.encode())
    in_units = ("" if args.format == "dh" else
                f"; lengths in metres ({units} scaled)" if units else
                "; the task names no unit: its lengths written as metres (--units to say one)")
    print(f"wrote {args.output}: solution {args.solution} of {system.topology} as {what}; "
          f"joint values 0 are task position 1, tip frames E1.. are the task's{in_units}")
    for n in notes:
        warn(n)
    return 0
