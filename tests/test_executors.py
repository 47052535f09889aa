"""Where starts run: each start handed over once, deadlines inside chunks, dead workers."""

import os
import signal
import time
from pathlib import Path

import pytest

from treesynth_cas import interrupt
from treesynth_cas.solver import executors
from treesynth_cas.solver.executors import pool as pool_module

_MARKS = {}


def _setup(marker_dir=None, sleep=0.0):
    _MARKS.update(dir=marker_dir, sleep=sleep)


def _square(i):
    if _MARKS["sleep"]:
        end = time.monotonic() + _MARKS["sleep"]
        while time.monotonic() < end:      # a start that checks its deadline as it works
            interrupt.check()
            time.sleep(0.01)
    return i, i * i


def _dies_once_at_5(i):
    """Start 5 kills its worker the first time it runs (a marker file remembers)."""
    mark = Path(_MARKS["dir"]) / "died"
    if i == 5 and not mark.exists():
        mark.write_text("x")
        os.kill(os.getpid(), signal.SIGKILL)
    return i, i * i


def _always_dies(i):
    os.kill(os.getpid(), signal.SIGKILL)


def test_serial_yields_after_every_start():
    got = list(executors.Serial(_square, range(5), _setup, ()))
    assert got == [[(i, i * i)] for i in range(5)]


def test_serial_stops_inside_a_start_at_the_deadline():
    t0 = time.monotonic()
    got = []
    with interrupt.watching(t0 + 0.5):
        with pytest.raises(interrupt.TimeUp):
            for batch in executors.Serial(_square, range(100), _setup, (None, 0.2)):
                got += batch
    assert 1 <= len(got) <= 3 and time.monotonic() - t0 < 1.0


def test_pool_hands_over_every_start_once():
    pool = executors.ProcessPool(_square, range(40), 2, None, _setup, (), max_chunk=4)
    got = [r for batch in pool for r in batch]
    pool.close()
    assert sorted(got) == [(i, i * i) for i in range(40)]
    assert pool.cpu >= 0


def test_pool_keeps_the_finished_starts_of_chunks_cut_by_the_deadline():
    t0 = time.monotonic()
    pool = executors.ProcessPool(_square, range(200), 2, t0 + 1.0, _setup, (None, 0.1),
                                 max_chunk=50)
    got = [r for batch in pool for r in batch]
    pool.close()
    took = time.monotonic() - t0
    assert took < 1.0 + executors.GRACE + 1.0
    # two workers at 0.1 s a start for 1 s: about 20 finished starts, handed over
    # (the first chunks take 1 start, then 2: CHUNK_SECONDS)
    assert 8 <= len(got) <= 24, len(got)
    assert len({i for i, _ in got}) == len(got)


def test_a_dead_worker_costs_nothing(tmp_path):
    events = []
    pool = executors.ProcessPool(_dies_once_at_5, range(30), 2, None, _setup, (str(tmp_path),),
                                 events.append, max_chunk=3)
    got = [r for batch in pool for r in batch]
    pool.close()
    assert sorted(got) == [(i, i * i) for i in range(30)]        # each start exactly once
    assert len(events) == 1 and "killed by SIGKILL" in events[0] and "run again" in events[0]


class _BreaksAtSecondSubmit:
    """An executor that, like ProcessPoolExecutor after a worker died unseen, refuses
    a submit: the chunk taken from the queue for it must not be lost."""
    submits = 0

    def __init__(self):
        self._processes = {}

    def submit(self, fn, *args):
        from concurrent.futures import Future
        from concurrent.futures.process import BrokenProcessPool
        type(self).submits += 1
        if type(self).submits == 2:
            raise BrokenProcessPool("a worker died")
        fut = Future()
        fut.set_result(fn(*args))
        return fut

    def shutdown(self, **kw):
        pass


def test_a_chunk_refused_by_a_broken_pool_is_run_again(monkeypatch):
    monkeypatch.setitem(pool_module._WORKER, "parent", os.getppid())
    monkeypatch.setattr(os, "getppid", lambda: pool_module._WORKER["parent"])
    _setup()
    events = []
    pool = executors.ProcessPool(_square, range(12), 2, None, _setup, (), events.append,
                                 max_chunk=3)

    def _open():
        pool.executor, pool.pending, pool.procs = _BreaksAtSecondSubmit(), {}, {}
    pool._open = _open
    got = [r for batch in pool for r in batch]
    assert sorted(got) == [(i, i * i) for i in range(12)]
    assert len(events) == 1 and "run again" in events[0]


def test_workers_that_keep_dying_stop_the_run():
    events = []
    with pytest.raises(executors.WorkersDied):
        for _ in executors.ProcessPool(_always_dies, [0, 1], 2, None, _setup, (),
                                       events.append):
            pass
    assert len(events) == executors.MAX_RESTARTS + 1 and "giving up" in events[-1]


def test_drain_hands_over_what_running_chunks_finished():
    """After an interruption: the finished starts of the chunks in flight, at once."""
    pool = executors.ProcessPool(_square, range(200), 2, None, _setup, (None, 0.1),
                                 max_chunk=50)
    pool.timed = [1, 0.001]                     # as if starts took 1 ms: chunks of 50
    import threading
    with interrupt.watching():                  # Ctrl-C after 0.6 s: no chunk is done ...
        threading.Timer(0.6, os.kill, (os.getpid(), signal.SIGINT)).start()
        with pytest.raises(interrupt.Interrupted):
            next(iter(pool))
    t0 = time.monotonic()
    got = [r for batch in pool.drain() for r in batch]
    pool.close()
    assert time.monotonic() - t0 < executors.GRACE + 0.5
    assert 6 <= len(got) <= 14, len(got)         # ... but each worker finished about 6 starts
    assert sorted(i for i, _ in got) == sorted({i for i, _ in got})


def test_chunks_are_sized_by_the_time_starts_take():
    pool = executors.ProcessPool(_square, range(10), 2, None, _setup, (), max_chunk=32)
    assert pool._chunk_size() == 1                     # nothing measured yet
    pool.timed = [100, 0.1]                            # 1 ms a start
    assert pool._chunk_size() == 32
    pool.timed = [4, 8.0]                              # 2 s a start: one at a time
    assert pool._chunk_size() == 1
    pool.timed = [10, 0.5]
    assert pool._chunk_size() == int(executors.CHUNK_SECONDS / 0.05)


def _reports_then_works(i):
    """A start that reports a root early, then works on (checking its deadline)."""
    executors.base.report_early((i, 0, f"root of {i}"))
    end = time.monotonic() + 0.6
    while time.monotonic() < end:
        interrupt.check()
        time.sleep(0.01)
    return i, [f"root of {i}"]


def test_the_pool_hands_over_early_roots_before_the_start_ends():
    pool = executors.ProcessPool(_reports_then_works, range(4), 2, None, _setup, (),
                                 max_chunk=1)
    batches = list(pool)
    pool.close()
    early = [item for b in batches if isinstance(b, executors.Early) for item in b]
    assert sorted(early) == [(i, 0, f"root of {i}") for i in range(4)]
    for i in range(4):              # each root before its start's result, which repeats it
        at = [n for n, b in enumerate(batches) if any(r[0] == i for r in b)]
        assert isinstance(batches[at[0]], executors.Early) and len(at) == 2
        assert batches[at[1]] == [(i, [f"root of {i}"])]


def test_early_roots_of_a_start_cut_by_the_deadline_are_kept():
    pool = executors.ProcessPool(_reports_then_works, range(2), 2, time.monotonic() + 0.3,
                                 _setup, (), max_chunk=1)
    batches = list(pool)
    pool.close()
    assert sorted(i for b in batches for i, *_ in b) == [0, 1]
    assert all(isinstance(b, executors.Early) for b in batches if b)   # no start finished


def test_serial_hands_early_roots_on_from_inside_the_start():
    heard = []
    runner = executors.Serial(_reports_then_works, range(2), _setup, (),
                              on_early=lambda b: heard.append((type(b), list(b), len(got))))
    got = []
    for batch in runner:
        got += batch
    assert heard == [(executors.Early, [(0, 0, "root of 0")], 0),
                     (executors.Early, [(1, 0, "root of 1")], 1)]
    assert not executors.base.listening()       # nothing listens once the run is over
