"""A solution's parts solved again with the rest of it held: the other roots they have.

Hold every joint of a solution but those of one part -- what lies above a body, or a
branch below it (:func:`~.combine.bodies`) -- and the part must still make the motions
the rest asks of it: a smaller system, square in its own unknowns, whose other roots
are other solutions of the whole.  On the Table 5 task the wrist RR and the finger RR
are such parts, each an RR dyad through the displacements it must make, which has two
roots (its Bennett partner, Perez and McCarthy 2003); with the combinations
(:mod:`.combine`) one start's root then gives the four solutions that move the
wrist's last body alike.

A part is tried only if it is exactly determined once the rest is held (as many
conditions as unknowns, :func:`conditions`: an overdetermined part's root is
generically its only one), has at least two joints (one joint between two held bodies
is fixed by their relative motions) and at most half the unknowns (a larger one costs
about what a new start does).  Each try draws the part's joints from its
own stream -- ``treesynth-part/<seed>/<mechanism>/<part>/<try>``, named by the root's
canonical key (:meth:`PartSolver.name`), so that a start's results still depend only on
(seed, start) and a process that meets a root again gives what its parts gave the first
time without solving them again (``StartRunner``) -- and runs the C loop of
:mod:`.native` on the part's unknowns alone, rotation rows first as ``oriented``
does; at most PART_TRIES tries a part, stopping at its first new root.  Systems with
design constraints are left out (their parts' joints are coupled by the constraints'
rows and unknowns).
"""

from __future__ import annotations

import numpy as np

from ..files import sha256
from .combine import bodies
from .identity import joint_keys, merge_tolerance
from .lm import MAX_ITER, _gtol, _weights
from .starts import StartStream

# Tries a part gets for each root before it is given up on: chosen on random tasks of
# RR-(RR,R,R) and R-(RR,RR,R) (seeds 201-208, never measured on; 3, 4 and 6 gave about the
# same there, 2 less; docs/speed.md): a try lands on the other root of an RR dyad half of
# the time.  (Without the rotation rows first the same CPU on those tasks: kept, as oriented.)
PART_TRIES = 4
TOL = 1e-9           # the loop's stopping residual, as the local methods'


def parts(system) -> list:
    """(joint names, mask of their unknowns) of every part tried, smallest first: the
    parts of at least two joints and at most half the unknowns that are exactly
    determined once the rest is held (:func:`conditions` equal to their unknowns).
    Kept on the system (a run builds one runner per process)."""
    got = getattr(system, "_parts", None)
    if got is None:
        got = system._parts = _parts(system)
    return got


def _parts(system) -> list:
    L = system.layout
    order = [b.joint for b in L.blocks]
    support = _row_joints(system)
    out, seen = [], set()
    for body in bodies(system.topology):
        below = {j for br in body.branches for j in br}
        for slot, through in [(tuple(j for j in order if j not in below), below),
                              *((br, None) for br in body.branches)]:
            if len(slot) < 2 or slot in seen:
                continue
            seen.add(slot)
            mask = np.zeros(L.n_x)
            for j in slot:
                mask[L.columns(j)] = 1
            n = int(mask.sum())
            if n <= L.n_x // 2 and conditions(system, slot, through, support) == n:
                out.append((slot, mask))
    return sorted(out, key=lambda p: p[1].sum())


def _row_joints(system) -> list:
    """The joints each row of r involves (from the Jacobian's sparsity)."""
    L = system.layout
    joint_of = {c: b.joint for b in L.blocks for c in L.columns(b.joint)}
    from .native import jacobian_pattern
    (m, _), rows, cols = jacobian_pattern(system)
    out = [set() for _ in range(m)]
    for k, c in zip(rows.tolist(), cols.tolist()):
        if c in joint_of:
            out[k].add(joint_of[c])
    return out


def conditions(system, slot, through=None, support=None) -> int:
    """How many independent conditions the joints of ``slot`` must meet when the rest
    of the mechanism is held: the rows that involve them alone (their joints'
    constraints), each end-effector's design rows (Eq. 35: ``rows_per_position`` at
    each of the m - 1 displacements) whose path meets the slot, and -- for what lies
    above a body, ``through`` the joints below it -- the 6 (m - 1) numbers of that
    body's displacements for all the end-effectors below it together, which the held
    branches below fix.  A part is exactly determined when this equals its unknowns
    (Table 5's wrist and finger RR: 2 x 6 + 4 = 16); with more it is overdetermined
    and its root, generically, the only one (a 3R finger at 9 positions: 8 x 6 + 6 = 54
    against 42 unknowns)."""
    L, m = system.layout, system.m
    m = m + L.n_specs          # a velocity or an acceleration adds what a position adds
    support = _row_joints(system) if support is None else support
    inside = set(slot)
    own = sum(1 for joints in support if joints and joints <= inside)
    task, below = 0, False
    for ee, rows in zip(system.topology.end_effectors, L.rows_per_position):
        path = {j.name for j in ee.joints}
        if not path & inside:
            continue
        if through is not None and path & through:
            below = True
        else:
            task += rows * (m - 1)
    return own + task + (6 * (m - 1) if below else 0)


def applicable(problem, method: str) -> bool:
    """Parts are solved again after the dense LM methods' roots, on square systems
    without design constraints whose library has the loop on a part.  A mixed task's part
    has its joints' rates among its columns (before they were, its parts were held to the
    old rates, and on the 12-joint tree's 3 + 3 + 3 took half of a run's time and found
    nothing, docs/mixed.md)."""
    s = problem.system
    return (method in ("oriented", "lm") and problem.clm is not None
            and getattr(problem.clm, "part", None) is not None and s.square
            and not s.layout.constraints and not s.layout.aux)


class PartSolver:
    """The other roots of a root's parts, for one problem: ``(x, key) -> [(part's joint
    names, x, r), ...]``, each converged and told apart from ``key`` (to be verified);
    its draws depend on the seed and the mechanism alone (:meth:`name`)."""

    def __init__(self, problem, seed: int, scale: float):
        from ..joints import JOINTS
        self.problem, self.seed, self.scale = problem, seed, scale
        self.parts = parts(problem.system)
        self.same = merge_tolerance(scale)
        L = problem.system.layout
        self._blocks = {b.joint: (b, JOINTS[b.type].model) for b in L.blocks}
        # where each joint's part of a canonical key lies (identity.canonical's order)
        ends, self._key_at = 0, {}
        for j, v in joint_keys(problem.system, np.ones(L.n_x)).items():
            self._key_at[j] = slice(ends, ends + len(v))
            ends += len(v)

    def _draw(self, x, slot, stream) -> np.ndarray:
        """x with the joints of ``slot`` drawn at random, as a start draws them."""
        s = self.problem.system
        L = s.layout
        y = np.array(x, dtype=float)
        for j in slot:
            b, model = self._blocks[j]
            u = model.random(stream, self.scale)
            for name, start, size in b.structural:
                y[start:start + size] = np.ravel(u[name])[:size]
            for k in range(2, s.m + 1):
                v = model.random_values(stream, self.scale, u)
                for i in range(b.per_position):
                    y[L.q_index(j, k, i)] = v[i]
            for i in range(b.per_position):     # a mixed task's rates: from 0, as a start's
                y[L.rate_track(j, i)] = 0.0
        return y

    def name(self, key) -> str:
        """The name of the mechanism of canonical ``key`` in the parts' streams: its key on a
        grid of the merge tolerance, hashed -- the same for every start that reaches it
        (but for a key within rounding of a grid line), so that what its parts give does
        not depend on which start got there, and a process can keep it."""
        grid = np.round(np.asarray(key, dtype=float) / self.same).astype(np.int64)
        return sha256(grid.tobytes()).hexdigest()[:20]

    def __call__(self, x, key) -> list:
        P = self.problem
        out = []
        name = self.name(key)
        w = _weights(P)                 # a mixed task's rows in its time unit, else None
        rotation = P.rotation_weights if w is None else P.rotation_weights * w
        for n, (slot, mask) in enumerate(self.parts):
            for t in range(PART_TRIES):
                stream = StartStream(f"treesynth-part/{self.seed}/{name}/{n}/{t}")
                y = self._draw(x, slot, stream)
                status, y, _ = P.clm(P.task, y, MAX_ITER, TOL, rotation, 0.0, mask)
                if status == 3:
                    continue
                status, y, _ = P.clm(P.task, y, MAX_ITER, TOL, w, _gtol(P), mask)
                r = P.r(y)
                if not np.max(np.abs(r if w is None else r * w)) <= TOL:
                    continue
                got = joint_keys(P.system, y, slot)
                if max(float(np.max(np.abs(v - key[self._key_at[j]]))) for j, v in got.items()) \
                        > self.same:
                    out.append((slot, y, r))
                    break
        return out
