"""Stopping a run from outside: Ctrl-C, SIGTERM and a deadline.

A KeyboardInterrupt alone does not stop a run reliably: CasADi catches it inside
its own calls (Ipopt returns "User_Requested_Stop", a Function call turns it into
a RuntimeError that a local method takes for a failed start).  So the signal
handlers installed here also *record* the signal, and the loops that can run for
long (one start after another, path tracking, the stages, Levenberg-Marquardt in
Python) call :func:`check`, which raises again until the run has stopped.  The
same call enforces the run's deadline, so that ``time_limit`` holds inside a
start as well as between starts.

Nothing here prints.  Only the main thread installs handlers (Python's rule);
elsewhere :func:`watching` and :func:`deferred` only do their bookkeeping.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from contextlib import contextmanager

# SIGHUP (the terminal closed, the ssh session dropped) stops a run as SIGTERM does
SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                if hasattr(signal, name))


class Interrupted(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP arrived; ``signum`` says which (the exit status is
    128 + it)."""

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class TimeUp(Exception):
    """The run's deadline has passed."""


class Cancelled(Exception):
    """The run this thread works for asked for what it has (:func:`scope`'s ``stop``)."""


_state = {"signal": None, "deadline": None, "defer": 0, "held": None, "seen": None}


def _handler(signum, frame):
    _state["signal"] = _state["seen"] = signum
    if _state["defer"]:
        _state["held"] = signum      # a write is in progress: raised when it ends
        return
    raise Interrupted(signum)


def record(signum: int) -> None:
    """Note a request to stop without raising (a worker's handler: it may arrive
    anywhere, and is honoured at the next :func:`check`)."""
    _state["signal"] = signum


def requested() -> int | None:
    """The signal recorded since the last :func:`reset`, if any."""
    return _state["signal"]


def seen(clear: bool = False) -> int | None:
    """The last signal our handler took, whatever block it arrived in and whatever
    :func:`watching` blocks began and ended since (each starts its own record): for a
    command that runs several solves one after another (a graph's loops, each path a
    solve of its own), one of which may have ended on a signal it did not report (taken
    inside Ipopt, where CasADi swallows the KeyboardInterrupt).  ``clear``: forget it."""
    got = _state["seen"]
    if clear:
        _state["seen"] = None
    return got


def check_signal() -> None:
    """Raise :class:`Interrupted` if a signal was recorded (and no write is deferring
    it); the deadline is not looked at (a runner waits out its grace past it)."""
    if _state["signal"] is not None and not _state["defer"]:
        raise Interrupted(_state["signal"])


def check() -> None:
    """Raise :class:`Interrupted` if a signal was recorded, :class:`TimeUp` past the
    deadline (the process's, or this thread's :func:`scope`), :class:`Cancelled` if the
    scope's ``stop()`` says so; cheap enough for every iteration of a loop."""
    if _state["signal"] is not None and not _state["defer"]:
        raise Interrupted(_state["signal"])
    deadline = _state["deadline"]
    if deadline is not None and time.monotonic() >= deadline:
        raise TimeUp()
    sc = getattr(_thread, "scope", None)
    if sc is not None:
        now = time.monotonic()
        if sc[0] is not None and now >= sc[0]:
            raise TimeUp()
        if sc[1] is not None and now >= sc[3]:
            sc[3] = now + sc[2]
            if sc[1]():
                raise Cancelled()


_thread = threading.local()


@contextmanager
def scope(deadline: float | None = None, stop=None, poll: float = 0.5):
    """Within the block, :func:`check` in this thread also enforces ``deadline``
    (``time.monotonic()`` seconds) and calls ``stop()`` at most every ``poll`` seconds,
    raising :class:`Cancelled` when it is true: how the starts of a run on a thread
    of another process (a Dask worker) hear of its deadline and of its end, where no
    signal reaches them."""
    saved = getattr(_thread, "scope", None)
    _thread.scope = [deadline, stop, poll, time.monotonic() + poll]
    try:
        yield
    finally:
        _thread.scope = saved


def reset(deadline: float | None = None) -> None:
    """Forget a recorded signal and set the deadline (``time.monotonic()`` seconds; the
    same clock in forked worker processes)."""
    _state.update(signal=None, deadline=deadline, held=None)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def install() -> None:
    """Make the :data:`SIGNALS` raise :class:`Interrupted` (and record it) from now on."""
    if _main_thread():
        for s in SIGNALS:
            signal.signal(s, _handler)


@contextmanager
def watching(deadline: float | None = None):
    """Within the block, the :data:`SIGNALS` are recorded and raised as
    :class:`Interrupted`, and :func:`check` enforces ``deadline``; the previous
    handlers, deadline and record come back afterwards.  Inside :func:`deferred`, the
    run still stops on a signal (and at once on one held before it began)."""
    saved_state = dict(_state)
    saved = {s: signal.getsignal(s) for s in SIGNALS} if _main_thread() else {}
    reset(deadline)
    _state.update(defer=0, signal=saved_state["held"])
    install()
    previous_hook = sys.unraisablehook
    sys.unraisablehook = _quiet_about_signals(previous_hook)
    try:
        yield
    finally:
        _state["defer"] += 1        # while the handlers are put back, a signal is only held
        sys.unraisablehook = previous_hook
        for s, h in saved.items():
            signal.signal(s, h)
        late = _state["held"]
        _state.update(deadline=saved_state["deadline"], signal=saved_state["signal"],
                      defer=saved_state["defer"], held=saved_state["held"] or late)


def _quiet_about_signals(previous):
    """An unraisable-exception hook that drops the :class:`Interrupted` our handler
    raised where nothing can catch it (inside a library's gc callback: Dask's
    ``GCDiagnosis``), which Python would print as "Exception ignored in ..." with a
    traceback: the signal is already recorded, and the run's waits look for it."""
    def hook(unraisable):
        if isinstance(unraisable.exc_value, KeyboardInterrupt) and _state["signal"] is not None:
            return
        previous(unraisable)
    return hook


class _Held:
    signum = None


@contextmanager
def deferred(swallow: bool = False):
    """Hold the :data:`SIGNALS` while the block runs (a file being written is never
    left half-done by them).  A signal that arrived is raised when it ends, through
    the handler that was in force before -- or, with ``swallow``, only noted in the
    ``signum`` of the object the block gets."""
    main = _main_thread()
    saved = {s: signal.getsignal(s) for s in SIGNALS} if main else {}
    recorded = _state["signal"]
    if main:
        for s in SIGNALS:
            signal.signal(s, _handler)
    _state["defer"] += 1
    holder = _Held()
    try:
        yield holder
    finally:
        _state["defer"] -= 1
        held = _state["held"]
        if not _state["defer"]:
            _state["held"] = None
            _state["signal"] = recorded       # the handler that gets it records it, if ours
        for s, h in saved.items():
            signal.signal(s, h)
        if held is not None and not _state["defer"]:
            if swallow:
                holder.signum = held
            else:
                _redeliver(held, saved.get(held))


def _redeliver(signum: int, previous) -> None:
    if previous is _handler or previous is None:
        _handler(signum, None)
    if callable(previous):
        previous(signum, None)
    elif previous == signal.SIG_DFL:
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        os.kill(os.getpid(), signum)
    # SIG_IGN: the signal was to be ignored anyway
