"""Where starts come from: one seeded random stream per (seed, start index).

Each start ``i`` draws its initial point from its own stream, Python's Mersenne Twister
seeded by the text ``treesynth-start/<seed>/<i>`` (unit directions uniform on the
sphere, moments from points in a box sized to the task, angles uniform), so the set of
solutions found by a given list of starts does not depend on how many processes or
machines ran them, nor in which order; and no start's stream is the ``default_rng(seed)``
that made a random task.
"""

from __future__ import annotations

import random

import numpy as np

from ..task import random_mechanism, task_scale  # noqa: F401  (the starts' box reads it)


# Half-width of the box the initial points on the joint axes are drawn in, as a
# fraction of the task's largest translation; measured on the Table 5 task
# (benchmarks/bench_solve.py, 256 starts): 0.1, 0.25, 0.5, 1.0 converge from
# 42 %, 54 %, 52 %, 40 % of starts.
BOX_FRACTION = 0.25


class StartStream:
    """The two draws of numpy's ``Generator`` that the joints' ``random`` make (normal,
    uniform), from :class:`random.Random`: a solve needs nothing else from
    ``numpy.random``, whose import costs 12 ms of CPU here, a tenth of a Table 5 solve
    (2026-12-17; task generation keeps numpy's generator).  Seeded by text (SHA-512 of
    it), the same on every machine."""

    def __init__(self, text: str):
        self._r = random.Random(text)

    def normal(self, loc: float = 0.0, scale: float = 1.0, size: int = None):
        if size is None:
            return self._r.gauss(loc, scale)
        return np.array([self._r.gauss(loc, scale) for _ in range(int(size))])

    def uniform(self, low: float = 0.0, high: float = 1.0, size: int = None):
        if size is None:
            return self._r.uniform(low, high)
        return np.array([self._r.uniform(low, high) for _ in range(int(size))])


def start_stream(seed: int, index: int) -> StartStream:
    """The random stream of start ``index`` of a run with ``seed``."""
    return StartStream(f"treesynth-start/{int(seed)}/{int(index)}")


def initial_point(system, seed: int, index: int, scale: float) -> np.ndarray:
    """Start ``index`` of a run: its own random stream, independent of the number of
    processes, and never the stream ``default_rng(seed)`` that made a random task."""
    return random_mechanism(system, start_stream(seed, index), scale)
