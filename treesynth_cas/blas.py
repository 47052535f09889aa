"""One BLAS thread while the solver runs, whatever loaded numpy first.

The package sets ``OPENBLAS_NUM_THREADS=1`` when it is imported (``__init__``), but
OpenBLAS reads it once, when numpy loads.  A script that imports numpy before
treesynth_cas, as most do, kept numpy's default threads; they spin after every small
matrix product of Newton's polish and the condition test, on the core a start or the
second worker needs.  A 128-start ``solve(..., jobs=2)`` of 3R-(3R,3R,3R) at 9 poses took
6.9-10.2 s of wall time so, against 1.8-2.3 s (2026-12-25, docs/mixed.md).  So
:func:`one_thread` sets OpenBLAS's count at run time, through the setter the loaded
library exports (the symbol threadpoolctl uses), and gives the old count back after.  A
BLAS with no such setter is left as it is.
"""

from __future__ import annotations

import contextlib
import ctypes

# (getter, setter) symbols: OpenBLAS as numpy's wheels ship it (scipy-openblas, 64-bit
# integers), as distributions build it, and its 64-bit-integer builds
_SYMBOLS = (("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
            ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
            ("openblas_get_num_threads", "openblas_set_num_threads"))
_found = None


def _openblas() -> list:
    """(get, set) of every OpenBLAS loaded in this process (Linux: read from its maps)."""
    global _found
    if _found is not None:
        return _found
    _found = []
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({p for p in (line.split()[-1] for line in fh if line.strip())
                            if "openblas" in p.lower() and ".so" in p})
    except OSError:
        return _found
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get, put in _SYMBOLS:
            if hasattr(lib, get) and hasattr(lib, put):
                g, s = getattr(lib, get), getattr(lib, put)
                g.restype, g.argtypes = ctypes.c_int, []
                s.restype, s.argtypes = None, [ctypes.c_int]
                _found.append((g, s))
                break
    return _found


def threads() -> list:
    """The thread count of each OpenBLAS loaded (numpy imported), [] where none is."""
    import numpy  # noqa: F401  (its BLAS is the one that matters, loaded with it)
    global _found
    _found = None
    return [g() for g, _ in _openblas()]


@contextlib.contextmanager
def one_thread():
    """Within: every loaded OpenBLAS on one thread; after: as before."""
    import numpy  # noqa: F401
    libs = _openblas()
    before = [g() for g, _ in libs]
    for (_, s), n in zip(libs, before):
        if n != 1:
            s(1)
    try:
        yield
    finally:
        for (_, s), n in zip(libs, before):
            if n != 1:
                s(n)
