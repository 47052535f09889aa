import importlib.util
import json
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
    assert man["compiler"]["command"][1] == "-O2"
    assert len(man["hash"]) == 64


@needs_cc
def test_second_generate_is_skipped(built):
    s, b = built
    so = b.directory / f"{s.name}.so"
    before = so.stat().st_mtime_ns
    again = generate(s, b.directory)
    assert again.skipped and so.stat().st_mtime_ns == before
    other = generate(s, b.directory, cflags=["-O1"])
    assert not other.skipped and other.manifest["hash"] != b.manifest["hash"]
    generate(s, b.directory)  # back to -O2 for the other tests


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
