"""Bad input of every kind: one message that says what and where, exit status 2, no
traceback, nothing written.  (Interruptions of real processes: test_signals.py.)"""

import copy
import json
import os
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from treesynth_cas.cli import main


def _run(argv, capsys):
    """(exit status, stderr) of the command run in this process; argparse's own
    errors (SystemExit) included."""
    try:
        code = main(argv)
    except SystemExit as e:
        code = e.code
    captured = capsys.readouterr()
    return code, captured.err


@pytest.fixture(scope="module")
def rr_files(tmp_path_factory):
    """A feasible RR task and its generating mechanism (a valid solutions file)."""
    d = tmp_path_factory.mktemp("rr")
    assert main(["task", "RR", "--seed", "1", "-o", str(d / "task.json")]) == 0
    return d / "task.json", d / "task.mechanism.json"


def _assert_one_message(code, err, words, lines=1):
    assert code == 2, err
    assert "Traceback" not in err
    assert words in err, err
    assert len(err.strip().splitlines()) <= lines, err


DEEP = "R-(" * 246 + "R" + ")" * 246


@pytest.mark.parametrize("argv,words,lines", [
    (["parse", "99999999999999999999R"], "column 1: a joint count of at most 64", 3),
    (["parse", "1" + "0" * 5000 + "R"], "longer than 1000 characters", 3),
    (["parse", "R" + "0" * 5000 + "R"], "longer than 1000 characters", 3),
    (["parse", "RR-(" + "9999R," * 3 + "R)"], "column 5: a joint count of at most 64", 3),
    (["parse", "33R-(33R,R)"], "column 6: more than 64 joints", 3),
    (["parse", DEEP], "column 51: forks nest more than 16 deep", 3),
    (["parse", "R\u0007"], "unexpected character '\\u0007'", 3),
    (["analyze", "R-(" + ",".join("R" * 11) + ")"], "at most 10", 1),
    (["parse", "RR", "--root", ""], "--root is empty", 1),
    (["solve", "--jobs", "-1"], "processes from 1 to 256, not -1", 1),
    (["solve", "--jobs", "0"], "processes from 1 to 256, not 0", 1),
    (["solve", "--seed", "-1"], "a seed from 0", 1),
    (["solve", "--starts", "0"], "starts from 1", 1),
    (["solve", "--starts", "9" * 5000], "starts from 1 to 1000000000, not a number of 5000", 1),
    (["solve", "--until-distinct", "0"], "a number of solutions from 1", 1),
    (["solve", "--until-distinct", "-3"], "a number of solutions from 1", 1),
    (["solve", "--time-limit", "nan"], "a time limit above 0", 1),
    (["solve", "--time-limit", "inf"], "a time limit above 0", 1),
    (["solve", "--time-limit", "-1"], "a time limit above 0", 1),
    (["solve", "-o", ""], "the output name is empty", 1),
    (["task", "RR", "--scale", "-1", "-o", "t.json"], "a scale above 0", 1),
    (["task", "RR", "--scale", "0", "-o", "t.json"], "a scale above 0", 1),
    (["task", "RR", "--scale", "nan", "-o", "t.json"], "a scale above 0", 1),
    (["task", "RR", "-m", "100000", "-o", "t.json"], "positions from 2 to 100, not 100000", 1),
    (["compile", "RR", "-m", "99999999999999999999", "-o", "g"], "positions from 2 to 100", 1),
    (["compile", "RR", "-o", "g", "--cflags", '-O2 "'], "No closing quotation", 1),
])
def test_bad_options_and_topologies(argv, words, lines, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, err = _run(argv, capsys)
    _assert_one_message(code, err, words, lines)
    assert list(tmp_path.iterdir()) == []
    assert "\u0007" not in err


def test_the_caret_stands_under_the_fault_after_a_newline(capsys):
    code, err = _run(["parse", "R-(R\nX)"], capsys)
    assert code == 2
    lines = err.splitlines()
    assert "column 6: unknown joint letter 'X'" in lines[0]
    assert lines[1] == "  R-(R\\nX)" and lines[2].index("^") == lines[1].index("X")


def _task_doc(path):
    return json.loads(Path(path).read_text())


def _mutate_task(kind, doc):
    d = copy.deepcopy(doc)
    if kind == "topology5":
        d["topology"] = 5
    elif kind == "topology_null":
        d["topology"] = None
    elif kind == "bad_topology":
        d["topology"] = "RR-(X)"
    elif kind == "translation_1e308":
        d["end_effectors"]["E1"][1] = {"quaternion": [1, 0, 0, 0], "translation": [1e308, 0, 0]}
    elif kind == "positions_1000":
        d["end_effectors"]["E1"] = d["end_effectors"]["E1"][:1] * 1000
    elif kind == "format":
        d["format"] = "treesynth-task/9"
    elif kind == "bool":
        d["end_effectors"]["E1"][0][3] = True
    return json.dumps(d)


@pytest.mark.parametrize("kind,text,words", [
    ("bytes", b"\xc3\x28", "not UTF-8 text"),
    ("deep", "[" * 100000 + "]" * 100000, "nests lists and objects more than"),
    ("int4301", '{"topology": "RR", "end_effectors": {"E1": [[' + "1" * 4301 + "]]}}",
     "an integer of 4301 digits"),
    ("int10^400", '{"topology": "RR", "end_effectors": {"E1": [[1' + "0" * 400 + "]]}}",
     "an integer of 401 digits"),
    ("float1e400", '{"topology": "RR", "end_effectors": {"E1": [[1e400, 0,0,0,0,0,0,0]]}}',
     "E1, pose 1: dual quaternion [w,x,y,z,dw,dx,dy,dz]: entry 1 is not finite (inf)"),
    ("dupkey", '{"topology": "RR", "topology": "R", "end_effectors": {}}',
     'duplicate key "topology"'),
    ("topology5", None, "topology must be a topology string"),
    ("topology_null", None, "topology must be a topology string"),
    ("bad_topology", None, "topology: invalid topology at column 5: unknown joint letter 'X'"),
    ("translation_1e308", None, "E1, pose 2: translation: entry 1 is 1e+308: beyond the bound"),
    ("positions_1000", None, "at most 100 positions"),
    ("format", None, "format is 'treesynth-task/9'"),
    ("bool", None, "E1, pose 1: dual quaternion [w,x,y,z,dw,dx,dy,dz]: entry 4 is true"),
])
def test_bad_task_files(kind, text, words, rr_files, capsys, tmp_path):
    task, _ = rr_files
    p = tmp_path / "bad.json"
    text = _mutate_task(kind, _task_doc(task)) if text is None else text
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    out = tmp_path / "out.json"
    code, err = _run(["solve", str(p), "-o", str(out)], capsys)
    _assert_one_message(code, err, words, lines=3)
    assert str(p) in err and not out.exists()


@pytest.mark.parametrize("make,words", [
    (lambda d: (os.mkfifo(d / "fifo.json"), d / "fifo.json")[1], "is a FIFO, not a regular file"),
    (lambda d: Path("/dev/zero"), "is a character device"),
    (lambda d: d, "is a directory"),
])
def test_task_files_that_are_not_files(make, words, capsys, tmp_path):
    code, err = _run(["solve", "RR", str(make(tmp_path))], capsys)
    _assert_one_message(code, err, words)


def _mutate_solutions(kind, doc):
    d = copy.deepcopy(doc)
    sol = d["solutions"][0]
    j = sol["joints"]
    sc = j[0]["screws"][0]
    if kind == "nan":
        sc["s"][0] = float("nan")
    elif kind == "null":
        sc["s0"][1] = None
    elif kind == "s4":
        sc["s"].append(0.0)
    elif kind == "string":
        sc["values"][0] = "1.0"
    elif kind == "bool":
        sc["values"][1] = False
    elif kind == "duplicate":
        j.append(copy.deepcopy(j[0]))
    elif kind == "unknown":
        j[1]["name"] = "R9"
    elif kind == "missing":
        del j[1]
    elif kind == "noname":
        del j[0]["name"]
    elif kind == "joints_not_list":
        sol["joints"] = {"R1": 1}
    elif kind == "empty":
        d["solutions"] = []
    elif kind == "screws":
        j[0]["screws"].append(copy.deepcopy(sc))
    elif kind == "values":
        sc["values"] = sc["values"][:1]
    elif kind == "format":
        d["format"] = "treesynth-task/1"
    elif kind == "topology":
        d["topology"] = "R-("
    elif kind == "positions":
        d["positions"] = 4
    elif kind == "type":
        j[0]["type"] = "P"
    elif kind == "kind":
        sc["kind"] = "H"
    elif kind == "not_object":
        d["solutions"][0] = [1, 2]
    elif kind == "s_zero":
        sc["s"] = [0, 0, 0]
    elif kind == "s_long":
        sc["s"] = [1e6, 0, 0]
    elif kind.startswith("search_"):
        d["search"] = {"search_list": [1], "search_str": "x"}[kind]
    elif kind == "combined_str":
        sol["combined"] = "abc"
    elif kind == "ref_joint":
        sol["partner"] = {"joints": ["R9"], "solution": 1}
    elif kind.startswith("ref_"):
        sol[kind.split("_")[1]] = {"joints": ["R1"], "solution": {
            "ref_partner_list": [1], "ref_combined_obj": {}, "ref_partner_big": 7,
            "ref_partner_bool": True}[kind]}
        if kind.startswith("ref_combined"):
            sol["combined"] = [sol["combined"]]
    return json.dumps(d, allow_nan=True)


@pytest.mark.parametrize("kind,words", [
    ("nan", "solution 1: R1, screw 1: s: entry 1 is not finite (nan)"),
    ("null", "solution 1: R1, screw 1: s0: entry 2 is null, not a number"),
    ("s4", "solution 1: R1, screw 1: s: expected a list of 3 numbers"),
    ("string", 'solution 1: R1, screw 1: values: entry 1 is "1.0", not a number'),
    ("bool", "solution 1: R1, screw 1: values: entry 2 is false, not a number"),
    ("duplicate", "solution 1: joint R1 appears twice"),
    ("unknown", "solution 1: RR has no joint R9 (its joints: R1, R2)"),
    ("missing", "solution 1: no joint R2"),
    ("noname", "solution 1: joint 1: an object with a 'name' string"),
    ("joints_not_list", "solution 1: a solution is an object with a list 'joints'"),
    ("empty", "the file lists no solutions"),
    ("screws", "solution 1: R1: a revolute joint has 1 primitive screw(s) (R)"),
    ("values", "solution 1: R1, screw 1: values: expected a list of 2 numbers"),
    ("format", "not a solutions file"),
    ("topology", "topology: invalid topology at column 4"),
    ("positions", "the solutions are for 4 positions, the task has 3"),
    ("type", "solution 1: R1 is a R joint in RR, not P"),
    ("kind", "solution 1: R1, screw 1: kind must be 'R', not H"),
    ("not_object", "solution 1: a solution is an object with a list 'joints'"),
])
def test_bad_solutions_files(kind, words, rr_files, capsys, tmp_path):
    task, mech = rr_files
    p = tmp_path / "sols.json"
    p.write_text(_mutate_solutions(kind, _task_doc(mech)))
    code, err = _run(["check", "RR", str(task), str(p)], capsys)
    _assert_one_message(code, err, words, lines=3)
    assert str(p) in err


# what no consumer of a solutions file may take: each gives one line, whatever reads it
_NOT_MECHANISMS = [
    ("s_zero", "solution 1: R1, screw 1: s = [0, 0, 0] is not a unit direction (|s| = 0"),
    ("s_long", "solution 1: R1, screw 1: s = [1e+06, 0, 0] is not a unit direction"),
    ("search_list", "'search' must be an object, not [1]"),
    ("search_str", "'search' must be an object, not \\\"x\\\""),
    ("combined_str", "solution 1: 'combined' must be a list of parts"),
    ("ref_partner_list", "solution 1: partner: 'solution' must be a solution number from 1 to 1"),
    ("ref_combined_obj", "solution 1: combined part 1: 'solution' must be a solution number"),
    ("ref_partner_big", "solution 1: partner: 'solution' must be a solution number from 1 to 1"),
    ("ref_partner_bool", "solution 1: partner: 'solution' must be a solution number"),
    ("ref_joint", "solution 1: partner: 'joints' must be a list of the topology's joint names"),
]


@pytest.mark.parametrize("command", ["check", "rank", "export", "plot"])
@pytest.mark.parametrize("kind,words", _NOT_MECHANISMS)
def test_what_is_not_a_mechanism_is_refused_by_every_command(kind, words, command, rr_files,
                                                             capsys, tmp_path):
    """A joint with s = 0, or references that name no solution: one line from every
    command that reads the file, nothing written (export wrote nan, plot and rank
    raised)."""
    task, mech = rr_files
    p = tmp_path / "sols.json"
    p.write_text(_mutate_solutions(kind, _task_doc(mech)))
    before = p.read_bytes()
    out = tmp_path / "out.png"
    argv = {"check": ["check", "RR", str(task), str(p)],
            "rank": ["rank", str(p), "--by", "travel", "--task", str(task)],
            "export": ["export", str(p), "--task", str(task), "--format", "urdf", "-o", str(out)],
            "plot": ["plot", str(p), "--task", str(task), "-o", str(out)]}[command]
    code, err = _run(argv, capsys)
    _assert_one_message(code, err, words, lines=1)
    assert p.read_bytes() == before and not out.exists()


def test_the_valid_solutions_file_checks(rr_files, capsys):
    task, mech = rr_files
    code, err = _run(["check", "RR", str(task), str(mech)], capsys)
    assert code == 0 and err == ""


@pytest.mark.parametrize("target,words", [
    ("DIR", "names a directory; give a file name"),
    ("DIR/newout/", "names a directory; give a file name"),
    ("FILE/x", "is not a directory"),
    ("/dev/null", "is a character device; only a regular file is replaced"),
    ("/proc/version", "cannot write here"),
])
def test_an_output_that_cannot_be_written_is_found_before_the_run(target, words, capsys,
                                                                  tmp_path):
    (tmp_path / "file").write_text("x")
    target = target.replace("DIR", str(tmp_path)).replace("FILE", str(tmp_path / "file"))
    for argv in (["solve", "--starts", "4", "--jobs", "1", "-o", target],
                 ["task", "RR", "-o", target]):
        code, err = _run(argv, capsys)
        _assert_one_message(code, err, words)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_compile_into_a_file_is_refused(capsys, tmp_path):
    (tmp_path / "file").write_text("x")
    code, err = _run(["compile", "RR", "-o", str(tmp_path / "file")], capsys)
    _assert_one_message(code, err, "is a file; -o names the directory to write")


def test_a_late_write_failure_keeps_the_results(capsys, tmp_path, monkeypatch):
    """The disk fills during the run: the results are printed and written elsewhere,
    the message says where."""
    import treesynth_cas.cli.solve as cli
    real = cli.write_json
    asked = tmp_path / "sols.json"

    def full(path, data):
        if Path(path) == asked:
            raise cli.FileError(f"{path}: cannot write: No space left on device")
        return real(path, data)
    monkeypatch.setattr(cli, "write_json", full)
    monkeypatch.chdir(tmp_path)
    code = main(["solve", "--starts", "16", "--jobs", "1", "-o", str(asked)])
    captured = capsys.readouterr()
    assert code == 1
    assert f"{asked}: cannot write: No space left on device; the solutions are in" in captured.err
    where = Path(captured.err.split("the solutions are in ")[1].split(" instead")[0])
    data = json.loads(where.read_text())
    assert data["search"]["starts"] == 16 and len(data["solutions"]) >= 1
    assert re.search(r"^solution 1: (reached from|made of) ", captured.out, re.M)


# -- random documents: never a traceback ----------------------------------------------

_json = st.recursive(
    st.none() | st.booleans() | st.integers(-10 ** 30, 10 ** 30) | st.floats(allow_nan=True)
    | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                max_size=4),
    max_leaves=20)


def _paths(doc, prefix=()):
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, prefix + (i,))


@st.composite
def _damaged(draw, doc):
    """A valid document with one part replaced by random JSON (or the whole of it)."""
    doc = copy.deepcopy(doc)
    paths = list(_paths(doc))
    where = draw(st.sampled_from(paths))
    new = draw(_json)
    if not where:
        return new
    parent = doc
    for k in where[:-1]:
        parent = parent[k]
    parent[where[-1]] = new
    return doc


@pytest.mark.parametrize("which,command", [("task", "check"), ("solutions", "check"),
                                           ("solutions", "rank"), ("solutions", "export")])
def test_random_documents_give_one_message_or_success(which, command, rr_files,
                                                      tmp_path_factory):
    task, mech = rr_files
    valid = _task_doc(task if which == "task" else mech)
    if which == "solutions":        # with what solve writes beside the joints
        valid["search"] = {"method": "oriented", "starts": 1, "stopped": "starts"}
        valid["solutions"].append(copy.deepcopy(valid["solutions"][0]))
        valid["solutions"][1]["partner"] = {"joints": ["R2"], "solution": 1}
        valid["solutions"][0]["combined"] = [{"joints": ["R1"], "solution": 2},
                                            {"joints": ["R2"], "solution": 2}]
    folder = tmp_path_factory.mktemp("fuzz")

    @given(_damaged(valid))
    @settings(max_examples=60, deadline=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    def check(doc):
        p = folder / "doc.json"
        p.write_text(json.dumps(doc, allow_nan=True))
        argv = {"check": ["check", "RR"] + ([str(p), str(mech)] if which == "task"
                                            else [str(task), str(p)]),
                "rank": ["rank", str(p), "--by", "travel", "--task", str(task), "-o",
                         str(folder / "ranked.json")],
                "export": ["export", str(p), "--task", str(task), "--format", "mjcf", "-o",
                           str(folder / "m.xml")]}[command]
        import contextlib
        import io
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = main(argv)
            except SystemExit as e:
                code = e.code
        text = err.getvalue()
        assert code in (0, 1, 2), text
        assert "Traceback" not in text
        if code == 2:
            assert text.startswith(f"treesynth {command}: ") and \
                len(text.strip().splitlines()) <= 3
    check()


@pytest.mark.parametrize("command", ["export", "rank", "plot"])
def test_a_task_the_solutions_do_not_reach_is_said(command, rr_files, capsys, tmp_path):
    """--task naming another task than the one solved: the command does its work on the
    joints as they are, with one warning line giving the worst residual."""
    task, mech = rr_files
    other = tmp_path / "other.json"
    assert main(["task", "RR", "--seed", "2", "-o", str(other)]) == 0
    capsys.readouterr()
    out = tmp_path / ("m.png" if command == "plot" else "out.json")
    argv = {"export": ["export", str(mech), "--task", str(other), "--format", "dh", "-o", str(out)],
            "rank": ["rank", str(mech), "--by", "travel", "--task", str(other), "-o", str(out)],
            "plot": ["plot", str(mech), "--task", str(other), "-o", str(out)]}[command]
    code, err = _run(argv, capsys)
    assert code == 0 and out.exists()
    assert re.fullmatch(r"treesynth \w+: warning: (solution 1 does not|1 of 1 solution\(s\) "
                        r"\(1\) do not) reach the task of \S+other.json \(largest residual "
                        r"[0-9.]+e[-+]\d+, solution 1's row \S+; verified solutions are at "
                        r"1e-10\): the joints are used as they are\n", err), err
    # its own task: no word
    code, err = _run([a if a != str(other) else str(task) for a in argv], capsys)
    assert code == 0 and err == ""


# -- the standard output and the warnings, as a real process has them --------------------

def _process(argv, tmp_path, stdout, env=None):
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", "treesynth_cas.cli", *argv], cwd=tmp_path,
                          stdout=stdout, stderr=subprocess.PIPE, text=True, timeout=240,
                          env=env)


@pytest.mark.parametrize("argv", [["solve", "--until-distinct", "1", "--jobs", "1", "-o", "s.json"],
                                  ["parse", "RR"], ["analyze", "RR"]])
def test_a_full_standard_output_is_exit_1_not_bad_input(argv, tmp_path):
    """stdout on /dev/full: the command does its work (the file is written whole), says
    in one line that its output could not be written, exit 1 -- not 2, bad input's."""
    with open("/dev/full", "w") as full:
        run = _process(argv, tmp_path, full)
    assert run.returncode == 1, run.stderr
    assert run.stderr == (f"treesynth {argv[0]}: cannot write to the standard output: "
                          "No space left on device\n")
    if "-o" in argv:
        assert json.loads((tmp_path / "s.json").read_text())["solutions"]


def test_every_warning_line_names_the_command(tmp_path):
    """A cache that cannot be written (its folder is a file): the warning begins with the
    command's name like every other line (it began ': warning:' on a full disk)."""
    import subprocess
    blocker = tmp_path / "file"
    blocker.write_text("")
    env = dict(os.environ, TREESYNTH_CACHE=str(blocker / "cache"))
    run = _process(["solve", "--until-distinct", "1", "--jobs", "1"], tmp_path,
                   subprocess.DEVNULL, env)
    assert run.returncode == 0, run.stderr
    lines = run.stderr.strip().splitlines()
    assert lines and all(line.startswith("treesynth solve: warning: ") for line in lines), lines
