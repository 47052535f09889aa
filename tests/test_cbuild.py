"""The C loop compiled once into the cache and linked into every system's library."""
import ctypes
import shutil
import subprocess

import numpy as np
import pytest

from treesynth_cas import compile
from treesynth_cas.cbuild import compiler_command
from treesynth_cas.codegen import generate
from treesynth_cas.solver.native import CompiledLM
from treesynth_cas.task import feasible_task

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TREESYNTH_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _engine(cache):
    (obj,) = (cache / "engine").glob("lm-*.o")
    return obj


def test_the_loop_is_compiled_once_and_stays_inside_each_library(cache, tmp_path):
    """Linked against the cached object, a library takes the same steps, bit for bit,
    as one built by the command the manifest records (the loop compiled with it)."""
    s = compile("RR")
    linked = generate(s, tmp_path / "linked")
    obj = _engine(cache)
    made = obj.stat().st_mtime_ns
    generate(s, tmp_path / "again", force=True)
    assert obj.stat().st_mtime_ns == made and _engine(cache) == obj
    lib = ctypes.CDLL(str(linked.directory / f"{s.name}.so"))
    assert hasattr(lib, f"{s.name}_lm") and not hasattr(lib, "ts_lm_loop")

    one = tmp_path / "one"
    one.mkdir()
    for f in (f"{s.name}.c", f"{s.name}.h", "lm.c"):
        shutil.copyfile(linked.directory / f, one / f)
    assert linked.manifest["compiler"]["command"] == compiler_command(s.name)
    subprocess.run(compiler_command(s.name), cwd=one, check=True, capture_output=True)
    x_true, poses = feasible_task(s, seed=3)
    task = s.task_vector(poses)
    runs = []
    for lib in (one, linked.directory):
        lm = CompiledLM(str(lib / f"{s.name}.so"), s.name)
        rng = np.random.default_rng(0)
        runs.append([lm(task, x_true + 0.5 * rng.standard_normal(len(x_true)), 300, 1e-12)
                     for _ in range(4)])
    for (st, x, info), (st0, x0, info0) in zip(*runs):
        assert st == st0 and np.array_equal(x, x0) and np.array_equal(info, info0)
    assert sum(info[0] for _, _, info in runs[0]) > 8        # steps were taken


def test_a_damaged_or_missing_object_still_gives_a_library(cache, tmp_path):
    s = compile("RR")
    generate(s, tmp_path / "a")
    _engine(cache).write_bytes(b"not an object file")
    b = generate(s, tmp_path / "b", force=True)
    assert hasattr(ctypes.CDLL(str(b.directory / f"{s.name}.so")), f"{s.name}_lm")
    assert _engine(cache).read_bytes()[:4] == b"\x7fELF"          # made again
    shutil.rmtree(cache / "engine")
    (cache / "engine").write_text("a file where the folder should be")
    c = generate(s, tmp_path / "c", force=True)                  # in one step
    assert hasattr(ctypes.CDLL(str(c.directory / f"{s.name}.so")), f"{s.name}_lm")
