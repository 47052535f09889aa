"""What makes two roots one mechanism: normal form, canonical key, merge.

Descriptions of the same mechanism merge: each joint is compared through its lines
with the sign fixed and its motion at every position as a dual quaternion with the
sign fixed, which absorbs ``(s, s0, theta) -> (-s, -s0, -theta)``, angles modulo
2 pi and ``Q -> -Q``.  The merge keeps the description of the earliest start, so
the set found, its hits and first starts depend only on which starts ran, not on
the order their results arrive in.
"""

from __future__ import annotations

import math

import numpy as np

from ..joints import JOINTS
from .solutions import Solution


def largest_sign(v) -> float:
    """-1 if the component of ``v`` largest in size (the first such) is negative, else 1."""
    return -1.0 if v[max(range(len(v)), key=lambda i: abs(v[i]))] < 0 else 1.0


def joint_keys(system, x, joints=None) -> dict:
    """Per joint (of ``joints``, default all), the part of the canonical key that
    describes it (its sign-fixed lines, its other unknowns, its sign-fixed motion at every
    position); the same for x and its :func:`normal_form`.  Worked out on plain
    floats: through the catalogue's algebra numpy scalars cost several times more per
    operation (a Table 5 key 0.34 ms that way; the starts and every combination take one)."""
    L = system.layout
    xs = np.asarray(x, dtype=float).ravel().tolist()
    out = {}
    for b in L.blocks if joints is None else [L.block(j) for j in joints]:
        model = JOINTS[b.type].model
        u = {name: xs[start:start + size] for name, start, size in b.structural}
        parts, on_a_line = [], set()
        for key, partner, _ in model.lines:
            sign = largest_sign(u[key])
            parts += [sign * c for c in u[key]] + ([sign * c for c in u[partner]] if partner else [])
            on_a_line |= {key, partner}
        for k, v in u.items():
            if k not in on_a_line:
                parts += v
        tracks = [xs[L.value_track(b.joint, i)] for i in range(b.per_position)]
        for q in (zip(*tracks) if tracks else [()] * (system.m - 1)):
            motion = [float(c) for c in model.motion(u, q, math.cos, math.sin)]
            sign = largest_sign(motion)
            parts += [sign * c for c in motion]
        out[b.joint] = np.array(parts)
    return out


def canonical(system, x) -> np.ndarray:
    """A description of the mechanism that is the same for every x describing it."""
    return np.concatenate(list(joint_keys(system, x).values()))


def normal_form(system, x) -> np.ndarray:
    """The same mechanism written with each line's largest direction component
    positive (``(s, s0, theta) -> (-s, -s0, -theta)``) and revolute angles in
    (-pi, pi] (not the helical angle: it drives the slide).  On a list of floats, as
    :func:`joint_keys`."""
    xs = np.asarray(x, dtype=float).ravel().tolist()
    L = system.layout
    # lines written s_B = s_A by a parallel constraint turn over with their group's first
    head = {j: g[0] for g in L.sign_groups for j in g}
    pinned = set(L.pinned)
    rates = L.n_specs > 0           # a mixed task's rates turn with their lines

    def first_direction(joint):
        blk = L.block(joint)
        key = JOINTS[blk.type].model.lines[0][0]
        start, size = next((st, sz) for name, st, sz in blk.structural if name == key)
        return xs[start:start + size]
    turn = {g[0]: largest_sign(first_direction(g[0])) < 0 for g in L.sign_groups}

    def flip(where):
        xs[where] = [-v for v in xs[where]]
    for b in L.blocks:
        model = JOINTS[b.type].model
        where = {name: (start, size) for name, start, size in b.structural}
        for key, partner, flips in model.lines:
            start, size = where[key]
            if b.joint in pinned:
                continue        # s = v: turning it over would break its constraint row
            if b.joint in head:
                if not turn[head[b.joint]]:
                    continue
            elif largest_sign(xs[start:start + size]) > 0:
                continue
            flip(slice(start, start + size))
            if partner:
                p0, n0 = where[partner]
                flip(slice(p0, p0 + n0))
            for i in flips:
                flip(L.value_track(b.joint, i))
                if rates:
                    flip(L.rate_track(b.joint, i))
        for i in model.angles:
            at = L.value_track(b.joint, i)
            xs[at] = [math.remainder(v, 2 * math.pi) for v in xs[at]]
    return np.array(xs)


def merge_tolerance(scale: float) -> float:
    """How close two canonical keys (or parts of them) are when they describe one
    mechanism, for a task of this scale."""
    return 1e-6 * max(1.0, scale)


def same_mechanism(a: np.ndarray, b: np.ndarray, scale: float) -> bool:
    return float(np.max(np.abs(a - b))) <= merge_tolerance(scale)


class Collector:
    """The distinct solutions of a run, merged as the starts' results arrive; with a
    ``combiner`` (:class:`~.combine.Combiner`), also those its combinations add."""

    def __init__(self, system, scale, approximate, combiner=None):
        self.system, self.scale, self.approximate = system, scale, approximate
        self.direct, self.keys = [], []       # what the starts found themselves
        self.combiner = combiner
        # the combinations as the run goes (in the order results arrive), and the set
        # of those a start has reached since
        self._live = combiner.start() if combiner is not None else None
        self._reached = set()
        self._combined = []
        self.done = self.converged = 0
        self.first_found_after = []
        self._early = {}            # start -> ordinals of its roots merged before its result
        # starts whose result came: the pool's queue of early roots and its results'
        # pipe are not ordered, so a start's early roots can come after its result.  Those
        # below ``_below`` all came; the set holds the rest (the starts are drawn in order,
        # so it stays as small as the starts running out of order)
        self._finished, self._below = set(), 0
        self.workers = 1            # where the run's starts run now (the progress line)

    @property
    def found(self) -> list:
        """The starts' own solutions, then the combinations made so far."""
        return self.direct + self._combined

    def final(self) -> list:
        """:attr:`found` with the combinations made afresh from the starts' own solutions
        in the order of their first starts: the same wherever the starts ran.  A start
        cut short after it reported roots counts as done."""
        self.done += len(self._early)
        self._early.clear()
        if self.combiner is None:
            return list(self.direct)
        ordered = sorted(zip(self.direct, self.keys), key=lambda sk: sk[0].first_start)
        self._combined = self.combiner.closure([s for s, _ in ordered],
                                               [k for _, k in ordered], self.done)
        return self.direct + self._combined

    @property
    def found_after(self) -> list:
        """Starts done when each of :attr:`found` first appeared."""
        return list(self.first_found_after) + [s.made_at for s in self._combined]

    def add(self, index, results):
        """The solutions of start ``index`` (none if it failed): (x, residual,
        condition, canonical key) each, and for another root of a part of one of them
        (:mod:`.partners`) a fifth item, (the part's joints, that root's key); those
        it reported early (:meth:`add_early`) are its first ones and are not counted
        again."""
        self.done += 1
        self._finished.add(index)
        while self._below in self._finished:
            self._finished.discard(self._below)
            self._below += 1
        early = self._early.pop(index, None)
        if early is None and not results:
            return
        if early is None:
            self.converged += 1
        for n, item in enumerate(results):
            if early is None or n not in early:
                self._merge(index, *item)
        self._combine()

    def _combine(self):
        if self._live is not None:      # the running closure: each new one against all
            self._live.run(self.done)
            self._combined = [s for s in self._live.new if id(s) not in self._reached]

    def add_early(self, items):
        """Roots running starts reported before their results: ``(index, ordinal,
        (x, residual, condition, key[, part]))`` each (a start run again after its worker
        died reports them again: each is merged once).  The start is not done until its
        result comes; it counts as converged from its first root.  Roots that come
        after their start's result are in that result already: dropped."""
        for index, n, item in items:
            if index < self._below or index in self._finished:
                continue
            early = self._early.setdefault(index, set())
            if n in early:
                continue
            if not early:
                self.converged += 1
            early.add(n)
            self._merge(index, *item)
        self._combine()

    def _partner(self, part):
        """(joint names, the Solution of the root whose part gave it), or None."""
        if part is None:
            return None
        names, root_key = part
        src = next((sol for sol, k in zip(self.direct, self.keys)
                    if same_mechanism(k, root_key, self.scale)), None)
        return (tuple(names), src) if src is not None else None

    def _merge(self, index, x, res, cond, key, part=None):
        for n, (sol, k) in enumerate(zip(self.direct, self.keys)):
            if same_mechanism(k, key, self.scale):
                if part is None:
                    sol.hits += 1
                elif sol.hits or index >= sol.first_start:
                    return                  # a part solved again: no start's arrival
                # the description of the earliest start that reached it, else of the
                # earliest whose part gave it: the same whatever order results came in
                if index < sol.first_start or (part is None and sol.hits == 1):
                    sol.x, sol.residual, sol.jacobian_condition, sol.first_start = x, res, cond, index
                    sol.partner = self._partner(part)
                    self.keys[n] = key
                return
        sol = Solution(x, res, cond, 0 if part is not None else 1, index, self.approximate)
        sol.partner = self._partner(part)
        self.direct.append(sol)
        self.keys.append(key)
        self.first_found_after.append(self.done)
        if self._live is not None:
            j = self._live.known(key)
            if j < 0:
                self._live.add(self.direct[-1], key)
            else:                           # a combination a start has now reached
                self._reached.add(id(self._live.items[j].solution))
