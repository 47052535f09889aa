"""Multistart solution of the design equations: find, verify, tell apart.

One module per concern (imports run downward, nothing here imports the CLI):

    problem.py      a system at one task: r, (r, J), the C loop, sparse solvers; prepare()
    starts.py       the seeded start streams, the box starts are drawn in
    methods.py      the local methods by name, each (problem, x0) -> candidate roots:
    lm.py           ``lm`` and ``oriented`` (the C loop c/lm.c, or its numpy twin)
    ipopt.py  continuation.py  staged.py (with homotopy.py, tracking.py, sparse.py)
    verify.py       Newton polish, residual and isolation test; verify()
    identity.py     normal form, canonical key, merge
    solutions.py    what a run gives
    worker.py       one start, a chunk of starts where the workers are
    executors/      serial, forked processes, any Executor, Dask
    multistart.py   the driver: solve()

``oriented`` (the default up to 400 unknowns): Levenberg-Marquardt on the rotation
rows and joint constraints first, then on all rows -- 96 converged solves per
CPU-second on the Table 5 task (benchmarks/results/solve.json); ``lm``: the same on
all rows from the start, 53; ``ipopt``: Ipopt through CasADi ``nlpsol``, 0.8;
``continuation``: from the random mechanism's own task to the target, every start
converges, 1.5; ``staged`` (the default above): position by position through
underdetermined systems, Levenberg-Marquardt where the last, square stage folds.
"""

from .methods import METHODS
from .multistart import default_method, solve
from .problem import prepare
from .solutions import Solution, Solutions
from .verify import CONDITION_LIMIT, SOLUTION_TOL, verify

__all__ = ["CONDITION_LIMIT", "METHODS", "SOLUTION_TOL", "Solution", "Solutions",
           "default_method", "prepare", "solve", "verify"]
