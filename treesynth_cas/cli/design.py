"""The commands about a topology before any task is solved: parse, draw, analyze, task, compile."""

from __future__ import annotations

import json
from pathlib import Path

from .. import topology as topo
from ..files import write_json
from ..parse import TopologyError
from .common import UsageError, _compile, _loaded, _plan, _writable, topology_m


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
    from .linkage import cmd_parse_loops, loop_text
    if loop_text(args.topology):
        return cmd_parse_loops(args)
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
    from ..draw import PlotError, draw_tree, picture_format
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
    from ..counts import fmt
    return (f"  {label:<9}{chain:<22}{c.nj:>4}{c.ns:>6}{c.d:>4}{c.dR:>4}{c.dT:>4}{c.nRs:>5}{c.nRj:>5}"
            f"  {fmt(c.m):>7}{fmt(c.mR):>8}{fmt(c.mT):>8}  {c.L:<6}{extra}")


def _describe_analysis(a) -> str:
    from ..counts import fmt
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
    from ..analysis import analyze
    from .linkage import cmd_analyze_loops, loop_text
    if loop_text(args.topology):
        return cmd_analyze_loops(args)
    plan = _plan(args.topology, args.constraint)
    try:
        a = analyze(topo.parse(args.topology), plan)
    except ValueError as err:
        if isinstance(err, TopologyError):
            raise
        raise UsageError(str(err)) from None
    car = None
    if plan:
        from ..constraints.carrier import carrier
        car = carrier(topo.parse(args.topology), plan)
    mixed = _mixed(args, a, plan) if (args.velocities or args.accelerations) else None
    if args.json:
        data = a.to_dict()
        if car:
            data["carrier"] = car.to_dict()
        if mixed:
            data["mixed"] = mixed
        print(json.dumps(data, indent=2))
        return 0
    print(_describe_analysis(a))
    if mixed:
        print(_describe_mixed(mixed))
    if car:
        print("\nruns whose axes' places move no end-effector (each reaches every motion of "
              f"the pair it is written as): {car.describe()}"
              + f"\n  `treesynth solve` solves the carrier {car.topology}"
              + (f" ({', '.join(c.text for c in car.constraints)})" if car.constraints else "")
              + " and places those axes for each root (docs/constraints.md)")
    return 0


def _mixed(args, a, plan) -> dict:
    """``analyze --velocities V --accelerations A``: the positions a mixed task needs."""
    from ..counts import fmt, mixed_positions
    from ..equations.rates import rate_ranks
    c = a.counts
    rates = rate_ranks(_loaded(args.topology, 2, plan))    # (its layout is enough: cached)
    positions, why = mixed_positions(c, args.velocities, args.accelerations, rates)
    return {"velocities": args.velocities, "accelerations": args.accelerations,
            "per_specification": rates, "positions": positions, "why": why, "m": fmt(c.m),
            "nj": c.nj, "d": c.d}


def _describe_mixed(mixed: dict) -> str:
    v, a = mixed["velocities"], mixed["accelerations"]
    r = mixed["per_specification"]
    lines = [f"\nmixed task, per end-effector {v} velocit{'y' if v == 1 else 'ies'} and {a} "
             f"acceleration{'' if a == 1 else 's'} (Section 6.1), by rank:",
             f"  a velocity adds {r['velocity']['equations']} equations and "
             f"{r['velocity']['rates']} independent rates, an acceleration "
             f"{r['acceleration']['equations']} and {r['acceleration']['rates']} "
             f"(a position: d = {mixed['d']} and nj = {mixed['nj']})"]
    if mixed["positions"] is None:
        lines.append(f"  no mixed task of this kind is square: {mixed['why']}")
    else:
        p = mixed["positions"]
        lines.append(f"  positions: {p} ({p} + {v} + {a}"
                     + (f" = m = {mixed['m']})" if str(p + v + a) == mixed["m"] else
                        f"; m = {mixed['m']})"))
    return "\n".join(lines)


def cmd_task(args) -> int:
    import numpy as np
    from .. import task as tasks
    out = Path(args.output)
    mech = out.with_name(out.stem + ".mechanism.json")
    _writable(args.output), _writable(mech)      # the text as given: "out/" names a folder
    if args.grasp:
        return _grasp_task(args, out, mech)
    if args.noise is not None:
        raise UsageError("--noise: only with --grasp (a random mechanism's task is exact)")
    from .linkage import cmd_task_loops, loop_text
    if loop_text(args.topology):
        return cmd_task_loops(args, out, mech)
    plan = _plan(args.topology, args.constraint)
    if args.velocities or args.accelerations:
        return _mixed_task(args, out, mech, plan)
    system = _loaded(args.topology, args.m, plan)
    try:
        x, poses = tasks.feasible_task(system, seed=args.seed, scale=args.scale,
                                       smooth=args.smooth)
    except ValueError as err:
        raise UsageError(str(err)) from None
    info = {"constraints": system.constraints} if system.constraints else {}
    write_json(out, tasks.task_dict(
        str(system.topology), poses,
        source=f"treesynth task --seed {args.seed} --scale {args.scale}"
               f"{' --smooth' if args.smooth else ''}: poses of a random "
               f"mechanism, written beside it as {out.stem}.mechanism.json", **info))
    r, J = system.jacobian(x, system.task_vector(poses))
    J = np.asarray(J.full())
    cond = float(np.linalg.cond(J)) if system.square else None
    from ..solutions_file import solutions_dict
    write_json(mech, solutions_dict(str(system.topology), system.m, [{
        "residual": float(np.abs(np.asarray(r)).max()), "jacobian_condition": cond,
        "joints": system.mechanism(x)}]))
    print(f"wrote {out} ({system.topology}, {system.m} positions, end-effectors "
          f"{', '.join(system.layout.end_effectors)}) and its mechanism {mech}")
    return 0


def _mixed_m(args, plan) -> int:
    """The positions of a mixed task: ``-m``, else the derived m less its rate
    specifications (or the reason there is no such number, as bad input)."""
    from ..analysis import analyze
    if args.m is not None:
        return args.m
    counted = _mixed(args, analyze(topo.parse(args.topology), plan), plan)
    if counted["positions"] is None:
        raise UsageError(f"--velocities {args.velocities} --accelerations "
                         f"{args.accelerations}: {counted['why']}; give the positions with -m")
    return counted["positions"]


def _mixed_compile(args, plan):
    """``compile --velocities V --accelerations A``: the mixed system whose rate rows sit
    where ``treesynth task`` puts a mixed task's (:func:`~treesynth_cas.equations.rates.spread`)."""
    from ..equations.mixed import compile_mixed
    from ..equations.rates import spread
    m = _mixed_m(args, plan)
    if not 0 <= args.accelerations <= args.velocities <= m:
        raise UsageError(f"--velocities {args.velocities} --accelerations {args.accelerations} "
                         f"on {m} positions: at most one velocity a position, and an "
                         "acceleration only where there is a velocity")
    ks = spread(args.velocities, m)
    try:
        return compile_mixed(args.topology, m, ks, ks[:args.accelerations], constraints=plan)
    except ValueError as err:
        raise UsageError(str(err)) from None


def _mixed_task(args, out, mech, plan) -> int:
    """``treesynth task TOPO --velocities V --accelerations A``: a random mechanism's poses
    and, at V of its positions, the end-effectors' velocities (and at A of those their
    accelerations) from random joint rates; the mechanism beside it with its rates."""
    from .. import task as tasks
    from ..equations.rates import feasible_mixed_task, screw_rates
    from ..solutions_file import solutions_dict
    if args.smooth:
        raise UsageError("--smooth: not with --velocities (the rates are drawn at random)")
    system = _loaded(args.topology, _mixed_m(args, plan), plan)
    try:
        x, poses, rates, qd, qdd = feasible_mixed_task(system, args.velocities,
                                                       args.accelerations, seed=args.seed,
                                                       scale=args.scale)
    except ValueError as err:
        raise UsageError(str(err)) from None
    info = {"constraints": system.constraints} if system.constraints else {}
    data = tasks.task_dict(
        str(system.topology), poses,
        source=f"treesynth task --seed {args.seed} --scale {args.scale} --velocities "
               f"{args.velocities} --accelerations {args.accelerations}: a random mechanism's "
               f"poses and, from random joint rates, its velocities and accelerations; the "
               f"mechanism with its rates beside it as {mech.name}", **info)
    data.update(rates.to_dict())
    write_json(out, data)
    joints = system.mechanism(x)
    for name, table in (("rates", screw_rates(system, x, qd)),
                        ("accelerations", screw_rates(system, x, qdd))):
        for j in joints:
            for n, sc in enumerate(j["screws"]):
                if (j["name"], n) in table:
                    sc[name] = table[(j["name"], n)]
    write_json(mech, solutions_dict(str(system.topology), system.m, [{"joints": joints}]))
    print(f"wrote {out} ({system.topology}, {system.m} positions, velocities at "
          f"{', '.join(map(str, rates.velocity_positions))}"
          + (f", accelerations at {', '.join(map(str, rates.acceleration_positions))}"
             if rates.accelerations else "")
          + f") and its mechanism with its rates {mech}")
    return 0


def _grasp_task(args, out, mech) -> int:
    """``treesynth task --grasp``: a human hand's grasp as the task of the topology."""
    from .. import grasp
    from .. import task as tasks
    from ..solutions_file import solutions_dict
    if args.constraint or args.smooth or args.scale != 1.0:
        raise UsageError("--grasp: the hand is a human one (cm, its own axes and motion); "
                         "--constraint, --smooth and --scale do not apply")
    t = topo.parse(args.topology)
    m = args.m if args.m is not None else topology_m(args.topology)
    try:
        m = int(m)
        poses, joints, info = grasp.grasp_task(t, m, seed=args.seed,
                                               noise=grasp.NOISE if args.noise is None
                                               else args.noise)
    except (grasp.GraspError, TypeError) as err:
        raise UsageError(f"--grasp: {err}") from None
    source = (f"treesynth task --grasp --seed {args.seed} --noise {info['noise_cm']:g}: a human "
              f"hand ({', '.join(info['fingers'])}; {info['hand_size_cm']:g} cm middle finger) "
              f"closing a grasp, its generating hand written beside it as {mech.name}")
    write_json(out, tasks.task_dict(str(t), poses, source=source, units="cm"))
    hand = solutions_dict(info["hand_topology"], m, [{"joints": joints, "hand": info}])
    write_json(mech, hand)
    print(f"wrote {out} ({t}, {m} frames of a human grasp: {', '.join(info['fingers'])}, "
          f"travel up to {info['largest_travel_rad']:.2f} rad, noise {info['noise_cm']:g} cm) "
          f"and its hand {mech} ({info['hand_topology']}: four joints a finger, the DIP moving "
          "with the PIP)")
    return 0


class _Given:
    """Constraints already recorded (a manifest's) in the shape of a task's."""

    def __init__(self, items):
        from ..constraints import load_list
        self.constraints = load_list(items, "manifest")


def cmd_compile(args) -> int:
    import shlex
    from ..codegen import DEFAULT_CFLAGS, BuildError, generate
    try:
        cflags = shlex.split(args.cflags) if args.cflags is not None else list(DEFAULT_CFLAGS)
    except ValueError as err:
        raise UsageError(f"--cflags {args.cflags!r}: {err}") from None
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{args.output}: is a file; -o names the directory to write")
    plan = _plan(args.topology, args.constraint)
    system = _mixed_compile(args, plan) if (args.velocities or args.accelerations) else \
        _compile(args.topology, args.m, plan)
    try:
        b = generate(system, out, cflags=cflags, force=args.force)
    except BuildError as err:
        raise UsageError(str(err)) from None
    man = b.manifest
    J = man["functions"]["jacobian"]["outputs"][1]
    state = "up to date (content hash matches), nothing rebuilt" if b.skipped else (
        f"generated in {man['seconds']['generate']:.2f} s, compiled in "
        f"{man['seconds']['compile']:.2f} s")
    if man.get("constraints"):
        print("design constraints: " + "; ".join(c.text for c in _plan(
            args.topology, [], _Given(man["constraints"])).items))
    if man.get("velocity_positions"):
        print(f"velocity rows at positions {', '.join(map(str, man['velocity_positions']))}"
              + (", acceleration rows at "
                 + ", ".join(map(str, man["acceleration_positions"]))
                 if man.get("acceleration_positions") else ""))
    print(f"{man['name']}: {man['topology']}, m = {man['m']}, x {len(man['x_names'])}, "
          f"r {len(man['r_names'])}, J {J['rows']}x{J['cols']} ({J['nnz']} nonzeros)\n"
          f"  {b.directory}/{man['files']['c']} ({man['c_bytes'] / 1e3:.0f} kB), .h, .so, .casadi, "
          f"manifest.json: {state}\n  {' '.join(man['compiler']['command'])}")
    return 0
