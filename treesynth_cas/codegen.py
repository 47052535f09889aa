"""Generate -> build -> load: C for the design equations, with a manifest.

``generate(system, DIR)`` writes

    DIR/NAME.c, DIR/NAME.h     residual, Jacobian and fk (CasADi code generation)
    DIR/NAME.so                built with the system C compiler (-O1 by default)
    DIR/NAME.casadi            the serialized CasADi Functions
    DIR/manifest.json          topology, m, counts, compiler command, content hash,
                               functions with their symbols and sizes, and one name
                               per scalar of x, task and r

NAME (``treesynth_RRoRRcRcRx_m3``) is a C identifier one-to-one with the
topology and m, and every exported C symbol starts with it, so two systems link
into one program.  When the content hash of what would be generated matches the
manifest, nothing is regenerated or rebuilt.  Files are written under temporary
names and renamed into place, the manifest last: a directory with a manifest is
complete.  ``load(DIR)`` gives back a :class:`DesignSystem` whose Functions are
the compiled ones (``casadi.external``), or the serialized ones.

For a machine that shares no file system with this one (a Dask worker),
``portable(system)`` packs what it needs -- the generated C, ``lm.c``, the
serialized Functions and the manifest, not the shared library -- and
``from_portable(payload)`` builds it there once into that machine's own cache
(``REMOTE-NAME-HASH``), or falls back to the serialized Functions as an SX graph
when it has no C compiler, and says so.
"""

from __future__ import annotations

import json
import os
import time
import zlib
from pathlib import Path

from . import __version__
from .cbuild import LM_SOURCE, BuildError, build, compiler_command  # noqa: F401 (API)
from .files import FileError, cache_root, read_regular, sha256, write_json
from .records import record

MANIFEST_FORMAT = "treesynth-manifest/1"
# -O1, by measurement: GCC 12 at -O2 makes the generated straight-line code of the
# Table 5 Jacobian 4x slower (51 us a call against 12 us, and compiles no faster);
# c/lm.c asks for -O3 itself (a pragma: 1.12x faster than at -O1, docs/speed.md)
DEFAULT_CFLAGS = ("-O1",)


_CASADI_VERSION = []


def casadi_version() -> str:
    """CasADi's version, from its installed metadata (the ``casadi-X.Y.Z.dist-info``
    folder beside the package) without importing it -- a warm solve runs on the compiled
    library and ctypes alone, and ``import casadi`` was 30 ms of it -- else from the
    module.  Every hash and manifest takes it from here, so the two never mix."""
    if not _CASADI_VERSION:
        import importlib.util
        found = []
        spec = importlib.util.find_spec("casadi")
        if spec is not None and spec.origin:
            site = Path(spec.origin).resolve().parent.parent
            try:
                found = [p.name[len("casadi-"):-len(".dist-info")] for p in site.iterdir()
                         if p.name.startswith("casadi-") and p.name.endswith(".dist-info")]
            except OSError:
                found = []
        if len(found) == 1:
            _CASADI_VERSION.append(found[0])
        else:
            import casadi
            _CASADI_VERSION.append(casadi.__version__)
    return _CASADI_VERSION[0]


def cache_dir(system) -> Path:
    """Where :func:`treesynth_cas.solve.solve` keeps the compiled code of a system:
    ``$TREESYNTH_CACHE`` or ``~/.cache/treesynth_cas``, one folder per system and
    version of the code (:func:`entry_name`)."""
    return cache_root() / entry_name(system.name)


def entry_name(name: str) -> str:
    """A cache entry's folder: the system's C name and the first digits of
    :func:`code_hash`, so that two versions of the package on one machine (two virtual
    environments, an upgrade and a downgrade) keep their entries side by side instead of
    rebuilding each other's on every run."""
    return f"{name}-{code_hash()[:12]}"


def _functions_info(system) -> dict:
    out = {}
    for key in ("residual", "jacobian", "fk"):
        f = getattr(system, key)
        out[key] = {
            "symbol": f.name(),
            "inputs": [{"name": f.name_in(i), "rows": f.size1_in(i), "cols": f.size2_in(i)}
                       for i in range(f.n_in())],
            "outputs": [{"name": f.name_out(i), "rows": f.size1_out(i), "cols": f.size2_out(i),
                         "nnz": f.nnz_out(i)} for i in range(f.n_out())],
            "sizes": {"sz_arg": int(f.sz_arg()), "sz_res": int(f.sz_res()),
                      "sz_iw": int(f.sz_iw()), "sz_w": int(f.sz_w())},
        }
    return out


def content_hash(system, command: list) -> str:
    """What determines the generated files: versions, topology, m, compiler command."""
    key = {"treesynth": __version__, "casadi": casadi_version(), "name": system.name,
           "topology": str(system.topology), "m": system.m, "command": command,
           "lm.c": sha256(LM_SOURCE.read_bytes()).hexdigest(),
           "graph": sha256(system.residual.serialize().encode()).hexdigest()}
    return sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


# what the generated files are made from: a cached system whose manifest records the
# same hash of these sources is loaded without building its CasADi graph again
_SOURCES = ("equations/__init__.py", "equations/layout.py", "equations/kernels.py",
            "equations/system.py", "equations/mixed.py", "equations/rates.py", "normalize.py", "dualquat.py", "joints.py", "algebra.py",
            "topology.py", "parse.py", "codegen.py", "solver/c/lm.c",
            "constraints/__init__.py", "constraints/spec.py", "constraints/plan.py",
            "constraints/rows.py", "constraints/place.py")


_CODE_HASH = []


def code_hash() -> str:
    """What every generated system depends on besides itself: this package's and
    CasADi's versions, the manifest's format and the package sources the equations are
    built from (read once a process)."""
    if not _CODE_HASH:
        here = Path(__file__).resolve().parent
        h = sha256(json.dumps({"treesynth": __version__, "casadi": casadi_version(),
                               "manifest": MANIFEST_FORMAT}, sort_keys=True).encode())
        for rel in _SOURCES:
            h.update(rel.encode() + b"\0" + (here / rel).read_bytes())
        _CODE_HASH.append(h.hexdigest())
    return _CODE_HASH[0]


def source_hash(name: str, topology: str, m: int, command: list) -> str:
    """A key for a cache entry that needs no graph: :func:`code_hash`, topology, m and
    the compiler command."""
    return sha256(json.dumps({"code": code_hash(), "name": name, "topology": topology,
                              "m": m, "command": command}, sort_keys=True).encode()).hexdigest()


def cached(topology, m: int, prefer: str = "so", plan=None, velocities=(), accelerations=()):
    """The compiled system of ``topology`` at ``m`` positions from the cache, if an
    entry built from these very sources is there and undamaged; else None.  Loading
    it builds no CasADi graph and derives no counts (0.3 s and 1 s of the Table 5
    run before, docs/speed.md).  ``m`` None: the topology's own m, as an entry's manifest
    records it (the counts that gave it are not derived again).  ``velocities`` and
    ``accelerations``: a mixed task's positions with them (its own entry, issue 32)."""
    from .equations import c_name
    from .equations.mixed import mixed_name
    from .topology import format_topology
    from .topology import parse as parse_topology
    t = parse_topology(topology) if isinstance(topology, str) else topology
    if m is None:
        m = _own_m(t, plan)
        if m is None:
            return None
    name = c_name(t, m, plan)
    if velocities:
        name = mixed_name(name, velocities, accelerations)
    d = cache_root() / entry_name(name)
    man = _read_manifest(d / "manifest.json")
    try:
        command = compiler_command(name)
    except BuildError:
        return None
    if not man or man.get("source_hash") != source_hash(name, format_topology(t), m, command):
        return None
    try:
        return load(d, prefer)
    except (OSError, ValueError):
        return None


def _own_m(t, plan=None):
    """The m of a cache entry of ``t`` built at the m its counts give, or None."""
    import re
    from .equations import c_name
    head, tail = c_name(t, 0, plan).split("_m0", 1)
    pattern = re.compile(re.escape(head + "_m") + r"(\d+)"
                         + re.escape(tail + entry_name("")))
    try:
        entries = sorted(cache_root().iterdir())
    except OSError:
        return None
    for d in entries:
        hit = pattern.fullmatch(d.name)
        if hit:
            man = _read_manifest(d / "manifest.json")
            if str((man.get("counts") or {}).get("m")) == hit.group(1):
                return int(hit.group(1))
    return None


def _sha256(path: Path) -> str:
    h = sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def damaged(directory, manifest: dict, keys=None) -> str | None:
    """Why a generated directory cannot be used as its manifest describes it (a file
    missing, or its content not the one the manifest recorded), or None; ``keys``: only
    those files (``"so"``, ``"c"``, ...), checked where they are read.  A truncated
    shared library would crash the process that loads it (SIGBUS), so it is checked
    before every load; the serialized Functions (0.7 MB of Table 5's 1 MB) and the C
    sources are checked when a load or :func:`portable` reads them."""
    d = Path(directory)
    if manifest.get("manifest_sha256") != manifest_digest(manifest):
        return ("the manifest is not the one that was written (its own content hash "
                "differs: edited or damaged)")
    files, sums = manifest.get("files"), manifest.get("sha256")
    if not isinstance(files, dict) or not isinstance(sums, dict):
        return "the manifest lists no files with their content hashes"
    for key, name in files.items():
        if not isinstance(name, str) or os.sep in name or name.startswith("."):
            return f"the manifest names an odd file {name!r}"
    for key in files if keys is None else keys:
        name = files.get(key)
        if name is None:
            return f"the manifest lists no {key} file"
        path = d / name
        if not path.is_file():
            return f"{name} is missing"
        if sums.get(key) != _sha256(path):
            return f"{name} is not the file that was built (its content hash differs)"
    return None


def _read_manifest(mpath: Path) -> dict:
    """A manifest as written, or {} for anything else (missing, not a regular file --
    a FIFO there must not block the run --, not JSON)."""
    try:
        man = json.loads(read_regular(mpath, "manifest"))
    except (FileError, UnicodeDecodeError, ValueError):
        return {}
    return man if isinstance(man, dict) else {}


def manifest_digest(manifest: dict) -> str:
    """The SHA-256 of a manifest's content as JSON, its own ``manifest_sha256`` aside: a
    manifest is part of what a cache entry must verify (a Jacobian's ``rows`` edited to
    4 had been trusted, and the solve found nothing)."""
    body = {k: v for k, v in manifest.items() if k != "manifest_sha256"}
    return sha256(json.dumps(body, sort_keys=True, allow_nan=False).encode()).hexdigest()


def _write_manifest(path: Path, manifest: dict) -> dict:
    """Write a manifest with its own digest (of its JSON form, as it will be read back)."""
    body = json.loads(json.dumps({k: v for k, v in manifest.items()
                                  if k != "manifest_sha256"}, allow_nan=False))
    body["manifest_sha256"] = manifest_digest(body)
    write_json(path, body)
    return body


@record
class Build:
    directory: Path
    manifest: dict
    skipped: bool


def generate(system, directory, cflags=DEFAULT_CFLAGS, cc: str = None, force: bool = False) -> Build:
    """Write C, header, shared library, serialized Functions and manifest for ``system``."""
    import shutil
    import tempfile

    import casadi as ca
    d = Path(directory)
    name = system.name
    command = compiler_command(name, tuple(cflags), cc)
    digest = content_hash(system, command)
    sources = source_hash(name, str(system.topology), system.m, command)
    mpath = d / "manifest.json"
    if not force and mpath.exists():
        old = _read_manifest(mpath)
        if old.get("hash") == digest and old.get("source_hash") == sources and \
                damaged(d, old) is None:
            return Build(d, old, True)

    d.mkdir(parents=True, exist_ok=True)
    # (the name must not appear in the path: CasADi reads NAME.c in it as an old-style call)
    work = Path(tempfile.mkdtemp(prefix=".build-", dir=d))
    try:
        t0 = time.perf_counter()
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": True})
        for f in (system.residual, system.jacobian, system.fk):
            cg.add(f)
        cg.generate(str(work) + os.sep)
        t_gen = time.perf_counter() - t0
        shutil.copyfile(LM_SOURCE, work / "lm.c")
        fs = ca.FileSerializer(str(work / f"{name}.casadi"))
        fs.pack([system.residual, system.jacobian, system.fk])
        del fs
        t0 = time.perf_counter()
        build(work, name, tuple(cflags), cc)
        t_cc = time.perf_counter() - t0
        files = {"c": f"{name}.c", "h": f"{name}.h", "so": f"{name}.so", "casadi": f"{name}.casadi",
                 "lm": "lm.c"}
        for f in files.values():
            os.replace(work / f, d / f)
    finally:
        shutil.rmtree(work, ignore_errors=True)

    manifest = {
        "format": MANIFEST_FORMAT,
        "name": name,
        "topology": str(system.topology),
        "m": system.m,
        "counts": system.counts.to_dict() if system.counts is not None else None,
        "compiler": {"command": command, "cflags": list(cflags)},
        "hash": digest,
        "source_hash": sources,
        "versions": {"treesynth_cas": __version__, "casadi": casadi_version()},
        "files": files,
        "sha256": {key: _sha256(d / f) for key, f in files.items()},
        "c_bytes": (d / files["c"]).stat().st_size,
        "seconds": {"generate": round(t_gen, 3), "compile": round(t_cc, 3)},
        "functions": {**_functions_info(system), "lm": {
            "symbol": f"{name}_lm",
            "signature": "int NAME_lm(const double *task, double *x, long long max_iter, "
                         "double tol, double gtol, const double *weights_or_NULL, double info[4], "
                         "double *state_or_NULL)"},
            "lm_part": {
            "symbol": f"{name}_lm_part",
            "signature": "int NAME_lm_part(const double *task, double *x, const double *free, "
                         "long long max_iter, double tol, double gtol, const double "
                         "*weights_or_NULL, double info[4], double *state_or_NULL)"}},
        **_layout_fields(system),
    }
    manifest = _write_manifest(mpath, manifest)
    return Build(d, manifest, False)


def _layout_fields(system) -> dict:
    """What a manifest records of a system's layout: enough to build it again without
    sympy (:func:`_manifest_layout`), and a name per scalar of x, task and r."""
    L = system.layout
    return {"x_names": L.x_names, "task_names": L.task_names, "r_names": L.r_names,
            "rows_per_position": L.rows_per_position, "normalization": L.normalization,
            "constraints": L.constraints, "projections": L.projections,
            "undetermined": L.undetermined,
            # a mixed task's (issue 32): where its velocities and accelerations are
            "velocity_positions": L.velocity_positions,
            "acceleration_positions": L.acceleration_positions}


def load(directory, prefer: str = "so"):
    """A :class:`~treesynth_cas.equations.DesignSystem` from a generated directory:
    its Functions are the compiled C (``prefer="so"``) or the serialized ones; a
    :class:`~treesynth_cas.equations.mixed.MixedSystem` where the manifest has a mixed
    task's velocities."""

    d = Path(directory)
    mpath = d / "manifest.json"
    if not mpath.exists():
        raise FileNotFoundError(f"{d}: no manifest.json; run `treesynth compile` first")
    man = _read_manifest(mpath)
    if man.get("format") != MANIFEST_FORMAT:
        raise ValueError(f"{mpath}: not a treesynth manifest")
    why = damaged(d, man, ("so",) if prefer == "so" else ("casadi",))
    if why:
        raise ValueError(f"{d}: damaged: {why}; regenerate it with `treesynth compile --force`")
    try:
        t, layout = _manifest_layout(man)
        names = (man["x_names"], man["task_names"], man["r_names"])
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"{mpath}: not a usable manifest ({err})") from None
    if (layout.x_names, layout.task_names, layout.r_names) != names:
        raise ValueError(f"{mpath}: its layout does not match this version of treesynth_cas; "
                         "regenerate it with `treesynth compile`")
    so = str((d / man["files"]["so"]).resolve())
    cls = _system_class(layout)
    try:
        if prefer == "so":
            import ctypes
            ctypes.CDLL(so)     # it loads here (the solvers call it through ctypes)
            symbols = [man["functions"][k]["symbol"] for k in ("residual", "jacobian", "fk")]
            J = man["functions"]["jacobian"]["outputs"][1]
            shape = (int(J["rows"]), int(J["cols"]))

            def functions():
                import casadi as ca
                try:
                    return [ca.external(sym, so) for sym in symbols]
                except RuntimeError as err:
                    raise ValueError(f"{d}: cannot load the compiled functions "
                                     f"({str(err)[:300]})") from None
            system = cls(t, man["m"], layout, counts=None, name=man["name"],
                         functions=functions, shape=shape)
        else:
            import casadi as ca
            fns = ca.FileDeserializer(str(d / man["files"]["casadi"])).unpack()
            system = cls(t, man["m"], layout, *fns, counts=None, name=man["name"])
    except (RuntimeError, KeyError, TypeError, IndexError, OSError) as err:
        raise ValueError(f"{d}: cannot load the compiled functions ({str(err)[:300]})") from None
    system.manifest = man
    system.library = str((d / man["files"]["so"]).resolve())
    return system


# -- a compiled system for another machine --------------------------------------------

PORTABLE_FORMAT = "treesynth-portable/1"
_PORTABLE_FILES = ("c", "h", "lm", "casadi")


def portable(system) -> dict:
    """What a machine with no access to this one's files needs to evaluate a system
    loaded from a generated directory: its sources, serialized Functions and manifest
    (compressed: 1.1 MB for the Table 5 system, 5 MB for the hand, before)."""
    man = getattr(system, "manifest", None)
    if not man or not getattr(system, "library", None):
        return _portable_graph(system)
    d = Path(system.library).parent
    why = damaged(d, man, _PORTABLE_FILES)
    if why:
        raise ValueError(f"{d}: damaged: {why}; regenerate it with `treesynth compile --force`")
    return {"format": PORTABLE_FORMAT, "manifest": man, "key": man["hash"],
            "files": {k: zlib.compress((d / man["files"][k]).read_bytes(), 1)
                      for k in _PORTABLE_FILES}}


def _portable_graph(system) -> dict:
    """A system with no compiled library (no C compiler, or a cache that could not be
    written, where it was made) travels as its serialized CasADi Functions alone; the
    other machine evaluates them on the SX virtual machine, and says so."""
    import shutil
    import tempfile

    import casadi as ca
    if not all(hasattr(getattr(system, k), "serialize") for k in ("residual", "jacobian", "fk")):
        raise ValueError("this system has no CasADi Functions to send")
    work = tempfile.mkdtemp(prefix="treesynth-portable-")
    try:
        path = os.path.join(work, "system.casadi")
        fs = ca.FileSerializer(path)
        fs.pack([system.residual, system.jacobian, system.fk])
        del fs
        with open(path, "rb") as f:
            data = f.read()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    man = {"format": MANIFEST_FORMAT, "name": system.name, "topology": str(system.topology),
           "m": system.m, **_layout_fields(system)}
    return {"format": PORTABLE_FORMAT, "manifest": man, "key": sha256(data).hexdigest(),
            "files": {"casadi": zlib.compress(data, 1)}}


def from_portable(payload: dict, root=None):
    """(system, note) on this machine from :func:`portable`'s payload: built into
    ``root`` (default the cache) on first use, loaded from there after; ``note`` is
    None, or says that there is no working C compiler here and the system runs on
    CasADi's SX virtual machine instead."""
    import shutil
    import tempfile
    if not isinstance(payload, dict) or payload.get("format") != PORTABLE_FORMAT:
        raise ValueError("not a treesynth portable system")
    man = payload["manifest"]
    name = man["name"]
    if "c" not in payload["files"]:             # :func:`_portable_graph`
        work = Path(tempfile.mkdtemp(prefix="treesynth-portable-"))
        try:
            (work / "system.casadi").write_bytes(zlib.decompress(payload["files"]["casadi"]))
            return _serialized(work / "system.casadi", man), (
                "the design equations came without compiled C (none could be built or kept "
                "where the run started): evaluated on CasADi's SX virtual machine, about 19x "
                "slower on the Table 5 system (benchmarks/results/equations.json)")
        finally:
            shutil.rmtree(work, ignore_errors=True)
    root = Path(root) if root is not None else cache_root()
    same = root / entry_name(name)      # a worker on the machine that made it: its entry
    if _read_manifest(same / "manifest.json").get("hash") == payload["key"]:
        try:
            return load(same), None
        except (OSError, ValueError):
            pass
    d = root / f"REMOTE-{name}-{payload['key'][:16]}"
    if (d / "manifest.json").exists():
        try:
            return load(d), None
        except (OSError, ValueError):
            pass                # damaged: built again below, under a new name
    root.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=".remote-", dir=root))
    try:
        files = dict(man["files"])
        for k in _PORTABLE_FILES:
            (work / files[k]).write_bytes(zlib.decompress(payload["files"][k]))
        try:
            command = compiler_command(name, tuple(man["compiler"]["cflags"]))
            build(work, name, tuple(man["compiler"]["cflags"]))
        except (BuildError, FileNotFoundError, OSError) as err:
            return _serialized(work / files["casadi"], man), (
                f"no working C compiler on {_host()} ({str(err).splitlines()[0][:200]}): "
                "it evaluates the design equations on CasADi's SX virtual machine, about "
                "19x slower on the Table 5 system (benchmarks/results/equations.json)")
        local = dict(man, compiler={"command": command, "cflags": man["compiler"]["cflags"]},
                     sha256={k: _sha256(work / f) for k, f in files.items()})
        _write_manifest(work / "manifest.json", local)
        try:
            os.rename(work, d)
        except OSError:         # another process of this machine got there first
            try:
                return load(d), None
            except (OSError, ValueError):   # or what is there is damaged: replaced
                shutil.rmtree(d, ignore_errors=True)
                os.rename(work, d)
        return load(d), None
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _manifest_layout(man: dict):
    """(topology, layout) a manifest describes, built without sympy (its rows per
    position and normalization are recorded)."""
    from .equations import _layout
    from .topology import parse as parse_topology
    t = parse_topology(man["topology"])
    rows = man.get("rows_per_position")
    plan = None
    if man.get("constraints"):
        from .constraints import load_list, resolve
        plan = resolve(load_list(man["constraints"], "manifest"), t)
    projections = man.get("projections") or None
    if plan and projections is None:
        projections = [None] * len(t.end_effectors)
    layout = _layout(t, man["m"], rows if isinstance(rows, list) else None,
                     man.get("normalization") or [], plan=plan, projections=projections)
    layout.undetermined = man.get("undetermined") or []
    if man.get("velocity_positions"):
        from .equations.mixed import mixed_layout
        layout = mixed_layout(layout, man["velocity_positions"],
                              man.get("acceleration_positions") or [])
    return t, layout


def _system_class(layout):
    """The system class a manifest's layout is of: mixed where it has rate columns."""
    if layout.n_specs:
        from .equations.mixed import MixedSystem
        return MixedSystem
    from .equations import DesignSystem
    return DesignSystem


def _serialized(path: Path, man: dict):
    import casadi as ca
    t, layout = _manifest_layout(man)
    fns = ca.FileDeserializer(str(path)).unpack()
    system = _system_class(layout)(t, man["m"], layout, *fns, counts=None, name=man["name"]).expand()
    system.manifest = man
    return system


def _host() -> str:
    import socket
    return f"{socket.gethostname()} (pid {os.getpid()})"
