"""Reading and writing the project's JSON files without surprises.

Reading (:func:`read_json`) takes regular files only (a FIFO or ``/dev/zero``
would block or fill the memory), at most :data:`MAX_INPUT_BYTES`, UTF-8, and
refuses what JSON parsers disagree on or what would exhaust the parser: duplicate
keys, integers of more than :data:`MAX_INT_DIGITS` digits, nesting deeper than
:data:`MAX_DEPTH`.  ``NaN``, ``Infinity`` and numbers beyond a double (read as
infinite) are left to the readers of each field, which say where they stand.

Writing (:func:`write_json`) is whole or nothing: the text is made first, written
to a temporary file beside the target, synced and renamed onto it, with SIGINT
and SIGTERM held meanwhile.  A symbolic link is written through (the link stays,
its target is replaced); a target that is not a regular file (a directory, a
device, a FIFO) is refused rather than replaced.  :func:`check_writable` finds
out before a long run whether its output can be written at all.

Every fault is a :class:`FileError` that names the file as the user gave it.
"""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path

from . import interrupt

MAX_INPUT_BYTES = 16 * 2 ** 20
MAX_INT_DIGITS = 30
MAX_DEPTH = 64


class FileError(ValueError):
    """A file that cannot be read or written as asked, and why."""


class TreesynthWarning(UserWarning):
    """Something the user should hear of that does not stop the work: a fallback to a
    slower path, a worker process that died.  The CLI prints each as one line."""


def warn(text: str, stacklevel: int = 3) -> None:
    """Say ``text`` as a :class:`TreesynthWarning` (the CLI: ``treesynth CMD: warning: ...``),
    pointing ``stacklevel`` frames up (default: the caller of the function that warns)."""
    import warnings
    warnings.warn(TreesynthWarning(text), stacklevel=stacklevel)


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def _no_duplicates(pairs):
    out = {}
    for k, v in pairs:
        if k in out:
            raise FileError(f"duplicate key {json.dumps(k)}")
        out[k] = v
    return out


def _parse_int(text: str):
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise FileError(f"an integer of {len(text.lstrip('-'))} digits (at most {MAX_INT_DIGITS})")
    return int(text)


def _depth(text: str) -> int:
    """The deepest nesting of [ and { outside strings (before the parser recurses)."""
    depth = deepest = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > MAX_DEPTH:
                    break
        elif ch in "]}":
            depth -= 1
    return deepest


def read_regular(path, what: str = "file", limit: int = None) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes, or a :class:`FileError`.

    Opened without blocking and judged by what was opened (``fstat``), not by a name
    looked up before: a FIFO, a device or a socket put where a file was expected -- by
    the user, or in the cache -- is refused at once instead of blocking the run (a FIFO
    opened for reading waits for a writer) or filling the memory (``/dev/zero``)."""
    p = Path(path)
    limit = MAX_INPUT_BYTES if limit is None else limit
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise FileError(f"{p}: no such {what}") from None
    except OSError as err:
        raise FileError(f"{p}: cannot read the {what}: {err.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise FileError(f"{p}: the {what} is {_kind(st.st_mode)}, not a regular file")
        if st.st_size > limit:
            raise FileError(f"{p}: the {what} has {st.st_size} bytes, more than the "
                            f"{limit // 2 ** 20} MiB read")
        with os.fdopen(fd, "rb") as f:
            fd = None
            raw = f.read(limit + 1)
    except OSError as err:
        raise FileError(f"{p}: cannot read the {what}: {err.strerror}") from None
    finally:
        if fd is not None:
            os.close(fd)
    if len(raw) > limit:
        raise FileError(f"{p}: the {what} has more than {limit // 2 ** 20} MiB")
    return raw


def read_json(path, what: str = "file") -> dict:
    """A JSON object from a regular file, with every fault a :class:`FileError`."""
    if str(path) == "":
        raise FileError(f"the {what} name is empty")
    p = Path(path)
    raw = read_regular(p, what)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise FileError(f"{p}: the {what} is not UTF-8 text (byte 0x{raw[err.start]:02x} at "
                        f"offset {err.start})") from None
    if _depth(text) > MAX_DEPTH:
        raise FileError(f"{p}: the {what} nests lists and objects more than {MAX_DEPTH} deep")
    try:
        data = json.loads(text, object_pairs_hook=_no_duplicates, parse_int=_parse_int)
    except json.JSONDecodeError as err:
        raise FileError(f"{p}: not valid JSON: line {err.lineno} column {err.colno}: "
                        f"{err.msg}") from None
    except FileError as err:
        raise FileError(f"{p}: {err}") from None
    except (RecursionError, ValueError) as err:
        raise FileError(f"{p}: not usable JSON: {err}") from None
    if not isinstance(data, dict):
        raise FileError(f"{p}: a {what} is a JSON object, not {type(data).__name__}")
    return data


def output_target(path) -> Path:
    """The file that writing ``path`` replaces: links followed; refused (FileError) when
    it names a directory or anything but a regular file, or its folder is a file."""
    text = str(path)
    if text == "":
        raise FileError("the output file name is empty")
    if text.endswith(os.sep) or os.path.isdir(text):
        raise FileError(f"{text}: names a directory; give a file name")
    target = Path(os.path.realpath(text))
    try:
        st = os.stat(target)
    except (FileNotFoundError, NotADirectoryError):
        st = None
    except OSError as err:
        raise FileError(f"{text}: cannot write here: {err.strerror}") from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise FileError(f"{text}: is {_kind(st.st_mode)}; only a regular file is replaced")
    for parent in target.parents:
        if parent.exists():
            if not parent.is_dir():
                raise FileError(f"{text}: {parent} is not a directory")
            break
    return target


def sha256(data: bytes = b""):
    """A SHA-256 hash object, as ``hashlib.sha256`` gives, from CPython's own
    implementation where it has one: ``import hashlib`` loads OpenSSL's libcrypto, 3 ms of
    a warm ``treesynth solve``, which hashes only its sources and the cached library."""
    if not _SHA256:
        try:
            from _sha2 import sha256 as impl            # CPython 3.12 and later
        except ImportError:
            try:
                from _sha256 import sha256 as impl      # CPython 3.11
            except ImportError:
                from hashlib import sha256 as impl
        _SHA256.append(impl)
    return _SHA256[0](data)


_SHA256 = []


def temporary_file(directory, prefix: str, suffix: str = "") -> tuple:
    """(descriptor, path) of a new private file in ``directory``, as tempfile's
    ``mkstemp`` makes one -- created here and now (``O_EXCL``), so never a file someone
    else made -- without importing tempfile (1 ms, and 4 more for the shutil, bz2 and
    lzma it brings where nothing else did: a solve through the Python API)."""
    flags = os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        name = os.path.join(directory, f"{prefix}{os.getpid()}-{os.urandom(6).hex()}{suffix}")
        try:
            return os.open(name, flags, 0o600), name
        except FileExistsError:
            continue
    raise FileExistsError(f"{directory}: no new temporary file name after 100 tries")


def check_writable(path) -> Path:
    """Fail now, not after a long run, if ``path`` cannot be written: make its folder and
    a temporary file in it.  Returns the target (see :func:`output_target`)."""
    target = output_target(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = temporary_file(target.parent, f".{target.name}.")
        os.close(fd)
        os.unlink(tmp)
    except OSError as err:
        raise FileError(f"{path}: cannot write here: {err.strerror}") from None
    if target.exists() and not os.access(target, os.W_OK) and os.geteuid() != 0:
        raise FileError(f"{path}: the file is read-only")
    return target


def _finite(obj):
    """JSON has no NaN or Infinity: they are written as null."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def write_bytes(path, data: bytes, durable: bool = True) -> None:
    """Write a file whole or not at all (see the module's docstring).  ``durable``:
    flushed to the disk before it is renamed into place; a cache file that is only
    worth a recomputation when lost (the remembered topologies) skips that."""
    target = output_target(path)
    tmp = None
    try:
        with interrupt.deferred():
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = temporary_file(target.parent, f".{target.name}.")
            try:
                mode = stat.S_IMODE(os.stat(target).st_mode)
            except FileNotFoundError:
                umask = os.umask(0)
                os.umask(umask)
                mode = 0o666 & ~umask      # mkstemp makes it private; a result file is not
            os.chmod(tmp, mode)
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                if durable:
                    os.fsync(f.fileno())
            os.replace(tmp, target)
            tmp = None
    except OSError as err:
        raise FileError(f"{path}: cannot write: {err.strerror or err}") from None
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)


def write_json(path, data) -> None:
    """Write a JSON file whole or not at all (see the module's docstring)."""
    write_bytes(path, (json.dumps(_finite(data), indent=2, allow_nan=False) + "\n").encode())


def cache_root() -> Path:
    """Where compiled systems and the parser tables are kept: ``$TREESYNTH_CACHE`` or
    ``~/.cache/treesynth_cas``."""
    return Path(os.environ.get("TREESYNTH_CACHE") or Path.home() / ".cache" / "treesynth_cas")
