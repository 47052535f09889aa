"""treesynth_cas: kinematic synthesis of tree-topology articulated systems on CasADi.

The pipeline, one module per stage: ``parse`` (text -> branches), ``topology``
(rooted tree, re-rooting, matrices, subgraphs), ``counts`` (Sections 4-8),
``equations`` (Eq. 35 in CasADi), ``multistart`` (solve), ``codegen``; ``cli`` on top.
"""

from .parse import TopologyError
from .topology import Topology, parse


def analyze(topology):
    """Counts and solvability of a topology (Sections 4-8): see :mod:`treesynth_cas.counts`."""
    from .counts import analyze as _analyze
    return _analyze(topology)


def compile(topology, positions=None):
    """CasADi design equations of a topology: see :mod:`treesynth_cas.equations`."""
    from .equations import compile as _compile
    return _compile(topology, positions)


def load(directory, prefer="so"):
    """A compiled system from ``treesynth compile`` output: see :mod:`treesynth_cas.codegen`."""
    from .codegen import load as _load
    return _load(directory, prefer)


def solve(system, task, **options):
    """Multistart synthesis of a compiled system for a task: see :mod:`treesynth_cas.multistart`."""
    from .multistart import solve as _solve
    return _solve(system, task, **options)


__all__ = ["Topology", "TopologyError", "analyze", "compile", "load", "parse", "solve"]
__version__ = "0.1.0"
