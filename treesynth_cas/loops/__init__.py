"""Topologies with kinematic loops (Section 5.1): the graph and its loops
(:mod:`.graph`), what each loop is equal to (:mod:`.analysis`), and the tree it becomes
(:func:`reduce`)."""

from .analysis import LoopAnalysis, analyze_loop, catalogue, signature, substitute_for
from .graph import GraphJoint, LinkageGraph, LoopOf, parse_graph
from .reduce import Reduction, reduce

__all__ = ["GraphJoint", "LinkageGraph", "LoopAnalysis", "LoopOf", "Reduction", "analyze_loop",
           "catalogue", "parse_graph", "reduce", "signature", "substitute_for"]
