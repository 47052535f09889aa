"""The process pool: the starts on forked worker processes of this machine.

What it guarantees (README, "Interruptions, bad input and bounds"):

* every finished start is handed over: a worker that reaches the deadline returns
  the starts of its chunk done so far;
* the deadline holds inside a start: workers and this process get it through
  :mod:`~treesynth_cas.interrupt`, whose ``check()`` the long loops call;
* on an interruption, :meth:`ProcessPool.drain` asks the workers (SIGUSR1) for the
  starts their running chunks finished, so Ctrl-C loses at most the start each
  worker was in;
* a worker that dies (killed, out of memory) costs only the chunks it and its
  siblings were running: the pool is started again and those chunks are run again,
  so each start is counted exactly once; after :data:`MAX_RESTARTS` deaths the run
  stops with :class:`WorkersDied`;
* workers never outlive their parent (``PR_SET_PDEATHSIG`` on Linux, and a check
  of the parent's pid between starts elsewhere), ignore SIGINT (Ctrl-C is the
  parent's: it keeps what was found) and die of SIGTERM.
"""

from __future__ import annotations

import os
import signal
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, wait

from ... import interrupt
from .base import GRACE, MAX_RESTARTS, Early, WorkersDied, chunk_size, listen_early

def _orphan_guard(parent: int) -> None:
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL))      # PR_SET_PDEATHSIG: die with the parent
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:                   # the parent died before prctl
        os._exit(1)


def _worker_init(parent, deadline, early, initializer, initargs):
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)     # the parent's, as SIGINT: it hands over
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    # the parent's request to hand over: recorded, and honoured at the next check()
    signal.signal(HAND_OVER, lambda signum, frame: interrupt.record(signum))
    _orphan_guard(parent)
    interrupt.reset(deadline)
    _WORKER["parent"] = parent
    listen_early(early.put)
    initializer(*initargs)


_WORKER = {}
HAND_OVER = signal.SIGUSR1
# s between looks at the workers' early roots while no chunk finishes (a start of the
# hand takes a minute or more; its first root can come after 20 s)
EARLY_POLL = 0.2


def _chunk(run_one, indices):
    """The starts of one chunk; at the deadline or when asked to hand over, those
    finished so far.  With the worker's CPU time and the chunk's wall time."""
    out, t0 = [], time.perf_counter()
    try:
        for i in indices:
            if os.getppid() != _WORKER["parent"]:
                os._exit(1)
            interrupt.check()
            out.append(run_one(i))
    except (interrupt.TimeUp, KeyboardInterrupt):
        pass
    return out, time.process_time(), time.perf_counter() - t0


class ProcessPool:
    """Run the starts ``indices`` on ``jobs`` forked processes, in chunks of at most
    ``max_chunk`` starts sized by CHUNK_SECONDS; iterating yields each chunk's results
    as it finishes.  ``deadline`` is in ``time.monotonic()`` seconds; ``on_event(text)``
    hears of every worker death.  After an interruption, :meth:`drain` collects what
    the running chunks had finished; :meth:`close` stops the workers.  ``cpu`` adds up
    the workers' CPU seconds."""

    name = "processes"

    def __init__(self, run_one, indices, jobs: int, deadline, initializer, initargs,
                 on_event=None, max_chunk: int = 32):
        self.run_one, self.queue, self.jobs, self.deadline = run_one, deque(indices), jobs, deadline
        self.initargs = (os.getpid(), deadline, None, initializer, initargs)
        self.early = None               # the workers' early roots (base.report_early)
        self.on_event, self.max_chunk = on_event, max_chunk
        self.workers = jobs
        self.executor, self.pending, self.procs, self.cpu, self.restarts = None, {}, {}, 0.0, 0
        self.timed = [0, 0.0]           # starts timed, their seconds

    def _chunk_size(self) -> int:
        return chunk_size(self.timed, self.max_chunk)

    def _open(self):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor
        if self.early is None:          # one queue for the run: forked workers inherit it
            self.early = mp.get_context("fork").Queue()
            self.initargs = self.initargs[:2] + (self.early,) + self.initargs[3:]
        self.executor = ProcessPoolExecutor(self.jobs, mp_context=mp.get_context("fork"),
                                            initializer=_worker_init, initargs=self.initargs)
        self.pending, self.procs = {}, {}

    def _submit(self):
        from concurrent.futures.process import BrokenProcessPool
        late = self.deadline is not None and time.monotonic() >= self.deadline
        while self.queue and not late and len(self.pending) < 2 * self.jobs:
            ch = [self.queue.popleft() for _ in range(min(self._chunk_size(), len(self.queue)))]
            try:
                fut = self.executor.submit(_chunk, self.run_one, ch)
            except BrokenProcessPool:
                # a worker died since the last wait: this chunk never ran
                self.queue.extendleft(reversed(ch))
                raise
            self.pending[fut] = ch
        # the executor forgets its processes when one dies: keep them to tell how
        self.procs.update(getattr(self.executor, "_processes", None) or {})

    def __iter__(self):
        from concurrent.futures.process import BrokenProcessPool
        while self.queue or self.pending:
            if self.executor is None:
                self._open()
            try:
                self._submit()
                if not self.pending:
                    return
                end = None if self.deadline is None else self.deadline + GRACE
                timeout = EARLY_POLL if end is None else \
                    max(0.0, min(EARLY_POLL, end - time.monotonic()))
                done, _ = wait(list(self.pending), timeout=timeout, return_when=FIRST_COMPLETED)
                early = self._early()
                if early:
                    yield early
                if not done:
                    if end is not None and time.monotonic() >= end:
                        return      # past the deadline and its grace: the rest is stopped
                    continue
                for fut in sorted(done, key=lambda f: self.pending[f][0]):
                    results, _, seconds = fut.result()   # BrokenProcessPool: a worker died
                    del self.pending[fut]
                    if results:
                        self.timed[0] += len(results)
                        self.timed[1] += seconds
                    yield results
            except BrokenProcessPool:
                self._restart()

    def _early(self) -> Early:
        """The early roots the workers have sent so far."""
        import pickle
        import queue
        out = Early()
        while self.early is not None:
            try:
                out.append(self.early.get_nowait())
            except (queue.Empty, OSError, ValueError, EOFError, pickle.UnpicklingError):
                break
        return out

    def _restart(self):
        for p in self.procs.values():
            p.join(timeout=2)           # the executor stops the siblings of a dead worker
        codes = {pid: p.exitcode for pid, p in self.procs.items() if p.exitcode not in (None, 0)}
        # the siblings die of the executor's SIGTERM: name them only if nothing else died
        first = {pid: c for pid, c in codes.items() if c != -signal.SIGTERM} or codes
        dead = [f"worker process {pid} " + (f"killed by {signal.Signals(-c).name}" if c < 0
                                            else f"exited with status {c}")
                for pid, c in first.items()]
        lost = sorted(self.pending.values())
        self.queue.extendleft(reversed([i for ch in lost for i in ch]))
        self.close()
        # a worker killed while writing can leave half a message: the next workers get a
        # new queue (the starts of the lost chunks report their roots again)
        self.early = None
        self.restarts += 1
        if self.on_event:
            self.on_event(f"{'; '.join(dead) or 'a worker process died'}: the "
                          f"{sum(map(len, lost))} starts that the workers were running are "
                          "run again" + ("" if self.restarts <= MAX_RESTARTS else "; giving up"))
        if self.restarts > MAX_RESTARTS:
            raise WorkersDied(f"worker processes died {self.restarts} times")

    def drain(self) -> list:
        """The starts the running chunks finished, asked for at once and waited for at
        most GRACE seconds; chunks not yet started are dropped."""
        if self.executor is None:
            return []
        from concurrent.futures.process import BrokenProcessPool
        for fut in list(self.pending):
            if fut.cancel():
                del self.pending[fut]
        for pid, proc in self.procs.items():
            if proc.exitcode is None:
                try:
                    os.kill(pid, HAND_OVER)
                except ProcessLookupError:
                    pass
        out, end = [], time.monotonic() + GRACE
        while self.pending and time.monotonic() < end:
            done, _ = wait(list(self.pending), timeout=end - time.monotonic(),
                           return_when=FIRST_COMPLETED)
            for fut in done:
                del self.pending[fut]
                try:
                    out.append(fut.result()[0])
                except BrokenProcessPool:
                    pass
        early = self._early()
        return ([early] if early else []) + out

    def close(self) -> None:
        """Stop the workers: the chunks still running are stopped (a start of a large
        tree can take minutes), their CPU time counted; never interrupted half-way."""
        if self.executor is None:
            return
        with interrupt.deferred():
            for fut in self.pending:
                fut.cancel()
            self.cpu += _children_cpu(self.executor)
            for proc in self.procs.values():
                if proc.exitcode is None:
                    proc.terminate()
            self.executor.shutdown(wait=True, cancel_futures=True)
            self.executor, self.pending = None, {}


def _children_cpu(executor) -> float:
    """CPU time of the worker processes (Linux /proc), for honest CPU-second figures."""
    total = 0.0
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    for pid in list(getattr(executor, "_processes", {}) or {}):
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
        except (OSError, IndexError, ValueError):
            pass
    return total
