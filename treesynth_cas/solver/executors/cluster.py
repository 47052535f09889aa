"""The starts on a Dask cluster (``pip install "treesynth_cas[dask]"``).

A :class:`DaskRunner` runs a run's chunks as Dask tasks through a
``distributed.Client``: the portable system (sources, serialized Functions, manifest)
is scattered to the workers once, and each builds it once into its own cache
(:func:`~treesynth_cas.codegen.from_portable`).  A worker that dies takes its tasks
with it and the scheduler runs them again on the others, so each start is counted
once; a task that killed too many workers (``KilledWorker``) is put back here, at
most MAX_RESTARTS times.  The deadline travels as wall-clock time; the end of a run
(enough solutions, Ctrl-C) reaches running chunks through a ``distributed.Event``
that their starts look at every STOP_POLL seconds, so they hand over what they
finished.  :func:`connect` makes the Client of ``--dask`` and ``--scheduler``.
"""

from __future__ import annotations

import signal
import threading
import time
import uuid
from concurrent.futures import CancelledError

from ..worker import STOP_POLL, run_chunk
from .base import GRACE, ExecutorLost
from .futures import FuturesRunner

CONNECT_TIMEOUT = 5.0       # s to reach a scheduler before giving up
# s the client may be without its scheduler (reconnecting) before the run counts it lost
LOST_SECONDS = 5.0


class ClusterError(RuntimeError):
    """No cluster: distributed is not installed, or the scheduler does not answer."""


def _distributed():
    try:
        import distributed
    except ImportError:
        raise ClusterError('Dask is not installed: pip install "treesynth_cas[dask]"') from None
    return distributed


def connect(address: str = None, scheduler_file: str = None, workers: int = 2):
    """(client, cluster or None): a running cluster's scheduler at ``address`` or named
    in ``scheduler_file``, or a new ``LocalCluster`` of ``workers`` processes with one
    thread each.  Raises :class:`ClusterError` with the reason."""
    distributed = _distributed()
    if scheduler_file:
        address = scheduler_address(scheduler_file)
    if address:
        # the command says what became of its scheduler in one line of its own: the
        # client's log lines (a failed reconnection, as an ERROR) are not for the user
        import logging
        logging.getLogger("distributed.client").setLevel(logging.CRITICAL)
        where = address + (f" (from {scheduler_file})" if scheduler_file else "")
        try:
            client = distributed.Client(address, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError, TypeError) as err:
            raise ClusterError(f"cannot reach the Dask scheduler at {where}: "
                               f"{str(err).splitlines()[0][:200] or type(err).__name__}") from None
        return client, None
    # the worker processes ignore SIGINT, as the process pool's do: Ctrl-C at a terminal
    # reaches the whole process group, and it is this process's to stop the run and keep
    # what was found (a worker's asyncio loop would die of it with a traceback).  Started
    # while SIGINT is ignored here, they inherit that through exec.
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1,
                                           processes=True, dashboard_address=":0",
                                           silence_logs=50)
    except (OSError, TimeoutError) as err:
        raise ClusterError(f"cannot start a local Dask cluster: {err}") from None
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    return distributed.Client(cluster), cluster


def scheduler_address(path) -> str:
    """The address a ``dask scheduler --scheduler-file FILE`` wrote, read here as any
    input file (regular, bounded, never blocking): Dask's own reading waits for a missing
    file to appear, for ever."""
    from ...files import FileError, read_json
    try:
        data = read_json(path, "scheduler file")
    except FileError as err:
        raise ClusterError(f"--scheduler-file {err} (`dask scheduler --scheduler-file FILE` "
                           "writes it)") from None
    address = data.get("address")
    if not isinstance(address, str) or "://" not in address or len(address) > 300:
        shown = repr(address)[:60]
        raise ClusterError(f"--scheduler-file {path}: 'address' must be the scheduler's address "
                           f"as a string such as tcp://HOST:PORT, not {shown}")
    return address


class _Stop:
    """Picklable: on a worker, whether the run's Event is set (one round trip)."""

    def __init__(self, name: str):
        self.name, self._event = name, None

    def __getstate__(self):
        return {"name": self.name}

    def __setstate__(self, state):
        self.name, self._event = state["name"], None

    def __call__(self) -> bool:
        if self._event is None:
            import distributed
            self._event = distributed.Event(self.name)
        return bool(self._event.is_set())


class DaskRunner(FuturesRunner):
    """Chunks of ``indices`` as tasks of a ``distributed.Client``; see :mod:`.base`."""

    name = "dask"

    def __init__(self, client, payload, spec, indices, deadline, on_event=None,
                 max_chunk: int = 32):
        distributed = _distributed()
        self.client = client
        self._workers_seen = set(self._worker_names())
        super().__init__(client, None, payload, spec, indices, deadline, on_event, max_chunk,
                         workers=max(1, len(self._workers_seen)))
        self.in_process = False
        self.run = uuid.uuid4().hex[:12]
        self.event = distributed.Event(f"treesynth-stop-{self.run}", client=client)
        self.stop = _Stop(self.event.name)
        self.payload = client.scatter(payload, broadcast=True, hash=False)
        self._killed = distributed.KilledWorker
        self._down_since = None
        try:
            self.address = client.scheduler.address
        except AttributeError:
            self.address = "?"

    def _worker_names(self):
        try:
            return list(self.client.scheduler_info(n_workers=-1)["workers"])
        except Exception:       # noqa: BLE001 -- only for the count and the notes
            return []

    def _submit_one(self, chunk):
        return self.client.submit(run_chunk, self.payload, self.spec, chunk,
                                  self._wall_deadline(), self.stop, pure=False,
                                  key=f"treesynth-{self.run}-{chunk[0]}-{self.restarts}")

    def _lost(self, fut, err) -> bool:
        if isinstance(err, self._killed):
            return True
        if isinstance(err, (CancelledError, OSError)) or self._status() != "running":
            # its futures cancelled, or the connection closed: the scheduler is gone
            raise ExecutorLost(self._gone()) from None
        return False

    def _status(self) -> str:
        return str(getattr(self.client, "status", "running"))

    def _gone(self) -> str:
        return (f"the Dask scheduler at {self.address} was lost (client {self._status()}): the "
                "run stopped with the starts it had finished")

    def _check_alive(self) -> None:
        if self._status() == "running":
            self._down_since = None
            return
        now = time.monotonic()
        if self._down_since is None:
            self._down_since = now
        elif now - self._down_since > LOST_SECONDS:
            raise ExecutorLost(self._gone())

    def _take(self, fut):
        self._note_workers()
        return super()._take(fut)

    def _note_workers(self):
        now = set(self._worker_names())
        if not now:
            return
        gone = self._workers_seen - now
        if gone and self.on_event:
            self.on_event(f"Dask worker(s) {', '.join(sorted(gone))} left: the scheduler runs "
                          "their starts again on the others")
        self._workers_seen = now
        self.workers = len(now)

    def _ask_to_stop(self):
        try:
            self.event.set()
        except Exception:       # noqa: BLE001 -- the scheduler is gone: nothing to tell
            pass

    # the running chunks hear of the end through the Event, which they look at every
    # STOP_POLL s; a queued chunk starts, sees it at once and hands over nothing (a Dask
    # future cannot tell queued from running, and cancelling a running one loses it)
    drain_seconds = GRACE + STOP_POLL

    def _drop_queued(self):
        pass

    def close(self) -> None:
        self._ask_to_stop()
        pending, self.pending = list(self.pending), {}
        try:
            if pending:
                self.client.cancel(pending)
            self.client.cancel([self.payload])
        except Exception:       # noqa: BLE001 -- the cluster may be gone already
            pass
