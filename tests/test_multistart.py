import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from treesynth_cas import compile, solve
from treesynth_cas.solver import verify
from treesynth_cas.solver.starts import initial_point
from treesynth_cas.solver.identity import canonical, normal_form, same_mechanism
from treesynth_cas.task import builtin_task, feasible_task, random_unit_dq

_spec = importlib.util.spec_from_file_location("helpers", Path(__file__).with_name("helpers.py"))
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)


@pytest.fixture(scope="module")
def table5_run():
    t = builtin_task()
    s = compile(t.topology)
    return s, t, solve(s, t, starts=192, jobs=1, seed=0)


def test_table_5_has_eight_solutions_and_table_6_is_one(table5_run, table5, table6):
    s, t, out = table5_run
    assert len(out) == 8
    assert all(sol.residual <= 1e-10 and sol.jacobian_condition < 1e12 for sol in out.solutions)
    x6, history = helpers.newton(s, helpers.table6_x(s, table6), s.task_vector(t.poses))
    assert history[-1] <= 1e-12
    key6 = canonical(s, x6)
    matches = [i for i, sol in enumerate(out.solutions)
               if same_mechanism(canonical(s, sol.x), key6, 10.0)]
    assert len(matches) == 1


def test_solutions_are_ordered_and_counted(table5_run):
    s, _, out = table5_run
    offsets = [sol.offset(s) for sol in out.solutions]
    assert offsets == sorted(offsets)
    assert sum(sol.hits for sol in out.solutions) == out.converged
    assert out.converged / out.starts > 0.3


def test_same_set_whatever_the_number_of_jobs(table5_run):
    s, t, one = table5_run
    two = solve(s, t, starts=192, jobs=2, seed=0)
    key = lambda out: sorted((round(sol.offset(s), 6), sol.hits) for sol in out.solutions)
    assert key(one) == key(two)
    for a, b in zip(one.solutions, two.solutions):
        assert np.abs(a.x - b.x).max() < 1e-9


@pytest.mark.parametrize("seed", range(20))
def test_rr_through_three_poses_has_two_solutions_forming_a_bennett_linkage(seed):
    """Perez & McCarthy (2003): an RR dyad through 3 spatial poses has exactly 2
    solutions, and the four axes form a Bennett linkage: opposite links have equal
    length and twist."""
    s = compile("RR")
    _, poses = feasible_task(s, seed=100 + seed, scale=1.0)
    out = solve(s, poses, starts=48, jobs=1, seed=seed)
    assert len(out) == 2
    (a1, b1), (a2, b2) = [[(sol.x[6 * j:6 * j + 3], sol.x[6 * j + 3:6 * j + 6]) for j in (0, 1)]
                          for sol in out.solutions]
    # fixed axes a1, a2; moving axes b1, b2 (reference position); the loop a1-b1-b2-a2
    helpers.assert_bennett(a1, b1, a2, b2)


@pytest.mark.parametrize("text", ["RR-(R,R)", "CC", "R-(RR,RR,R)", "RR-(RR,R,R)"])
def test_random_feasible_tasks_are_solved(text):
    s = compile(text)
    x, poses = feasible_task(s, seed=11, scale=2.0)
    out = solve(s, poses, starts=96, jobs=1, seed=1)
    assert len(out) >= 1
    keys = [canonical(s, sol.x) for sol in out.solutions]
    for sol in out.solutions:
        assert verify(s, poses, sol.x)["verified"]
    # the generating mechanism is one of them, or at least a root as good
    assert any(same_mechanism(canonical(s, normal_form(s, x)), k, 10.0) for k in keys) or len(out) > 1


def test_stops_early_and_keeps_what_it_found():
    t = builtin_task()
    s = compile(t.topology)
    out = solve(s, t, starts=400, jobs=1, until_distinct=2)
    assert out.stopped == "distinct" and len(out) >= 2 and out.starts < 400
    out = solve(s, t, starts=100000, jobs=1, time_limit=0.3)
    assert out.stopped == "time limit" and out.starts < 100000

    def interrupt(col):
        if col.done >= 16:
            raise KeyboardInterrupt
    out = solve(s, t, starts=400, jobs=1, progress=interrupt)
    assert out.stopped == "interrupted" and 16 <= out.starts < 400


def test_ipopt_method_runs():
    s = compile("RR")
    _, poses = feasible_task(s, seed=3)
    out = solve(s, poses, starts=16, jobs=1, method="ipopt")
    assert out.method == "ipopt"
    assert all(sol.residual <= 1e-10 for sol in out.solutions)


def test_other_number_of_positions_is_approximate():
    s = compile("RR", 4)
    rng = np.random.default_rng(0)
    poses = {"E1": [random_unit_dq(rng, 1.0) for _ in range(4)]}
    out = solve(s, poses, starts=16, jobs=1)
    assert out.approximate and all(sol.approximate for sol in out.solutions)
    assert out.to_dict()["search"]["approximate"] is True


def test_continuation_reaches_the_table_5_solutions():
    """Parameter continuation from random mechanisms converges from every start here
    (benchmarks/results/solve.json) and finds solutions the multistart also finds."""
    t = builtin_task()
    s = compile(t.topology)
    out = solve(s, t, starts=6, jobs=1, seed=0, method="continuation")
    assert out.converged >= 5 and len(out) >= 3
    lm = solve(s, t, starts=192, jobs=1, seed=0)
    lm_keys = [canonical(s, sol.x) for sol in lm.solutions]
    for sol in out.solutions:
        assert verify(s, t.poses, sol.x)["verified"]
        assert any(same_mechanism(canonical(s, sol.x), k, 10.0) for k in lm_keys)


def test_continuation_on_an_rr_dyad():
    s = compile("RR")
    _, poses = feasible_task(s, seed=5)
    out = solve(s, poses, starts=8, jobs=1, method="continuation")
    assert len(out) == 2


@pytest.mark.parametrize("text,m", [("E-(C,H)", 3), ("TS-(R,P)", 3)])
def test_normal_form_absorbs_the_descriptions_of_one_mechanism(text, m):
    s = compile(text, m)
    x, poses = feasible_task(s, seed=4)
    task = s.task_vector(poses)
    y = x.copy()
    L = s.layout
    from treesynth_cas.joints import JOINTS
    for b in L.blocks:                                   # flip every line with its values
        model = JOINTS[b.type].model
        where = {n: (st, sz) for n, st, sz in b.structural}
        for key, partner, flips in model.lines:
            for name in filter(None, (key, partner)):
                st, sz = where[name]
                y[st:st + sz] *= -1
            for k in range(2, m + 1):
                for i in flips:
                    y[L.q_index(b.joint, k, i)] *= -1
        for k in range(2, m + 1):                        # and turn every angle once more
            for i in model.angles:
                y[L.q_index(b.joint, k, i)] += 2 * np.pi
    assert s.max_residual(y, task) <= 1e-12             # the same mechanism ...
    assert np.abs(normal_form(s, y) - normal_form(s, x)).max() < 1e-9   # ... one description
    assert same_mechanism(canonical(s, y), canonical(s, x), 1.0)
    assert np.abs(normal_form(s, normal_form(s, x)) - normal_form(s, x)).max() == 0


def test_orientation_first_converges_more_often_than_plain_lm():
    """The default method matches the rotations first; on the Table 5 task it
    converges from nearly every start where plain LM converges from about half."""
    t = builtin_task()
    s = compile(t.topology)
    oriented = solve(s, t, starts=64, jobs=1, seed=3, method="oriented")
    plain = solve(s, t, starts=64, jobs=1, seed=3, method="lm")
    assert oriented.converged > 0.8 * 64 > plain.converged
    assert len(oriented) >= len(plain) - 1


def test_sparse_levenberg_marquardt_takes_the_dense_steps(monkeypatch):
    """Above DENSE_LIMIT the LM step solves the augmented sparse system instead of the
    normal equations: the same step (J^T J + lam D) dx = -J^T r, and it converges to the
    root the dense loop converges to from near it."""
    from treesynth_cas.solver import problem as problem_module
    from treesynth_cas.solver.lm import _dense_steps, _sparse_steps, levenberg_marquardt
    from treesynth_cas.solver.starts import BOX_FRACTION, task_scale
    t = builtin_task()
    s = compile(t.topology).expand()
    task = s.task_vector(t.poses)
    scale = BOX_FRACTION * task_scale(t.poses)
    dense = problem_module.Problem(s, task)
    monkeypatch.setattr(problem_module, "DENSE_LIMIT", 0)
    sparse = problem_module.Problem(s, task)
    assert dense.dense and not sparse.dense
    x0 = initial_point(s, 0, 0, scale)
    r, J = dense.rj(x0)
    _, Js = sparse.sparse_jacobian(x0)
    D0 = np.zeros(len(x0))
    Dd, step_d = _dense_steps(J, r, D0)
    Ds, step_s = _sparse_steps(sparse, Js, r, D0)
    assert np.allclose(Dd, Ds, rtol=1e-12)
    for lam in (1e-3, 1.0, 1e3):
        (dd, pd), (ds, ps) = step_d(lam), step_s(lam)
        assert np.allclose(dd, ds, rtol=1e-7, atol=1e-10 * np.abs(dd).max())
        assert pd == pytest.approx(ps, rel=1e-7)
    # from near a root both converge to it (from far away they need not take the same
    # path: only the dense loop bends its steps by geodesic acceleration)
    root = next(x for x, r in (levenberg_marquardt(dense, initial_point(s, 0, i, scale))
                               for i in range(20)) if np.abs(r).max() < 1e-9)
    near = root + 1e-3 * np.random.default_rng(0).normal(size=len(root))
    for problem in (dense, sparse):
        x, r = levenberg_marquardt(problem, near)
        assert np.abs(r).max() < 1e-9 and np.abs(x - root).max() < 1e-6


def test_the_time_limit_holds_while_starts_are_still_running():
    import time
    t = builtin_task()
    s = compile(t.topology)
    t0 = time.perf_counter()
    out = solve(s, t, starts=10 ** 6, time_limit=4.0, jobs=2, method="staged", chunk=64)
    assert time.perf_counter() - t0 < 4.0 + 3.0       # a chunk of 64 staged starts takes ~50 s
    assert out.stopped == "time limit" and out.starts < 64 * 2


@pytest.mark.parametrize("topology, method", [("RR-(RR,R,R)", "oriented"),
                                              ("3R-(4R,4R,5R,5R,5R)", "staged")])
def test_the_default_method_is_the_one_measured_best_for_the_size(topology, method):
    from treesynth_cas.solver import default_method
    assert default_method(compile(topology)) == method


@pytest.mark.parametrize("jobs", [1, 2])
def test_staged_roots_arrive_before_their_start_ends_and_count_once(jobs):
    """The staged method hands each root over as it finds it (serially and on the
    process pool): the run knows a solution while no start has finished, and the
    solutions, hits and first starts are those of an executor that takes only the
    starts' results (a thread pool)."""
    from concurrent.futures import ThreadPoolExecutor
    t = builtin_task()
    system = compile(t.topology)
    seen = []
    # a root known while its own start runs (another start may have ended first: with
    # two workers one without roots can finish before the other's first root arrives)
    out = solve(system, t.poses, starts=3, jobs=jobs, seed=2, method="staged",
                progress=lambda col: seen.append((len(col._early), len(col.found))))
    assert any(running >= 1 and found >= 1 for running, found in seen)
    with ThreadPoolExecutor(1) as ex:
        ref = solve(system, t.poses, starts=3, seed=2, method="staged", executor=ex)
    assert len(ref) >= 1 and out.starts == ref.starts == 3
    assert out.converged == ref.converged
    assert [(s.hits, s.first_start) for s in out.solutions] == \
        [(s.hits, s.first_start) for s in ref.solutions]
    for a, b in zip(out.solutions, ref.solutions):
        assert np.allclose(a.x, b.x, atol=1e-9)


def test_early_roots_that_come_after_their_starts_result_are_not_counted_again():
    """The pool's queue of early roots and its results' pipe are not ordered: a start's
    roots can come after its result, which holds them already (CI once counted 4 starts
    of 3 and a second hit this way)."""
    from treesynth_cas.solver.identity import Collector
    col = Collector(None, 1.0, False)
    root = (np.zeros(3), 1e-14, 10.0, np.array([1.0, 2.0, 3.0]))
    col.add_early([(0, 0, root)])
    col.add(0, [root])
    col.add(1, [root])
    col.add_early([(1, 0, root), (2, 0, root)])    # 1's late, 2's before its result
    col.final()
    assert (col.done, col.converged) == (3, 3)
    assert [(s.hits, s.first_start) for s in col.direct] == [(3, 0)]
    # what it remembers of finished starts stays as small as the starts out of order
    col = Collector(None, 1.0, False)
    for i in [1, 0, 3, 2] + list(range(5, 1000)):
        col.add(i, [root] if i == 0 else [])
    assert len(col._finished) == 995
    col.add(4, [])
    col.add_early([(500, 0, root), (4, 0, root)])
    assert not col._finished and col.done == 1000 and col.direct[0].hits == 1


def test_what_the_workers_hand_over_after_ctrl_c_keeps_the_run_interrupted(monkeypatch):
    """After Ctrl-C the run takes what the running work finished (``drain``); a checkpoint
    written then still says "running" in its file, and the run ends "interrupted" (a Dask
    run once ended "starts", exit 0, when a drained result made a new solution)."""
    import treesynth_cas.solver.multistart as multistart
    from treesynth_cas.solver.worker import StartRunner
    from treesynth_cas.solver.starts import BOX_FRACTION, task_scale
    t = builtin_task()
    s, _ = multistart.prepare(compile(t.topology), "oriented")
    runner = StartRunner(s, s.task_vector(t.poses), "oriented", 0,
                         BOX_FRACTION * task_scale(t.poses), partners=False)   # a root a start
    first = next(r for r in (runner(i) for i in range(20)) if r[1])
    second = next(r for r in (runner(i) for i in range(first[0] + 1, 40))
                  if r[1] and not same_mechanism(r[1][0][3], first[1][0][3], 10.0))

    class Interrupted:
        name, workers, cpu = "fake", 1, 0.0

        def __iter__(self):
            yield [first]
            raise KeyboardInterrupt

        def drain(self):
            return [[second]]

        def close(self):
            pass

    monkeypatch.setattr(multistart, "_runner", lambda *a, **k: Interrupted())
    monkeypatch.setattr(multistart, "CHECKPOINT_SECONDS", 0.0)
    written = []
    out = multistart.solve(s, t.poses, starts=40, jobs=1, combine=False,
                           checkpoint=lambda sols: written.append((sols.stopped, len(sols))))
    assert written == [("running", 1), ("running", 2)]
    assert out.stopped == "interrupted" and len(out) == 2


def test_a_fault_of_the_code_mid_run_keeps_what_was_found(tmp_path, capsys, monkeypatch):
    """A bug that raises in the middle of a run (here: the 6th result taken in): what the
    starts had found is still printed and written whole, "stopped": "failed" with the
    error in the notes, one line says it, exit 1; the Python API raises, carrying them."""
    from treesynth_cas.cli import main
    from treesynth_cas.solver import identity
    real, calls = identity.Collector.add, []

    def add(self, index, results):
        calls.append(index)
        if len(calls) == 6:
            raise ZeroDivisionError("a bug")
        return real(self, index, results)
    monkeypatch.setattr(identity.Collector, "add", add)
    out = tmp_path / "s.json"
    code = main(["solve", "--starts", "50", "--jobs", "1", "-o", str(out)])
    captured = capsys.readouterr()
    assert code == 1
    data = json.loads(out.read_text())
    assert data["search"]["stopped"] == "failed" and data["search"]["starts"] == 5
    assert data["search"]["notes"] == ["ZeroDivisionError: a bug"]
    assert len(data["solutions"]) >= 1 and "stopped: failed" in captured.out
    assert captured.err.strip() == (
        "treesynth solve: internal error (ZeroDivisionError: a bug) stopped the run; the "
        f"solutions found before it are above and in {out}; please report it with the task")
    calls.clear()
    t = builtin_task()
    with pytest.raises(ZeroDivisionError) as err:
        solve(compile(t.topology), t, starts=50, jobs=1)
    assert err.value.solutions.stopped == "failed" and err.value.solutions.starts == 5
