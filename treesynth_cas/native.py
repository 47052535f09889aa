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
    """One generated CasADi function ``NAME_key(arg, res, iw, w, mem)``."""

    def __init__(self, lib, symbol: str, n_in: int, n_out: int):
        self.fn = getattr(lib, symbol)
        self.fn.restype = ctypes.c_int
        work = getattr(lib, f"{symbol}_work")
        sizes = [_INT() for _ in range(4)]
        work(*[ctypes.byref(s) for s in sizes])
        sz_arg, sz_res, sz_iw, sz_w = (max(int(s.value), 1) for s in sizes)
        self.arg = (_DBL * max(sz_arg, n_in))()
        self.res = (_DBL * max(sz_res, n_out))()
        self.iw = (_INT * sz_iw)()
        self.w = (ctypes.c_double * sz_w)()

    def __call__(self, inputs, outputs) -> None:
        for i, a in enumerate(inputs):
            self.arg[i] = a.ctypes.data_as(_DBL)
        for i, a in enumerate(outputs):
            self.res[i] = a.ctypes.data_as(_DBL)
        if self.fn(self.arg, self.res, self.iw, self.w, 0):
            raise RuntimeError(f"the compiled {self.fn.__name__} failed")


class NativeSystem:
    """Residual and Jacobian of a loaded system at one task, in numpy arrays.

    ``rj(x)`` gives ``(r, J)`` with J dense; ``r(x)`` the residual alone.  The
    arrays returned are new on every call (callers keep earlier iterates).
    """

    def __init__(self, system, task: np.ndarray):
        self._lib = ctypes.CDLL(system.library)
        name = system.name
        self.task = np.ascontiguousarray(task, dtype=float)
        sp = system.jacobian.sparsity_out(1)
        self.shape = sp.shape
        rows, cols = (np.asarray(v, dtype=np.intp) for v in sp.get_triplet())
        self.flat = np.ravel_multi_index((rows, cols), self.shape)
        self.nnz = len(self.flat)
        self._res = _Function(self._lib, f"{name}_residual", 2, 1)
        self._jac = _Function(self._lib, f"{name}_jacobian", 2, 2)

    def r(self, x) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=float)
        out = np.empty(self.shape[0])
        self._res((x, self.task), (out,))
        return out

    def rj(self, x):
        x = np.ascontiguousarray(x, dtype=float)
        r, nz = np.empty(self.shape[0]), np.empty(self.nnz)
        self._jac((x, self.task), (r, nz))
        J = np.zeros(self.shape)
        J.flat[self.flat] = nz
        return r, J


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
    :func:`treesynth_cas.interrupt.check` between them."""

    def __init__(self, library: str, name: str):
        self._lib = ctypes.CDLL(library)
        self.fn = getattr(self._lib, f"{name}_lm")
        self.fn.argtypes = [_DBL, _DBL, ctypes.c_longlong, ctypes.c_double, _DBL, _DBL, _DBL]
        self.fn.restype = ctypes.c_int

    def __call__(self, task: np.ndarray, x0: np.ndarray, max_iter: int, tol: float,
                 weights: np.ndarray = None):
        from . import interrupt
        x = np.ascontiguousarray(x0, dtype=float).copy()
        info = np.zeros(4)
        state = np.zeros(2 + len(x) + STALL_STEPS)
        w = None if weights is None else np.ascontiguousarray(weights, dtype=float)
        per_call = max(1, CALL_WORK // len(x) ** 2)
        evaluations = np.zeros(2)          # residuals and Jacobians over all calls
        while True:
            todo = min(per_call, max_iter - int(state[1]))
            status = self.fn(task.ctypes.data_as(_DBL), x.ctypes.data_as(_DBL), todo, tol,
                             None if w is None else w.ctypes.data_as(_DBL),
                             info.ctypes.data_as(_DBL), state.ctypes.data_as(_DBL))
            evaluations += info[2:]
            if status != 1 or int(state[1]) >= max_iter:
                info[2:] = evaluations
                return status, x, info
            interrupt.check()
