import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import treesynth_cas
from treesynth_cas.cli import main
from treesynth_cas.parse import grammar_path

REPO = Path(__file__).resolve().parents[1]
HAND = "3R-(4R,4R,5R,5R,5R)"


def _treesynth():
    exe = shutil.which("treesynth") or str(Path(sys.executable).parent / "treesynth")
    if not Path(exe).exists():
        pytest.skip("the treesynth command is not installed")
    return exe


def test_parse_json_gives_eqs_54_55(capsys):
    assert main(["parse", HAND, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["topology"] == HAND
    assert out["root"] == "V1"
    assert out["path_matrix"]["rows"] == ["e1", "e2", "e3", "e4", "e5", "e6"]
    assert out["path_matrix"]["columns"] == ["V3", "V4", "V5", "V6", "V7"]
    assert out["path_matrix"]["data"][0] == [1, 1, 1, 1, 1]
    assert out["path_matrix"]["data"][1:] == [[int(i == j) for j in range(5)] for i in range(5)]
    assert out["incidence_matrix"]["rows"] == ["V2", "V3", "V4", "V5", "V6", "V7"]
    assert out["incidence_matrix"]["data"][0] == [1] * 6
    assert [ee["vertex"] for ee in out["end_effectors"]] == ["V3", "V4", "V5", "V6", "V7"]
    assert out["joints"][3] == {"name": "R4", "type": "R", "edge": "e2"}
    assert out["edges"][0]["chain"] == "3R" and out["edges"][0]["from"] == "V1"


def test_parse_text_and_root(capsys):
    assert main(["parse", "RR-(RR,R,R)", "--root", "E2"]) == 0
    out = capsys.readouterr().out
    assert "R-(RR,RR,R)" in out and "P*_i = P_E2^-1 P_i" in out
    assert main(["parse", "RR-(RR,R,R)", "--root", "E2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["rerooted_from"]["end_effectors"] == {"E1": "base", "E2": "E1", "E3": "E3"}


@pytest.mark.parametrize("argv,words", [
    (["parse", "R-(R,R)-R"], "column 8"),
    (["parse", "RR-(RR,R,R)", "--root", "E9"], "--root E9: no end-effector 'E9'"),
    (["parse", "(RR,R)", "--root", "E1"], "base has 2 edges"),
])
def test_bad_input_exits_2_with_one_message(argv, words, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


def test_installed_command_runs_outside_the_repo(tmp_path):
    exe = _treesynth()
    run = subprocess.run([exe, "parse", HAND, "--json"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["topology"] == HAND
    bad = subprocess.run([exe, "parse", "RR-(X)"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
    assert "column 5" in bad.stderr and "Traceback" not in bad.stderr


def test_installed_package_carries_its_grammar():
    pkg = Path(treesynth_cas.__file__).resolve().parent
    if pkg == REPO / "treesynth_cas":
        pytest.skip("running from the source tree, not an installed wheel")
    assert Path(str(grammar_path())).resolve().is_relative_to(pkg)


@pytest.mark.skipif(shutil.which("pip") is None and not (Path(sys.executable).parent / "pip").exists(),
                    reason="pip not available")
def test_wheel_ships_grammar_and_example(tmp_path):
    run = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                          str(tmp_path), str(REPO)], capture_output=True, text=True, timeout=300)
    if run.returncode != 0:
        pytest.skip(f"could not build a wheel here: {run.stderr[-300:]}")
    wheel = next(tmp_path.glob("treesynth_cas-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert "treesynth_cas/grammar/topology.lark" in names
    assert "treesynth_cas/data/table5_task.json" in names
    text = zipfile.ZipFile(wheel).read("treesynth_cas/grammar/topology.lark").decode()
    assert text == (REPO / "grammar" / "topology.lark").read_text()
    # the command: its own script, the installer's Python put in its first line
    (script,) = [n for n in names if n.endswith(".data/scripts/treesynth")]
    lines = zipfile.ZipFile(wheel).read(script).decode().splitlines()
    assert lines[0] == "#!python" and lines[1:] == \
        (REPO / "scripts" / "treesynth").read_text().splitlines()[1:]


def test_shipped_table5_is_the_shared_one(table5):
    shipped = json.loads((Path(treesynth_cas.__file__).parent / "data" / "table5_task.json").read_text())
    assert shipped == table5


def test_analyze_json(capsys):
    assert main(["analyze", "RR-(RR,R,R)", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["solvable"] is True
    assert out["counts"]["m"] == "3" and out["counts"]["nx"] == "36"
    assert out["topology"] == "RR-(RR,R,R)"
    assert {s["root"] for s in out["subgraphs"]} == {"base", "E1", "E2", "E3"}


def test_analyze_text(capsys):
    assert main(["analyze", "PR-(R,P)"]) == 0
    out = capsys.readouterr().out
    assert "PR-(R,P): solvable, m = 5/2" in out
    assert "task scenario (Section 6.4): 2" in out


def test_analyze_bad_topology(capsys):
    assert main(["analyze", "RR-(RR,R,"]) == 2
    err = capsys.readouterr().err
    assert "column 10" in err and "Traceback" not in err


def test_task_writes_task_and_mechanism(tmp_path, capsys):
    out = tmp_path / "t.json"
    assert main(["task", "RR-(RR,R,R)", "--seed", "3", "-o", str(out)]) == 0
    task = json.loads(out.read_text())
    mech = json.loads((tmp_path / "t.mechanism.json").read_text())
    assert task["format"] == "treesynth-task/1" and len(task["end_effectors"]["E2"]) == 3
    assert mech["format"] == "treesynth-solutions/1" and mech["positions"] == 3
    sol = mech["solutions"][0]
    assert sol["residual"] < 1e-12 and sol["jacobian_condition"] > 1
    assert [j["name"] for j in sol["joints"]] == ["R1", "R2", "R3", "R4", "R5", "R6"]
    # the file reads back and its mechanism reaches it
    from treesynth_cas import compile
    from treesynth_cas.task import load_task
    s = compile("RR-(RR,R,R)")
    t = load_task(out)
    assert s.max_residual(s.x_from_mechanism(sol["joints"]), s.task_vector(t.poses)) < 1e-12


def test_task_and_compile_errors(tmp_path, capsys):
    assert main(["task", "R", "-o", str(tmp_path / "x.json")]) == 2
    assert "9/5" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_compile_command(tmp_path, capsys):
    assert main(["compile", "RR-(RR,R,R)", "-o", str(tmp_path)]) == 0
    assert "treesynth_RRoRRcRcRx_m3" in capsys.readouterr().out
    assert main(["compile", "RR-(RR,R,R)", "-o", str(tmp_path)]) == 0
    assert "up to date" in capsys.readouterr().out
    assert main(["compile", "RR-(RR,R,R)", "-o", str(tmp_path), "--cflags", "-O2 -Wbogus-flag"]) == 2
    assert "the C compiler failed" in capsys.readouterr().err


def test_solve_default_is_table_5(tmp_path, capsys):
    out = tmp_path / "sols.json"
    assert main(["solve", "--starts", "96", "--jobs", "1", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("RR-(RR,R,R), 3 positions: ")
    assert "solution 1: reached from" in text and "R6" in text
    data = json.loads(out.read_text())
    assert data["format"] == "treesynth-solutions/1" and data["positions"] == 3
    assert len(data["solutions"]) >= 4 and data["search"]["starts"] == 96
    # and the check command verifies them against the shipped task
    task = Path(treesynth_cas.__file__).parent / "data" / "table5_task.json"
    assert main(["check", "RR-(RR,R,R)", str(task), str(out)]) == 0
    assert f"{len(data['solutions'])} of {len(data['solutions'])} solution(s) verified" in capsys.readouterr().out
    # a damaged solution fails the check, naming where
    data["solutions"][0]["joints"][2]["screws"][0]["values"][1] += 0.1
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    assert main(["check", "RR-(RR,R,R)", str(task), str(bad)]) == 1
    assert "NOT verified" in capsys.readouterr().out


def test_solve_a_task_file(tmp_path, capsys):
    task = tmp_path / "t.json"
    assert main(["task", "RR", "--seed", "2", "-o", str(task)]) == 0
    capsys.readouterr()
    assert main(["solve", str(task), "--starts", "32", "--jobs", "1"]) == 0
    assert "RR, 3 positions: 2 distinct solution(s)" in capsys.readouterr().out


def test_solve_with_the_staged_method(tmp_path, capsys):
    out = tmp_path / "sols.json"
    assert main(["solve", "--method", "staged", "--starts", "2", "--jobs", "1", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "method staged" in text
    data = json.loads(out.read_text())
    assert len(data["solutions"]) >= 2 and data["search"]["method"] == "staged"
    assert all(sol["residual"] <= 1e-10 for sol in data["solutions"])
    task = Path(treesynth_cas.__file__).parent / "data" / "table5_task.json"
    assert main(["check", "RR-(RR,R,R)", str(task), str(out)]) == 0


@pytest.mark.parametrize("argv,words", [
    (["solve", "RR-(RR,R,R)"], "give TOPOLOGY and TASK.json"),
    (["solve", "RR", "nope.json"], "no such task file"),
    (["check", "RR", "nope.json", "x.json"], "no such task file"),
])
def test_solve_errors(argv, words, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


def test_solve_warns_on_other_positions(tmp_path, capsys):
    import numpy as np
    from treesynth_cas.task import random_unit_dq, task_dict, write_json
    rng = np.random.default_rng(1)
    task = tmp_path / "t4.json"
    write_json(task, task_dict("RR", {"E1": [random_unit_dq(rng, 1.0) for _ in range(4)]}))
    assert main(["solve", "RR", str(task), "--starts", "8", "--jobs", "1"]) == 0
    captured = capsys.readouterr()
    assert "the task has 4 positions and the topology takes m = 3" in captured.err
    assert "APPROXIMATE" in captured.out


def test_version_and_a_single_start(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.startswith("treesynth_cas ")
    assert main(["solve", "--starts", "1", "--jobs", "1"]) == 0
    assert "from 1 starts" in capsys.readouterr().out


def test_long_topologies_get_short_file_names(tmp_path, capsys):
    from treesynth_cas.equations import C_NAME_CHARS, c_name
    text = "R-(" + ",".join(["R"] * 40) + ")"
    name = c_name(text, 2)
    assert len(name) <= len("treesynth__m2") + C_NAME_CHARS and name.startswith("treesynth_Ro")
    assert c_name(text.replace("R)", "P)"), 2) != name
    assert main(["compile", text, "-m", "2", "-o", str(tmp_path)]) == 0
    assert (tmp_path / f"{name}.so").exists()


def test_a_solutions_file_carries_its_task(tmp_path, capsys):
    task = tmp_path / "t.json"
    out = tmp_path / "s.json"
    assert main(["task", "RR", "--seed", "4", "-o", str(task)]) == 0
    assert main(["solve", str(task), "--starts", "16", "--jobs", "1", "-o", str(out)]) == 0
    data = json.loads(out.read_text())
    import numpy as np     # the poses as read (normalised to the last digit)
    assert np.allclose(data["task"]["end_effectors"]["E1"],
                       json.loads(task.read_text())["end_effectors"]["E1"], atol=1e-15)
    capsys.readouterr()
    assert main(["check", "RR", str(out), str(out)]) == 0     # the file alone is enough
    assert "2 of 2 solution(s) verified" in capsys.readouterr().out
    mech = tmp_path / "t.mechanism.json"
    assert main(["check", "RR", str(mech), str(out)]) == 2
    assert "does not carry its task" in capsys.readouterr().err


def test_a_signal_a_library_swallowed_still_ends_the_command(monkeypatch, capsys):
    """SIGTERM raised inside a command whose callee catches every exception (as code in
    a library may): the signal was recorded, so the command does not report success."""
    import os
    import signal
    import time

    import treesynth_cas.cli as cli
    import treesynth_cas.cli.design as design

    def swallowing(args):
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(2)
        except KeyboardInterrupt:
            pass
        return 0
    monkeypatch.setattr(design, "cmd_parse", swallowing)
    assert cli.main(["parse", "RR"]) == 128 + signal.SIGTERM
    assert "interrupted (SIGTERM)" in capsys.readouterr().err
