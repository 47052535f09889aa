"""The starts on any ``concurrent.futures.Executor`` (a user's thread or process pool).

Each chunk of starts is one task, :func:`~treesynth_cas.solver.worker.run_chunk`, that
carries what its worker needs: the system (itself on a thread pool, which shares this
process; portable -- sources and manifest -- elsewhere) and the run's small
:class:`~treesynth_cas.solver.worker.RunSpec`, built once per worker process.  The
deadline travels as wall-clock time; on a thread pool, an interruption reaches the
running chunks through a flag their starts look at.  A ``concurrent.futures`` pool
whose worker died is broken for good: the run stops there with what it found (the
process pool of :mod:`.pool` starts itself again instead).  The executor is the
caller's: it is never shut down here.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from concurrent.futures import BrokenExecutor, ThreadPoolExecutor

from ... import interrupt
from ..worker import run_chunk
from .base import GRACE, MAX_RESTARTS, WorkersDied, chunk_size

WAIT_SLICE = 0.2        # s: how long a wait goes without looking for a recorded signal


class FuturesRunner:
    """Chunks of ``indices`` as tasks of ``executor``; see :mod:`.base`.  ``deadline``
    is in ``time.monotonic()`` seconds of this process."""

    def __init__(self, executor, system, payload, spec, indices, deadline, on_event=None,
                 max_chunk: int = 32, workers: int = None):
        self.executor, self.spec, self.queue = executor, spec, deque(indices)
        self.deadline, self.on_event, self.max_chunk = deadline, on_event, max_chunk
        self.in_process = isinstance(executor, ThreadPoolExecutor)
        # a thread pool shares this process: the system itself, and a stop flag it sees
        self.payload = system if self.in_process else payload
        self._flag = threading.Event()
        self.stop = self._flag.is_set if self.in_process else None
        self.workers = workers or getattr(executor, "_max_workers", None) or 1
        self.pending, self.timed, self.cpu, self.restarts = {}, [0, 0.0], 0.0, 0
        # finished tasks, put there by their done-callbacks: one way to wait for the
        # first of many that concurrent.futures and Dask futures both offer
        self.finished = queue.SimpleQueue()

    @property
    def name(self) -> str:
        """Where the starts ran, for the record: the executor's class."""
        return type(self.executor).__name__

    def _wall_deadline(self):
        if self.deadline is None:
            return None
        return time.time() + (self.deadline - time.monotonic())

    def _submit_one(self, chunk):
        return self.executor.submit(run_chunk, self.payload, self.spec, chunk,
                                    self._wall_deadline(), self.stop)

    def _late(self) -> bool:
        return self.deadline is not None and time.monotonic() >= self.deadline

    def _submit(self):
        while self.queue and not self._late() and len(self.pending) < 2 * self.workers:
            n = min(chunk_size(self.timed, self.max_chunk), len(self.queue))
            chunk = [self.queue.popleft() for _ in range(n)]
            fut = self._submit_one(chunk)
            self.pending[fut] = chunk
            fut.add_done_callback(self.finished.put)

    def _wait(self, timeout):
        """The pending tasks that finished, waiting at most ``timeout`` s for the first."""
        end = None if timeout is None else time.monotonic() + timeout
        done = set()
        while not done:
            # in slices, looking for a signal between them: a Ctrl-C that struck inside a
            # library's callback (Dask's gc hook) is only recorded, never raised there
            interrupt.check_signal()
            self._check_alive()
            left = WAIT_SLICE if end is None else min(WAIT_SLICE, end - time.monotonic())
            if left <= 0:
                break
            try:
                fut = self.finished.get(timeout=left)
            except queue.Empty:
                continue
            if fut in self.pending:
                done.add(fut)
        while True:                 # and those that finished meanwhile
            try:
                fut = self.finished.get_nowait()
            except queue.Empty:
                return done
            if fut in self.pending:
                done.add(fut)

    def _check_alive(self) -> None:
        """Raise :class:`~.base.ExecutorLost` if what runs the tasks is gone (a Dask
        scheduler); a ``concurrent.futures`` executor is the caller's and always here."""

    def _lost(self, fut, err) -> bool:
        """Whether ``fut`` failed because its worker died and its chunk can run again
        (a Dask cluster); a broken ``concurrent.futures`` pool takes no more work."""
        if isinstance(err, BrokenExecutor):
            raise WorkersDied(f"a worker of the executor died ({type(err).__name__}): it "
                              "takes no more work; the run stops with what it found") from None
        return False

    def _take(self, fut):
        """The results of a finished task, or None if its chunk was put back."""
        chunk = self.pending.pop(fut)
        try:
            results, cpu, seconds, note = fut.result()
        except Exception as err:    # noqa: BLE001 -- told apart by _lost, else raised
            if not self._lost(fut, err):
                raise
            self.restarts += 1
            self.queue.extendleft(reversed(chunk))
            if self.on_event:
                self.on_event(f"a worker died ({type(err).__name__}): the {len(chunk)} starts "
                              "it was running are run again"
                              + ("" if self.restarts <= MAX_RESTARTS else "; giving up"))
            if self.restarts > MAX_RESTARTS:
                raise WorkersDied(f"workers died {self.restarts} times") from None
            return None
        if note and self.on_event:
            self.on_event(note)
        if not self.in_process:
            self.cpu += cpu
        if results:
            self.timed[0] += len(results)
            self.timed[1] += seconds
        return results

    def __iter__(self):
        while self.queue or self.pending:
            self._submit()
            if not self.pending:
                return
            timeout = (None if self.deadline is None
                       else max(0.0, self.deadline + GRACE - time.monotonic()))
            done = self._wait(timeout)
            if not done:
                return          # past the deadline and its grace: the rest is stopped
            for fut in sorted(done, key=lambda f: self.pending[f][0]):
                results = self._take(fut)
                if results is not None:
                    yield results

    def _ask_to_stop(self):
        self._flag.set()

    # how long drain() waits for the running chunks to hand over
    drain_seconds = GRACE

    def _drop_queued(self):
        """Cancel the chunks not yet started (a concurrent.futures future that has
        started cannot be cancelled, so only those go)."""
        for fut in list(self.pending):
            if fut.cancel():
                del self.pending[fut]

    def drain(self) -> list:
        """What the running chunks finished, asked for at once and waited for at most
        ``drain_seconds``; chunks not yet started are dropped."""
        self._ask_to_stop()
        self._drop_queued()
        out, end = [], time.monotonic() + self.drain_seconds
        while self.pending and time.monotonic() < end:
            for fut in self._wait(max(0.0, end - time.monotonic())):
                try:
                    results = self._take(fut)
                except Exception:       # noqa: BLE001 -- a dead worker: nothing more to take
                    results = None
                if results:
                    out.append(results)
        return out

    def close(self) -> None:
        self._ask_to_stop()
        for fut in self.pending:
            fut.cancel()
        self.pending = {}
