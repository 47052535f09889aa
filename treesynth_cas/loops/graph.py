"""A topology with kinematic loops, and the tree it becomes (Section 5.1).

``R-[3R|3R]-(RR,R)`` is a graph: a chain, a loop of two paths between the same two
bodies, then a fork.  Its joints are numbered depth-first as a tree's are, a loop's
first path before its second (``R1``, then ``R2``-``R4`` and ``R5``-``R7``, then
``R8``-``R10``), so that design constraints name them as usual.  Each loop is replaced
by what :mod:`.analysis` finds it equal to (its dominant path, the catalogue joint of
its paths' intersection, or nothing where its two bodies merge), and what is left is a
tree (:class:`~treesynth_cas.topology.Topology`), numbered again as a tree; ``joint_map``
says which graph joint, or which loop's substitute, every tree joint stands for.
"""

from __future__ import annotations

from ..parse import Branch, Loop, has_loops, parse_branches
from ..records import record


@record(frozen=True)
class GraphJoint:
    name: str
    type: str


@record(frozen=True)
class LoopOf:
    """A loop of the graph: ``L1``.., its two paths (graph joints) and its column."""

    name: str
    paths: tuple
    column: int

    @property
    def text(self) -> str:
        from ..topology import format_chain
        return "[" + "|".join(format_chain(j.type for j in p) for p in self.paths) + "]"

    @property
    def joints(self) -> tuple:
        return self.paths[0] + self.paths[1]


class LinkageGraph:
    """A parsed topology that may hold loops (module doc)."""

    def __init__(self, text: str, branch: Branch = None):
        self.text = text
        self.branch = branch if branch is not None else parse_branches(text)
        self.joints, self.loops = [], []
        self._number(self.branch)

    def _number(self, b: Branch) -> None:
        for item in b.chain:
            if isinstance(item, Loop):
                paths = []
                for path in item.paths:
                    paths.append(tuple(self._joint(letter) for letter in path))
                self.loops.append(LoopOf(f"L{len(self.loops) + 1}", tuple(paths), item.column))
            else:
                self._joint(item)
        for c in b.children:
            self._number(c)

    def _joint(self, letter: str) -> GraphJoint:
        j = GraphJoint(f"{letter}{len(self.joints) + 1}", letter)
        self.joints.append(j)
        return j

    def __str__(self) -> str:
        return self.text

    def __eq__(self, other) -> bool:
        return isinstance(other, LinkageGraph) and \
            "".join(self.text.split()) == "".join(other.text.split())

    def __hash__(self) -> int:
        return hash("".join(self.text.split()))

    @property
    def end_effectors(self) -> list:
        """The leaves, as a tree's: every loop stands for one of its paths here (a loop
        joins two bodies and makes no leaf of its own)."""
        if not hasattr(self, "_leaves"):
            first = {lp.name: tuple((j.type, j.name) for j in lp.paths[0]) for lp in self.loops}
            self._leaves = self.tree(first)[0].end_effectors
        return self._leaves

    @property
    def has_loops(self) -> bool:
        return bool(self.loops)

    def loop(self, name: str) -> LoopOf:
        for lp in self.loops:
            if lp.name == name:
                return lp
        raise KeyError(f"no loop {name!r} in {self.text}")

    def loop_of(self, joint: str):
        """The loop a graph joint is in, or None."""
        for lp in self.loops:
            if any(j.name == joint for j in lp.joints):
                return lp
        return None

    def tree(self, substitutes: dict):
        """(Topology, joint_map): each loop replaced by ``substitutes[name]``, a tuple of
        (letter, stands_for) -- ``stands_for`` a graph joint's name, or ``L1`` for a
        substitute joint of its own -- or () where its two bodies merge.  ``joint_map``:
        {tree joint name: what it stands for}."""
        from ..topology import Topology
        standing = []
        counter = iter(self.joints)

        def walk(b: Branch) -> Branch:
            chain = []
            for item in b.chain:
                if isinstance(item, Loop):
                    lp = self.loops[len(_seen)]
                    _seen.append(lp)
                    for _ in lp.joints:
                        next(counter)
                    for letter, stands in substitutes[lp.name]:
                        chain.append(letter)
                        standing.append(stands)
                else:
                    chain.append(item)
                    standing.append(next(counter).name)
            return Branch(tuple(chain), tuple(walk(c) for c in b.children))
        _seen = []
        shape = walk(self.branch)
        if not _any_joint(shape):
            raise ValueError(f"{self.text}: no joint is left once its loops are reduced "
                             "(every loop's two bodies merge): there is nothing to synthesize")
        t = Topology(shape)
        # the tree numbers its joints depth-first in the same order as the walk above
        return t, {j.name: s for j, s in zip(t.joints, standing)}

    def to_dict(self) -> dict:
        return {"text": self.text,
                "joints": [{"name": j.name, "type": j.type} for j in self.joints],
                "loops": [{"name": lp.name, "text": lp.text,
                           "paths": [[j.name for j in p] for p in lp.paths]}
                          for lp in self.loops]}


def _any_joint(b: Branch) -> bool:
    return bool(b.chain) or any(_any_joint(c) for c in b.children)


def parse_graph(text: str) -> LinkageGraph:
    """Parse a topology that may hold loops."""
    return LinkageGraph(text)


__all__ = ["GraphJoint", "LinkageGraph", "LoopOf", "has_loops", "parse_graph"]
