"""A graph with loops -> the tree it becomes (Section 5.1: "This process is to be repeated
until there are no loops in the graph and it becomes a tree graph")."""

from __future__ import annotations

from ..records import record
from .analysis import LoopAnalysis, analyze_loop
from .graph import LinkageGraph


@record
class Reduction:
    """A graph's loops analysed, and the tree it becomes (None where a loop is
    paradoxical or unmatched: ``why`` says which)."""

    graph: LinkageGraph
    loops: list               # LoopAnalysis, one per loop
    topology: object = None   # the tree
    joint_map: dict = None    # tree joint -> graph joint, or the loop it substitutes
    why: str = ""

    def to_dict(self) -> dict:
        return {"graph": self.graph.to_dict(), "loops": [a.to_dict() for a in self.loops],
                "tree": None if self.topology is None else str(self.topology),
                "joint_map": self.joint_map, "why": self.why or None}


def loop_plan(graph: LinkageGraph, plan):
    """The design constraints of ``plan`` (resolved on the graph) that name a loop's
    joints, as each loop's own plan: {loop name: Plan or None}."""
    if plan is None:
        return {lp.name: None for lp in graph.loops}
    from ..constraints import resolve
    out = {}
    for lp in graph.loops:
        names = {j.name for j in lp.joints}
        mine = [c for c in plan.items if set(c.joints) & names]
        for c in mine:
            if not set(c.joints) <= names:
                raise c.error(f"it names joints inside {lp.name} {lp.text} and outside it: a "
                              "constraint is either within one loop or on the tree")
        out[lp.name] = resolve(mine, graph) if mine else None
    return out


def reduce(graph: LinkageGraph, plan=None, lines: dict = None) -> Reduction:
    """Analyse every loop (with its constraints) and replace it: by its dominant path
    (trivial), its substitute (exceptional), or nothing (partitioned)."""
    plans = loop_plan(graph, plan)
    found = [analyze_loop(lp, plans[lp.name], lines=lines) for lp in graph.loops]
    bad = [a for a in found if not a.reducible]
    if bad:
        return Reduction(graph, found, why="; ".join(f"{a.name} {a.text} is {a.kind}: {a.why}"
                                                    for a in bad))
    subs = {}
    for lp, a in zip(graph.loops, found):
        if a.kind == "trivial":
            subs[lp.name] = tuple((j.type, j.name) for j in lp.paths[a.dominant])
        else:
            subs[lp.name] = tuple((letter, lp.name) for letter in a.substitute)
    try:
        t, jmap = graph.tree(subs)
    except ValueError as err:
        return Reduction(graph, found, why=str(err))
    return Reduction(graph, found, t, jmap)


def tree_plan(reduction, plan):
    """The constraints the tree takes, in its joints' names: those outside every loop,
    and those within one dominant path (a planar dyad's parallel axes); None if none."""
    from ..constraints import resolve
    if plan is None or reduction.topology is None:
        return None
    back = {v: k for k, v in reduction.joint_map.items()}
    items = []
    for c in plan.items:
        held = [j for j in c.joints if j in back]
        if len(held) == len(c.joints):
            items.append(c.on(back[j] for j in c.joints))
        elif c.kind in ("parallel", "concurrent") and len(held) >= 2:
            # a group across a loop's paths: its members on the dominant path hold in the
            # tree (a planar four-bar's dyad is planar); the removed path takes the rest
            items.append(c.on(back[j] for j in held))
    return resolve(items, reduction.topology) if items else None
