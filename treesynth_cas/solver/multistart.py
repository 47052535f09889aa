"""The driver of a multistart run: starts -> executor -> merge -> Solutions.

Each start ``i`` has its own random initial point (:mod:`.starts`); a local method
(:mod:`.methods`: ``oriented`` by default up to DENSE_LIMIT unknowns, ``staged``
above) takes it to a root, Newton polishes it and it is verified (:mod:`.verify`);
solutions that describe one mechanism merge (:mod:`.identity`).  The starts run
where the caller says (:mod:`.executors`: serially, on forked processes, on any
``concurrent.futures.Executor`` or a Dask cluster); what is found depends only on the
seed and the list of starts.  Solutions are ordered by their largest link offset
``max |s0|`` (the most compact mechanism first).
"""

from __future__ import annotations

import os
import time

from .. import interrupt
from ..files import warn
from . import executors
from .identity import Collector
from .problem import DENSE_LIMIT, prepare
from .solutions import Solutions
from . import starts as _starts
from .worker import init_forked, run_forked


def default_method(system, executor=None) -> str:
    """``oriented`` up to DENSE_LIMIT unknowns, ``staged`` above, by measurement: on the
    Table 5 task (48 unknowns) ``oriented`` finds all 8 solutions about 240x faster; on
    the hand (832) it solves none of 5 tasks, ``staged`` 5 (benchmarks/results/hand.json).
    Off m (more positions, or fewer): ``fit`` (:mod:`.fit`), in this process or its pool; on another
    executor (its workers have no CasADi graph) ``oriented``; a mixed task above its m
    ``oriented`` (the fit's program reads pose rows alone)."""
    if not system.square and not system.exact and executor is None \
            and not system.layout.n_specs:
        return "fit"
    return "oriented" if system.layout.n_x <= DENSE_LIMIT else "staged"


class _Enough(Exception):
    """Enough distinct solutions are known (raised from inside a serial start)."""


def _runner(executor, system, graph, task, method, seed, scale, starts, jobs, deadline,
            event, chunk, early=None, partners=True, conditions=None):
    """The executor of a run's starts (see :mod:`.executors`); its ``name`` is recorded."""
    indices = range(starts)
    if executor is None:
        init = (system, task, method, seed, scale, graph, partners, conditions)
        if jobs == 1:
            return executors.Serial(run_forked, indices, init_forked, init, on_early=early)
        return executors.ProcessPool(run_forked, indices, jobs, deadline, init_forked, init,
                                     event, max_chunk=chunk)
    from ..codegen import portable
    from .worker import RunSpec
    if method in ("ipopt", "fit", "fit-continued"):
        raise ValueError(f"method {method} runs only in this process or its process pool: it "
                         "needs the CasADi graph, which does not travel to other workers")
    payload = portable(system)
    spec = RunSpec.make(payload["key"], task, method, seed, scale, partners, conditions)
    if type(executor).__module__.startswith("distributed"):
        from .executors.cluster import DaskRunner
        return DaskRunner(executor, payload, spec, indices, deadline, event, max_chunk=chunk)
    from concurrent.futures import Executor
    if not isinstance(executor, Executor):
        raise ValueError(f"executor must be a distributed.Client or a concurrent.futures."
                         f"Executor, not {type(executor).__name__}")
    from .executors.futures import FuturesRunner
    return FuturesRunner(executor, system, payload, spec, indices, deadline, event,
                         max_chunk=chunk)


# a new distinct solution is written out (``checkpoint``) at most this often, the first
# time this long after the run began, so that a process killed outright loses at most
# this much of what it found; a run that ends sooner writes only its result (Table 5's
# first checkpoint, 7 ms with its fsync, had been a tenth of the solver's time)
CHECKPOINT_SECONDS = 1.0


def _one_blas_thread(run):
    """The run on one BLAS thread, and its forked workers with it (:mod:`~treesynth_cas.blas`:
    numpy loaded before the package kept its threads, which spun on the workers' cores)."""
    import functools

    @functools.wraps(run)
    def wrapped(*args, **kwargs):
        from ..blas import one_thread
        with one_thread():
            return run(*args, **kwargs)
    return wrapped


@_one_blas_thread
def solve(system, poses, starts: int = 256, time_limit: float = None,
          until_distinct: int = None, jobs: int = None, seed: int = 0, method: str = "auto",
          chunk: int = None, progress=None, checkpoint=None, executor=None,
          combine: bool = True, partners: bool = True, conditions=None) -> Solutions:
    """Multistart solution of ``system`` for a task (a :class:`~treesynth_cas.task.Task`
    or poses per end-effector).

    Stops after ``starts`` starts, at ``time_limit`` seconds (also inside a start), once
    ``until_distinct`` distinct solutions are known, on SIGINT (KeyboardInterrupt) or
    SIGTERM, or when worker processes keep dying -- whichever comes first -- and returns
    what was found so far (``stopped`` says why; a start cut short counts only if it
    had reported roots: ``staged`` hands each root over as its last stage finds it, in
    this process and on the process pool, so that the first solution is known before
    the start ends).
    ``converged`` counts the starts that gave at least one solution (``staged`` can give
    several).  ``progress(collector)`` is called as results arrive; ``checkpoint(
    solutions)`` with what is known whenever a new distinct solution appears (at most
    every CHECKPOINT_SECONDS).

    Where the starts run: ``executor``, a ``distributed.Client`` (a Dask cluster) or any
    ``concurrent.futures.Executor``; without one, with ``jobs`` = 1 in this process, one
    at a time, and otherwise on ``jobs`` forked worker processes.  Except serially, in
    chunks sized to take about :data:`~treesynth_cas.solver.executors.CHUNK_SECONDS`
    each and of at most ``chunk`` starts (default 32, or 8 when waiting for
    ``until_distinct``).  Which starts run, and so what is found, depends only on
    (seed, start): every executor gives the same solutions, hits and first starts for
    the same starts.

    ``combine``: solutions that move a body alike also give the mechanisms made of the
    parts of both (:mod:`.combine`), each verified like a start's root and reported
    with ``hits`` 0; a function of what the starts found, so the same wherever they ran.
    ``partners``: after each root, its parts solved again with the rest held
    (:mod:`.partners`), their other roots reported by the same start.
    ``conditions``: the motion conditions (:mod:`~treesynth_cas.conditions`) the ``fit``
    method holds (more positions than m, or fewer: a family of exact designs, of which
    ``--optimize`` chooses).
    """
    units = getattr(poses, "units", None)
    rates = getattr(poses, "rates", None)       # a mixed task's velocities and accelerations
    poses = getattr(poses, "poses", poses)
    if conditions is not None:
        from ..conditions import require_budget
        require_budget(conditions, system.below)
    method = default_method(system, executor) if method == "auto" else method
    # at most 8 starts a chunk when waiting for ``until_distinct``: few run past the moment
    # enough are known (chunks are sized by time below that bound: executors.CHUNK_SECONDS)
    chunk = chunk or (8 if until_distinct else 32)
    system, graph = prepare(system, method)
    task = system.task_vector(poses, rates)
    if getattr(system, "check_task", None) is not None:
        system.check_task(poses)     # a pose outside a constrained path's locus space
    scale = _starts.BOX_FRACTION * _starts.task_scale(poses)
    jobs = jobs or os.cpu_count() or 1
    approximate = system.least_squares
    combiner = None
    if combine and not approximate:
        from .combine import Combiner
        from .problem import Problem
        # the problem a combination is verified on, built when the first one is made
        combiner = Combiner(system, lambda: Problem(system, task, graph, c_loop=False), scale)
    col = Collector(system, scale, approximate, combiner)
    t0, c0 = time.perf_counter(), time.process_time()
    deadline = None if time_limit is None else time.monotonic() + time_limit
    state = {"stopped": "starts", "signal": None, "notes": [], "written": 0, "at": t0}
    pool_cpu = []

    def result(final=False):
        found = col.final() if final else col.found
        # the most compact first; in the least-squares sense the closest to the task first
        key = ((lambda s: (s.residual, s.first_start)) if approximate else
               (lambda s: (s.offset(system), s.first_start)))
        out = Solutions(system, sorted(found, key=key),
                        col.done, col.converged, time.perf_counter() - t0,
                        time.process_time() - c0 + sum(pool_cpu), method, state["stopped"],
                        approximate, col.found_after, list(state["notes"]),
                        state["signal"], poses, runner.name, runner.workers)
        out.units, out.rates = units, rates
        return out

    def event(text):
        state["notes"].append(text)
        warn(text)

    def take(results):
        """A list of results, or of early roots (executors.Early); True once enough
        distinct solutions are known."""
        if isinstance(results, executors.Early):
            col.add_early(results)
        else:
            for i, res in results:
                col.add(i, res)
        col.workers = runner.workers
        if progress:
            progress(col)
        if checkpoint and len(col.found) > state["written"] and \
                time.perf_counter() - state["at"] >= CHECKPOINT_SECONDS:
            state["written"], state["at"] = len(col.found), time.perf_counter()
            # "running" in the file; then what it was (also "interrupted" while draining)
            was, state["stopped"] = state["stopped"], "running"
            checkpoint(result())
            state["stopped"] = was
        return until_distinct is not None and len(col.found) >= until_distinct

    def early(results):
        # in this process, from inside a start (the serial runner): enough ends the run
        if take(results):
            raise _Enough

    runner = _runner(executor, system, graph, task, method, seed, scale, starts, jobs,
                     deadline, event, chunk, early, partners, conditions)
    col.workers = runner.workers

    with interrupt.watching(deadline):
        try:
            for results in runner:
                if take(results):
                    state["stopped"] = "distinct"
                    break
        except _Enough:
            state["stopped"] = "distinct"
        except KeyboardInterrupt as err:
            state["stopped"], state["signal"] = "interrupted", getattr(err, "signum", None)
            try:
                with interrupt.deferred():      # what the running starts finished
                    for results in runner.drain():
                        take(results)
            except KeyboardInterrupt:
                pass
        except interrupt.TimeUp:
            state["stopped"] = "time limit"
        except executors.WorkersDied as err:
            state["stopped"] = "workers died"
            state["notes"].append(str(err))
        except executors.ExecutorLost as err:
            state["stopped"] = "scheduler lost"
            state["notes"].append(str(err))
        except Exception as err:
            # the KeyboardInterrupt may surface as another error where it struck inside
            # a C extension (numpy's __array__ on a CasADi DM gives SystemError)
            if interrupt.requested() is None:
                # a fault of the code, not of the run: raised, with what the run had
                # found on it (``err.solutions``), which the command still writes
                state["stopped"] = "failed"
                state["notes"].append(f"{type(err).__name__}: {err}")
                try:
                    err.solutions = result()
                except Exception:       # noqa: BLE001 -- the fault may be in what result reads
                    pass
                raise
            state["stopped"], state["signal"] = "interrupted", interrupt.requested()
        finally:
            try:
                runner.close()
            except KeyboardInterrupt:
                pass
            pool_cpu.append(runner.cpu)
        if state["stopped"] == "starts" and deadline is not None and time.monotonic() >= deadline:
            state["stopped"] = "time limit"      # the pool stops itself at the deadline
    out = result(final=True)
    if system.below:
        out.family = family(system, poses, out.solutions,
                            conditions is not None and conditions.optimize != "error")
    return out


def family(system, poses, solutions, optimized: bool = False) -> dict:
    """Below m: the family's dimension as the counts give it (Eq. 28 less Eq. 29 at the
    task's positions) and as the design equations' Jacobian has it at the run's first
    design (:func:`~.verify.null_space_dimension`); ``optimized`` (``--optimize`` chose
    among the family): how many designs have a line held at the fit's reach bound."""
    import numpy as np
    from ..task import task_scale
    from .fit_program import REACH, moment_columns
    from .verify import null_space_dimension
    c = system.counts
    out = {"dimension": int(c.nx(system.m) - c.nf(system.m)) if c is not None else None}
    if solutions:
        out["null_space_at_a_design"] = null_space_dimension(
            system, solutions[0].x, system.task_vector(poses))
    if solutions and optimized:
        # the designs the fit's bound on the lines holds (fit_program.REACH): an objective
        # that would take them farther (--optimize travel, sigma)
        cols = moment_columns(system.layout)
        far = REACH * task_scale(poses) * (1 - 1e-6)
        out["at_reach_bound"] = sum(bool(np.any(np.abs(np.asarray(sol.x)[cols]) >= far))
                                    for sol in solutions)
    return out


