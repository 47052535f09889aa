import importlib.util
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from treesynth_cas import compile, load
from treesynth_cas.codegen import generate
from treesynth_cas.task import feasible_task

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("helpers", Path(__file__).with_name("helpers.py"))
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)

needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    s = compile("RR-(RR,R,R)")
    d = tmp_path_factory.mktemp("gen")
    return s, generate(s, d)


@needs_cc
def test_files_and_manifest(built):
    s, b = built
    name = s.name
    for ext in ("c", "h", "so", "casadi"):
        assert (b.directory / f"{name}.{ext}").exists()
    man = json.loads((b.directory / "manifest.json").read_text())
    assert man["topology"] == "RR-(RR,R,R)" and man["m"] == 3
    assert man["counts"]["m"] == "3"
    assert man["functions"]["jacobian"]["symbol"] == f"{name}_jacobian"
    assert man["functions"]["jacobian"]["outputs"][1]["nnz"] == s.jacobian.nnz_out(1)
    assert man["x_names"] == s.layout.x_names and man["task_names"][-1] == "E3.P3[7]"
    assert man["compiler"]["command"][1] == "-O1"
    assert len(man["hash"]) == 64


@needs_cc
def test_second_generate_is_skipped(built):
    s, b = built
    so = b.directory / f"{s.name}.so"
    before = so.stat().st_mtime_ns
    again = generate(s, b.directory)
    assert again.skipped and so.stat().st_mtime_ns == before
    small = compile("RR")                 # other flags build again (a small system: faster)
    first = generate(small, b.directory / "small")
    other = generate(small, b.directory / "small", cflags=["-O2"])
    assert not other.skipped and other.manifest["hash"] != first.manifest["hash"]


@needs_cc
@pytest.mark.parametrize("prefer", ["so", "casadi"])
def test_loaded_functions_agree_with_sx(built, prefer):
    s, b = built
    c = load(b.directory, prefer=prefer)
    x, poses = feasible_task(s, seed=3)
    task = s.task_vector(poses)
    x = x + 0.02
    r1, J1 = s.jacobian(x, task)
    r2, J2 = c.jacobian(x, task)
    assert np.abs(np.asarray(r1) - np.asarray(r2)).max() <= 1e-12
    assert np.abs((J1 - J2).full()).max() <= 1e-12
    assert np.abs(np.asarray(s.fk(x)) - np.asarray(c.fk(x))).max() <= 1e-12
    assert c.layout.x_names == s.layout.x_names


@needs_cc
def test_two_systems_link_into_one_program(built, tmp_path):
    s, b = built
    other = generate(compile("PR-(R,P)", 3), tmp_path / "other")
    srcs = [str(b.directory / f"{s.name}.c"), str(other.directory / f"{other.manifest['name']}.c")]
    run = subprocess.run(["cc", "-shared", "-fPIC", *srcs, "-o", str(tmp_path / "both.so"), "-lm"],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    nm = subprocess.run(["nm", "-D", "--defined-only", str(tmp_path / "both.so")],
                        capture_output=True, text=True)
    if nm.returncode == 0:
        symbols = [line.split()[-1] for line in nm.stdout.splitlines() if line.strip()]
        assert symbols and all(sym.startswith("treesynth_") for sym in symbols if not sym.startswith("_"))


@needs_cc
def test_embedding_example(built, tmp_path, shared_data, table5, table6):
    s, b = built
    exe = tmp_path / "embed"
    build = subprocess.run(["cc", "-O2", f"-I{b.directory}", str(REPO / "examples/embed_c/main.c"),
                            str(b.directory / f"{s.name}.c"), "-o", str(exe), "-lm"],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    run = subprocess.run([str(exe), str(shared_data / "table5_task.json"),
                          str(shared_data / "table6_solution.json")], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    printed = float(run.stdout.split()[2])
    task = s.task_vector(helpers.table5_poses(table5))
    want = s.max_residual(helpers.table6_x(s, table6), task)
    assert printed == pytest.approx(want, rel=1e-6)
    assert "48x48" in run.stdout


def test_load_without_manifest(tmp_path):
    with pytest.raises(FileNotFoundError, match="treesynth compile"):
        load(tmp_path)


# -- a damaged cache is rebuilt, never loaded ---------------------------------------------

def _damage(d: Path, how: str, name: str):
    so, man = d / f"{name}.so", d / "manifest.json"
    if how == "truncated so":
        so.write_bytes(so.read_bytes()[:4096])
    elif how == "garbage so":
        so.write_bytes(b"\x7fELF" + b"\0" * 5000)
    elif how == "so missing":
        so.unlink()
    elif how == "manifest edited":
        m = json.loads(man.read_text())
        m["x_names"] = m["x_names"][::-1]
        man.write_text(json.dumps(m))
    elif how == "manifest lies":        # consistent with itself, not with the library
        m = json.loads(man.read_text())
        m["functions"]["jacobian"]["outputs"][1]["rows"] = 4
        man.write_text(json.dumps(m))
    elif how == "manifest fifo":
        man.unlink()
        os.mkfifo(man)
    elif how == "manifest garbage":
        man.write_text("{not json")
    elif how == "hashes removed":
        m = json.loads(man.read_text())
        del m["sha256"]
        man.write_text(json.dumps(m))


@needs_cc
# "garbage so" and "manifest garbage" are the solver's cache test's (below)
@pytest.mark.parametrize("how", ["truncated so", "so missing", "manifest edited", "manifest lies",
                                 "hashes removed"])
def test_a_damaged_build_is_found_and_rebuilt(how, tmp_path):
    """Every file of a build, the manifest included, is checked against what was
    written before anything is loaded: a manifest edited to lie (the Jacobian's rows)
    is damage like a truncated library."""
    from treesynth_cas.codegen import damaged
    s = compile("RR")
    first = generate(s, tmp_path)
    _damage(tmp_path, how, s.name)
    why = damaged(tmp_path, json.loads((tmp_path / "manifest.json").read_text()))
    assert why and (how not in ("manifest edited", "manifest lies")
                    or "the manifest is not the one that was written" in why)
    with pytest.raises(ValueError, match="damaged"):
        load(tmp_path)             # never handed to the dynamic loader
    again = generate(s, tmp_path)
    assert not again.skipped
    assert damaged(tmp_path, again.manifest) is None
    assert again.manifest["sha256"] == first.manifest["sha256"] or how != "truncated so"
    x = np.zeros(s.layout.n_x)
    t = np.zeros(s.layout.n_task)
    assert np.allclose(load(tmp_path).residual(x, t), s.residual(x, t))


@needs_cc
def test_solve_rebuilds_a_truncated_library(tmp_path):
    """In a process of its own: a truncated library that got loaded would end it (SIGBUS)."""
    import os
    import sys
    env = dict(os.environ, TREESYNTH_CACHE=str(tmp_path / "cache"))
    run = [sys.executable, "-m", "treesynth_cas.cli", "solve", "--starts", "16", "--jobs", "1"]
    assert subprocess.run(run, env=env, capture_output=True, timeout=300).returncode == 0
    (entry,) = [p for p in (tmp_path / "cache").iterdir()      # beside the parser tables
                if p.is_dir() and p.name != "engine"]           # and the C loop's object
    _damage(entry, "truncated so", entry.name.rsplit("-", 1)[0])
    res = subprocess.run(run, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "16 starts" in res.stdout and "warning" not in res.stderr
    from treesynth_cas.codegen import damaged
    assert damaged(entry, json.loads((entry / "manifest.json").read_text())) is None


@needs_cc
@pytest.mark.parametrize("how", ["manifest edited", "manifest lies", "manifest garbage",
                                 "manifest fifo", "garbage so"])
def test_the_solvers_cache_rebuilds_a_damaged_entry(how, tmp_path, monkeypatch):
    import warnings
    from treesynth_cas.codegen import cache_dir, damaged
    from treesynth_cas.solver import prepare
    monkeypatch.setenv("TREESYNTH_CACHE", str(tmp_path))
    s = compile("RR")
    prepare(s)
    _damage(cache_dir(s), how, s.name)
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # no fallback to the slow path
        compiled, _ = prepare(s)
    assert compiled.library and damaged(cache_dir(s), compiled.manifest) is None


def test_no_compiler_falls_back_with_a_warning(tmp_path, capsys, monkeypatch):
    from treesynth_cas.cli import main
    monkeypatch.setenv("TREESYNTH_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    assert main(["solve", "--starts", "8", "--jobs", "1"]) == 0
    err = capsys.readouterr().err
    assert "warning: cannot use compiled C" in err and "no C compiler" in err
    assert "SX virtual machine" in err and len(err.strip().splitlines()) == 1


def test_cc_may_carry_flags(tmp_path, monkeypatch):
    from treesynth_cas.codegen import compiler_command
    monkeypatch.setenv("CC", "gcc -O0")
    assert compiler_command("n")[:3] == ["gcc", "-O0", "-O1"]


@needs_cc
def test_a_cached_system_loads_without_its_graph(tmp_path, monkeypatch):
    """What `solve` does with a warm cache: the entry built from these sources is
    loaded as it is; one built from other sources, or damaged, is not used."""
    from treesynth_cas import codegen
    from treesynth_cas.solver import prepare
    monkeypatch.setenv("TREESYNTH_CACHE", str(tmp_path))
    assert codegen.cached("RR-(R,R)", 3) is None                  # nothing built yet
    s = compile("RR-(R,R)")
    built, _ = prepare(s)
    got = codegen.cached("RR-(R,R)", s.m)
    assert got is not None and got.library == built.library and got.counts is None
    assert got.layout.r_names == s.layout.r_names and got.manifest["rows_per_position"] == [6, 6]
    x, poses = feasible_task(s, seed=2)
    task = s.task_vector(poses)
    np.testing.assert_allclose(np.asarray(got.residual(x, task)), np.asarray(s.residual(x, task)),
                               atol=1e-14)
    monkeypatch.setattr(codegen, "source_hash", lambda *a: "other sources")
    assert codegen.cached("RR-(R,R)", s.m) is None
    monkeypatch.undo()
    monkeypatch.setenv("TREESYNTH_CACHE", str(tmp_path))
    _damage(codegen.cache_dir(s), "so missing", s.name)   # (loaded here: never truncate it)
    assert codegen.cached("RR-(R,R)", s.m) is None


def _imported(argv, env, modules) -> list:
    """Which of ``modules`` a ``treesynth`` command run in a fresh process imported."""
    import sys
    probe = (f"import sys\nfrom treesynth_cas import cli\n"
             f"try:\n    cli.main({argv!r})\nexcept SystemExit:\n    pass\n"
             f"print(sorted(m for m in {tuple(modules)!r} if m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1].replace("'", '"'))


def test_solve_with_a_warm_cache_imports_neither_sympy_nor_networkx(tmp_path):
    """Goal 1 of issue 13 as a fact, not a timing: the Table 5 run from the cache
    derives no counts, builds no graph and parses no topology (the text is remembered:
    no Lark), its starts draw without numpy.random (12 ms to import), and it runs on the
    compiled library through ctypes alone: no CasADi (its import is 30 ms or more, the
    floor the process was measured against)."""
    import os
    import sys
    env = dict(os.environ, TREESYNTH_CACHE=str(tmp_path))
    run = [sys.executable, "-m", "treesynth_cas.cli", "solve", "--starts", "4", "--jobs", "1"]
    assert subprocess.run(run, env=env, capture_output=True, timeout=300).returncode == 0
    assert _imported(["solve", "--starts", "4", "--jobs", "1"], env,
                     ("sympy", "networkx", "lark", "treesynth_cas.counts",
                      "treesynth_cas.equations", "concurrent.futures.process",
                      "numpy.random", "casadi", "treesynth_cas.equations.kernels")) == \
        ["treesynth_cas.equations"]


def test_task_at_the_topologys_own_m_loads_the_cached_system(tmp_path):
    """`treesynth task` without --m finds the entry a solve built at the topology's own m
    (its manifest records the counts): no counts derived, no graph built, the same file."""
    import os
    import sys
    env = dict(os.environ, TREESYNTH_CACHE=str(tmp_path / "cache"))
    cold = tmp_path / "cold.json"
    run = [sys.executable, "-m", "treesynth_cas.cli", "task", "RR-(RR,R,R)", "--seed", "4"]
    assert subprocess.run(run + ["-o", str(cold)], env=env, capture_output=True,
                          timeout=300).returncode == 0
    solve = [sys.executable, "-m", "treesynth_cas.cli", "solve", "--starts", "2", "--jobs", "1"]
    assert subprocess.run(solve, env=env, capture_output=True, timeout=300).returncode == 0
    warm = tmp_path / "warm.json"
    assert _imported(["task", "RR-(RR,R,R)", "--seed", "4", "-o", str(warm)], env,
                     ("sympy", "treesynth_cas.counts")) == []
    strip = lambda p: {k: v for k, v in json.loads(p.read_text()).items() if k != "source"}  # noqa: E731
    assert strip(warm) == strip(cold)


def _solve_process(env, *extra, timeout=120):
    import sys
    return subprocess.run([sys.executable, "-m", "treesynth_cas.cli", "solve", "--until-distinct",
                           "1", "--jobs", "1", *extra], env=env, capture_output=True, text=True,
                          timeout=timeout, cwd=Path(env["TREESYNTH_CACHE"]).parent)   # not the checkout


def _entries(cache: Path) -> dict:
    """Each system entry of a cache: its manifest's modification time."""
    return {p.name: (p / "manifest.json").stat().st_mtime_ns for p in cache.iterdir()
            if p.is_dir() and (p / "manifest.json").is_file()}


@needs_cc
def test_two_versions_keep_their_entries_side_by_side(tmp_path):
    """Two versions of the package on one machine (here a copy whose version differs,
    as two virtual environments would be) share one cache: each builds its entry once,
    then each run of either loads its own -- they no longer rebuild each other's."""
    import treesynth_cas
    other = tmp_path / "other"
    shutil.copytree(Path(treesynth_cas.__file__).parent, other / "treesynth_cas",
                    ignore=shutil.ignore_patterns("__pycache__"))
    from treesynth_cas.parse import grammar_path
    grammar = grammar_path()        # in the wheel, or at the top of the source tree
    if not (other / "treesynth_cas" / "grammar" / grammar.name).exists():
        (other / "grammar").mkdir()
        shutil.copy(grammar, other / "grammar" / grammar.name)
    init = other / "treesynth_cas" / "__init__.py"
    init.write_text(init.read_text().replace('__version__ = "', '__version__ = "9.9.9+'))
    cache = tmp_path / "cache"
    envs = [dict(os.environ, TREESYNTH_CACHE=str(cache)),
            dict(os.environ, TREESYNTH_CACHE=str(cache), PYTHONPATH=str(other))]
    for env in envs:
        res = _solve_process(env)
        assert res.returncode == 0, res.stderr
    built = _entries(cache)
    assert len(built) == 2 and len({n.rsplit("-", 1)[0] for n in built}) == 1
    for env in envs + envs:
        res = _solve_process(env)
        assert res.returncode == 0 and "1 distinct solution" in res.stdout, res.stderr
    assert _entries(cache) == built            # nothing rebuilt


@needs_cc
@pytest.mark.parametrize("how", ["manifest lies", "manifest fifo"])
def test_a_solve_over_a_lying_or_blocking_manifest(how, tmp_path):
    """A real process: a manifest that lies is rebuilt (the run finds its solution), one
    that is a FIFO does not block the run (it hung until killed)."""
    env = dict(os.environ, TREESYNTH_CACHE=str(tmp_path / "cache"))
    assert _solve_process(env).returncode == 0
    (entry,) = _entries(tmp_path / "cache")
    _damage(tmp_path / "cache" / entry, how, entry.rsplit("-", 1)[0])
    res = _solve_process(env, timeout=60)
    assert res.returncode == 0 and "1 distinct solution" in res.stdout, res.stderr
    assert "warning" not in res.stderr
    assert (tmp_path / "cache" / entry / "manifest.json").is_file()
