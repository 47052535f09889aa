"""The ``treesynth`` command: a thin layer over the pipeline's Python API.

Every expected failure (a bad topology, a bad task file, a wrong option, an
output that cannot be written) becomes one message on stderr and exit status 2,
never a traceback.  SIGINT and SIGTERM stop a command cleanly: ``solve`` keeps and
writes what it found, and the exit status is 128 + the signal.
"""

from __future__ import annotations

import gc
import json
import signal
import sys
import warnings

from .. import interrupt
from ..files import FileError, TreesynthWarning
from ..parse import TopologyError
from . import common
from .common import UsageError, _stdout_to_null
from .parser import COMMANDS, build_parser


def _os_error(err: OSError) -> str:
    what = err.strerror or str(err)
    return f"{err.filename}: {what}" if err.filename else what


class _Stdout:
    """The standard output of one command.  A write that fails -- a full disk, /dev/full,
    a reader gone -- is not the user's input and must not stop the command half way: the
    rest of the output goes nowhere, the command does its work (its files are written),
    and ``error`` says what happened (a closed pipe is the reader's choice and said nowhere)."""

    def __init__(self, inner):
        self.inner, self.error = inner, None

    def _guard(self, how, *args):
        if self.error is None:
            try:
                return how(*args)
            except OSError as err:
                self.error = err
                _stdout_to_null()
        return len(args[0]) if args else None

    def write(self, text):
        return self._guard(self.inner.write, text)

    def flush(self):
        return self._guard(self.inner.flush)

    def __getattr__(self, name):
        return getattr(self.inner, name)


def main(argv=None, early=None) -> int:
    """The command of ``argv`` (default the process's); its exit status.  ``early``: the
    signals that arrived before it began (:func:`console`), which stop it at once."""
    # the handlers, the warning hook and the guarded standard output are the command's:
    # a caller's come back after
    code = None
    out, sys.stdout = sys.stdout, _Stdout(sys.stdout)
    guarded = sys.stdout
    try:
        with interrupt.watching(), warnings.catch_warnings():
            code = _main(argv, guarded, early)
    except KeyboardInterrupt as err:        # as the command ends: its work is done
        if code is None:
            code = 128 + getattr(err, "signum", signal.SIGINT)
    finally:
        sys.stdout = out
    return code


def _shown(message: str) -> str:
    """A message with any control character that came from the input escaped (the
    line breaks of a topology's caret display are the message's own)."""
    return "\n".join("".join(c if c.isprintable() else json.dumps(c)[1:-1] for c in line)
                     for line in message.split("\n"))


def _interrupted(command: str, signum: int) -> int:
    print(f"\n{command}: interrupted ({signal.Signals(signum).name})", file=sys.stderr)
    return 128 + signum


def _main(argv, stdout=None, early=None) -> int:
    command = "treesynth"
    if early:
        return _interrupted(command, early[0])
    try:
        words = sys.argv[1:] if argv is None else list(argv)
        only = words[0] if words and words[0] in COMMANDS else None
        args = build_parser(only).parse_args(words)
        command = f"treesynth {args.command}"

        def show(message, category, filename, lineno, file=None, line=None):
            print(f"{command}: warning: {message}", file=sys.stderr)
        warnings.showwarning = show
        warnings.simplefilter("always", TreesynthWarning)
        code = args.func(args)
        if stdout is not None:
            stdout.flush()
            if stdout.error is not None and not isinstance(stdout.error, BrokenPipeError):
                print(f"{command}: cannot write to the standard output: "
                      f"{stdout.error.strerror or stdout.error}", file=sys.stderr)
                code = code or 1
        if interrupt.requested() is not None and code == 0:
            # a signal that a library swallowed (a KeyboardInterrupt caught inside it)
            # and that no check saw: the command did its work, but it was asked to stop
            return _interrupted(command, interrupt.requested())
        return code
    except (TopologyError, UsageError, FileError) as err:
        print(f"{command}: {_shown(str(err))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        return _interrupted(command, getattr(err, "signum", signal.SIGINT))
    except BrokenPipeError:
        _stdout_to_null()
        return 0
    except OSError as err:
        print(f"{command}: {_os_error(err)}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"{command}: out of memory", file=sys.stderr)
        return 1
    except Exception:
        if interrupt.requested() is None:   # else a signal that struck inside a C extension
            raise
        return _interrupted(command, interrupt.requested())


def console(early: list = None) -> None:
    """The ``treesynth`` command (``scripts/treesynth``, ``python -m treesynth_cas.cli``).
    Before :func:`main` installs its handlers, a signal is noted -- in ``early`` from the
    script's first line on, else from here -- and ends the command at once as
    interrupted; after it, signals are ignored: a Ctrl-C pressed as the process ends has
    nothing left to stop and must not turn a clean exit into a traceback."""
    early = [] if early is None else early
    for s in interrupt.SIGNALS:
        signal.signal(s, lambda signum, frame: early.append(signum))
    # what the imports made lives as long as the process: out of the collector's way, so
    # that neither its collections during the run nor its last one at exit walk it again
    # (numpy's objects among them): 10 % of a warm Table 5 solve's CPU (docs/speed.md).
    # Only here, in a process of its own: main() called from a program freezes nothing
    common.FREEZE = True
    gc.freeze()
    code = main(early=early)
    for s in interrupt.SIGNALS:
        signal.signal(s, signal.SIG_IGN)
    sys.exit(code)



__all__ = ["UsageError", "build_parser", "console", "main"]
