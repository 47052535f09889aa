"""Solutions that move a body alike exchange what hangs below it.

Along every path the design equations (Eq. 35) read the product of the joints' motions
from the root: a body's displacement D_b(k) at each position k, then the motions of
the joints after it.  If two solutions move a body b the same way at every position
(D_b^A(k) = D_b^B(k), up to the sign of the dual quaternion), each branch below b
closes its loop through D_b alone, so A with a branch of b taken from B is a solution
too: the branches below a body, and what lies above it, combine freely among the
solutions that share its motion.  On the Table 5 task the 8 solutions are such a
product, 2 x 2 x 2: two motions of the wrist's last body (the single-R fingers fix it),
and for each two wrists and two fingers RR (each an RR dyad through the displacements
it must make, which has 2 solutions), so that every start that finds one of the 8
also gives the others it combines with.

The combinations are a function of the solutions the starts found alone
(:func:`closure`): the same set, descriptions and order for the same starts wherever
they ran.  Every combination is polished and verified like a start's root
(:func:`~treesynth_cas.solver.verify.verified`): a design constraint or gauge row
across a branch, or a motion that only looked alike, fails there.
"""

from __future__ import annotations

import itertools

import numpy as np

from .. import dualquat as dq
from ..records import field, record
from .identity import canonical, joint_keys, largest_sign, merge_tolerance, normal_form
from .solutions import Solution
from .verify import verified


@record(frozen=True)
class Body:
    """A body of the tree: the joints from the root to it, and the branches below it
    (each a tuple of joint names: what closes its loops through this body alone)."""

    name: str
    path: tuple
    branches: tuple


def bodies(topology) -> list:
    """Every body below which something can be exchanged: the base if several edges
    leave it, and the body after each joint that is not at an end-effector."""
    below = {}

    def subtree(vertex):
        if vertex not in below:
            out = []
            for e in topology.edges:
                if e.tail == vertex:
                    out += [j.name for j in e.joints] + subtree(e.head)
            below[vertex] = out
        return below[vertex]

    def leaving(vertex):
        return [tuple([j.name for j in e.joints] + subtree(e.head))
                for e in topology.edges if e.tail == vertex]

    out = []
    root = leaving(topology.root)
    if len(root) > 1:
        out.append(Body(topology.root, (), tuple(root)))
    for e in topology.edges:
        path = tuple(j.name for edge in topology.edges_to(e.tail) for j in edge.joints)
        names = [j.name for j in e.joints]
        for i, name in enumerate(names):
            up = path + tuple(names[:i + 1])
            if i + 1 < len(names):
                branches = (tuple(names[i + 1:] + subtree(e.head)),)
            else:
                branches = tuple(leaving(e.head))
            if branches:
                out.append(Body(f"after {name}", up, branches))
    return out


def _motion_products(path_motions: list) -> np.ndarray:
    """The product of the joints' motions (each an (m - 1) x 8 array, one row a
    position), sign-fixed row by row: the body's displacement at every position.  On
    plain floats, position by position: through the algebra a product on arrays of the
    positions costs 20 times more at Table 5's two positions (a third of combining)."""
    tracks = [M.tolist() for M in path_motions]
    out = []
    for k in range(len(tracks[0])):
        D = tracks[0][k]
        for T in tracks[1:]:
            D = dq.dqmul(D, T[k])
        sign = largest_sign(D)
        out.append([sign * c for c in D])
    return np.array(out)


@record
class _Item:
    """A solution as the closure sees it: its joints' keys and its bodies' motions."""

    solution: object
    joints: dict
    motions: list
    parts: dict = field(default_factory=dict)      # slot -> its joints' keys, end to end

    def part(self, slot: tuple) -> np.ndarray:
        """The keys of the joints of ``slot``, end to end (kept: every later solution
        compares its parts with this one's)."""
        if slot not in self.parts:
            self.parts[slot] = (np.concatenate([self.joints[j] for j in slot]) if slot
                                else np.zeros(0))
        return self.parts[slot]


class Combiner:
    """The combinations of a run's solutions, each verified once on ``problem`` (a
    :class:`~.problem.Problem`, or a function that builds it when first needed)."""

    def __init__(self, system, problem, scale: float):
        self.system, self._problem, self.scale = system, problem, scale
        self.bodies = bodies(system.topology)
        # motions closer than this are the same, as the merge's keys are
        self.tolerance = merge_tolerance(scale)
        self.order = [b.joint for b in system.layout.blocks]
        # where each joint's part sits in a canonical key; its last 8 (m - 1) numbers
        # are its motion at each position, sign-fixed (identity.joint_keys)
        sizes = [len(v) for v in joint_keys(system, np.ones(system.layout.n_x)).values()]
        ends = np.cumsum(sizes)
        self._slices = {j: slice(int(e - n), int(e)) for j, n, e in zip(self.order, sizes, ends)}
        self._same = merge_tolerance(scale)        # parts and keys, as same_mechanism's
        self._parts = {}            # bytes of a key -> (joint keys, body motions)
        self._checked = {}          # bytes of an assembled x -> (x, residual, condition, key)
        self._made_at = {}          # bytes of an assembled x -> starts done when first made

    @property
    def problem(self):
        if callable(self._problem):
            self._problem = self._problem()
        return self._problem

    def _item(self, sol, key: np.ndarray) -> _Item:
        tag = key.tobytes()
        if tag not in self._parts:
            joints = {j: key[sl] for j, sl in self._slices.items()}
            motion = {j: v[len(v) - 8 * (self.system.m - 1):].reshape(-1, 8)
                      for j, v in joints.items()}
            self._parts[tag] = (joints, [
                _motion_products([motion[j] for j in b.path]).ravel() if b.path else np.zeros(0)
                for b in self.bodies])
        return _Item(sol, *self._parts[tag])

    def start(self) -> "Closure":
        """An empty :class:`Closure` to add a run's solutions to as they come."""
        return Closure(self)

    def closure(self, found: list, keys: list, done: int = 0) -> list:
        """The solutions that combinations of ``found`` (the starts' own, in the order of
        their first starts, with their canonical keys) add, each a
        :class:`~.solutions.Solution` with ``hits`` 0 and ``combined`` saying which
        joints came from which solution.  A pure function of ``found``; ``done`` (the
        starts run so far) is recorded where a combination is first made."""
        state = Closure(self)
        for sol, key in zip(found, keys):
            state.add(sol, key)
        return state.run(done)

    def _assemble(self, combo: dict, done: int):
        """(the solution made of each joint's member in ``combo``, polished and verified,
        its canonical key), or None if it is not one."""
        L = self.system.layout
        base = combo[self.order[0]]
        x = np.array(base.solution.x, dtype=float)
        for name in self.order:
            if combo[name] is base:
                continue
            at = L.columns(name)
            x[at] = combo[name].solution.x[at]
        tag = x.tobytes()
        if tag not in self._checked:
            self._made_at[tag] = done
            with np.errstate(all="ignore"):
                got = verified(self.problem, x, self.problem.r(x))
            if got is not None:
                xn = normal_form(self.system, got[0])
                got = (xn, got[1], got[2], canonical(self.system, xn))
            self._checked[tag] = got
        got = self._checked[tag]
        if got is None:
            return None
        members = {}                # each source with its joints, in the joints' order
        for name in self.order:
            members.setdefault(id(combo[name].solution), (combo[name].solution, []))[1].append(name)
        members = [(tuple(names), sol) for sol, names in members.values()]
        out = Solution(got[0], got[1], got[2], 0, max(s.first_start for _, s in members), False)
        out.combined = members
        out.made_at = self._made_at[tag]
        return out, got[3]


class Closure:
    """The combinations of solutions added one by one (:meth:`add`, then :meth:`run`):
    each new one is compared with those before it, body by body, and every way of
    putting the parts of a group that moves a body alike together is made once.  What
    it holds depends on the order solutions came in only to rounding (which member a
    part is copied from): :meth:`Combiner.closure` starts one afresh in a fixed order."""

    def __init__(self, combiner: Combiner):
        self.c = combiner
        self.items, self.new = [], []
        self.keys = np.zeros((0, 0))
        self.motions = [np.zeros((0, 0)) for _ in combiner.bodies]
        self._n = self._done = 0          # rows of keys / motions in use; items processed

    def _append(self, item: _Item, key: np.ndarray) -> None:
        n = self._n
        if n == len(self.keys):             # grow the stacked arrays by doubling
            grow = max(8, 2 * n)
            self.keys = np.vstack([self.keys.reshape(n, len(key)), np.zeros((grow - n, len(key)))])
            self.motions = [np.vstack([M.reshape(n, len(v)), np.zeros((grow - n, len(v)))])
                            for M, v in zip(self.motions, item.motions)]
        self.keys[n] = key
        for M, v in zip(self.motions, item.motions):
            M[n] = v
        self.items.append(item)
        self._n += 1

    def known(self, key: np.ndarray) -> int:
        """The index of an item describing the mechanism of ``key``, or -1."""
        if not self._n:
            return -1
        d = np.max(np.abs(self.keys[:self._n] - key), axis=1)
        j = int(np.argmin(d))
        return j if d[j] <= self.c._same else -1

    def add(self, sol, key: np.ndarray) -> None:
        self._append(self.c._item(sol, key), key)

    def run(self, done: int = 0) -> list:
        """Process what was added since the last call; the combinations it made."""
        c, made = self.c, []
        while self._done < len(self.items):
            i = self._done
            for bi, body in enumerate(c.bodies):
                M = self.motions[bi]
                if not M.shape[1]:
                    near = np.ones(i, dtype=bool)
                else:
                    near = np.max(np.abs(M[:i] - M[i]), axis=1) <= c.tolerance
                if not near.any():
                    continue
                group = [self.items[j] for j in np.flatnonzero(near)] + [self.items[i]]
                for combo in _combinations(body, group, c.order, c._same):
                    key = np.concatenate([combo[j].joints[j] for j in c.order])
                    if self.known(key) >= 0:
                        continue
                    got = c._assemble(combo, done)
                    if got is None or self.known(got[1]) >= 0:
                        continue
                    self._append(c._item(*got), got[1])
                    made.append(got[0])
            self._done += 1
        self.new += made
        return made


def _combinations(body: Body, group: list, order: list, tol: float):
    """Each way to take what lies above ``body``, and each branch below it, from the
    members of ``group`` (parts told apart by their joints' keys) with at least one part
    from its last member (the others' were made when their last came), other than a
    member whole: a dict joint -> member per combination."""
    inside = {j for br in body.branches for j in br}
    slots = [tuple(j for j in order if j not in inside)] + list(body.branches)
    choices = []
    for slot in slots:
        distinct = []
        for it in group:
            part = it.part(slot)
            if not any(np.max(np.abs(part - p), initial=0.0) <= tol for _, p in distinct):
                distinct.append((it, part))
        choices.append([(slot, it) for it, _ in distinct])
    newest = group[-1]
    for pick in itertools.product(*choices):
        used = {id(it) for slot, it in pick if slot}
        if len(used) > 1 and id(newest) in used:
            yield {j: it for slot, it in pick for j in slot}
