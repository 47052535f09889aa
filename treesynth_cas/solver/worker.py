"""What runs where the starts run: one start, and a chunk of starts on any executor.

:class:`StartRunner` is one start from its index to its verified solutions in normal
form with their canonical keys (so the parent only compares keys: it shares the
cores with the workers).  It is built once per worker process -- by the process
pool's initializer from the forked parent's objects, or, for an executor whose
workers share nothing with this process (Dask, a user's executor), from a
:class:`RunSpec` and the portable system (:func:`~treesynth_cas.codegen.portable`)
that travel with the work, remembered per process by the spec's key.
"""

from __future__ import annotations

import os
import threading
import time

import numpy as np

from .. import interrupt
from ..files import sha256
from ..records import record
from .executors.base import listening, report_early
from .identity import canonical, normal_form, same_mechanism
from .methods import local_method
from .problem import Problem
from .starts import initial_point
from .verify import verified


PARTNERS_KEPT = 4096      # mechanisms whose parts' roots a process keeps


class StartRunner:
    """Start ``i`` -> (i, [(x, residual, condition, key), ...]) for one system and task:
    the local method's verified roots, then the other roots of their parts
    (:mod:`.partners`, ``partners``), each told apart from the start's others and
    carrying a fifth item, (the part's joint names, the key of the root it came from)."""

    def __init__(self, system, task, method: str, seed: int, scale: float, graph=None,
                 partners: bool = True, conditions=None):
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        self.system, self.seed, self.scale = system, seed, scale
        self.problem = Problem(system, task, graph)
        self.problem.conditions = conditions
        self.method = local_method(method)
        self.partners, self._partner_memo = None, {}
        if partners:
            from . import partners as _partners
            if _partners.applicable(self.problem, method):
                self.partners = _partners.PartSolver(self.problem, seed, scale)

    def candidates(self, x0, on_root=None) -> list:
        """Every verified solution one start gives: (x, residual, condition), each also
        handed to ``on_root(verified)`` as it is known.  A method that reports its roots
        as it finds them (``Problem.report``) has each verified at once; they come first,
        in the order reported."""
        reported, seen = [], []

        def report(x, r):
            v = verified(self.problem, x, r)
            seen.append(x)
            if v is not None:
                reported.append(v)
                if on_root is not None:
                    on_root(v)

        self.problem.on_root = report
        with np.errstate(all="ignore"):
            try:
                found = self.method(self.problem, x0)
            except (RuntimeError, np.linalg.LinAlgError, ValueError):
                found = []
            finally:
                self.problem.on_root = None
            rest = []
            for x, r in found:
                if not any(x is y for y in seen):
                    v = verified(self.problem, x, r)
                    if v is not None:
                        rest.append(v)
                        if on_root is not None:
                            on_root(v)
            return reported + rest

    def _solution(self, v):
        x = normal_form(self.system, v[0])
        return x, v[1], v[2], canonical(self.system, x)

    def __call__(self, i: int):
        out, early = [], listening()

        def keep(v, part=None, sol=None):
            sol = (sol or self._solution(v)) + ((part,) if part is not None else ())
            if any(same_mechanism(sol[3], o[3], self.scale) for o in out):
                return
            out.append(sol)
            if early:
                report_early((i, len(out) - 1, sol))

        x0 = initial_point(self.system, self.seed, i, self.scale)
        self.candidates(x0, keep)
        if self.partners is not None:
            with np.errstate(all="ignore"):
                for x, _, _, key in list(out):
                    for names, sol in self._partners_of(x, key):
                        keep(None, (names, key), sol)
        return i, out

    def _partners_of(self, x, key) -> list:
        """The verified other roots of a root's parts in normal form, [(part's joints,
        (x, residual, condition, key)), ...]: solved the first time this process meets
        the mechanism, kept for the starts that reach it again (a 256-start Table 5 run
        meets its 8 mechanisms about 250 times; the draws depend on the mechanism alone,
        so a start's result is the same either way, to rounding)."""
        name = self.partners.name(key)
        if name not in self._partner_memo:
            if len(self._partner_memo) >= PARTNERS_KEPT:
                self._partner_memo.pop(next(iter(self._partner_memo)))
            found = []
            for names, y, r in self.partners(x, key):
                v = verified(self.problem, y, r)
                if v is not None:
                    found.append((names, self._solution(v)))
            self._partner_memo[name] = found
        return self._partner_memo[name]


# -- the process pool: the runner built by each forked worker's initializer -------------

_FORKED = {}


def init_forked(system, task, method, seed, scale, graph=None, partners=True, conditions=None):
    _FORKED["runner"] = StartRunner(system, task, method, seed, scale, graph, partners,
                                    conditions)


def run_forked(i: int):
    return _FORKED["runner"](i)


# -- executors that share nothing with this process -------------------------------------

@record(frozen=True)
class RunSpec:
    """What a start needs besides the system: small, sent with every chunk."""

    key: str                 # the system's content hash + this run's task, method, seed
    task: np.ndarray
    method: str
    seed: int
    scale: float
    partners: bool = True    # parts solved again (partners.py)
    conditions: object = None    # the motion conditions the fit holds (conditions.py)

    @staticmethod
    def make(payload_key: str, task, method: str, seed: int, scale: float,
             partners: bool = True, conditions=None) -> "RunSpec":
        h = sha256(payload_key.encode())
        h.update(np.ascontiguousarray(task, dtype=float).tobytes())
        h.update(f"{method}/{seed}/{scale!r}/{partners}".encode())
        h.update(repr(conditions.to_dict() if conditions else None).encode())
        return RunSpec(h.hexdigest(), np.array(task, dtype=float), method, seed, scale, partners,
                       conditions)


_RUNNERS, _NOTES, _LOCK = {}, {}, threading.Lock()
_RUNNERS_KEPT = 4            # runs remembered per process (each holds a loaded library)


def _runner(payload, spec: RunSpec):
    with _LOCK:
        if spec.key not in _RUNNERS:
            if isinstance(payload, dict):
                from ..codegen import from_portable
                system, note = from_portable(payload)
            else:                   # the system itself: a thread of this process
                system, note = payload, None
            if len(_RUNNERS) >= _RUNNERS_KEPT:
                _RUNNERS.pop(next(iter(_RUNNERS)))
            # one runner per thread: the ctypes buffers of a Problem are not shared
            _RUNNERS[spec.key] = (system, threading.local())
            _NOTES[spec.key] = note
        system, per_thread = _RUNNERS[spec.key]
    runner = getattr(per_thread, "runner", None)
    if runner is None:
        runner = per_thread.runner = StartRunner(system, spec.task, spec.method, spec.seed,
                                                 spec.scale, partners=spec.partners,
                                                 conditions=spec.conditions)
    return runner, _NOTES[spec.key]


STOP_POLL = 0.5      # s between looks at a remote stop flag (a round trip to the scheduler)


def run_chunk(payload, spec: RunSpec, indices, deadline: float = None, stop=None):
    """Run starts ``indices`` where this is called: (results, CPU seconds of this
    thread, wall seconds, note).  ``deadline`` in ``time.time()`` seconds (the clocks
    of the machines are taken to agree); ``stop()``, looked at every STOP_POLL seconds
    inside the starts too, asks for the starts finished so far.  The note says once per
    process if the system could not be compiled here."""
    t0, c0 = time.perf_counter(), time.thread_time()
    runner, note = _runner(payload, spec)
    local = None if deadline is None else time.monotonic() + (deadline - time.time())
    out = []
    with interrupt.scope(local, stop, STOP_POLL):
        try:
            for i in indices:
                interrupt.check()
                out.append(runner(i))
        except (interrupt.TimeUp, interrupt.Cancelled, KeyboardInterrupt):
            pass
    with _LOCK:
        note, _NOTES[spec.key] = _NOTES.get(spec.key), None
    return out, time.thread_time() - c0, time.perf_counter() - t0, note
