"""The generated library called directly: residual, Jacobian and the LM loop of ``c/lm.c``.

CasADi's ``external`` Functions called from Python convert every argument and
result through ``DM``: about 0.3 ms a call on the Table 5 system, against
the 12 us the compiled Jacobian takes (profiled, docs/speed.md).  The local
methods call residual and Jacobian hundreds of times per start, so they call the
C symbols through ctypes with preallocated work arrays instead, and read the
Jacobian into a dense array through index arrays computed once.
"""

from __future__ import annotations

import ctypes

import numpy as np

_DBL = ctypes.POINTER(ctypes.c_double)
_INT = ctypes.c_longlong              # casadi_int of the generated code


class _Function:
    """One generated CasADi function ``NAME_key(arg, res, iw, w, mem)`` on fixed numpy
    buffers: their addresses are written into ``arg``/``res`` once, because numpy's
    ``.ctypes`` costs about 10 us an array, three times the residual it would wrap."""

    def __init__(self, lib, symbol: str, inputs, outputs):
        self.fn = getattr(lib, symbol)
        self.fn.restype = ctypes.c_int
        self.fn.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
        work = getattr(lib, f"{symbol}_work")
        sizes = [_INT() for _ in range(4)]
        work(*[ctypes.byref(s) for s in sizes])
        sz_arg, sz_res, sz_iw, sz_w = (max(int(s.value), 1) for s in sizes)
        self.inputs, self.outputs = inputs, outputs
        arg = (_DBL * max(sz_arg, len(inputs)))()
        res = (_DBL * max(sz_res, len(outputs)))()
        for i, a in enumerate(inputs):
            arg[i] = a.ctypes.data_as(_DBL)
        for i, a in enumerate(outputs):
            res[i] = a.ctypes.data_as(_DBL)
        self._keep = (arg, res, (_INT * sz_iw)(), (ctypes.c_double * sz_w)())
        self.args = [ctypes.addressof(v) for v in self._keep] + [0]

    def __call__(self) -> None:
        if self.fn(*self.args):
            raise RuntimeError(f"the compiled {self.fn.__name__} failed")


def jacobian_pattern(system):
    """(shape, rows, cols) of the Jacobian's nonzeros in CasADi's column-major order: read
    from the compiled library's ``NAME_jacobian_sparsity_out`` when the system has one (no
    CasADi Function is made for it), else from the Function.  Kept on the system."""
    got = getattr(system, "_pattern", None)
    if got is not None:
        return got
    library = getattr(system, "library", None)
    if library:
        fn = getattr(ctypes.CDLL(library), f"{system.name}_jacobian_sparsity_out")
        fn.restype, fn.argtypes = ctypes.POINTER(_INT), [_INT]
        sp = fn(1)
        m, n = int(sp[0]), int(sp[1])
        colind = np.array(sp[2:3 + n], dtype=np.intp)
        rows = np.array(sp[3 + n:3 + n + int(colind[-1])], dtype=np.intp)
        cols = np.repeat(np.arange(n, dtype=np.intp), np.diff(colind))
        got = ((m, n), rows, cols)
    else:
        sp = system.jacobian.sparsity_out(1)
        rows, cols = (np.asarray(v, dtype=np.intp) for v in sp.get_triplet())
        got = (tuple(sp.shape), rows, cols)
    system._pattern = got
    return got


class NativeSystem:
    """Residual and Jacobian of a loaded system at one task, in numpy arrays.

    ``rj(x)`` gives ``(r, J)`` with J dense; ``r(x)`` the residual alone.  The
    arrays returned are new on every call (callers keep earlier iterates).
    """

    def __init__(self, system, task: np.ndarray):
        self._lib = ctypes.CDLL(system.library)
        name = system.name
        self.task = np.ascontiguousarray(task, dtype=float).copy()
        self.shape, rows, cols = jacobian_pattern(system)
        self.flat = np.ravel_multi_index((rows, cols), self.shape)
        self.nnz = len(self.flat)
        self._x = np.zeros(self.shape[1])
        self._r, self._nz = np.zeros(self.shape[0]), np.zeros(self.nnz)
        self._res = _Function(self._lib, f"{name}_residual", (self._x, self.task), (self._r,))
        self._jac = _Function(self._lib, f"{name}_jacobian", (self._x, self.task),
                              (self._r, self._nz))

    def r(self, x, task=None) -> np.ndarray:
        """The residual, at ``task`` if given (it stays the task of later calls)."""
        if task is not None:
            self.task[:] = task
        self._x[:] = x
        self._res()
        return self._r.copy()

    def rj(self, x):
        self._x[:] = x
        self._jac()
        J = np.zeros(self.shape)
        J.flat[self.flat] = self._nz
        return self._r.copy(), J

    def r_nonzeros(self, x, task=None):
        """(r, the Jacobian's nonzeros in its sparsity's order), at ``task`` if given (it
        stays the task of later calls): for sparse systems, whose J is never dense."""
        if task is not None:
            self.task[:] = task
        self._x[:] = x
        self._jac()
        return self._r.copy(), self._nz.copy()


# multiply-adds of work per call of the C loop, about: a call runs max(1, CALL_WORK / n^2)
# iterations and hands its state to the next, so that a Ctrl-C or a deadline is seen
# between calls.  Each call sets up again (the ordering, the symbolic factorisation, the
# n x n buffers: 25 ms on the hand), so calls are made long: on the hand (832 unknowns,
# about 10 ms an iteration) 28 iterations, a check every 0.3 s or so, and an LM solve
# from near a root costs 0.14 s against 0.18 s at a fifth of this and 0.12 s in one call;
# Table 5 (48) and 3R-(3R,3R,3R) (168) run a whole solve in one call
CALL_WORK = 20_000_000
# c/lm.c's stall rule (the numpy twin in multistart reads it here): stalled if the cost
# fell by less than STALL_DROP over STALL_STEPS steps; the state carries that many costs
STALL_STEPS, STALL_DROP = 50, 1e-6


class CompiledLM:
    """``NAME_lm`` of the generated library (``c/lm.c``), called through ctypes; a long
    solve as calls of a few iterations each (the same iterates as one call), with
    :func:`treesynth_cas.interrupt.check` between them.  With ``free`` (a mask of the
    unknowns), ``NAME_lm_part``: the same loop on those unknowns alone, the others held."""

    def __init__(self, library: str, name: str):
        self._lib = ctypes.CDLL(library)
        self.fn = getattr(self._lib, f"{name}_lm")
        self.fn.argtypes = [_DBL, _DBL, ctypes.c_longlong, ctypes.c_double, ctypes.c_double,
                            _DBL, _DBL, _DBL]
        self.fn.restype = ctypes.c_int
        self.part = getattr(self._lib, f"{name}_lm_part")
        self.part.argtypes = [_DBL, _DBL, _DBL, ctypes.c_longlong, ctypes.c_double,
                              ctypes.c_double, _DBL, _DBL, _DBL]
        self.part.restype = ctypes.c_int

    def __call__(self, task: np.ndarray, x0: np.ndarray, max_iter: int, tol: float,
                 weights: np.ndarray = None, gtol: float = 0.0, free: np.ndarray = None):
        from .. import interrupt
        x = np.ascontiguousarray(x0, dtype=float).copy()
        info = np.zeros(4)
        n = len(x) if free is None else int(np.count_nonzero(free))
        state = np.zeros(2 + n + STALL_STEPS)
        w = None if weights is None else np.ascontiguousarray(weights, dtype=float)
        mask = None if free is None else np.ascontiguousarray(free, dtype=float)
        per_call = max(1, CALL_WORK // max(n, 1) ** 2)
        evaluations = np.zeros(2)          # residuals and Jacobians over all calls
        while True:
            todo = min(per_call, max_iter - int(state[1]))
            common = (todo, tol, gtol, None if w is None else w.ctypes.data_as(_DBL),
                      info.ctypes.data_as(_DBL), state.ctypes.data_as(_DBL))
            if mask is None:
                status = self.fn(task.ctypes.data_as(_DBL), x.ctypes.data_as(_DBL), *common)
            else:
                status = self.part(task.ctypes.data_as(_DBL), x.ctypes.data_as(_DBL),
                                   mask.ctypes.data_as(_DBL), *common)
            evaluations += info[2:]
            if status != 1 or int(state[1]) >= max_iter:
                info[2:] = evaluations
                return status, x, info
            interrupt.check()
