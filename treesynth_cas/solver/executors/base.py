"""The one small interface every executor of starts offers, and what they share.

A runner is made for one run from ``run_one`` (a start index -> its result, see
:mod:`~treesynth_cas.solver.worker`) and the indices of the starts, and is

* iterable: lists of results, yielded as the starts (one, or a chunk) finish;
* ``drain()``: after an interruption, the results the running work finished;
* ``close()``: stop its workers (never leaving one running for this run);
* ``cpu``: CPU seconds its workers spent, beyond this process's own;
* ``workers``: how many workers it runs on now;
* ``name``: where the starts ran (``serial``, ``processes``, ``dask``, an executor's class),
  recorded in the solutions file.

They know nothing of kinematics.  The result of a run depends only on the seed and
the list of starts, never on the runner (tests/test_executors.py).
"""

from __future__ import annotations

GRACE = 1.0          # s after the deadline for workers to hand over their finished starts
MAX_RESTARTS = 3

# A chunk is sized to take about this long (from the time its starts took so far): big
# enough that the parent's share of the cores stays small for millisecond starts,
# small enough that results, progress and checkpoints come often, and that a dead
# worker or an interruption costs little.
CHUNK_SECONDS = 0.25


class WorkersDied(RuntimeError):
    """Worker processes kept dying; the run stopped with what it had."""


def chunk_size(timed, max_chunk: int) -> int:
    """Starts in the next chunk, from ``timed`` = [starts timed, their seconds]."""
    if not timed[0]:
        return 1
    per_start = timed[1] / timed[0]
    return max(1, min(max_chunk, int(CHUNK_SECONDS / max(per_start, 1e-6))))
