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


def _sign_fixed(v: np.ndarray) -> np.ndarray:
    i = int(np.argmax(np.abs(v)))
    return v if v[i] >= 0 else -v


def canonical(system, x) -> np.ndarray:
    """A description of the mechanism that is the same for every x describing it."""
    parts = []
    for name, (u, values) in system.joints_of(x).items():
        model = JOINTS[system.layout.block(name).type].model
        on_a_line = set()
        for key, partner, _ in model.lines:
            sign = 1.0 if u[key][int(np.argmax(np.abs(u[key])))] >= 0 else -1.0
            parts += [sign * u[key]] + ([sign * u[partner]] if partner else [])
            on_a_line |= {key, partner}
        parts += [np.asarray(v, dtype=float) for k, v in u.items() if k not in on_a_line]
        for vals in values:
            parts.append(_sign_fixed(np.array(model.motion(u, vals, np.cos, np.sin), dtype=float)))
    return np.concatenate([np.ravel(p) for p in parts])


def normal_form(system, x) -> np.ndarray:
    """The same mechanism written with each line's largest direction component
    positive (``(s, s0, theta) -> (-s, -s0, -theta)``) and revolute angles in
    (-pi, pi] (not the helical angle: it drives the slide)."""
    x = np.array(x, dtype=float)
    L = system.layout
    # lines written s_B = s_A by a parallel constraint turn over with their group's first
    head = {j: g[0] for g in L.sign_groups for j in g}
    pinned = set(L.pinned)

    def first_direction(joint):
        blk = L.block(joint)
        key = JOINTS[blk.type].model.lines[0][0]
        start, size = next((st, sz) for name, st, sz in blk.structural if name == key)
        return x[start:start + size]
    turn = {g[0]: first_direction(g[0])[int(np.argmax(np.abs(first_direction(g[0]))))] < 0
            for g in L.sign_groups}
    for b in L.blocks:
        model = JOINTS[b.type].model
        where = {name: (start, size) for name, start, size in b.structural}
        for key, partner, flips in model.lines:
            start, size = where[key]
            s = x[start:start + size]
            if b.joint in pinned:
                continue        # s = v: turning it over would break its constraint row
            if b.joint in head:
                if not turn[head[b.joint]]:
                    continue
            elif s[int(np.argmax(np.abs(s)))] >= 0:
                continue
            x[start:start + size] *= -1
            if partner:
                p0, n0 = where[partner]
                x[p0:p0 + n0] *= -1
            for k in range(2, system.m + 1):
                for i in flips:
                    x[L.q_index(b.joint, k, i)] *= -1
        for k in range(2, system.m + 1):
            for i in model.angles:
                j = L.q_index(b.joint, k, i)
                x[j] = math.remainder(x[j], 2 * math.pi)
    return x


def same_mechanism(a: np.ndarray, b: np.ndarray, scale: float) -> bool:
    return float(np.max(np.abs(a - b))) <= 1e-6 * max(1.0, scale)


class Collector:
    """The distinct solutions of a run, merged as the starts' results arrive."""

    def __init__(self, system, scale, approximate):
        self.system, self.scale, self.approximate = system, scale, approximate
        self.found, self.keys = [], []
        self.done = self.converged = 0
        self.first_found_after = []
        self.workers = 1            # where the run's starts run now (the progress line)

    def add(self, index, results):
        """The solutions of start ``index`` (none if it failed): (x, residual,
        condition, canonical key) each."""
        self.done += 1
        if not results:
            return
        self.converged += 1
        for x, res, cond, key in results:
            self._merge(index, x, res, cond, key)

    def _merge(self, index, x, res, cond, key):
        for sol, k in zip(self.found, self.keys):
            if same_mechanism(k, key, self.scale):
                sol.hits += 1
                if index < sol.first_start:     # keep the description of the earliest start
                    sol.x, sol.residual, sol.jacobian_condition, sol.first_start = x, res, cond, index
                return
        self.found.append(Solution(x, res, cond, 1, index, self.approximate))
        self.keys.append(key)
        self.first_found_after.append(self.done)
