import atexit
import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest

# one BLAS thread, as the package sets it when it is imported first (a test module that
# imports numpy before it would otherwise get OpenBLAS's threads, spinning against the
# other xdist worker: 10x slower least squares measured on tests/test_fit.py)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# compiled systems go to a cache private to this test session
os.environ["TREESYNTH_CACHE"] = tempfile.mkdtemp(prefix="treesynth-test-cache-")
atexit.register(shutil.rmtree, os.environ["TREESYNTH_CACHE"], True)

# ../shared beside the checkout (the developers' machines and CI lay it there)
SHARED = Path(__file__).resolve().parents[2] / "shared"


@pytest.fixture(scope="session")
def shared_data():
    d = SHARED / "data"
    if not d.exists():
        pytest.skip("../shared/data is not beside this checkout")
    return d


@pytest.fixture(scope="session")
def table5(shared_data):
    return json.loads((shared_data / "table5_task.json").read_text())


@pytest.fixture(scope="session")
def table6(shared_data):
    return json.loads((shared_data / "table6_solution.json").read_text())


@pytest.fixture(scope="module")
def grasp10():
    """A 10-frame human grasp for RR-(RR,R,R) (``treesynth task --grasp --seed 5``), its
    system and the error fit's design from one start: the fit's conditions start there."""
    from treesynth_cas import compile, grasp
    from treesynth_cas.solver import solve
    poses = grasp.grasp_task("RR-(RR,R,R)", 10, seed=5)[0]
    s = compile("RR-(RR,R,R)", 10)
    plain = solve(s, poses, starts=1, jobs=1, seed=0, method="fit").solutions[0]
    return s, poses, plain
