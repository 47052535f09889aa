"""Where starts run, behind one small interface (:mod:`.base`): in this process
(:class:`~.serial.Serial`), on forked processes of this machine
(:class:`~.pool.ProcessPool`), on any ``concurrent.futures.Executor``
(:class:`~.futures.FuturesRunner`), or on a Dask cluster
(:class:`~.cluster.DaskRunner`, with the ``dask`` extra)."""

from .base import CHUNK_SECONDS, GRACE, MAX_RESTARTS, Early, ExecutorLost, WorkersDied
from .serial import Serial


def __getattr__(name):
    # the process pool (and concurrent.futures with it, 10-15 ms) only when a run uses it
    if name == "ProcessPool":
        from .pool import ProcessPool
        return ProcessPool
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["CHUNK_SECONDS", "Early", "ExecutorLost", "GRACE", "MAX_RESTARTS", "ProcessPool", "Serial", "WorkersDied"]
