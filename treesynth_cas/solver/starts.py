"""Where starts come from: one seeded random stream per (seed, start index).

Each start ``i`` draws its initial point from ``default_rng([tag, seed, i])`` (unit
directions uniform on the sphere, moments from points in a box sized to the task,
angles uniform), so the set of solutions found by a given list of starts does not
depend on how many processes or machines ran them, nor in which order.
"""

from __future__ import annotations

import numpy as np

from ..task import random_mechanism, task_scale  # noqa: F401  (the starts' box reads it)


# Half-width of the box the initial points on the joint axes are drawn in, as a
# fraction of the task's largest translation; measured on the Table 5 task
# (benchmarks/bench_solve.py, 256 starts): 0.1, 0.25, 0.5, 1.0 converge from
# 42 %, 54 %, 52 %, 40 % of starts.
BOX_FRACTION = 0.25


START_STREAM = 0x54535354   # tags the start streams: default_rng([s, 0]) is default_rng(s)


def initial_point(system, seed: int, index: int, scale: float) -> np.ndarray:
    """Start ``index`` of a run: its own random stream, independent of the number of
    processes, and never the stream ``default_rng(seed)`` that made a random task."""
    return random_mechanism(system, np.random.default_rng([START_STREAM, seed, index]), scale)
