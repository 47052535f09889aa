"""A mechanism with loops as a tree of bodies and the welds that close it (issue 33).

URDF and MJCF describe trees of bodies.  Each loop is written as its main path (the
dominant one of a trivial loop, the first of an exceptional one) in the tree, followed by
the rest of the mechanism, and its other path as a chain of its own from the same body,
ending in a body of its own (``L1.closing``).  MJCF closes the loop by welding that body
to the main path's last body (``<equality><weld>``), and its joints are passive; URDF
cannot close a loop, which the file says.  Joints keep the graph's names (``R5``..).
"""

from __future__ import annotations

from ..parse import Branch, Loop


def export_tree(graph, loops: list, joints: list) -> tuple:
    """(Topology, joints in its names with their graph names as ``label``, {tip name in the
    topology: what it stands for (an end-effector or ``L1.closing``)}, welds [(main path's
    last joint, closing path's last joint)], closing joints) of a graph solution; ``loops``:
    the solutions file's analyses (``class``, ``dominant_path``)."""
    from ..topology import Topology
    by_name = {j["name"]: j for j in joints}
    order = []                      # graph joint names, depth-first as the tree numbers them
    welds, passive = [], []
    leaves = iter(ee.name for ee in graph.end_effectors)
    loop_iter = iter(zip(graph.loops, loops))

    def build(b: Branch) -> Branch:
        chain, names = [], []
        for i, item in enumerate(b.chain):
            if not isinstance(item, Loop):
                chain.append(item)
                names.append(None)
                continue
            lp, info = next(loop_iter)
            main = (info.get("dominant_path") or 1) - 1 if info.get("class") == "trivial" else 0
            rest = Branch(tuple(b.chain[i + 1:]), b.children)
            main_path, other = lp.paths[main], lp.paths[1 - main]
            return _with(chain, names, lp, main_path, other, rest)
        children = tuple(build(c) for c in b.children)
        return _Pending(chain, names, children, None if b.children else next(leaves))

    def _with(chain, names, lp, main_path, other, rest):
        welds.append((main_path[-1].name, other[-1].name))
        passive.extend(j.name for j in other)
        inner = build(rest)
        main = _Pending([j.type for j in main_path] + inner.chain,
                        [j.name for j in main_path] + inner.names, inner.children, inner.leaf)
        closing = _Pending([j.type for j in other], [j.name for j in other], (),
                           f"{lp.name}.closing")
        return _Pending(chain, names, (main, closing), None)

    pending = build(graph.branch)
    # the letters' graph names: plain chain letters take the graph's numbering in order
    plain = iter(j.name for j in graph.joints if graph.loop_of(j.name) is None)
    shape = pending.to_branch(order, plain)
    t = Topology(shape)
    named = []
    for tj, gname in zip(t.joints, order):
        named.append(dict(by_name[gname], name=tj.name, label=gname))
    from ..export.bodies import primitive_labels
    last = {j["label"]: primitive_labels(j)[-1] for j in named}
    labels = {j["label"]: primitive_labels(j) for j in named}
    tips = {ee.name: ee.origin for ee in t.end_effectors}
    return (t, named, tips, [(last[a], last[b]) for a, b in welds],
            [lab for n in passive for lab in labels[n]])


class _Pending:
    """A branch being built, with the graph name of each letter (None: taken in order)."""

    def __init__(self, chain, names, children, leaf):
        self.chain, self.names, self.children, self.leaf = list(chain), list(names), \
            tuple(children), leaf

    def to_branch(self, order: list, plain) -> Branch:
        for n in self.names:
            order.append(n if n is not None else next(plain))
        return Branch(tuple(self.chain), tuple(c.to_branch(order, plain) for c in self.children),
                      leaf=self.leaf)
