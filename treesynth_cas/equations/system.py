"""The compiled design system: residual, Jacobian and forward kinematics at any task,
and the conversions between x and mechanisms."""

from __future__ import annotations


import numpy as np

from .. import dualquat as dq
from ..joints import JOINTS
from ..topology import Topology
from .layout import Layout, _axis_of, _locus_name, _plan, gauge_of


class DesignSystem:
    """The compiled design equations of one topology at m positions.

    ``residual(x, task) -> r``, ``jacobian(x, task) -> (r, J)`` and
    ``fk(x) -> poses`` are CasADi Functions with named inputs and outputs;
    ``layout`` names every scalar of x, task and r.  A system loaded from the cache
    (:func:`~treesynth_cas.codegen.load`) makes its Functions when first asked for
    (``functions``: a callable giving the three, ``shape`` the Jacobian's): a solve that
    runs on the compiled library through ctypes never imports CasADi.
    """

    def __init__(self, topology: Topology, m: int, layout: Layout, residual=None, jacobian=None,
                 fk=None, counts=None, name: str = None, functions=None, shape=None):
        self.name = name
        self.topology = topology
        self.m = m
        self.layout = layout
        self._fns = (residual, jacobian, fk) if functions is None else None
        self._make = functions
        self._shape = tuple(shape) if shape is not None else None
        self.counts = counts

    def _functions(self) -> tuple:
        if self._fns is None:
            self._fns = tuple(self._make())
        return self._fns

    @property
    def residual(self):
        return self._functions()[0]

    @property
    def jacobian(self):
        return self._functions()[1]

    @property
    def fk(self):
        return self._functions()[2]

    @property
    def shape(self) -> tuple:
        if self._shape is None:
            self._shape = tuple(self.jacobian.sparsity_out(1).shape)
        return self._shape

    @property
    def square(self) -> bool:
        rows, cols = self.shape
        return rows == cols

    @property
    def topology_m(self):
        """The topology's m (Eq. 42) as an exact fraction: from the counts, or from the
        manifest of a system loaded from the cache; None where it has none (oo)."""
        from fractions import Fraction
        c = self.counts
        m = c.m if c is not None else \
            ((getattr(self, "manifest", None) or {}).get("counts") or {}).get("m")
        try:
            return None if m is None else Fraction(str(m))
        except (ValueError, ZeroDivisionError):
            return None

    @property
    def exact(self) -> bool:
        """The system is at the topology's own m (Eq. 42): a task it solves is reached
        exactly, and a point that misses it is no solution, square system or not."""
        return self.topology_m == self.m

    @property
    def below(self) -> bool:
        """Fewer positions than the topology's m (Eq. 42): the designs that reach a task
        form a family, each member reaching it exactly (issue 30: the motion conditions
        choose among them)."""
        m = self.topology_m
        return m is not None and self.m < m

    @property
    def least_squares(self) -> bool:
        """More positions than the topology's m (or a topology with none): a task is
        reached in the least-squares sense, every design approximate."""
        return not self.square and not self.exact and not self.below

    @property
    def gauge(self) -> int:
        """Freedoms of x that change no motion, left after the normalization rows: see
        :func:`gauge_of`."""
        if self.counts is None:
            return None
        return gauge_of(self.layout, self.counts)[0]

    # -- numbers in and out ---------------------------------------------------------
    def task_vector(self, poses: dict, rates=None) -> np.ndarray:
        """Absolute poses {E1: [8-vectors, m of them], ...} -> the task input.  ``rates``
        (a mixed task's velocities and accelerations) is read by a mixed system
        (:mod:`.mixed`); a pose system has no rows for them."""
        out = []
        for ee in self.layout.end_effectors:
            ps = poses[ee]
            if len(ps) != self.m:
                raise ValueError(f"{ee} has {len(ps)} poses; this system takes {self.m}")
            out += [float(c) for p in ps for c in p]
        return np.array(out)

    def x_vector(self, joints: dict) -> np.ndarray:
        """Mechanism -> x.  ``joints`` maps joint names to (unknowns, values) with
        ``values[k - 2]`` the joint's values at position k."""
        L = self.layout
        x = np.zeros(L.n_x)
        for b in L.blocks:
            un, values = joints[b.joint]
            for name, start, size in b.structural:
                x[start:start + size] = np.ravel(un[name])[:size]
            if len(values) != self.m - 1:
                raise ValueError(f"{b.joint} has values at {len(values)} positions; "
                                 f"this system takes {self.m - 1} (k = 2..{self.m})")
            for k, v in enumerate(values, start=2):
                for i in range(b.per_position):
                    x[L.q_index(b.joint, k, i)] = v[i]
        return self.with_aux(x)

    def with_aux(self, x) -> np.ndarray:
        """x with the constraints' own unknowns (the common point of concurrent axes)
        set from its lines: the point nearest to all of them."""
        plan = _plan(self.layout)
        if not plan or not self.layout.aux:
            return x
        from ..constraints import nearest_point
        x = np.array(x, dtype=float)
        axis_of = _axis_of(self.layout, x)
        where = {name: (start, size) for name, start, size in self.layout.aux}
        for i, (members, p) in enumerate(plan.points):
            if p is None:
                lines = []
                for j in members:
                    sv, s0 = (np.asarray(v, dtype=float) for v in axis_of(j))
                    n = np.linalg.norm(sv)
                    lines.append((sv / n, s0 / n - (sv @ s0) / n ** 3 * sv))
                start, size = where[f"point{i}"]
                x[start:start + size] = nearest_point(lines)
        return x

    @property
    def constraints(self) -> list:
        """The design constraints of the system, as task-file objects."""
        return list(self.layout.constraints)

    def check_task(self, poses: dict, tol: float = 1e-8) -> None:
        """Raise ValueError naming the end-effector and pose where a task leaves the
        locus space the design constraints give a path (planar about z, spherical about
        a point): its design rows read only that space, so such a pose could not be told
        from a reachable one."""
        L = self.layout
        for i, ee in enumerate(L.end_effectors):
            P = L.projections[i] if L.projections else None
            if P is None:
                continue
            B = np.asarray(P, dtype=float)
            first = np.asarray(poses[ee][0], dtype=float)
            for k, pose in enumerate(poses[ee][1:], start=2):
                D = np.asarray(dq.dqmul(np.asarray(pose, dtype=float), dq.dqconj(first)))
                v = D[[1, 2, 3, 5, 6, 7]]
                off = float(np.linalg.norm(v - B.T @ (B @ v)))
                if off > tol * max(1.0, float(np.linalg.norm(v))):
                    raise ValueError(
                        f"{ee}, pose {k}: the design constraints make the locus space of its "
                        f"path {_locus_name(B)}, and the motion from pose 1 to pose {k} leaves "
                        f"it (by {off:.3g}): no mechanism with these constraints reaches it")

    def joints_of(self, x) -> dict:
        """Inverse of :meth:`x_vector`."""
        L = self.layout
        x = np.asarray(x, dtype=float).ravel()
        out = {}
        for b in L.blocks:
            un = {name: x[start:start + size].copy() for name, start, size in b.structural}
            values = [[x[L.q_index(b.joint, k, i)] for i in range(b.per_position)]
                      for k in range(2, self.m + 1)]
            out[b.joint] = (un, values)
        return out

    def mechanism(self, x) -> list:
        """x -> the joints of the solutions format (DESIGN.md section 3)."""
        return [{"name": name, "type": self.layout.block(name).type,
                 "screws": JOINTS[self.layout.block(name).type].model.screws(un, values)}
                for name, (un, values) in self.joints_of(x).items()]

    def x_from_mechanism(self, joints: list) -> np.ndarray:
        """Solutions-format joints -> x."""
        by_name = {j["name"]: j for j in joints}
        parsed = {}
        for b in self.layout.blocks:
            if b.joint not in by_name:
                raise KeyError(f"the mechanism has no joint {b.joint}")
            parsed[b.joint] = JOINTS[b.type].model.from_screws(by_name[b.joint]["screws"])
        return self.x_vector(parsed)

    def max_residual(self, x, task) -> float:
        return float(np.max(np.abs(np.asarray(self.residual(x, task)))))

    def expand(self) -> "DesignSystem":
        """The same Functions as SX graphs (every map unrolled): the SX virtual machine."""
        return DesignSystem(self.topology, self.m, self.layout, self.residual.expand(),
                            self.jacobian.expand(), self.fk.expand(), self.counts, self.name)
