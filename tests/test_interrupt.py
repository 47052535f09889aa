"""Signals and deadlines: recorded, raised again by check(), held during writes."""

import os
import signal
import time

import pytest

from treesynth_cas import interrupt


@pytest.fixture(autouse=True)
def _ctrl_c_as_in_a_terminal():
    """Python's own SIGINT handler, as a terminal's process has it: a process started in
    the background by a non-interactive shell (or by some test runners) inherits SIGINT
    ignored, and Python then keeps it ignored."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


def test_a_signal_is_raised_and_recorded_until_the_run_stops():
    with interrupt.watching():
        with pytest.raises(interrupt.Interrupted) as info:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)
        assert info.value.signum == signal.SIGTERM
        # a library that swallowed the exception does not swallow the record
        with pytest.raises(interrupt.Interrupted):
            interrupt.check()
    interrupt.check()        # the record belongs to the run that ended
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


def test_the_deadline_holds_in_check():
    with interrupt.watching(time.monotonic() + 0.05):
        interrupt.check()
        time.sleep(0.06)
        with pytest.raises(interrupt.TimeUp):
            interrupt.check()
    interrupt.check()


def test_deferred_holds_signals_until_the_block_ends():
    done = []
    with interrupt.watching():
        with pytest.raises(interrupt.Interrupted):
            with interrupt.deferred():
                os.kill(os.getpid(), signal.SIGINT)
                os.kill(os.getpid(), signal.SIGINT)     # several Ctrl-C in a row
                time.sleep(0.05)
                done.append("written")
    assert done == ["written"]


def test_deferred_gives_a_held_ctrl_c_to_pythons_own_handler():
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with pytest.raises(KeyboardInterrupt):
        with interrupt.deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_held_signal_leaves_no_record_behind():
    """Outside a run, a Ctrl-C held by a write is Python's KeyboardInterrupt, and later
    runs do not see it again."""
    with pytest.raises(KeyboardInterrupt):
        with interrupt.deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
    assert interrupt.requested() is None
    interrupt.check()


def test_a_signal_raised_where_nothing_can_catch_it_prints_no_traceback(monkeypatch):
    """Our handler's Interrupted can strike inside a gc callback or a __del__ (Dask's
    GCDiagnosis did): Python would print "Exception ignored in ..." with a traceback.
    While a run watches for signals and one is recorded, that is dropped; any other
    unraisable error still reaches the hook that was there before."""
    import gc
    import sys
    seen = []
    monkeypatch.setattr(sys, "unraisablehook", seen.append)

    class Struck:
        def __del__(self):
            raise interrupt.Interrupted(2)

    class Broken:
        def __del__(self):
            raise ValueError("a real error")

    with interrupt.watching():
        interrupt.record(2)
        Struck()
        gc.collect()
        assert seen == []
        Broken()
        gc.collect()
        assert [type(u.exc_value) for u in seen] == [ValueError]
    assert sys.unraisablehook == seen.append
