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

A start that finds its roots one by one (``staged``: its last stage's attempts) reports
each as it is verified, through :func:`report_early`, to whoever runs the start: the
serial runner hands it on at once, the process pool's workers send it on a queue the
pool reads while it waits.  Such a list comes as :class:`Early`; the start's own result
follows and repeats those roots first (the other executors hand over results only).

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


class ExecutorLost(RuntimeError):
    """What runs the starts went away (a Dask scheduler killed mid-run): the run stops
    with what it had, as at a time limit, and says why."""


def chunk_size(timed, max_chunk: int) -> int:
    """Starts in the next chunk, from ``timed`` = [starts timed, their seconds]."""
    if not timed[0]:
        return 1
    per_start = timed[1] / timed[0]
    return max(1, min(max_chunk, int(CHUNK_SECONDS / max(per_start, 1e-6))))


class Early(list):
    """Roots of running starts, before their results: ``(index, ordinal, result)``
    each, ``ordinal`` counting the verified roots of start ``index`` in the order it
    found them (its result lists the same ones first, in that order)."""


_EARLY = [None]


def listen_early(put) -> None:
    """Where :func:`report_early` sends, in this process (None: nowhere)."""
    _EARLY[0] = put


def listening() -> bool:
    return _EARLY[0] is not None


def report_early(item) -> None:
    """A running start's verified root ``(index, ordinal, result)``, sent where this
    process's runner listens; dropped if none does (a send that fails loses nothing:
    the start's result repeats it)."""
    put = _EARLY[0]
    if put is not None:
        try:
            put(item)
        except (OSError, ValueError):
            pass
