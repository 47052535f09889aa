"""The commands on a solutions file of a topology with kinematic loops (issue 33): `check`
(each design verified from its own joints), `export` (URDF, and MJCF closed by welds),
`plot` and `rank`, all on the tree of bodies :mod:`treesynth_cas.loops.export` makes."""

from __future__ import annotations

from .common import UsageError
from .linkage import loop_text


def solutions_topology(path):
    """The topology text a solutions file names, if it holds loops; else None."""
    from ..files import FileError, read_json
    try:
        data = read_json(path, "solutions file")
    except FileError:
        return None             # (the command's own reading says what is wrong)
    text = data.get("topology") if isinstance(data, dict) else None
    return text if isinstance(text, str) and loop_text(text) else None


def _export_tips(graph, named, stands, welds, task) -> dict:
    """Pose 1 of every tip of a loop's export tree: the task's, and for a closing path's
    end a frame on its last joint's line (world-aligned)."""
    import numpy as np
    by_label = {j["label"]: j for j in named}
    closing_ends = {w[1].split(".")[0] for w in welds}
    tips = {}
    for ee, what in stands.items():
        if what in task.poses:
            tips[ee] = task.poses[what][0]
            continue
        lp = graph.loop(what.split(".")[0])
        other = [p for p in lp.paths if p[-1].name in closing_ends]
        sc = by_label[(other[0] if other else lp.paths[1])[-1].name]["screws"][-1]
        s = np.asarray(sc["s"], float)
        foot = np.cross(s, np.asarray(sc.get("s0", [0, 0, 0]), float)) / (s @ s)
        tips[ee] = np.array([1.0, 0, 0, 0, 0, *(foot / 2)])
    return tips


def _graph_solution(args) -> tuple:
    """(data, graph, task, export tree, named joints, tip names, welds, passive) of
    solution ``args.solution`` of a solutions file with loops."""
    from ..files import read_json
    from ..loops import parse_graph
    from ..loops.export import export_tree
    from ..task import TaskError, load_task
    data = read_json(args.solutions, "solutions file")
    sols = data.get("solutions") or []
    if not 1 <= args.solution <= len(sols):
        raise UsageError(f"--solution {args.solution}: {args.solutions} has solutions 1 to "
                         f"{len(sols)}")
    try:
        task = load_task(getattr(args, "task", None) or args.solutions, data["topology"])
    except TaskError as err:
        raise UsageError(str(err)) from None
    graph = parse_graph(data["topology"])
    t, named, stands, welds, passive = export_tree(graph, data.get("loops") or [],
                                                   sols[args.solution - 1]["joints"])
    return data, graph, task, t, named, stands, welds, passive


def _graph_poses(graph, task, t, named, stands, welds) -> dict:
    """Every tip's poses at the task positions, in the export tree's names: the task's,
    and a closing path's end moved by its own path."""
    from .. import dualquat as dq
    from ..loops.synthesis import path_motion
    tips = _export_tips(graph, named, stands, welds, task)
    by = {j["name"]: j for j in named}
    poses = {}
    for ee in t.end_effectors:
        if stands[ee.name] in task.poses:
            poses[ee.name] = task.poses[stands[ee.name]]
        else:
            M = path_motion([by[j.name] for j in ee.joints], task.m)
            poses[ee.name] = [dq.dqmul(Mk, tips[ee.name]) for Mk in M]
    return poses


def graph_criteria(args) -> tuple:
    """(solutions file data with each entry's criteria, topology text) of a file with
    loops: the criteria of each design's bodies as the export builds them (the closing
    paths among them: their links' clearance counts)."""
    from types import SimpleNamespace

    from ..criteria import criteria
    from ..files import read_json
    data = read_json(args.solutions, "solutions file")
    for n in range(1, len(data.get("solutions") or []) + 1):
        _, graph, task, t, named, stands, welds, _ = _graph_solution(
            SimpleNamespace(solutions=args.solutions, solution=n, task=args.task))
        data["solutions"][n - 1]["criteria"] = criteria(
            t, named, _graph_poses(graph, task, t, named, stands, welds))
    return data, data["topology"]


def cmd_plot_loops(args) -> int:
    """`treesynth plot` of a solution with loops: its export tree drawn (each loop's closing
    path a chain of its own, its end labelled ``L1.closing``), the task frames at the
    task's end-effectors."""
    from ..draw import PlotError
    from ..plot import animate_mechanism, plot_mechanism
    from .common import _writable
    _writable(args.output)
    if args.animate:
        _writable(args.animate)
    data, graph, task, t, named, stands, welds, _ = _graph_solution(args)
    poses = _graph_poses(graph, task, t, named, stands, welds)
    targets = {ee.name for ee in t.end_effectors if stands[ee.name] in task.poses}
    title = f"{data['topology']}, solution {args.solution}"
    try:
        plot_mechanism(t, named, poses, args.output, title, args.positions, None, stands,
                       targets)
        frames = animate_mechanism(t, named, poses, args.animate,
                                   frames_per_step=args.frames_per_step, title=title) \
            if args.animate else 0
    except PlotError as err:
        raise UsageError(str(err)) from None
    print(f"wrote {args.output}" + (f" and {args.animate} ({frames} frames)" if args.animate
                                    else "") + f": solution {args.solution} of {data['topology']}")
    return 0


def cmd_export_loops(args) -> int:
    """`treesynth export` of a solution with loops: the tree with each loop's main path and
    its closing path as a chain of its own; MJCF welds the two ends, URDF says it cannot."""
    from ..export.bodies import ExportError
    from ..export.mjcf import mjcf_text
    from ..export.urdf import urdf_text
    from ..files import read_json, write_bytes
    from ..task import task_size
    from .common import _writable
    _writable(args.output)
    if args.format == "dh":
        raise UsageError(f"--format dh: {read_json(args.solutions, 'solutions file')['topology']} "
                         "has loops; Denavit-Hartenberg tables describe serial paths (export "
                         "urdf or mjcf)")
    data, graph, task, t, named, stands, welds, passive = _graph_solution(args)
    tips = _export_tips(graph, named, stands, welds, task)
    units = args.units or task.units
    bodies = dict(reach=task_size(task.poses), radius=args.link_radius, density=args.density,
                  units=units)
    notes = []
    try:
        if args.format == "urdf":
            text = urdf_text(t, named, tips, **bodies)
            loops = ", ".join(f"{a} and {b}" for a, b in welds)
            text = text.replace("<robot ", f"<!-- {data['topology']} has kinematic loops, which "
                                "URDF cannot close: each loop's second path is written as a chain "
                                "of its own ending at its own link; a simulator must weld the "
                                f"links of {loops} (the MJCF export does) -->\n<robot ", 1)
            what = "URDF (its loops open: see the comment)"
        else:
            text = mjcf_text(t, named, tips, contacts=args.contacts, notes=notes, welds=welds,
                             passive=passive, **bodies)
            what = ("MJCF (MuJoCo): each loop closed by a weld, its closing path passive; the "
                    "task positions as keyframes")
    except ExportError as err:
        raise UsageError(f"--format {args.format}: {err}") from None
    # the tree's tips are numbered anew (E1.., the closing ends among them): each named in
    # the file by what it stands for, the task's end-effector or L1.closing
    import re
    text = re.sub(r'"(E\d+)"', lambda mt: f'"{stands.get(mt.group(1), mt.group(1))}"', text)
    notes = [re.sub(r"\b(E\d+)\b", lambda mt: stands.get(mt.group(1), mt.group(1)), n)
             for n in notes]
    write_bytes(args.output, text.encode())
    print(f"wrote {args.output}: solution {args.solution} of {data['topology']} as {what}")
    for n in notes:
        from ..files import warn
        warn(n)
    return 0


def cmd_check_loops(args) -> int:
    """`treesynth check` of a solutions file with loops: each written mechanism reaches the
    task through its loops' main paths, and every loop closes by both of its paths."""
    from ..files import read_json
    from ..loops import parse_graph
    from ..loops.synthesis import CLOSURE, verify_graph
    from ..task import TaskError, load_task, task_scale
    try:
        task = load_task(args.task, args.topology)
    except TaskError as err:
        raise UsageError(str(err)) from None
    data = read_json(args.solutions, "solutions file")
    if data.get("topology") != task.topology:
        raise UsageError(f"{args.solutions}: its solutions are for {data.get('topology')}, not "
                         f"{task.topology}")
    graph = parse_graph(task.topology)
    tol = CLOSURE * max(1.0, task_scale(task.poses))
    sols = data.get("solutions") or []
    failed = 0
    for n, sol in enumerate(sols, start=1):
        try:
            v = verify_graph(graph, data.get("loops") or [], sol["joints"], task.poses)
        except (KeyError, TypeError, ValueError) as err:
            raise UsageError(f"{args.solutions}: solution {n}: not a mechanism of "
                             f"{task.topology} ({err})") from None
        ok = v["poses"] <= tol and all(c <= tol for c in v["closure"].values())
        failed += not ok
        loops = ", ".join(f"{k} closed to {c:.1e}" for k, c in v["closure"].items())
        print(f"solution {n}: {'verified' if ok else 'NOT verified'}: largest pose error "
              f"{v['poses']:.2e}; {loops}")
    print(f"{len(sols) - failed} of {len(sols)} solution(s) verified (pose error and every "
          f"loop's closure <= {tol:.0e})")
    return 0 if failed == 0 else 1


def cmd_report_loops(args) -> int:
    """`treesynth report` of a file with loops: every design as the export builds its
    bodies (each loop's closing path a path of its own, moving with the design), the task
    frames at the task's end-effectors, the criteria of those bodies."""
    from pathlib import Path
    from types import SimpleNamespace

    from ..criteria import criteria
    from ..files import read_json
    from ..report import write_report
    from .common import _writable
    _writable(args.output)
    data = read_json(args.solutions, "solutions file")
    if not data.get("solutions"):
        raise UsageError(f"{args.solutions}: no solutions to report")
    entries, t, stands, task = [], None, None, None
    for n, sol in enumerate(data["solutions"], start=1):
        _, graph, task, t, named, stands, welds, _ = _graph_solution(
            SimpleNamespace(solutions=args.solutions, solution=n, task=args.task))
        poses = _graph_poses(graph, task, t, named, stands, welds)
        sol["criteria"] = criteria(t, named, poses)
        entries.append((sol, named, poses))
    shown = {ee: what for ee, what in stands.items()}
    task_poses = {ee: task.poses[what] for ee, what in stands.items() if what in task.poses}
    name = Path(task.file).name if task.file else "the task"
    made = write_report(args.output, t, task.m, task_poses, entries,
                        f"{data['topology']}: {len(entries)} design(s) of {name}",
                        task.source, task.units, shown, data["topology"])
    print(f"wrote {args.output}: {len(entries)} design(s) of {data['topology']}, "
          f"{len(made['ks'])} samples of the motion each, "
          f"{Path(args.output).stat().st_size / 1e6:.1f} MB (open it in a browser, offline)")
    return 0
