"""Interruptions of real `treesynth solve` processes: nothing found is ever lost.

Each run writes its solutions file as it finds solutions; the tests wait for that
file (a solution is known), then interrupt the run and compare what it finally
wrote with what it had found.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from treesynth_cas.solver import METHODS

HAND = "3R-(4R,4R,5R,5R,5R)"


def _children(pid: int) -> list:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(d.name))
    return out


def _state(pid: int):
    """The process state letter (Z: dead, not yet reaped), or None when it is gone."""
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return None


def _wait_cpu(pid: int, seconds: float, timeout: float = 120.0) -> None:
    """Until process ``pid`` has used ``seconds`` of CPU (Linux: /proc), or has ended:
    a measure of how far it got that a loaded machine does not stretch, as it does a
    sleep's."""
    tick = os.sysconf("SC_CLK_TCK")
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            return
        if fields[0] in "ZX" or (int(fields[11]) + int(fields[12])) / tick >= seconds:
            return              # (a zombie: it has ended)
        time.sleep(0.02)


def _start(tmp_path, *args, wait_for_file=True):
    out = tmp_path / "sols.json"
    proc = subprocess.Popen([sys.executable, "-m", "treesynth_cas.cli", "solve", *args,
                             "-o", str(out)], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    t0 = time.monotonic()
    while wait_for_file and not out.exists():
        if proc.poll() is not None:
            pytest.fail(f"the run ended before finding anything: {proc.communicate()[1]}")
        if time.monotonic() - t0 > 240:
            proc.kill()
            pytest.fail("no solution within 240 s")
        time.sleep(0.05)
    return proc, out


def _lines(data) -> list:
    return [np.concatenate([np.r_[sc["s"], sc["s0"]] for j in sol["joints"] for sc in j["screws"]])
            for sol in data["solutions"]]


def _kept(before: dict, after: dict) -> bool:
    """Every solution of ``before`` is among ``after``'s."""
    return all(any(np.max(np.abs(a - b)) < 1e-6 for b in _lines(after)) for a in _lines(before))


def _finish(proc, timeout=60):
    t0 = time.monotonic()
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        # it did not stop: fail, and leave no run of 100000 starts behind on the machine
        # (one that did once kept both cores busy for the rest of the suite)
        os.killpg(proc.pid, signal.SIGKILL)
        stdout, stderr = proc.communicate()
        pytest.fail(f"still running {timeout} s after the signal: {stderr[-2000:]}")
    return stdout, stderr, time.monotonic() - t0


# every method in this process and on 2 processes; staged (seconds a start) on 1 only: its
# 2-process case is the hand's, which test_the_time_limit_holds_on_the_hand runs
# (the fit's methods are least squares, above m: on a task of their own below)
_FITS = ("fit", "fit-continued")
_RUNS = [(m, j) for m in METHODS for j in (1, 2) if (m, j) != ("staged", 2) and m not in _FITS]


def _interrupted(proc, out, before: dict, limit: float, what: str) -> tuple:
    """(stdout, the file after) of a run stopped by Ctrl-C within ``limit`` seconds,
    which kept what it had found and said so without a traceback."""
    stdout, stderr, took = _finish(proc)
    assert proc.returncode == 130, stderr
    assert took < limit, f"{what}: {took:.1f} s to stop"
    after = json.loads(out.read_text())
    assert after["search"]["stopped"] == "interrupted" and _kept(before, after)
    assert "Traceback" not in stderr and "stopped by SIGINT" in stderr
    return stdout, after


@pytest.mark.parametrize("method,jobs", _RUNS)
def test_ctrl_c_keeps_what_was_found(method, jobs, tmp_path):
    proc, out = _start(tmp_path, "--method", method, "--jobs", str(jobs), "--starts", "100000")
    before = json.loads(out.read_text())
    time.sleep(0.3)
    os.killpg(proc.pid, signal.SIGINT)          # a terminal sends Ctrl-C to the whole group
    stdout, after = _interrupted(proc, out, before, 15, f"{method}, jobs {jobs}")
    assert f"{len(after['solutions'])} distinct solution(s)" in stdout


@pytest.mark.parametrize("method,jobs", [(m, j) for m in _FITS for j in (1, 2)])
def test_ctrl_c_stops_the_fit_inside_ipopt(method, jobs, tmp_path):
    """A start of the fit is seconds of Ipopt: Ctrl-C stops it from Ipopt's iteration
    callback, and what was found is kept."""
    from treesynth_cas import grasp
    from treesynth_cas.task import task_dict
    task = tmp_path / "grasp.json"
    task.write_text(json.dumps(task_dict("RR-(RR,R,R)", grasp.grasp_task("RR-(RR,R,R)", 12,
                                                                         seed=2)[0])))
    proc, out = _start(tmp_path, str(task), "--method", method, "--jobs", str(jobs),
                       "--starts", "100000")
    before = json.loads(out.read_text())
    os.killpg(proc.pid, signal.SIGINT)
    _interrupted(proc, out, before, 3, f"{method}, jobs {jobs}")


@pytest.mark.parametrize("method,jobs", _RUNS)
def test_sigterm_keeps_what_was_found(method, jobs, tmp_path):
    proc, out = _start(tmp_path, "--method", method, "--jobs", str(jobs), "--starts", "100000")
    before = json.loads(out.read_text())
    proc.send_signal(signal.SIGTERM)
    stdout, stderr, took = _finish(proc)
    assert proc.returncode == 128 + signal.SIGTERM, stderr
    after = json.loads(out.read_text())
    assert after["search"]["stopped"] == "interrupted" and _kept(before, after)
    assert "stopped by SIGTERM" in stderr and "Traceback" not in stderr


@pytest.mark.parametrize("jobs", [1, 2])
def test_sighup_is_taken_as_sigterm(jobs, tmp_path):
    """The terminal closes (SIGHUP to the whole group, the workers included): the run
    stops as on SIGTERM, keeps what it found and says so, exit 129 (it died of it,
    leaving only its checkpoint)."""
    proc, out = _start(tmp_path, "--jobs", str(jobs), "--starts", "100000")
    before = json.loads(out.read_text())
    os.killpg(proc.pid, signal.SIGHUP)
    stdout, stderr, _ = _finish(proc)
    assert proc.returncode == 128 + signal.SIGHUP, stderr
    after = json.loads(out.read_text())
    assert after["search"]["stopped"] == "interrupted" and _kept(before, after)
    assert "stopped by SIGHUP" in stderr and "Traceback" not in stderr
    assert f"{len(after['solutions'])} distinct solution(s)" in stdout


def _mapped(pid: int, name: str) -> bool:
    try:
        return name in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_signal_while_the_imports_run_is_no_traceback(sig, tmp_path):
    """The installed command, interrupted while its imports run (numpy's library being
    loaded, before any of the command's code): one line, exit 128 + N, nothing written.
    (Before, a Ctrl-C there was a KeyboardInterrupt traceback.  Only the interpreter's
    own start-up, its site module, comes before the script's first line.)"""
    script = Path(sys.executable).with_name("treesynth")
    if not script.exists():
        pytest.skip("no installed treesynth command beside this Python")
    out = tmp_path / "sols.json"
    proc = subprocess.Popen([str(script), "solve", "--starts", "50", "--jobs", "1", "-o", str(out)],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    end = time.monotonic() + 60
    while not _mapped(proc.pid, "_multiarray_umath") and proc.poll() is None:
        assert time.monotonic() < end
        time.sleep(0.0005)
    proc.send_signal(sig)
    stdout, stderr, _ = _finish(proc)
    assert "Traceback" not in stderr, stderr
    assert proc.returncode == 128 + sig, stderr
    name = signal.Signals(sig).name
    # (on a machine fast enough that the imports ended first, the run itself stops)
    assert stderr.strip() in (f"treesynth: interrupted ({name})",
                              f"treesynth solve: interrupted ({name})") or \
        stderr.strip().startswith(f"stopped by {name}"), stderr


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_killed_parent_leaves_its_file_and_no_workers(jobs, tmp_path):
    proc, out = _start(tmp_path, "--jobs", str(jobs), "--starts", "100000")
    kids = _children(proc.pid)
    assert len(kids) == (jobs if jobs > 1 else 0)
    proc.kill()
    proc.communicate(timeout=30)
    t0 = time.monotonic()
    while any(_state(k) not in (None, "Z") for k in kids):
        assert time.monotonic() - t0 < 10, [(k, _state(k)) for k in kids]
        time.sleep(0.1)
    data = json.loads(out.read_text())
    assert data["solutions"] and data["search"]["stopped"] == "running"


@pytest.fixture(scope="module")
def serial_300():
    """The Table 5 starts 0..299 (seed 3) run one by one in this process."""
    from treesynth_cas import compile
    from treesynth_cas.solver import solve
    from treesynth_cas.task import builtin_task
    task = builtin_task()
    return solve(compile(task.topology), task, starts=300, jobs=1, seed=3)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_worker_loses_nothing(sig, serial_300, tmp_path):
    # the worker is killed while it works: once both exist and one has begun (waiting for
    # the first checkpoint, 1 s, met runs that had ended by then in a fast hour)
    proc, out = _start(tmp_path, "--jobs", "2", "--starts", "300", "--seed", "3",
                       wait_for_file=False)
    t0, kids = time.monotonic(), []
    while len(kids) < 2:
        assert proc.poll() is None and time.monotonic() - t0 < 120, proc.communicate()
        kids = _children(proc.pid)
        time.sleep(0.005)
    _wait_cpu(kids[0], 0.05)
    os.kill(kids[0], sig)
    stdout, stderr, _ = _finish(proc, timeout=180)
    assert proc.returncode == 0, stderr
    assert f"killed by {signal.Signals(sig).name}" in stderr and "run again" in stderr
    data = json.loads(out.read_text())
    # every start counted once, and the same solutions, each reached as often, as serially
    assert data["search"]["starts"] == 300
    assert data["search"]["converged"] == serial_300.converged
    assert len(data["solutions"]) == len(serial_300)
    assert sorted(s["hits"] for s in data["solutions"]) == sorted(s.hits for s in serial_300.solutions)
    assert data["search"]["notes"] and "run again" in data["search"]["notes"][0]


@pytest.mark.parametrize("jobs,method", [(1, "continuation"), (2, "continuation"), (1, "ipopt")])
def test_the_time_limit_holds_inside_a_start(jobs, method, tmp_path):
    proc, out = _start(tmp_path, "--method", method, "--jobs", str(jobs), "--starts", "100000",
                       "--time-limit", "2", wait_for_file=False)
    stdout, stderr, _ = _finish(proc, timeout=120)
    assert proc.returncode == 0, stderr
    search = json.loads(out.read_text())["search"]
    assert search["stopped"] == "time limit"
    assert search["seconds"] <= 2 + 2.0, search


def test_the_time_limit_holds_inside_a_staged_start(tmp_path):
    """A staged start of 3R-(3R,3R,3R) takes several times the limit (the hand's, which
    `auto` runs staged, minutes): the limit stops it inside the start.  The start counts
    only if it had handed roots over before it was stopped (its last stage's attempts)."""
    task = tmp_path / "mid.json"
    run = subprocess.run([sys.executable, "-m", "treesynth_cas.cli", "task", "3R-(3R,3R,3R)",
                          "--seed", "4", "-o", str(task)], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr
    proc, out = _start(tmp_path, str(task), "--jobs", "1", "--time-limit", "3",
                       "--method", "staged", wait_for_file=False)
    stdout, stderr, _ = _finish(proc, timeout=300)
    assert proc.returncode == 0, stderr
    search = json.loads(out.read_text())["search"]
    assert search["stopped"] == "time limit" and search["method"] == "staged"
    assert search["seconds"] <= 3 + 2.0 and search["starts"] <= 1, search
    assert search["converged"] == search["starts"], search


def test_a_storm_of_ctrl_c_leaves_a_whole_file(tmp_path):
    """Ctrl-C pressed again and again, also while the file is being written."""
    proc, out = _start(tmp_path, "--jobs", "2", "--starts", "100000")
    before = json.loads(out.read_text())
    for _ in range(30):
        try:
            os.killpg(proc.pid, signal.SIGINT)
        except ProcessLookupError:
            break
        time.sleep(0.01)
    stdout, stderr, took = _finish(proc)
    assert proc.returncode == 130 and "Traceback" not in stderr, stderr
    after = json.loads(out.read_text())
    assert after["search"]["stopped"] == "interrupted" and _kept(before, after)
    assert [p.name for p in tmp_path.iterdir()] == ["sols.json"]     # no temporary left


def _wait_child(pid: int, timeout: float = 120.0) -> None:
    """Until process ``pid`` runs a child process (the C compiler), or has ended."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            if Path(f"/proc/{pid}/task/{pid}/children").read_text().split():
                return
            if Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] in "ZX":
                return
        except OSError:
            return
        time.sleep(0.01)


@pytest.mark.parametrize("argv,sig,cpu", [(["analyze", HAND], signal.SIGINT, 1.2),
                                          (["compile", HAND, "-o", "gen"], signal.SIGTERM, None)])
def test_other_commands_stop_cleanly(argv, sig, cpu, tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "treesynth_cas.cli", *argv], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    # into the work: past the imports (0.5 CPU-s) of the hand's analysis (3.6 CPU-s), and
    # the compile while its C compiler runs (about 3 s; the Python part before it can take
    # under a CPU-second in a fast hour, so a wait for 0.9 CPU-s once met a run that was
    # ending); a fixed sleep of 2.5 s raced with a loaded machine
    _wait_cpu(proc.pid, cpu) if cpu else _wait_child(proc.pid)
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, stderr
    assert stderr.strip().endswith(f"interrupted ({signal.Signals(sig).name})")
    assert "Traceback" not in stderr
    gen = tmp_path / "gen"
    assert not gen.exists() or not [p for p in gen.iterdir() if p.name.startswith(".build-")]


def test_ctrl_c_with_the_reader_gone(tmp_path):
    """`treesynth solve ... | less` and Ctrl-C: the pager dies too; the file is written and
    the message still says so."""
    proc, out = _start(tmp_path, "--jobs", "1", "--starts", "100000")
    proc.stdout.close()
    os.killpg(proc.pid, signal.SIGINT)
    stderr = proc.stderr.read()
    proc.wait(timeout=60)
    assert proc.returncode == 130 and "stopped by SIGINT" in stderr and "Traceback" not in stderr
    assert json.loads(out.read_text())["search"]["stopped"] == "interrupted"
