"""The ``treesynth`` command: a thin layer over the pipeline's Python API.

Every expected failure (a bad topology, a bad task file, a wrong option, an
output that cannot be written) becomes one message on stderr and exit status 2,
never a traceback.  SIGINT and SIGTERM stop a command cleanly: ``solve`` keeps and
writes what it found, and the exit status is 128 + the signal.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
import warnings
from pathlib import Path

from . import interrupt
from . import topology as topo
from .files import FileError, TreesynthWarning, check_writable, write_json
from .parse import TopologyError

EXAMPLE_TOPOLOGY = "3R-(4R,4R,5R,5R,5R)"


class UsageError(Exception):
    """A user error the CLI reports in one line."""


def _describe_topology(t: topo.Topology) -> str:
    lines = [f"topology  {t}   ({len(t.joints)} joints, {len(t.edges)} edges, "
             f"{len(t.vertices)} vertices, {t.b} end-effectors; root {t.root})", "", "edges"]
    for e in t.edges:
        lines.append(f"  {e.name:<4} {e.tail} -> {e.head:<4} {e.chain:<8} "
                     + " ".join(j.name for j in e.joints))
    lines += ["", "end-effectors (joints on the path from the root)"]
    for ee in t.end_effectors:
        origin = f"  [{ee.origin}]" if ee.origin else ""
        lines.append(f"  {ee.name:<4} {ee.vertex:<4} " + " ".join(j.name for j in ee.joints) + origin)
    lines += ["", "reduced path matrix [T] (Eqs. 36-37): edge i on the path root -> vertex j",
              t.path_matrix().format(), "",
              "reduced incidence matrix [B] (Eqs. 38-39): vertex i is an end of edge j",
              t.incidence_matrix().format()]
    return "\n".join(lines)


def cmd_parse(args) -> int:
    t = topo.parse(args.topology)
    rerooting = _rerooted(t, args.root) if args.root else None
    if args.json:
        out = (rerooting.topology if rerooting else t).to_dict()
        if rerooting:
            out["rerooted_from"] = {
                "topology": str(t), "root": rerooting.root_end_effector,
                "end_effectors": rerooting.end_effector_origin,
                "joints": {k: {"joint": v[0], "reversed": v[1]}
                           for k, v in rerooting.joint_origin.items()},
                "poses": f"P*_i = P_{rerooting.root_end_effector}^-1 P_i (Eq. 1)"}
        print(json.dumps(out, indent=2))
        return 0
    if rerooting:
        r = rerooting
        print(f"{t} re-rooted at {r.root_end_effector}: task poses become "
              f"P*_i = P_{r.root_end_effector}^-1 P_i (Eq. 1); the old base is "
              f"an end-effector with poses P_{r.root_end_effector}^-1\n")
        print(_describe_topology(r.topology))
        print("\njoints (original joint, '-' where the chain is walked backwards)")
        print("  " + "  ".join(f"{k}={v[0]}{'-' if v[1] else ''}"
                               for k, v in r.joint_origin.items()))
    else:
        print(_describe_topology(t))
    return 0


def _rerooted(t, root):
    try:
        return t.reroot(root)
    except KeyError as err:
        raise UsageError(f"--root {root}: {err.args[0]}") from None
    except ValueError as err:
        raise UsageError(f"--root {root}: {err}") from None


def cmd_draw(args) -> int:
    from .draw import PlotError, draw_tree, picture_format
    t = topo.parse(args.topology)
    if args.root:
        t = _rerooted(t, args.root).topology
    try:
        picture_format(args.output)
        _writable(args.output)
        draw_tree(t, args.output)
    except PlotError as err:
        raise UsageError(str(err)) from None
    print(f"wrote {args.output}: the rooted tree of {t} ({len(t.vertices)} vertices, "
          f"{len(t.edges)} edges, {t.b} end-effectors)")
    return 0


def _row(label: str, chain: str, c, extra: str = "") -> str:
    from .counts import fmt
    return (f"  {label:<9}{chain:<22}{c.nj:>4}{c.ns:>6}{c.d:>4}{c.dR:>4}{c.dT:>4}{c.nRs:>5}{c.nRj:>5}"
            f"  {fmt(c.m):>7}{fmt(c.mR):>8}{fmt(c.mT):>8}  {c.L:<6}{extra}")


def _describe_analysis(a) -> str:
    from .counts import fmt
    verdict = "solvable" if a.solvable else "not solvable"
    lines = [f"{a.topology}: {verdict}, m = {fmt(a.counts.m)} (Definition 8.3)", "",
             "counts (Table 2 columns, by exact ranks of the design-equation map; per-edge sums: "
             "Eqs. 40-43)",
             f"  {'':<9}{'chain':<22}{'nj':>4}{'ns':>6}{'d':>4}{'dR':>4}{'dT':>4}{'nRs':>5}{'nRj':>5}"
             f"  {'m':>7}{'mR':>8}{'mT':>8}  {'L':<6}Eqs. 22, 25, 26",
             _row("tree", str(a.topology), a.counts),
             _row("by edges", "", a.per_edge)]
    for e in a.edges:
        cond = f"r={e.redundancy} " + ("finite" if e.finite else
                                      "NOT finite" + (f" -> {e.substitute}" if e.substitute else ""))
        lines.append(_row(e.name, e.chain, e.counts, cond))
    lines += ["", "separately solvable subgraphs, every rooting (Table 3; m_i in Q+, Eq. 46)",
              f"  {'root':<6}{'end-effectors':<22}{'topology':<24}{'b':>3}{'nj':>4}{'r':>3}"
              f"{'m':>8}{'mR':>8}{'mT':>8}{'nf = nx':>9}"]
    full = [("base", ", ".join(ee.name for ee in a.topology.end_effectors), str(a.topology),
             a.topology.b, a.counts)]
    full += [(s.root, ", ".join(s.end_effectors), s.topology, s.b, s.counts)
             for s in a.separately_solvable]
    for root, ees, text, b, c in full:
        lines.append(f"  {root:<6}{ees:<22}{text:<24}{b:>3}{c.nj:>4}{c.r:>3}{fmt(c.m):>8}"
                     f"{fmt(c.mR):>8}{fmt(c.mT):>8}{fmt(c.nx()):>9}")
    if a.scenario:
        what = {1: "every position may carry an arbitrary rotation",
                2: f"only {fmt(a.positions_with_rotation)} position(s) may carry arbitrary "
                   "rotations; the others give translations",
                3: f"only {fmt(a.positions_with_rotation)} position(s) may carry rotations and "
                   "the translations are not finitely solvable"}[a.scenario]
        lines += ["", f"task scenario (Section 6.4): {a.scenario}: {what}"]
    if a.messages:
        lines += [""] + [f"note: {m}" for m in a.messages]
    return "\n".join(lines)


def cmd_analyze(args) -> int:
    from .counts import analyze
    try:
        a = analyze(topo.parse(args.topology))
    except ValueError as err:
        if isinstance(err, TopologyError):
            raise
        raise UsageError(str(err)) from None
    print(json.dumps(a.to_dict(), indent=2) if args.json else _describe_analysis(a))
    return 0


def _compile(topology: str, m):
    from .equations import compile as compile_system
    try:
        return compile_system(topo.parse(topology), m)
    except ValueError as err:
        raise UsageError(str(err)) from None


def _writable(path):
    try:
        return check_writable(path)
    except FileError as err:
        raise UsageError(str(err)) from None


def cmd_task(args) -> int:
    import numpy as np
    from . import task as tasks
    out = Path(args.output)
    mech = out.with_name(out.stem + ".mechanism.json")
    _writable(args.output), _writable(mech)      # the text as given: "out/" names a folder
    system = _compile(args.topology, args.m)
    x, poses = tasks.feasible_task(system, seed=args.seed, scale=args.scale)
    write_json(out, tasks.task_dict(
        str(system.topology), poses,
        source=f"treesynth task --seed {args.seed} --scale {args.scale}: poses of a random "
               f"mechanism, written beside it as {out.stem}.mechanism.json"))
    r, J = system.jacobian(x, system.task_vector(poses))
    J = np.asarray(J.full())
    cond = float(np.linalg.cond(J)) if system.square else None
    write_json(mech, tasks.solutions_dict(str(system.topology), system.m, [{
        "residual": float(np.abs(np.asarray(r)).max()), "jacobian_condition": cond,
        "joints": system.mechanism(x)}]))
    print(f"wrote {out} ({system.topology}, {system.m} positions, end-effectors "
          f"{', '.join(system.layout.end_effectors)}) and its mechanism {mech}")
    return 0


def cmd_compile(args) -> int:
    import shlex
    from .codegen import DEFAULT_CFLAGS, BuildError, generate
    try:
        cflags = shlex.split(args.cflags) if args.cflags is not None else list(DEFAULT_CFLAGS)
    except ValueError as err:
        raise UsageError(f"--cflags {args.cflags!r}: {err}") from None
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{args.output}: is a file; -o names the directory to write")
    system = _compile(args.topology, args.m)
    try:
        b = generate(system, out, cflags=cflags, force=args.force)
    except BuildError as err:
        raise UsageError(str(err)) from None
    man = b.manifest
    J = man["functions"]["jacobian"]["outputs"][1]
    state = "up to date (content hash matches), nothing rebuilt" if b.skipped else (
        f"generated in {man['seconds']['generate']:.2f} s, compiled in "
        f"{man['seconds']['compile']:.2f} s")
    print(f"{man['name']}: {man['topology']}, m = {man['m']}, x {len(man['x_names'])}, "
          f"r {len(man['r_names'])}, J {J['rows']}x{J['cols']} ({J['nnz']} nonzeros)\n"
          f"  {b.directory}/{man['files']['c']} ({man['c_bytes'] / 1e3:.0f} kB), .h, .so, .casadi, "
          f"manifest.json: {state}\n  {' '.join(man['compiler']['command'])}")
    return 0


def _load_task(path, topology=None):
    from .task import TaskError, load_task
    try:
        return load_task(path, topology)
    except TaskError as err:
        raise UsageError(str(err)) from None


def _system_for(task, topology_text, method="auto"):
    """The design system for a task's number of positions, with a warning when that
    is not the topology's m (least squares, approximate results).  Loaded from the
    cache when it holds the compiled system (Ipopt needs the CasADi graph itself)."""
    system = None
    if method != "ipopt":
        from .codegen import cached
        system = cached(topology_text, task.m)
    if system is None:
        system = _compile(topology_text, task.m)
    if not system.square:
        from .counts import fmt, tree_counts
        m = tree_counts(topo.parse(topology_text)).m
        why = (f"the topology takes m = {fmt(m)} positions (Eq. 42)" if m != task.m
               else f"its design equations are {system.shape[0]} x {system.shape[1]}")
        print(f"warning: the task has {task.m} positions and {why}: solving in the "
              "least-squares sense; the results are approximate", file=sys.stderr)
    return system


def _fmt_vec(v, width=7, prec=3):
    return "(" + ", ".join(f"{float(c):{width}.{prec}f}" for c in v) + ")"


def _describe_solutions(out) -> str:
    s = out.system
    rate = 100.0 * out.converged / max(out.starts, 1)
    lines = [f"{s.topology}, {s.m} positions: {len(out)} distinct solution(s) from {out.starts} "
             f"starts ({out.converged} converged, {rate:.0f} %), {out.seconds:.2f} s "
             f"({out.cpu_seconds:.2f} CPU-s), method {out.method}"
             + ("" if out.stopped == "starts" else f"; stopped: {out.stopped}"),
             {"compact": "ordered by the largest link offset max |s0|, the most compact mechanism "
                         "first", "travel": "ordered by the joint travel, the least first",
              "singularity": "ordered by the smallest singular value along the motion, the "
                             "farthest from a singularity first",
              "clearance": "ordered by the clearance between links along the motion, the "
                           "largest first"}[getattr(out, "sort", "compact")]
             + ("; APPROXIMATE (least squares)" if out.approximate else "")]
    for n, sol in enumerate(out.solutions, start=1):
        cond = (f"{sol.jacobian_condition:.1e}" if sol.jacobian_condition is not None else "n/a")
        lines += ["", f"solution {n}: reached from {sol.hits} start(s); largest residual "
                      f"{sol.residual:.1e}; Jacobian condition {cond}"]
        head = "".join(f"{'d' + str(k):>9}" for k in range(2, s.m + 1))
        lines.append(f"  {'':<7}{'s':<26}{'s0':<29}{head}   (R, H: dtheta_k in rad; P: d_k)")
        for joint in s.mechanism(sol.x):
            for i, sc in enumerate(joint["screws"]):
                label = joint["name"] + (f".{sc['kind']}{i + 1}" if len(joint["screws"]) > 1 else "")
                vals = "".join(f"{v:9.3f}" for v in sc["values"])
                extra = f"  pitch {sc['pitch']:.4f}" if "pitch" in sc else ""
                lines.append(f"  {label:<7}{_fmt_vec(sc['s'], 6)}  {_fmt_vec(sc['s0'], 8)}{vals}{extra}")
    return "\n".join(lines)


class _Progress:
    """A one-line progress bar on a terminal: starts done, converged, distinct, rate."""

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
                          f"{rate:.0f}/s ")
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
    """Writes what a run knows whenever it finds a new solution: a process killed
    outright (SIGKILL, power) leaves the file as of its last find."""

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


def cmd_solve(args) -> int:
    from .task import builtin_task
    if args.topology and not args.task:
        if args.topology.endswith(".json"):
            args.topology, args.task = None, args.topology
        else:
            raise UsageError("give TOPOLOGY and TASK.json, or a task file alone, or nothing "
                             "(the paper's Table 5 task)")
    if args.output is not None:
        _writable(args.output)          # before the run, not after minutes of it
    if args.task:
        task = _load_task(args.task, args.topology)
    else:
        task = builtin_task()
    system = _system_for(task, task.topology, args.method)
    # from here on a signal stops the run, and the results are written and shown whatever
    # arrives meanwhile: the run takes its signals itself, a later one is only noted
    with interrupt.deferred(swallow=True) as late:
        status, out, wrote = _solve_and_write(args, system, task)
    if out.stopped == "interrupted" or late.signum:
        signum = out.signal or late.signum or signal.SIGINT
        print(f"stopped by {signal.Signals(signum).name}: the solutions found so far are above"
              + (f" and in {wrote}" if wrote else ""), file=sys.stderr)
        return 128 + signum
    if out.stopped == "workers died":
        print("stopped: worker processes kept dying; the solutions found so far are above"
              + (f" and in {wrote}" if wrote else ""), file=sys.stderr)
        return 1
    return status


def _solve_and_write(args, system, task):
    from .multistart import solve
    progress = _Progress(args.starts, sys.stderr) if sys.stderr.isatty() else None
    out = solve(system, task, starts=args.starts, time_limit=args.time_limit,
                until_distinct=args.until_distinct, jobs=args.jobs, seed=args.seed,
                method=args.method, progress=progress,
                checkpoint=_Checkpoint(args.output) if args.output else None)
    if progress:
        progress.close()
    status, wrote = 0, None
    data = out.to_dict()
    # the criteria cost more than a small solve (benchmarks/results/criteria.json): on request
    if args.criteria or args.sort != "compact":
        from .criteria import criteria, order
        for sol in data["solutions"]:
            sol["criteria"] = criteria(system.topology, sol["joints"], task.poses)
    out.sort = args.sort
    if args.sort != "compact":
        ranked = order([sol["criteria"] for sol in data["solutions"]], args.sort)
        data["solutions"] = [data["solutions"][i] for i in ranked]
        out.solutions = [out.solutions[i] for i in ranked]
    data["search"]["sort"] = args.sort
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
    try:
        print(_describe_solutions(out))
        if wrote:
            print(f"\nwrote {len(out)} solution(s) to {wrote}")
        sys.stdout.flush()
    except BrokenPipeError:     # the reader went away (Ctrl-C kills `| less` too): go on
        _stdout_to_null()
    return status, out, wrote


def cmd_check(args) -> int:
    from .multistart import verify
    from .task import TaskError, load_solutions
    task = _load_task(args.task, args.topology)
    system = _compile(args.topology, task.m)
    try:
        xs = load_solutions(args.solutions, system)
    except TaskError as err:
        raise UsageError(str(err)) from None
    failed = 0
    for n, x in enumerate(xs, start=1):
        v = verify(system, task.poses, x)
        failed += not v["verified"]
        cond = v["jacobian_condition"]
        print(f"solution {n}: {'verified' if v['verified'] else 'NOT verified'}: largest residual "
              f"{v['residual']:.2e}, joint constraints {v['constraints']:.2e}, Jacobian condition "
              + (f"{cond:.2e}" if cond is not None else "n/a (not square)"))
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
    from .files import read_json
    from .task import SOLUTIONS_FORMAT, TaskError, load_solutions, load_task
    data = read_json(path, "solutions file")
    if data.get("format") != SOLUTIONS_FORMAT or not isinstance(data.get("topology"), str):
        raise UsageError(f"{path}: not a solutions file (format {SOLUTIONS_FORMAT!r} with a "
                         "topology)")
    try:
        task = load_task(task_path or path, data["topology"])
    except TaskError as err:
        raise UsageError(f"{err}; give the task with --task") from None
    system = _compile(task.topology, task.m)
    try:
        xs = load_solutions(path, system)
    except TaskError as err:
        raise UsageError(str(err)) from None
    return data, system, task, xs


def _one_solution(args):
    """(system, task, joints) of solution ``args.solution`` of ``args.solutions``."""
    _, system, task, xs = _solutions_file(args.solutions, args.task)
    if not 1 <= args.solution <= len(xs):
        raise UsageError(f"--solution {args.solution}: {args.solutions} has solutions 1 to "
                         f"{len(xs)}")
    return system, task, system.mechanism(xs[args.solution - 1])


def cmd_plot(args) -> int:
    from .draw import PlotError, picture_format
    from .plot import animate_mechanism, plot_mechanism
    try:
        picture_format(args.output)
        if args.animate and not args.animate.lower().endswith(".gif"):
            raise PlotError(f"{args.animate}: the motion is written as .gif")
    except PlotError as err:
        raise UsageError(str(err)) from None
    _writable(args.output)
    if args.animate:
        _writable(args.animate)
    system, task, joints = _one_solution(args)
    title = f"{system.topology}, solution {args.solution}"
    try:
        plot_mechanism(system.topology, joints, task.poses, args.output, title)
        frames = animate_mechanism(system.topology, joints, task.poses, args.animate,
                                   title=title) if args.animate else 0
    except PlotError as err:
        raise UsageError(str(err)) from None
    print(f"wrote {args.output}: {title} at its {system.m} task positions"
          + (f"; {args.animate}: the motion, {frames} frames" if args.animate else ""))
    return 0


def cmd_rank(args) -> int:
    from .criteria import ORDERS, criteria, order
    from .task import task_dict
    _writable(args.output or args.solutions)
    data, system, task, xs = _solutions_file(args.solutions, args.task)
    for sol, x in zip(data["solutions"], xs):
        sol["criteria"] = criteria(system.topology, system.mechanism(x), task.poses)
    ranked = order([sol["criteria"] for sol in data["solutions"]], args.by)
    data["solutions"] = [data["solutions"][i] for i in ranked]
    data.setdefault("search", {})["sort"] = args.by
    data["task"] = data.get("task") or task_dict(str(system.topology), task.poses)
    write_json(args.output or args.solutions, data)
    print(f"{system.topology}: {len(ranked)} solution(s) ordered by {args.by} "
          f"({ORDERS[args.by][0]}, {'largest' if ORDERS[args.by][1] else 'smallest'} first)")
    print(f"  {'new':>3} {'was':>4} {'max|s0|':>9} {'max a':>9} {'sum a':>9} {'travel':>8} "
          f"{'min sigma':>10} {'clearance':>10}")
    for n, i in enumerate(ranked, start=1):
        c = data["solutions"][n - 1]["criteria"]
        clear = "n/a" if c["clearance"] is None else f"{c['clearance']:.4g}"
        print(f"  {n:>3} {i + 1:>4} {c['largest_offset']:9.4g} {c['largest_link']:9.4g} "
              f"{c['total_link_length']:9.4g} {c['joint_travel']:8.4g} "
              f"{c['smallest_singular_value']:10.3e} {clear:>10}")
    print(f"wrote {args.output or args.solutions}")
    return 0


def cmd_export(args) -> int:
    from .export.bodies import ExportError
    from .export.dh import dh_chains, dh_text
    from .export.mjcf import mjcf_text
    from .export.urdf import urdf_text
    from .files import write_bytes
    _writable(args.output)
    system, task, joints = _one_solution(args)
    tips = {ee: p[0] for ee, p in task.poses.items()}
    try:
        if args.format == "dh":
            text = dh_text(dh_chains(system.topology, joints, tips), str(system.topology))
            what = "Denavit-Hartenberg tables (modified convention) of every path"
        elif args.format == "urdf":
            text, what = urdf_text(system.topology, joints, tips), "URDF"
        else:
            text, what = mjcf_text(system.topology, joints, tips), "MJCF (MuJoCo)"
    except ExportError as err:
        raise UsageError(f"--format {args.format}: {err}") from None
    write_bytes(args.output, text.encode())
    print(f"wrote {args.output}: solution {args.solution} of {system.topology} as {what}; "
          "joint values 0 are task position 1, tip frames E1.. are the task's")
    return 0


def _whole(lo: int, hi: int, what: str):
    """An argparse type: a whole number from lo to hi, said in the message."""
    def parse(text: str) -> int:
        t = text.strip()
        if len(t.lstrip("+-")) > 20:
            raise argparse.ArgumentTypeError(f"{what} from {lo} to {hi}, not a number of "
                                             f"{len(t)} characters")
        try:
            v = int(t)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{what} from {lo} to {hi}, not {v}")
        return v
    return parse


def _positive(hi: float, what: str):
    """An argparse type: a finite number > 0 and at most hi."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not (math.isfinite(v) and 0 < v <= hi):
            raise argparse.ArgumentTypeError(f"{what} above 0 and at most {hi:g}, not {text!r}")
        return v
    return parse


def _nonempty(what: str):
    def parse(text: str) -> str:
        if not text.strip():
            raise argparse.ArgumentTypeError(f"{what} is empty")
        return text
    return parse


class _Parser(argparse.ArgumentParser):
    """argparse with its errors in one line (the usage is one --help away)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__
    from .parse import MAX_JOINTS
    from .task import MAX_POSITIONS
    p = _Parser(
        prog="treesynth",
        description="Kinematic synthesis of tree-topology articulated systems "
                    "(Simo-Serra & Perez-Gracia), compiled to CasADi.",
        epilog="Exit status: 0 done; 1 a check failed or the output had to go elsewhere; 2 bad "
               "input (one message says what and where); 128 + N stopped by signal N (what was "
               "found is kept). Put -- before a topology that starts with '-'. "
               f"Bounds: {MAX_JOINTS} joints, {MAX_POSITIONS} positions.")
    p.add_argument("--version", action="version", version=f"treesynth_cas {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sp = sub.add_parser("parse", help="parse a topology and show its rooted tree and matrices")
    sp.add_argument("topology", nargs="?", default=EXAMPLE_TOPOLOGY,
                    help=f"topology text, e.g. 'RR-(RR,R,R)' (default: the paper's hand "
                         f"{EXAMPLE_TOPOLOGY})")
    sp.add_argument("--root", metavar="EJ", type=_nonempty("--root"),
                    help="re-root the tree at end-effector EJ (Eq. 1)")
    sp.add_argument("--json", action="store_true", help="print a JSON object instead of text")
    sp.set_defaults(func=cmd_parse)

    sd = sub.add_parser("draw", help="draw the contracted rooted tree (Fig. 4) as .png, .svg "
                                     "or .pdf (needs the [plot] extra)")
    sd.add_argument("topology")
    sd.add_argument("--root", metavar="EJ", type=_nonempty("--root"),
                    help="re-rooted at end-effector EJ (Eq. 1)")
    sd.add_argument("-o", "--output", type=_nonempty("the output name"), required=True,
                    help="picture to write: .png, .svg or .pdf")
    sd.set_defaults(func=cmd_draw)

    sa = sub.add_parser("analyze", help="counts, edge conditions and solvability (Sections 4-8)")
    sa.add_argument("topology", nargs="?", default=EXAMPLE_TOPOLOGY,
                    help=f"topology text (default: {EXAMPLE_TOPOLOGY})")
    sa.add_argument("--json", action="store_true", help="print a JSON object instead of text")
    sa.set_defaults(func=cmd_analyze)

    positions = _whole(2, MAX_POSITIONS, "positions")
    seed = _whole(0, 2 ** 63 - 1, "a seed")
    output = _nonempty("the output name")

    st = sub.add_parser("task", help="a random feasible task: a random mechanism's poses")
    st.add_argument("topology")
    st.add_argument("-m", type=positions, help="positions (default: the derived m)")
    st.add_argument("--seed", type=seed, default=0)
    st.add_argument("--scale", type=_positive(1e4, "a scale"), default=1.0,
                    help="size of the box the joint axes and poses are drawn in (default 1)")
    st.add_argument("-o", "--output", type=output, required=True, help="task file to write")
    st.set_defaults(func=cmd_task)

    sc = sub.add_parser("compile", help="generate and build C for the design equations")
    sc.add_argument("topology")
    sc.add_argument("-m", type=positions, help="positions (default: the derived m)")
    sc.add_argument("-o", "--output", type=output, required=True, help="directory to write")
    sc.add_argument("--cflags", help="compiler flags (default: -O1, the fastest code by measurement)")
    sc.add_argument("--force", action="store_true", help="regenerate even if up to date")
    sc.set_defaults(func=cmd_compile)

    so = sub.add_parser("solve", help="find every mechanism that reaches a task exactly "
                                      "(default: the paper's Table 5 task)")
    so.add_argument("topology", nargs="?", help="topology (default: the task file's)")
    so.add_argument("task", nargs="?", help="task file (default: the paper's Table 5 task)")
    so.add_argument("--starts", type=_whole(1, 10 ** 9, "starts"), default=256,
                    help="random starts (default 256)")
    so.add_argument("--time-limit", type=_positive(1e7, "a time limit"), metavar="S",
                    help="stop after S seconds (also inside a start)")
    so.add_argument("--until-distinct", type=_whole(1, 10 ** 6, "a number of solutions"),
                    metavar="K", help="stop once K distinct solutions are known")
    so.add_argument("--jobs", type=_whole(1, 256, "processes"),
                    help="processes (default: every core; 1 runs in this process)")
    so.add_argument("--seed", type=seed, default=0)
    so.add_argument("--method", choices=["auto", "oriented", "lm", "ipopt", "continuation", "staged"],
                    default="auto",
                    help="local method (default auto: oriented -- LM on the rotations first, then "
                         "on everything -- up to 400 unknowns, staged -- position by position "
                         "through underdetermined systems -- above; each measured best there)")
    so.add_argument("--sort", choices=["compact", "travel", "singularity", "clearance"],
                    default="compact", help="order of the solutions (default compact: the "
                    "smallest max |s0| first); another order also writes --criteria")
    so.add_argument("--criteria", action="store_true",
                    help="write every solution's criteria (link lengths, joint travel, smallest "
                         "singular value and clearance along the motion) into the file")
    so.add_argument("-o", "--output", type=output,
                    help="solutions file to write (written whole or not at all; checked before "
                         "the run, rewritten as solutions are found)")
    so.set_defaults(func=cmd_solve)

    se = sub.add_parser("export", help="a solution as URDF, MJCF or Denavit-Hartenberg tables")
    se.add_argument("solutions", help="solutions file (it carries its task; else --task)")
    se.add_argument("--solution", type=_whole(1, 10 ** 6, "a solution number"), default=1,
                    help="which solution, 1 = the first listed (default)")
    se.add_argument("--task", help="the task file (default: the one the solutions file carries)")
    se.add_argument("--format", choices=["urdf", "mjcf", "dh"], required=True,
                    help="urdf (ROS), mjcf (MuJoCo): one body per rigid body, joints named as in "
                         "the topology; dh: modified (Craig) convention, per path, with base "
                         "and tip transforms")
    se.add_argument("-o", "--output", type=_nonempty("the output name"), required=True)
    se.set_defaults(func=cmd_export)

    sl = sub.add_parser("plot", help="a solution in 3D at every task position, and its motion "
                                     "(needs the [plot] extra)")
    sl.add_argument("solutions", help="solutions file (it carries its task; else --task)")
    sl.add_argument("--solution", type=_whole(1, 10 ** 6, "a solution number"), default=1,
                    help="which solution, 1 = the first listed (default)")
    sl.add_argument("--task", help="the task file (default: the one the solutions file carries)")
    sl.add_argument("-o", "--output", type=_nonempty("the output name"), required=True,
                    help="picture to write: .png, .svg or .pdf")
    sl.add_argument("--animate", metavar="GIF", type=_nonempty("the motion's name"),
                    help="also the motion from position 1 through m, as a GIF")
    sl.set_defaults(func=cmd_plot)

    sr = sub.add_parser("rank", help="order a solutions file by a criterion and print them all")
    sr.add_argument("solutions", help="solutions file (it carries its task; else --task)")
    sr.add_argument("--by", choices=["compact", "travel", "singularity", "clearance"],
                    required=True)
    sr.add_argument("--task", help="the task file (default: the one the solutions file carries)")
    sr.add_argument("-o", "--output", type=_nonempty("the output name"),
                    help="write the ordered file here (default: rewrite SOLUTIONS in place)")
    sr.set_defaults(func=cmd_rank)

    ck = sub.add_parser("check", help="verify a solutions file against a task")
    ck.add_argument("topology")
    ck.add_argument("task")
    ck.add_argument("solutions")
    ck.set_defaults(func=cmd_check)
    return p


def _os_error(err: OSError) -> str:
    what = err.strerror or str(err)
    return f"{err.filename}: {what}" if err.filename else what


def main(argv=None) -> int:
    # the handlers and the warning hook are the command's: a caller's come back after
    code = None
    try:
        with interrupt.watching(), warnings.catch_warnings():
            code = _main(argv)
    except KeyboardInterrupt as err:        # as the command ends: its work is done
        if code is None:
            code = 128 + getattr(err, "signum", signal.SIGINT)
    return code


def _stdout_to_null() -> None:
    import os
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second complaint at exit


def _shown(message: str) -> str:
    """A message with any control character that came from the input escaped (the
    line breaks of a topology's caret display are the message's own)."""
    return "\n".join("".join(c if c.isprintable() else json.dumps(c)[1:-1] for c in line)
                     for line in message.split("\n"))


def _interrupted(command: str, signum: int) -> int:
    print(f"\n{command}: interrupted ({signal.Signals(signum).name})", file=sys.stderr)
    return 128 + signum


def _main(argv) -> int:
    command = "treesynth"
    try:
        args = build_parser().parse_args(argv)
        command = f"treesynth {args.command}"

        def show(message, category, filename, lineno, file=None, line=None):
            print(f"{command}: warning: {message}", file=sys.stderr)
        warnings.showwarning = show
        warnings.simplefilter("always", TreesynthWarning)
        code = args.func(args)
        if interrupt.requested() is not None and code == 0:
            # a signal that a library swallowed (a KeyboardInterrupt caught inside it)
            # and that no check saw: the command did its work, but it was asked to stop
            return _interrupted(command, interrupt.requested())
        return code
    except (TopologyError, UsageError, FileError) as err:
        print(f"{command}: {_shown(str(err))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        return _interrupted(command, getattr(err, "signum", signal.SIGINT))
    except BrokenPipeError:
        _stdout_to_null()
        return 0
    except OSError as err:
        print(f"{command}: {_os_error(err)}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"{command}: out of memory", file=sys.stderr)
        return 1
    except Exception:
        if interrupt.requested() is None:   # else a signal that struck inside a C extension
            raise
        return _interrupted(command, interrupt.requested())


def console() -> None:
    """The ``treesynth`` command.  Signals are ignored outside :func:`main`, which
    installs its own handlers while it runs: a Ctrl-C pressed as the process ends has
    nothing left to stop and must not turn a clean exit into a traceback."""
    for s in interrupt.SIGNALS:
        signal.signal(s, signal.SIG_IGN)
    sys.exit(main())


if __name__ == "__main__":
    console()
