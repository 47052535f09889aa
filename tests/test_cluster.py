"""Starts on other executors: a real Dask cluster (LocalCluster, and `dask scheduler` with
`dask worker` processes), a user's thread and process pools -- the same solutions as
serially, each start counted once when a worker is killed, deadlines kept, clear errors."""

import json
import multiprocessing as mp
import os
import re
import signal
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from treesynth_cas import compile, solve
from treesynth_cas.cli import main
from treesynth_cas.task import builtin_task, feasible_task

distributed = pytest.importorskip("distributed")

STARTS = 40


def _record(out):
    """What must not depend on where the starts ran."""
    return (out.starts, out.converged,
            [(s.first_start, s.hits) for s in out.solutions],
            np.array([s.x for s in out.solutions]))


def _same(a, b):
    ra, rb = _record(a), _record(b)
    assert ra[:3] == rb[:3]
    assert np.array_equal(ra[3], rb[3])     # the same starts on the same code: bit for bit


@pytest.fixture(scope="module")
def table5():
    t = builtin_task()
    system = compile(t.topology)
    return system, t, solve(system, t, starts=STARTS, jobs=1, seed=3)


@pytest.fixture(scope="module")
def rr_rr():
    system = compile("RR-(RR,RR)")
    _, poses = feasible_task(system, seed=11)
    return system, poses, solve(system, poses, starts=STARTS, jobs=1, seed=4)


@pytest.fixture(scope="module")
def own_cache(tmp_path_factory):
    """The workers' own cache: they share no file system with this process's."""
    return tmp_path_factory.mktemp("worker-cache")


@pytest.fixture(scope="module")
def client(own_cache):
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", silence_logs=50,
                                       env={"TREESYNTH_CACHE": str(own_cache)})
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def test_a_local_cluster_finds_what_serial_finds(client, table5, rr_rr, own_cache):
    system, t, serial = table5
    assert len(serial) == 8
    out = solve(system, t, starts=STARTS, seed=3, executor=client)
    assert out.executor == "dask" and out.workers == 2 and not out.notes
    _same(serial, out)
    # the workers built the system once into their own cache (both workers, one entry)
    assert len(list(own_cache.glob("REMOTE-treesynth_RRoRRcRcRx_m3-*/manifest.json"))) == 1
    system, poses, serial = rr_rr
    _same(serial, solve(system, poses, starts=STARTS, seed=4, executor=client))


def test_a_cluster_keeps_the_time_limit(client, table5):
    system, t, _ = table5
    t0 = time.monotonic()
    out = solve(system, t, starts=10 ** 6, seed=1, time_limit=2.0, executor=client)
    took = time.monotonic() - t0
    assert out.stopped == "time limit" and out.starts > 10
    assert took < 2.0 + 1.0 + 1.5, took       # GRACE, and the workers' look at the clock


def test_until_distinct_on_a_cluster_stops_and_cancels(client, table5):
    system, t, _ = table5
    out = solve(system, t, starts=10 ** 6, seed=2, until_distinct=8, executor=client)
    assert out.stopped == "distinct" and len(out) == 8 and out.starts < 1000
    # nothing of that run is left on the cluster
    time.sleep(0.5)
    assert not [k for k in client.processing().values() if k]


def test_a_killed_worker_loses_nothing(table5):
    """SIGKILL of a worker process in the middle of a run: the scheduler runs its starts
    again elsewhere; the set, the hits and the count of starts are those of serial."""
    system, t, serial = table5
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", silence_logs=50)
    with distributed.Client(cluster) as c:
        pids = list(c.run(os.getpid).values())
        killed = []

        def progress(col):
            if col.done >= 4 and not killed:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
        out = solve(system, t, starts=STARTS, seed=3, executor=c, progress=progress,
                    chunk=2)
    cluster.close()
    assert killed
    _same(serial, out)
    assert out.starts == STARTS


def test_a_worker_without_a_compiler_says_so_and_still_solves(table5, tmp_path):
    """A worker with its own empty cache (no shared file system) and no C compiler:
    it evaluates on the SX graph, the run's notes say so, the results are the same set."""
    system, t, serial = table5
    env = {"CC": str(tmp_path / "no-such-compiler"), "TREESYNTH_CACHE": str(tmp_path / "c")}
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", silence_logs=50, env=env)
    with distributed.Client(cluster) as c:
        out = solve(system, t, starts=12, seed=3, executor=c)
    cluster.close()
    assert any("no working C compiler" in n and "SX" in n for n in out.notes), out.notes
    assert {s.first_start for s in out.solutions} == \
        {s.first_start for s in serial.solutions if s.first_start < 12}


@pytest.mark.parametrize("kind", ["threads", "processes"])
def test_any_concurrent_futures_executor(kind, table5):
    system, t, serial = table5
    make = (lambda: ThreadPoolExecutor(2)) if kind == "threads" else \
        (lambda: ProcessPoolExecutor(2, mp_context=mp.get_context("forkserver")))
    with make() as ex:
        out = solve(system, t, starts=STARTS, seed=3, executor=ex)
    _same(serial, out)


def test_an_executor_of_another_kind_is_refused(table5):
    system, t, _ = table5
    with pytest.raises(ValueError, match="executor must be a distributed.Client"):
        solve(system, t, starts=4, executor=object())


# -- the command line -------------------------------------------------------------------

def test_a_scheduler_that_does_not_answer(capsys):
    t0 = time.monotonic()
    code = main(["solve", "--starts", "4", "--scheduler", "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err
    assert code == 2 and time.monotonic() - t0 < 15
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("content, words", [
    (None, "no such scheduler file"),
    ("{not json", "not valid JSON"),
    ('{"address": 5}', "'address' must be the scheduler's address"),
    ('{"address": ""}', "'address' must be the scheduler's address"),
    ("fifo", "is a FIFO, not a regular file"),
])
def test_a_scheduler_file_that_names_no_scheduler(content, words, tmp_path):
    """A real process: one line, exit 2, at once -- a missing file had hung (Dask waits
    for it to appear), a FIFO would block the read."""
    f = tmp_path / "scheduler.json"
    if content == "fifo":
        os.mkfifo(f)
    elif content is not None:
        f.write_text(content)
    t0 = time.monotonic()
    run = subprocess.run([sys.executable, "-m", "treesynth_cas.cli", "solve", "--starts", "4",
                          "--scheduler-file", str(f)], capture_output=True, text=True,
                         timeout=60, cwd=tmp_path)
    assert run.returncode == 2 and time.monotonic() - t0 < 30, run.stderr
    assert words in run.stderr and str(f) in run.stderr, run.stderr
    assert "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1


def _code(argv):
    try:
        return main(argv)
    except SystemExit as err:           # argparse's own errors
        return err.code


def test_cluster_options_that_do_not_go_together(capsys):
    assert _code(["solve", "--dask", "--scheduler", "tcp://127.0.0.1:9"]) == 2
    assert "not allowed with" in capsys.readouterr().err
    assert main(["solve", "--scheduler", "tcp://127.0.0.1:9", "--jobs", "2"]) == 2
    assert "--jobs" in capsys.readouterr().err
    assert main(["solve", "--dask", "--method", "ipopt"]) == 2
    assert "ipopt" in capsys.readouterr().err


def _dask(*args):
    return [str(Path(sys.executable).parent / "dask"), *args]


def test_a_user_runs_a_scheduler_and_two_workers(tmp_path, table5):
    """As a user would: `dask scheduler`, two `dask worker` processes on 127.0.0.1, and
    `treesynth solve --scheduler-file` from a separate process."""
    _, _, serial = table5
    sched_file = tmp_path / "scheduler.json"
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
    procs = [subprocess.Popen(_dask("scheduler", "--host", "127.0.0.1", "--port", "0",
                                    "--no-dashboard", "--scheduler-file", str(sched_file)),
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)]
    try:
        end = time.monotonic() + 30
        while not sched_file.exists() and time.monotonic() < end:
            time.sleep(0.1)
        assert sched_file.exists()
        address = json.loads(sched_file.read_text())["address"]
        for _ in range(2):
            procs.append(subprocess.Popen(
                _dask("worker", "--scheduler-file", str(sched_file), "--nthreads", "1",
                      "--no-dashboard", "--host", "127.0.0.1"),
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env))
        with distributed.Client(address, timeout=10) as c:
            c.wait_for_workers(2, timeout=60)
        sols = tmp_path / "sols.json"
        run = subprocess.run([sys.executable, "-m", "treesynth_cas.cli", "solve", "--scheduler",
                              address, "--starts", str(STARTS), "--seed", "3", "-o", str(sols)],
                             capture_output=True, text=True, timeout=240)
        assert run.returncode == 0, run.stderr
        assert "2 Dask workers" in run.stderr
        data = json.loads(sols.read_text())
        assert data["search"]["executor"] == "dask" and data["search"]["starts"] == STARTS
        assert len(data["solutions"]) == len(serial) == 8
        assert sorted(s["hits"] for s in data["solutions"]) == \
            sorted(s.hits for s in serial.solutions)
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_ctrl_c_on_a_local_cluster_keeps_what_was_found(tmp_path):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it, Dask's worker
    processes included) during `treesynth solve --dask`: exit 130, the file whole with
    every solution found, the cluster gone."""
    out = tmp_path / "sols.json"
    proc = subprocess.Popen([sys.executable, "-m", "treesynth_cas.cli", "solve", "--dask",
                             "--jobs", "2", "--starts", "1000000", "-o", str(out)],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        t0 = time.monotonic()
        while not out.exists():
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() - t0 < 120
            time.sleep(0.05)
        before = json.loads(out.read_text())
        time.sleep(1.0)
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:         # never leave a cluster running behind a failure
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, stderr
    after = json.loads(out.read_text())
    assert after["search"]["stopped"] == "interrupted"
    assert after["search"]["executor"] == "dask"
    assert len(after["solutions"]) >= len(before["solutions"]) >= 1
    assert "Traceback" not in stderr and "stopped by SIGINT" in stderr
    end = time.monotonic() + 15          # the workers and multiprocessing's resource tracker
    while time.monotonic() < end:
        ps = subprocess.run(["ps", "-o", "pid=", "-s", str(proc.pid)], capture_output=True,
                            text=True)
        if not ps.stdout.split():
            break
        time.sleep(0.2)
    assert not ps.stdout.split(), "processes of the run outlived it"


def test_a_scheduler_killed_mid_run_ends_it_like_a_time_limit(tmp_path):
    """`dask scheduler` killed outright while `treesynth solve --scheduler-file` runs:
    what was found is printed and written whole, the file says why the run stopped, one
    line says it, exit 1 -- no traceback, no file left at its last checkpoint."""
    sched_file = tmp_path / "scheduler.json"
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
    procs = [subprocess.Popen(_dask("scheduler", "--host", "127.0.0.1", "--port", "0",
                                    "--no-dashboard", "--scheduler-file", str(sched_file)),
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)]
    solver = None
    try:
        end = time.monotonic() + 30
        while not sched_file.exists() and time.monotonic() < end:
            time.sleep(0.1)
        procs.append(subprocess.Popen(
            _dask("worker", "--scheduler-file", str(sched_file), "--nthreads", "1",
                  "--no-dashboard", "--host", "127.0.0.1"),
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env))
        out = tmp_path / "sols.json"
        solver = subprocess.Popen([sys.executable, "-m", "treesynth_cas.cli", "solve",
                                   "--scheduler-file", str(sched_file), "--starts", "1000000",
                                   "-o", str(out)], cwd=tmp_path, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)
        t0 = time.monotonic()
        while not out.exists():         # the first checkpoint: something was found
            assert solver.poll() is None, solver.communicate()[1]
            assert time.monotonic() - t0 < 120
            time.sleep(0.05)
        time.sleep(1.5)
        procs[0].kill()
        stdout, stderr = solver.communicate(timeout=90)
    finally:
        for p in procs[::-1] + ([solver] if solver else []):
            if p.poll() is None:
                p.kill()
                p.wait(timeout=20)
    assert solver.returncode == 1, stderr
    assert "Traceback" not in stderr
    assert re.search(r"^stopped: the Dask scheduler at tcp://127.0.0.1:\d+ was lost \(client \w+\): "
                     r"the run stopped with the starts it had finished; the solutions found so "
                     r"far are above and in \S+sols.json$", stderr, re.M), stderr
    assert "ERROR" not in stderr                # Dask's own log lines are not the user's
    data = json.loads(out.read_text())
    assert data["search"]["stopped"] == "scheduler lost" and data["solutions"]
    assert any("scheduler" in n for n in data["search"]["notes"])
    assert f"wrote {len(data['solutions'])} solution(s) to {out}" in stdout


def test_dask_without_compiled_c_here_still_solves(tmp_path):
    """No C compiler where the run starts (nothing in the cache to send): the system
    travels as its serialized CasADi graph, each warning said once, the run solves
    (a traceback before: only a system loaded from a generated directory could travel)."""
    env = dict(os.environ, CC=str(tmp_path / "no-such-cc"), TREESYNTH_CACHE=str(tmp_path / "c"))
    run = subprocess.run([sys.executable, "-m", "treesynth_cas.cli", "solve", "--dask", "--jobs",
                          "1", "--until-distinct", "1"], capture_output=True, text=True,
                         timeout=240, env=env, cwd=tmp_path)
    assert run.returncode == 0 and "1 distinct solution" in run.stdout, run.stderr
    assert "Traceback" not in run.stderr and "came without compiled C" in run.stderr


def test_the_installed_command_solves_a_mixed_task_on_a_local_cluster(tmp_path):
    """The `treesynth` script itself with --dask: its LocalCluster's workers are spawned and
    import the script as their main module (unguarded, each ran the command again: "Nanny
    failed to start"); a mixed task's system travels to them with its manifest, and every
    solution they find verifies."""
    script = Path(sys.executable).with_name("treesynth")
    if not script.exists():
        pytest.skip("no installed treesynth script beside this Python")
    env = dict(os.environ, TREESYNTH_CACHE=str(tmp_path / "c"))
    t, s = tmp_path / "t.json", tmp_path / "s.json"
    assert main(["task", "RR", "--velocities", "1", "-o", str(t)]) == 0
    run = subprocess.run([str(script), "solve", str(t), "--dask", "--jobs", "2", "--starts",
                          "16", "-o", str(s)], capture_output=True, text=True, timeout=300,
                         env=env, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "Traceback" not in run.stderr and "local Dask cluster: 2 Dask workers" in run.stderr
    check = subprocess.run([str(script), "check", "RR", str(t), str(s)], capture_output=True,
                           text=True, timeout=120, env=env)
    assert check.returncode == 0 and "NOT verified" not in check.stdout, check.stdout
    assert json.loads(s.read_text())["solutions"][0]["joints"][0]["screws"][0]["rates"]
