"""The problem a local method solves: a design system at one task.

:class:`Problem` evaluates the residual r(x) of Eq. 35 with the joint constraints,
and (r, J), on the fastest path the system offers -- the generated library through
ctypes (:mod:`.native`) up to DENSE_LIMIT unknowns, CasADi's sparse Jacobian above --
and holds what the methods share: the C Levenberg-Marquardt loop, the rotation rows'
weights, the sparse linear solvers, each built once per problem.  :func:`prepare`
gives a system something fast to evaluate (the generated library, from the cache).
"""

from __future__ import annotations


import numpy as np

from ..files import warn
from .native import CompiledLM, NativeSystem

DENSE_LIMIT = 400       # unknowns: above, LM solves sparse systems instead of dense normal equations
# unknowns up to which LM runs the C loop of the generated library: its factorisation
# follows the arrowhead's runs (c/lm.c), so on the hand (832 unknowns) an LM solve from
# near a root takes 0.33-0.38 s against 3.5-8.3 s on the sparse Python path (docs/speed.md);
# its two n x n matrices cost 2 n^2 doubles (64 MB at this limit)
C_LM_LIMIT = 2000


class Problem:
    """``system`` (a :class:`~treesynth_cas.equations.DesignSystem`, compiled or not) at
    ``task`` (its task vector).  ``graph``: the CasADi graph of the same system, for the
    methods that need symbolic derivatives (Ipopt), when ``system`` is a loaded library."""

    def __init__(self, system, task: np.ndarray, graph=None, c_loop: bool = True):
        self.system, self.task, self.graph = system, np.asarray(task, dtype=float), graph
        self.square = system.square
        self.exact = system.exact
        self.below = system.below               # a family (issue 30)
        self.least_squares = system.least_squares
        self.n = system.layout.n_x
        self.dense = self.n <= DENSE_LIMIT      # dense normal equations, or sparse steps
        self.native = self.clm = None
        library = getattr(system, "library", None)
        if library and self.dense:
            self.native = NativeSystem(system, self.task)
        if library and c_loop and self.n <= C_LM_LIMIT:
            self.clm = CompiledLM(library, system.name)
        self._memo = {}
        self.on_root = None      # set by the start's runner: where report() sends
        self.conditions = None   # the motion conditions the fit method holds (fit.py)
        self.conditioned = False    # set by the fit: its end points keep their bounds

    def report(self, x, r) -> None:
        """A root found before the method ends (``staged``'s attempts): verified and
        handed on at once by whoever runs the start, so that a run sees it, and keeps
        it, before the start ends.  The method still returns it."""
        if self.on_root is not None:
            self.on_root(x, r)

    def memo(self, key: str, build):
        """What ``build()`` returns, built once per problem (a method's solver, say)."""
        if key not in self._memo:
            self._memo[key] = build()
        return self._memo[key]

    def rj(self, x):
        """(r, J) with J dense."""
        if self.native is not None:
            return self.native.rj(x)
        r, J = self.system.jacobian(x, self.task)
        return np.asarray(r).ravel(), np.asarray(J.full()) if hasattr(J, "full") else np.asarray(J)

    def r(self, x) -> np.ndarray:
        if self.native is not None:
            return self.native.r(x)
        return np.asarray(self.system.residual(x, self.task)).ravel()

    def sparse_jacobian(self, x, task=None):
        """(r, J) with J a CasADi sparse matrix (at another task if given)."""
        return self.system.jacobian(x, self.task if task is None else task)

    @property
    def rotation_weights(self) -> np.ndarray:
        """Row weights that keep every row but the translational ones: the rotation
        part of the design equations and the joint constraints, which involve no
        position of a line (the ``oriented`` method's first stage)."""
        def build():
            s = self.system
            w = []
            for i in range(len(s.layout.rows_per_position)):
                w += [1.0 if rot else 0.0 for rot in s.layout.rotational(i)] * (s.m - 1)
            rates = [1.0 if rot else 0.0 for rot in s.layout.rate_rotational]
            return np.array(w + [1.0] * (s.shape[0] - len(w) - len(rates)) + rates)
        return self.memo("rotation_weights", build)

    @property
    def pose_weights(self):
        """Row weights that keep every row of the pose system and leave a mixed task's rate
        rows out (its ``oriented`` method's second stage), or None on a pose system."""
        def build():
            s = self.system
            n = len(s.layout.rate_rotational)
            return np.array([1.0] * (s.shape[0] - n) + [0.0] * n) if n else None
        return self.memo("pose_weights", build)

    @property
    def pose_columns(self):
        """A mixed task's unknowns less its rates (what :attr:`pose_weights`' rows read: the
        poses stage holds the rates and factorises the pose system's size), or None."""
        def build():
            L = self.system.layout
            if not L.n_specs:
                return None
            return (np.asarray(L.x_position) >= 0).astype(float)
        return self.memo("pose_columns", build)

    @property
    def rate_weights(self):
        """A mixed task's rows in its own time unit (:meth:`~treesynth_cas.equations.mixed.
        MixedSystem.rate_weights`), or None on a pose system."""
        if not hasattr(self.system, "rate_weights"):
            return None
        return self.memo("rate_weights", lambda: self.system.rate_weights(self.task))

    def square_solver(self):
        """J, b -> J^-1 b with CasADi's sparse QR (1.2 ms for the hand's 832 x 832
        Jacobian, against 52 ms dense), built once."""
        from .sparse import square_solver
        return self.memo("square_solver",
                         lambda: square_solver(self.system.jacobian.sparsity_out(1), "qr"))


def _clear_odd(entry) -> None:
    """Remove from a cache entry what is not a regular file where a file belongs (a FIFO
    or a folder named manifest.json): the cache is ours to rebuild, and writing refuses
    to replace anything but a regular file."""
    import os
    import shutil
    import stat
    for name in ("manifest.json",):
        path = os.path.join(entry, name)
        try:
            mode = os.lstat(path).st_mode
        except OSError:
            continue
        if not stat.S_ISREG(mode) and not stat.S_ISLNK(mode):
            try:
                (shutil.rmtree if stat.S_ISDIR(mode) else os.unlink)(path)
            except OSError:
                pass


def prepare(system, method: str = "oriented"):
    """(system to evaluate, CasADi graph) for a method: all but ``ipopt`` run on the
    generated library, compiled once into :func:`~treesynth_cas.codegen.cache_dir` (and
    reused while its content hashes match; a damaged entry is rebuilt); without a usable
    C compiler or cache it falls back to the expanded SX graph, with a
    :class:`~treesynth_cas.files.TreesynthWarning`."""
    from ..codegen import BuildError, cache_dir, generate, load
    from .methods import check_method
    check_method(method)
    graph = system if system.counts is not None and hasattr(system.residual, "expand") else None
    if method == "ipopt" or getattr(system, "library", None) is not None:
        return system, graph
    where = cache_dir(system)
    why = None
    for force in (False, True):       # a cache entry that does not load is built again
        try:
            compiled = load(generate(system, where, force=force).directory)
            compiled.counts = system.counts
            return compiled, graph
        except (BuildError, OSError, ValueError) as err:
            why = str(err).strip().splitlines()[0][:300]
            _clear_odd(where)
    warn(f"cannot use compiled C in {where} ({why}); solving on CasADi's SX virtual machine "
          "instead, which evaluates residual and Jacobian about 19x slower on the Table 5 "
          "system (benchmarks/results/equations.json)")
    return system.expand(), graph
