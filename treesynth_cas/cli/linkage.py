"""`parse` and `analyze` on a topology with kinematic loops (Section 5.1, issue 33): each
loop's two paths, what it is equal to, and the tree it becomes, whose counts follow."""

from __future__ import annotations

import json

from .common import UsageError


def loop_text(text) -> bool:
    """Does a topology text hold a loop?  (Parsing it raises its own positioned error.)"""
    from ..parse import has_loops, parse_branches
    return isinstance(text, str) and "[" in text and has_loops(parse_branches(text))


def graph_plan(graph, given=None, task=None):
    """The design constraints of a command on a graph's joints (None if none)."""
    from .. import constraints as cons
    items = list(task.constraints or []) if task is not None else []
    if not items and not given:
        return None
    try:
        for i, text in enumerate(given or []):
            c = cons.parse(text, f"--constraint {i + 1}")
            if not any(c == d for d in items):
                items.append(c)
        return cons.resolve(items, graph) if items else None
    except cons.ConstraintError as err:
        raise UsageError(str(err)) from None


def reduced(text: str, given=None, task=None):
    """(graph, plan, Reduction) of a topology with loops."""
    from ..constraints import ConstraintError
    from ..loops import parse_graph, reduce
    g = parse_graph(text)
    plan = graph_plan(g, given, task)
    try:
        return g, plan, reduce(g, plan)
    except ConstraintError as err:
        raise UsageError(str(err)) from None


def tree_plan(reduction, plan):
    """The constraints the tree takes, in its joints' names: those outside every loop,
    and those within one dominant path (a planar dyad's parallel axes); None if none."""
    from dataclasses import replace

    from ..constraints import resolve
    if plan is None or reduction.topology is None:
        return None
    back = {v: k for k, v in reduction.joint_map.items()}
    items = [replace(c, joints=tuple(back[j] for j in c.joints)) for c in plan.items
             if all(j in back for j in c.joints)]
    return resolve(items, reduction.topology) if items else None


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
