"""Where starts run, behind one small interface (:mod:`.base`): in this process
(:class:`~.serial.Serial`), on forked processes of this machine
(:class:`~.pool.ProcessPool`), on any ``concurrent.futures.Executor``
(:class:`~.futures.FuturesRunner`), or on a Dask cluster
(:class:`~.cluster.DaskRunner`, with the ``dask`` extra)."""

from .base import CHUNK_SECONDS, GRACE, MAX_RESTARTS, WorkersDied
from .pool import ProcessPool
from .serial import Serial

__all__ = ["CHUNK_SECONDS", "GRACE", "MAX_RESTARTS", "ProcessPool", "Serial", "WorkersDied"]
