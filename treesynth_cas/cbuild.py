"""Build a system's shared library: its generated C and the solver's C loop.

The loop (``solver/c/lm.c``) is the same for every system, and compiling it is most of
a small system's build (1.1-1.8 s of RR's 1.9 s on the development machine, against
0.1-0.2 s for RR's own code), so it is compiled once per compiler command into the
cache (``CACHE/engine/lm-HASH.o``, ``-DTS_ENGINE``) and each system's library links
that object with a small binding (``lm.c -DTS_BIND_ONLY -DTS_NAME=NAME``).  The
command a user would type to build the same library from a manifest's files is
:func:`compiler_command` (one step, ``lm.c`` compiled with the system's name); it is
what the manifest records and what the content hash reads.  Whenever the cached
object cannot be made or linked (no writable cache, a damaged object) the build runs
that one-step command instead: the result is the same library, only slower to make.
"""

from __future__ import annotations

import os
import shlex
from pathlib import Path

from .files import cache_root, sha256, temporary_file

# the solver's C loop, built into every generated library beside the residual and
# Jacobian it calls (read here as data: nothing of the solver is imported)
LM_SOURCE = Path(__file__).resolve().parent / "solver" / "c" / "lm.c"


class BuildError(RuntimeError):
    """The C compiler failed or is missing; the message has its command and output."""


def _which(program: str):
    """The first executable ``program`` on PATH, as shutil's ``which`` finds it (a warm
    solve asks for the compiler command, to find its cache entry, and imports no shutil)."""
    for folder in os.get_exec_path():
        path = os.path.join(folder, program)
        if os.path.isfile(path) and os.access(path, os.X_OK):
            return path
    return None


def _cc_words(cc: str = None) -> list:
    cc = cc or os.environ.get("CC") or _which("cc") or _which("gcc") or "cc"
    try:
        words = shlex.split(cc)          # CC="gcc -O0", as make reads it
    except ValueError as err:
        raise BuildError(f"CC={cc!r} cannot be split into words: {err}") from None
    if not words:
        raise BuildError("CC is empty")
    return words


def _library_line(name: str, cflags, cc, extra=()) -> list:
    return [*_cc_words(cc), *cflags, "-fPIC", "-shared", f"-DTS_NAME={name}", *extra[:1],
            f"{name}.c", "lm.c", *extra[1:], "-o", f"{name}.so", "-lm"]


def compiler_command(name: str, cflags=("-O1",), cc: str = None) -> list:
    """The build line, run inside the output directory: the generated code and the
    Levenberg-Marquardt loop of ``c/lm.c`` (symbol ``NAME_lm``) in one library."""
    return _library_line(name, cflags, cc)


def _run(command: list, cwd):
    import subprocess       # only where something is built
    try:
        return subprocess.run(command, cwd=cwd, capture_output=True, text=True)
    except FileNotFoundError:
        raise BuildError(f"no C compiler: {command[0]!r} was not found (set CC)") from None


def engine_object(cflags=("-O1",), cc: str = None, fresh: bool = False):
    """The loop compiled once for this compiler command (``-DTS_ENGINE``), from the cache;
    None where it cannot be made (the caller then builds in one step)."""
    words = [*_cc_words(cc), *cflags, "-fPIC", "-c", "-DTS_ENGINE"]
    key = sha256(repr(words).encode() + b"\0" + LM_SOURCE.read_bytes()).hexdigest()
    target = cache_root() / "engine" / f"lm-{key[:20]}.o"
    if target.is_file() and not fresh:      # (a FIFO there would block the linker)
        return target
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = temporary_file(target.parent, ".lm-", ".o")
        os.close(fd)
    except OSError:
        return None
    try:
        run = _run([*words, str(LM_SOURCE), "-o", tmp], target.parent)
        if run.returncode != 0:
            return None
        os.replace(tmp, target)          # whole or not at all, whoever builds it first
        return target
    except OSError:
        return None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def build(work: Path, name: str, cflags=("-O1",), cc: str = None) -> None:
    """``NAME.so`` in ``work`` from ``NAME.c`` and ``lm.c`` there; raises BuildError."""
    command = compiler_command(name, cflags, cc)
    for fresh in (False, True):
        engine = engine_object(cflags, cc, fresh=fresh)
        if engine is None:
            break
        linked = _library_line(name, cflags, cc, ("-DTS_BIND_ONLY", str(engine)))
        if _run(linked, work).returncode == 0:
            return
    run = _run(command, work)
    if run.returncode != 0:
        raise BuildError(f"the C compiler failed ({' '.join(command)}):\n{run.stderr[-2000:]}")
