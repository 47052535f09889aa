"""treesynth_cas: kinematic synthesis of tree-topology articulated systems on CasADi.

The pipeline, one module per stage: ``parse`` (text -> branches), ``topology``
(rooted tree, re-rooting, matrices, subgraphs), ``counts`` (Sections 4-8),
``equations`` (Eq. 35 in CasADi), ``codegen``, ``solver`` (the multistart, its local
methods and executors); ``cli`` on top.
"""

import os as _os

# MUMPS (in casadi's Ipopt and linear-solver plugins) writes through the Fortran
# runtime, which reads this when a plugin first loads: unbuffered, what MUMPS prints
# when a solver is freed goes where treesynth_cas.solver.sparse sends it (nowhere), and
# cannot surface later on standard output
_os.environ.setdefault("GFORTRAN_UNBUFFERED_PRECONNECTED", "y")

# One BLAS thread unless the user says otherwise: the matrices here are small (Newton's
# polish, condition numbers) and the starts already run in parallel processes; with its
# default threads OpenBLAS spun 21 % of a 3R-(3R,3R,3R) run's CPU time waiting
# (perf on a 3R-(3R,3R,3R) run, docs/speed.md).  Read when numpy first loads, hence before any import.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

from .parse import TopologyError  # noqa: E402
from .topology import Topology, parse  # noqa: E402


def analyze(topology, constraints=None):
    """Counts and solvability of a topology (Sections 4-8), with design constraints
    between joint axes (texts such as ``"parallel R4 R5"`` or task-file objects): see
    :mod:`treesynth_cas.counts` and :mod:`treesynth_cas.constraints`."""
    from .analysis import analyze as _analyze
    plan = None
    if constraints:
        from .equations import as_plan
        t = parse(topology) if isinstance(topology, str) else topology
        plan, topology = as_plan(constraints, t), t
    return _analyze(topology, plan)


def compile(topology, positions=None, constraints=None, velocities=None, accelerations=None):
    """CasADi design equations of a topology, with design constraints if given: see
    :mod:`treesynth_cas.equations`.  ``velocities`` and ``accelerations`` (task positions,
    1-based): a mixed task's system (:mod:`treesynth_cas.equations.mixed`), which
    :func:`solve` takes with a task that carries its rates (``load_task`` of a mixed task
    file)."""
    if velocities or accelerations:
        from .equations.mixed import compile_mixed
        return compile_mixed(topology, positions, velocities or [], accelerations or [],
                             constraints=constraints)
    from .equations import compile as _compile
    return _compile(topology, positions, constraints=constraints)


def load(directory, prefer="so"):
    """A compiled system from ``treesynth compile`` output: see :mod:`treesynth_cas.codegen`."""
    from .codegen import load as _load
    return _load(directory, prefer)


def solve(system, task, carrier=True, **options):
    """Multistart synthesis of a compiled system for a task: see :mod:`treesynth_cas.solver`.
    A tree whose runs' axes' places move nothing (three parallel or three concurrent
    revolutes that its constraints tie and nothing places) is solved through its carrier
    and its solutions placed back on it (:mod:`treesynth_cas.solver.carrier`), as
    ``treesynth solve`` does; ``carrier=False`` solves its own wide system."""
    from .solver import solve as _solve
    if carrier:
        from .solver.carrier import carrier_for, solve_carried
        found = carrier_for(system)
        if found:
            return solve_carried(system, found[1], found[0], task, **options)
    return _solve(system, task, **options)


__all__ = ["Topology", "TopologyError", "analyze", "compile", "load", "parse", "solve"]
__version__ = "0.1.0"
