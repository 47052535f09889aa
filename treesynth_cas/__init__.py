"""treesynth_cas: kinematic synthesis of tree-topology articulated systems on CasADi.

The pipeline, one module per stage: ``parse`` (text -> branches), ``topology``
(rooted tree, re-rooting, matrices, subgraphs), ``counts`` (Sections 4-8),
``equations`` (Eq. 35 in CasADi), ``solve``, ``codegen``; ``cli`` on top.
"""

from .parse import TopologyError
from .topology import Topology, parse

__all__ = ["Topology", "TopologyError", "parse"]
__version__ = "0.1.0"
