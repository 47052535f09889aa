"""The contracted rooted tree of a topology (Sections 2 and 8).

Vertices are links, edges are contracted serial chains carrying their joints
(Section 2.1).  Vertices ``V1`` (the root) .. ``Vv`` and edges ``e1`` .. ``ee``
are numbered depth-first as in the paper's Fig. 4; joints are named by type
letter and global depth-first index (``R1`` .. ``R6`` for ``RR-(RR,R,R)``);
end-effectors ``E1`` .. ``Eb`` are the leaves, left to right.  Edges are
written ``e1``.. (the paper's E1..E6 of Fig. 4 and Eq. 54) because ``E1``..
names end-effectors in the task files (DESIGN.md section 1).
"""

from __future__ import annotations

import itertools

import numpy as np

from . import dualquat as dq
from .parse import Branch, parse_branches
from .records import record

BASE = "base"


@record(frozen=True)
class Joint:
    """A joint of the tree: ``origin`` is ``(name, reversed)`` of the joint it
    stands for in the tree this one was re-rooted or cut from."""

    name: str
    type: str
    edge: str
    origin: tuple = None


@record(frozen=True)
class Edge:
    name: str
    tail: str
    head: str
    joints: tuple

    @property
    def chain(self) -> str:
        return format_chain(j.type for j in self.joints)


@record(frozen=True)
class EndEffector:
    """A leaf; ``origin`` names the end-effector (or ``base``) it stands for."""

    name: str
    vertex: str
    joints: tuple
    origin: str = None


def format_chain(letters) -> str:
    """A chain with runs of three or more joints written with a count (``3R``, ``RR``)."""
    out = []
    for letter, run in itertools.groupby(letters):
        n = len(list(run))
        out.append(f"{n}{letter}" if n >= 3 else letter * n)
    return "".join(out)


def contract(branch: Branch) -> Branch:
    """Section 2.1: remove vertices of degree 2 (a fork with a single branch)."""
    chain, origins, children, leaf = branch.chain, branch.origins, branch.children, branch.leaf
    while len(children) == 1:
        only = children[0]
        chain, origins = chain + only.chain, origins + only.origins
        children, leaf = only.children, only.leaf
    return Branch(chain, tuple(contract(c) for c in children), origins, leaf)


def _shape_key(branch: Branch):
    return (branch.chain, tuple(_shape_key(c) for c in branch.children))


class Topology:
    """A contracted rooted tree built from a :class:`Branch` shape.

    ``root_origin`` names what the root stands for in the tree this one was
    re-rooted from (``base`` for a tree as written).
    """

    def __init__(self, shape: Branch, root_origin: str = BASE):
        self.shape = contract(shape)
        self.root_origin = root_origin
        self.root = "V1"
        self._vertices = [self.root]
        self._graph = None
        self.edges: list = []
        self.joints: list = []
        self.end_effectors: list = []
        self._build(self.shape, self.root, ())

    # -- construction -------------------------------------------------------
    def _new_vertex(self) -> str:
        v = f"V{len(self._vertices) + 1}"
        self._vertices.append(v)
        return v

    def _build(self, branch: Branch, tail: str, path: tuple):
        head = tail
        if branch.chain:
            head = self._new_vertex()
            name = f"e{len(self.edges) + 1}"
            joints = []
            for k, letter in enumerate(branch.chain):
                origin = branch.origins[k] if branch.origins else None
                joints.append(Joint(f"{letter}{len(self.joints) + 1}", letter, name, origin))
                self.joints.append(joints[-1])
            edge = Edge(name, tail, head, tuple(joints))
            self.edges.append(edge)
            path = path + edge.joints
        if not branch.children:
            self.end_effectors.append(
                EndEffector(f"E{len(self.end_effectors) + 1}", head, path, branch.leaf))
        for child in branch.children:
            self._build(child, head, path)

    # -- identity -------------------------------------------------------------
    def __eq__(self, other) -> bool:
        return isinstance(other, Topology) and _shape_key(self.shape) == _shape_key(other.shape)

    def __hash__(self) -> int:
        return hash(_shape_key(self.shape))

    def __str__(self) -> str:
        return format_topology(self)

    def __repr__(self) -> str:
        return f"Topology({format_topology(self)!r})"

    # -- accessors ------------------------------------------------------------
    @property
    def vertices(self) -> list:
        return list(self._vertices)

    @property
    def graph(self):
        """The tree as a ``networkx.DiGraph`` (edges carry ``name`` and ``edge``), built on
        first use: solving a compiled system never needs it, and networkx takes 0.3 s
        to import (docs/speed.md)."""
        if self._graph is None:
            import networkx as nx
            g = nx.DiGraph()
            g.add_nodes_from(self._vertices)
            for e in self.edges:
                g.add_edge(e.tail, e.head, name=e.name, edge=e)
            self._graph = g
        return self._graph

    def out_degree(self, vertex: str) -> int:
        return sum(e.tail == vertex for e in self.edges)

    @property
    def b(self) -> int:
        """Number of end-effectors (branches)."""
        return len(self.end_effectors)

    def edge(self, name: str) -> Edge:
        return next(e for e in self.edges if e.name == name)

    def end_effector(self, name: str) -> EndEffector:
        for ee in self.end_effectors:
            if ee.name == name:
                return ee
        names = ", ".join(e.name for e in self.end_effectors)
        raise KeyError(f"no end-effector {name!r} in {self}; it has {names}")

    def edges_to(self, vertex: str) -> list:
        """Edges on the path from the root to ``vertex``, root first."""
        into = {e.head: e for e in self.edges}
        out = []
        while vertex != self.root:
            e = into[vertex]
            out.append(e)
            vertex = e.tail
        return out[::-1]

    # -- matrices (Section 8) -------------------------------------------------
    def path_matrix(self, reduced: bool = True) -> "LabelledMatrix":
        """The path matrix [T] (Eqs. 36-37): t_ij = 1 if edge i lies on the path
        from the root to vertex j.  Reduced (the default): end-effector columns only."""
        columns = ([ee.vertex for ee in self.end_effectors] if reduced
                   else [v for v in self.vertices if v != self.root])
        rows = [e.name for e in self.edges]
        data = np.zeros((len(rows), len(columns)), dtype=int)
        for j, v in enumerate(columns):
            for e in self.edges_to(v):
                data[rows.index(e.name), j] = 1
        return LabelledMatrix(rows, columns, data)

    def incidence_matrix(self) -> "LabelledMatrix":
        """The reduced incidence matrix [B] (Eqs. 38-39): b_ij = 1 if vertex i
        (root excluded) is an end of edge j."""
        rows = [v for v in self.vertices if v != self.root]
        columns = [e.name for e in self.edges]
        data = np.zeros((len(rows), len(columns)), dtype=int)
        for j, e in enumerate(self.edges):
            for v in (e.tail, e.head):
                if v != self.root:
                    data[rows.index(v), j] = 1
        return LabelledMatrix(rows, columns, data)

    # -- operations -----------------------------------------------------------
    def reroot(self, end_effector: str) -> "Rerooting":
        """Set the root at an end-effector (Section 2.2, Eq. 1)."""
        ee = self.end_effector(end_effector)
        if self.out_degree(self.root) > 1:
            raise ValueError(
                f"cannot re-root {self} at {ee.name}: its base has "
                f"{self.out_degree(self.root)} edges, so the base would become an "
                "end-effector inside the tree, which a topology string cannot write")
        shape = _restricted_shape(self, ee.vertex, {e.name for e in self.edges})
        return Rerooting(self, ee.name, Topology(shape, root_origin=ee.origin or ee.name))

    def subgraphs(self) -> list:
        """The 2^b - 2 proper subgraphs of this rooting (Eqs. 44-45)."""
        T, B = self.path_matrix().data, self.incidence_matrix().data
        return [self._subgraph(chosen, T, B) for size in range(1, self.b)
                for chosen in itertools.combinations(range(self.b), size)]

    def subgraph(self, end_effectors) -> "Subgraph":
        """The subgraph spanned by the root and the named end-effectors."""
        names = [ee.name for ee in self.end_effectors]
        chosen = tuple(sorted(names.index(self.end_effector(n).name) for n in end_effectors))
        return self._subgraph(chosen, self.path_matrix().data, self.incidence_matrix().data)

    def _subgraph(self, chosen, T, B) -> "Subgraph":
        bee = np.zeros(self.b, dtype=int)
        bee[list(chosen)] = 1
        E_i = (T @ bee > 0).astype(int)                          # Eq. 44
        B_i = (B @ E_i > 0).astype(int)                          # Eq. 45
        edges = tuple(e.name for e, keep in zip(self.edges, E_i) if keep)
        vertices = (self.root,) + tuple(
            v for v, keep in zip([v for v in self.vertices if v != self.root], B_i) if keep)
        shape = _restricted_shape(self, self.root, set(edges))
        return Subgraph(self, tuple(self.end_effectors[i].name for i in chosen),
                        edges, vertices, Topology(shape, root_origin=self.root_origin))

    def terminal_vertex(self, name: str) -> str:
        """The vertex of an end-effector, or of the root for ``base``."""
        return self.root if name == self.root_origin else self.end_effector(name).vertex

    def rooted_subgraphs(self, root: str) -> list:
        """The 2^b - 2 proper subgraphs of the tree rooted at terminal ``root``
        (``base`` or an end-effector), in this tree's names (Section 8.2: every
        end-effector is set as the root in turn).

        For ``base`` this is :meth:`subgraphs` (Eqs. 44-45); for an end-effector
        the edges of a subgraph are those on the paths from it to the kept
        terminals, as [T] of the re-rooted tree gives them.  A subgraph that
        would hold the base of a multi-armed base inside it cannot be written
        and is left out.
        """
        if root == self.root_origin:
            return self.subgraphs()
        start = self.terminal_vertex(root)
        others = [self.root_origin] + [ee.name for ee in self.end_effectors if ee.name != root]
        und = self.graph.to_undirected(as_view=True)
        out = []
        for size in range(1, len(others)):
            for chosen in itertools.combinations(others, size):
                edges, vertices = set(), {start}
                for name in chosen:
                    import networkx as nx
                    path = nx.shortest_path(und, start, self.terminal_vertex(name))
                    vertices.update(path)
                    edges.update(und.edges[u, v]["name"] for u, v in zip(path, path[1:]))
                sub = Topology(_restricted_shape(self, start, edges), root_origin=root)
                if sub.b != len(chosen):
                    continue
                out.append(Subgraph(self, tuple(chosen), tuple(e.name for e in self.edges
                                                               if e.name in edges),
                                    tuple(v for v in self.vertices if v in vertices), sub, root))
        return out

    def to_dict(self) -> dict:
        T, B = self.path_matrix(), self.incidence_matrix()
        return {
            "topology": format_topology(self),
            "root": self.root,
            "vertices": self.vertices,
            "joints": [{"name": j.name, "type": j.type, "edge": j.edge} for j in self.joints],
            "edges": [{"name": e.name, "from": e.tail, "to": e.head, "chain": e.chain,
                       "joints": [j.name for j in e.joints]} for e in self.edges],
            "end_effectors": [{"name": ee.name, "vertex": ee.vertex,
                               "joints": [j.name for j in ee.joints]} for ee in self.end_effectors],
            "path_matrix": T.to_dict(),
            "incidence_matrix": B.to_dict(),
        }


@record(frozen=True)
class LabelledMatrix:
    rows: list
    columns: list
    data: np.ndarray

    def to_dict(self) -> dict:
        return {"rows": list(self.rows), "columns": list(self.columns),
                "data": self.data.astype(int).tolist()}

    def format(self) -> str:
        width = max(len(c) for c in self.columns + self.rows) + 1
        lines = [" " * width + "".join(f"{c:>{width}}" for c in self.columns)]
        for r, row in zip(self.rows, self.data):
            lines.append(f"{r:<{width}}" + "".join(f"{int(x):>{width}}" for x in row))
        return "\n".join(lines)


@record(frozen=True)
class Rerooting:
    """A tree re-rooted at an end-effector, with the maps back to the original.

    The task poses undergo Eq. 1, ``P*_i = P_j^-1 P_i``; the old base becomes an
    end-effector whose poses are ``P_j^-1``.
    """

    original: Topology
    root_end_effector: str
    topology: Topology

    @property
    def end_effector_origin(self) -> dict:
        return {ee.name: ee.origin for ee in self.topology.end_effectors}

    @property
    def joint_origin(self) -> dict:
        return {j.name: j.origin for j in self.topology.joints}

    def transform_poses(self, poses: dict) -> dict:
        """Eq. 1 on a task: ``poses`` maps original end-effector names to lists of
        unit dual quaternions; returns the poses of the re-rooted end-effectors."""
        Pj = [np.asarray(p, dtype=float) for p in poses[self.root_end_effector]]
        local = {ee.origin or ee.name: ee.name for ee in self.original.end_effectors}
        out = {}
        for ee in self.topology.end_effectors:
            if ee.origin == self.original.root_origin:
                out[ee.name] = [np.array(dq.dqconj(p)) for p in Pj]
            else:
                out[ee.name] = [np.array(dq.dqmul(dq.dqconj(pj), np.asarray(pi, dtype=float)))
                                for pj, pi in zip(Pj, poses[local[ee.origin]])]
        return out


@record(frozen=True)
class Subgraph:
    """A proper subgraph (Eqs. 44-45): the end-effectors kept, the edges E_i and
    vertices B_i (with the root) in the parent's names, and the contracted tree.
    ``root`` is the parent's terminal it is rooted at (``base`` unless re-rooted)."""

    parent: Topology
    end_effectors: tuple
    edges: tuple
    vertices: tuple
    topology: Topology
    root: str = BASE

    @property
    def terminals(self) -> frozenset:
        """The root and end-effectors, in the parent's names: the mechanism it is."""
        return frozenset(self.end_effectors) | {self.root}


def _restricted_shape(t: Topology, root: str, keep: set) -> Branch:
    """The tree seen from ``root`` through the edges in ``keep``, as a Branch.

    Chains walked against their original direction are reversed; every joint
    and every leaf remembers what it stood for in ``t``.
    """
    und = t.graph.to_undirected(as_view=True)
    order = {v: i for i, v in enumerate(t.vertices)}
    leaf_name = {ee.vertex: ee.origin or ee.name for ee in t.end_effectors}
    leaf_name[t.root] = t.root_origin  # used only where the old root ends up a leaf

    def origin_of(j: Joint, reversed_: bool) -> tuple:
        name, was_reversed = j.origin or (j.name, False)
        return (name, was_reversed != reversed_)

    def walk(v: str, came_from) -> Branch:
        neighbours = [u for u in und.neighbors(v)
                      if u != came_from and und.edges[v, u]["name"] in keep]
        # the edge towards the old root first, then the children left to right
        neighbours.sort(key=lambda u: (not t.graph.has_edge(u, v), order[u]))
        children = []
        for u in neighbours:
            edge = und.edges[v, u]["edge"]
            forward = edge.tail == v
            joints = edge.joints if forward else tuple(reversed(edge.joints))
            sub = walk(u, v)
            children.append(Branch(tuple(j.type for j in joints) + sub.chain, sub.children,
                                   tuple(origin_of(j, not forward) for j in joints) + sub.origins,
                                   None if sub.children else leaf_name[u]))
        return Branch((), tuple(children))

    return walk(root, None)


def format_topology(t: Topology) -> str:
    """The canonical text of a tree: ``parse(format_topology(t)) == t``."""

    def fmt(branch: Branch) -> str:
        text = format_chain(branch.chain)
        if branch.children:
            inner = ",".join(fmt(c) for c in branch.children)
            text = f"{text}-({inner})" if text else f"({inner})"
        return text

    return fmt(t.shape)


def parse(text: str) -> Topology:
    """Parse topology text (DESIGN.md section 2) into a contracted :class:`Topology`.
    A text with a kinematic loop is refused here, at the loop's column: a tree is what
    the equations take, and :mod:`treesynth_cas.loops` reduces a graph to one."""
    from .parse import Loop, TopologyError, has_loops
    b = parse_branches(text)
    if has_loops(b):
        def first(br):
            for c in br.chain:
                if isinstance(c, Loop):
                    return c
            return next((f for f in map(first, br.children) if f), None)
        raise TopologyError("a kinematic loop: this takes a tree (`treesynth analyze` shows "
                            "the tree the loops become)", text, first(b).column)
    return Topology(b)
