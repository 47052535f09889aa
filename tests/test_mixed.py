"""Mixed tasks solved (issue 32, equations/mixed.py): poses with velocities and
accelerations.  The generating mechanism, with its rates, is among the solutions of random
mixed tasks of RR, 3R, RR-(RR,R,R) and a tree with P and C; every solution of a solve has,
in pinocchio's own forward kinematics (its URDF export moved with the solution's screw
rates), the task's velocities and classical accelerations at every tip; `check` verifies
the rows and refuses rates that are wrong."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from treesynth_cas.cli import main
from treesynth_cas.equations import compile
from treesynth_cas.equations.mixed import compile_mixed
from treesynth_cas.equations.rates import feasible_mixed_task
from treesynth_cas.solver import solve
from treesynth_cas.solver.identity import canonical, same_mechanism
from treesynth_cas.task import Task, task_scale

_spec = importlib.util.spec_from_file_location("helpers", Path(__file__).with_name("helpers.py"))
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)
pinocchio_rate_error = helpers.pinocchio_rate_error


@pytest.mark.parametrize("topology, m, V, A, starts", [
    ("RR", 2, 1, 0, 32), ("3R", 3, 1, 1, 64), ("RR-(RR,R,R)", 2, 1, 0, 32),
    ("RP-(C,R)", 2, 1, 0, 32), ("ER", 2, 1, 1, 32)])
def test_the_generating_mechanism_is_found_with_its_rates(topology, m, V, A, starts):
    for seed in (0,):
        pose_system = compile(topology, m)
        x, poses, rates, qd, qdd = feasible_mixed_task(pose_system, V, A, seed=seed)
        s = compile_mixed(topology, m, rates.velocity_positions, rates.acceleration_positions)
        assert s.square and s.exact
        xg = np.concatenate([x] + [qd[k] for k in rates.velocity_positions]
                            + [qdd[k] for k in rates.acceleration_positions])
        task = s.task_vector(poses, rates)
        assert np.abs(np.asarray(s.residual(xg, task))).max() < 1e-12
        out = solve(s, Task(topology, poses, rates=rates), starts=starts, jobs=1, seed=seed)
        key = canonical(s, xg)
        hit = [sol for sol in out.solutions
               if same_mechanism(key, canonical(s, sol.x), task_scale(poses))]
        assert hit, (topology, seed, len(out))
        qd_found, qdd_found = s.rate_columns(hit[0].x)
        # the rates of the same description (its lines' signs as the generator's)
        got = s.x_from_mechanism(s.mechanism(hit[0].x))
        assert np.abs(np.asarray(s.residual(got, task))).max() < 1e-9
        assert len(qd_found) == V and len(qdd_found) == A


@pytest.mark.parametrize("topology, argv", [("3R", ["--velocities", "1", "--accelerations", "1"]),
                                            ("RR-(RR,R,R)", ["--velocities", "1"])])
def test_every_solution_of_a_solve_has_the_task_s_rates_in_pinocchio(topology, argv, tmp_path,
                                                                     capsys):
    from treesynth_cas.task import load_task
    task_file, sols = tmp_path / "t.json", tmp_path / "s.json"
    assert main(["task", topology, "-o", str(task_file), "--seed", "3", *argv]) == 0
    assert main(["solve", str(task_file), "--starts", "32", "--jobs", "1", "-o", str(sols)]) == 0
    data = json.loads(sols.read_text())
    assert data["task"]["velocities"] and data["solutions"]
    task = load_task(sols)
    for sol in data["solutions"]:
        assert pinocchio_rate_error(topology, task, sol["joints"]) < 1e-9
    capsys.readouterr()
    assert main(["check", topology, str(task_file), str(sols)]) == 0
    out = capsys.readouterr().out
    assert "velocity and acceleration rows" in out and " 0 of" not in out
    sc = data["solutions"][0]["joints"][0]["screws"][0]
    sc["rates"][0][1] += 0.1                    # a wrong rate: not verified
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    assert main(["check", topology, str(task_file), str(bad)]) == 1
    del sc["rates"]
    bad.write_text(json.dumps(data))
    assert main(["check", topology, str(task_file), str(bad)]) == 2
    assert "its screws give no rates at position" in capsys.readouterr().err


def test_a_mixed_task_below_its_count_is_refused(tmp_path, capsys):
    """Below m the designs are a family; a mixed task is not solved so (yet), and says why."""
    task_file = tmp_path / "t.json"
    assert main(["task", "3R", "--positions", "2", "--velocities", "1", "-o", str(task_file)]) == 0
    capsys.readouterr()
    assert main(["solve", str(task_file)]) == 2
    err = capsys.readouterr().err
    assert "2 positions, 1 velocities and 0 accelerations" in err and "--velocities 1" in err
    assert "fewer than the topology's m" in err and "Traceback" not in err


def _over_task(tmp_path, nudge: float = 0.0):
    """RR-(RR,R,R) at 3 poses (its m) and a velocity of every tip at position 1: one
    condition more than m.  The generator reaches it; ``nudge`` moves E1's velocity off."""
    from treesynth_cas.task import task_dict
    x, poses, rates, qd, _ = feasible_mixed_task(compile("RR-(RR,R,R)", 3), 1, 0, seed=4)
    data = task_dict("RR-(RR,R,R)", poses)
    data["velocities"] = {ee: [[k, [float(c) for c in v]] for k, v in vs.items()]
                          for ee, vs in rates.velocities.items()}
    data["velocities"]["E1"][0][1][3] += nudge
    path = tmp_path / f"over{nudge}.json"
    path.write_text(json.dumps(data))
    return path, np.concatenate([x, qd[1]])


def test_a_mixed_task_above_its_count_is_solved_in_the_least_squares_sense(tmp_path, capsys):
    """More conditions than m: the designs are approximate, the closest first, each with how
    far it is from every pose and from every velocity (the design's own tip's frame
    velocity against the task's).  A task its generator reaches gives it back, exact; a
    velocity nudged off gives designs near it that miss by a little, every axis a line."""
    from treesynth_cas.task import load_task
    path, xg = _over_task(tmp_path)
    out_file = tmp_path / "s.json"
    assert main(["solve", str(path), "--starts", "32", "--jobs", "1", "-o", str(out_file)]) == 0
    said = capsys.readouterr().out
    assert "APPROXIMATE" in said and "off the rates" in said
    data = json.loads(out_file.read_text())
    first = data["solutions"][0]
    assert first["approximate"] and first["residual"] < 1e-10
    assert first["errors"]["rates"]["all"]["linear_velocity_worst"] < 1e-9
    task = load_task(str(path))
    s = compile_mixed("RR-(RR,R,R)", 3, [1])
    key = canonical(s, xg)
    assert same_mechanism(key, canonical(s, s.x_from_mechanism(first["joints"])),
                          task_scale(task.poses))
    nudged, _ = _over_task(tmp_path, 0.05)
    assert main(["solve", str(nudged), "--starts", "32", "--jobs", "1", "-o", str(out_file)]) == 0
    data = json.loads(out_file.read_text())
    e = data["solutions"][0]["errors"]
    assert 1e-6 < data["solutions"][0]["residual"] < 0.05
    assert 0 < e["rates"]["all"]["linear_velocity_worst"] < 0.05
    assert e["all"]["position_worst"] < 0.05
    for entry in data["solutions"]:            # every axis a line: |s| = 1, s . s0 = 0
        for j in entry["joints"]:
            sc = j["screws"][0]
            assert abs(np.linalg.norm(sc["s"]) - 1) < 1e-9 and abs(np.dot(sc["s"], sc["s0"])) < 1e-9



def test_the_pictures_exports_and_report_take_a_mixed_solutions_file(tmp_path, capsys):
    """`plot` draws an arrow for each given velocity (in the panels of its positions);
    `export`, `rank` and `report` read the file as the poses' mechanisms."""
    pytest.importorskip("matplotlib")
    from treesynth_cas.plot import mechanism_figure
    from treesynth_cas.task import load_task
    task_file, sols = tmp_path / "t.json", tmp_path / "s.json"
    assert main(["task", "3R", "--positions", "3", "--velocities", "2", "-o", str(task_file)]) == 0
    assert main(["solve", str(task_file), "--starts", "8", "--jobs", "1", "-o", str(sols)]) == 0
    task = load_task(sols)
    joints = json.loads(sols.read_text())["solutions"][0]["joints"]
    fig = mechanism_figure(compile("3R", 3).topology, joints, task.poses, rates=task.rates)
    panels = [ax for ax in fig.axes if ax.name == "3d"]
    given = [any(t.get_text().strip() == "v E1" for t in ax.texts) for ax in panels]
    assert given == [k in task.rates.velocity_positions for k in (1, 2, 3)]
    for argv in (["plot", str(sols), "-o", str(tmp_path / "m.png")],
                 ["export", str(sols), "--format", "mjcf", "-o", str(tmp_path / "m.xml")],
                 ["rank", str(sols), "--by", "travel"],
                 ["report", str(sols), "-o", str(tmp_path / "r.html")]):
        assert main(argv) == 0, argv


def test_the_api_compiles_and_solves_a_mixed_task(tmp_path):
    import treesynth_cas as ts
    from treesynth_cas.task import load_task
    assert main(["task", "RR", "--velocities", "1", "-o", str(tmp_path / "t.json")]) == 0
    task = load_task(tmp_path / "t.json")
    s = ts.compile("RR", task.m, velocities=task.rates.velocity_positions)
    out = ts.solve(s, task, starts=16, jobs=1)
    assert len(out) >= 1 and all(sol.residual <= 1e-10 for sol in out.solutions)
    assert "rates" in s.mechanism(out.solutions[0].x)[0]["screws"][0]


def test_a_mixed_task_with_design_constraints(tmp_path, capsys):
    """The planar RR (both axes along z): m = 5 by rank with its constraints, so 4 poses
    and a velocity; its solutions verified, rates included, and checked in pinocchio."""
    from treesynth_cas.task import load_task
    cons = ["--constraint", "direction R1 0 0 1", "--constraint", "direction R2 0 0 1"]
    assert main(["analyze", "RR", *cons, "--velocities", "1"]) == 0
    assert "positions: 4 (4 + 1 + 0 = m = 5)" in capsys.readouterr().out
    task_file, sols = tmp_path / "t.json", tmp_path / "s.json"
    assert main(["task", "RR", *cons, "--velocities", "1", "-o", str(task_file)]) == 0
    assert main(["solve", str(task_file), "--starts", "16", "--jobs", "1", "-o", str(sols)]) == 0
    assert main(["check", "RR", str(task_file), str(sols)]) == 0
    task = load_task(sols)
    for sol in json.loads(sols.read_text())["solutions"]:
        assert pinocchio_rate_error("RR", task, sol["joints"]) < 1e-9


def test_compile_writes_a_mixed_system_whose_manifest_names_its_layout(tmp_path, capsys):
    """`compile --velocities --accelerations`: the rate rows sit where `task` puts them; the
    manifest records those positions, and `load` makes the same mixed system again from it
    (every name of x, task and r; no CasADi graph), which reaches the task's generator."""
    from treesynth_cas.codegen import load
    from treesynth_cas.equations.mixed import MixedSystem
    from treesynth_cas.task import load_task
    out, t = tmp_path / "c", tmp_path / "t.json"
    assert main(["compile", "3R", "--velocities", "1", "--accelerations", "1", "-o", str(out)]) == 0
    said = capsys.readouterr().out
    assert "velocity rows at positions 1, acceleration rows at 1" in said
    man = json.loads((out / "manifest.json").read_text())
    assert man["velocity_positions"] == [1] and man["acceleration_positions"] == [1]
    assert man["m"] == 3 and "R1.qd1" in man["x_names"] and "R3.qdd1" in man["x_names"]
    assert "E1.a1.dz" in man["r_names"] and "E1.A1[5]" in man["task_names"]
    loaded = load(out)
    built = compile_mixed("3R", 3, [1], [1])
    assert isinstance(loaded, MixedSystem) and loaded.exact and loaded.square
    for key in ("x_names", "task_names", "r_names", "x_position", "r_position",
                "rate_rotational"):
        assert getattr(loaded.layout, key) == getattr(built.layout, key), key
    assert main(["task", "3R", "--velocities", "1", "--accelerations", "1", "-o", str(t)]) == 0
    capsys.readouterr()
    task = load_task(t)
    mech = json.loads(t.with_suffix(".mechanism.json").read_text())["solutions"][0]["joints"]
    xg = loaded.x_from_mechanism(mech)
    r = np.asarray(loaded.residual(xg, loaded.task_vector(task.poses, task.rates))).ravel()
    assert np.abs(r).max() < 1e-10


def test_a_mixed_system_comes_from_the_cache_without_its_graph(tmp_path, monkeypatch, capsys):
    """The second solve of a mixed task loads its compiled system (a manifest with the
    rates' positions) instead of building the CasADi graph again."""
    import treesynth_cas.equations.mixed as mixed
    monkeypatch.setenv("TREESYNTH_CACHE", str(tmp_path / "cache"))
    t = tmp_path / "t.json"
    assert main(["task", "RR", "--velocities", "1", "-o", str(t)]) == 0
    assert main(["solve", str(t), "--starts", "8", "--jobs", "1", "-o",
                 str(tmp_path / "a.json")]) == 0
    monkeypatch.setattr(mixed, "compile_mixed",
                        lambda *a, **k: pytest.fail("the graph was built again"))
    assert main(["solve", str(t), "--starts", "8", "--jobs", "1", "-o",
                 str(tmp_path / "b.json")]) == 0
    assert main(["check", "RR", str(t), str(tmp_path / "b.json")]) == 0
    said = capsys.readouterr().out
    assert "NOT verified" not in said and "velocity and acceleration rows" in said


@pytest.mark.parametrize("topology, distinct", [("3R-(3R,3R,3R)", 1), ("RR-(RR,R,R)", 2),
                                                ("RP-(C,R)", 2)])
def test_paths_of_one_shape_share_their_rate_functions(topology, distinct):
    """The fingers of a hand have one set of rate kernels, so the generated C has it once."""
    from treesynth_cas.equations.rates import path_rate_functions
    fns = {id(f[2]) for f in path_rate_functions(compile(topology, 2))}
    assert len(fns) == distinct


def test_motion_conditions_judge_the_designs_of_a_mixed_task(tmp_path, capsys):
    """--joint-range and --max-step on a mixed task: every design is judged (its margins and
    whether it meets them in the file, the ones that meet them first) and keeps its rates."""
    t, s = tmp_path / "t.json", tmp_path / "s.json"
    assert main(["task", "RR-(RR,R,R)", "--velocities", "1", "-o", str(t), "--seed", "2"]) == 0
    assert main(["solve", str(t), "--starts", "16", "--jobs", "1", "--max-step", "2.0",
                 "--joint-range", "R1", "-120", "120", "-o", str(s)]) == 0
    out = capsys.readouterr().out
    assert "motion conditions (R1 within [-120, 120], steps <= 2)" in out
    data = json.loads(s.read_text())
    assert data["conditions"]["max_step"] == 2.0
    meets = [e["meets"] for e in data["solutions"]]
    assert meets == sorted(meets, reverse=True)                 # those that meet them first
    assert all("margins" in e and e["joints"][0]["screws"][0]["rates"] for e in data["solutions"])
    assert main(["check", "RR-(RR,R,R)", str(t), str(s)]) == 0


def _in_time(rates, c):
    """The same motion with time measured in units c times as long: velocities times c,
    accelerations times c^2."""
    from treesynth_cas.twists import Rates
    return Rates({e: {k: np.asarray(v) * c for k, v in d.items()}
                  for e, d in rates.velocities.items()},
                 {e: {k: np.asarray(v) * c * c for k, v in d.items()}
                  for e, d in rates.accelerations.items()})


def test_the_time_unit_is_the_fastest_end_effector_s():
    """tau: the fastest tip turns a radian, or crosses the task's size, in one tau; or
    reaches that from rest (accelerations alone); 1 where nothing moves."""
    from treesynth_cas.twists import Rates
    s = compile_mixed("RR", 2, [1], [1])
    _, poses, rates, _, _ = feasible_mixed_task(compile("RR", 2), 1, 1, seed=4)
    tau = s.time_unit(s.task_vector(poses, rates))
    assert s.time_unit(s.task_vector(poses, _in_time(rates, 3.0))) == pytest.approx(tau / 3)
    still = Rates({"E1": {1: np.zeros(6)}}, {"E1": {1: np.array([0, 0, 4.0, 0, 0, 0])}})
    assert s.time_unit(s.task_vector(poses, still)) == pytest.approx(0.5)
    at_rest = Rates({"E1": {1: np.zeros(6)}}, {"E1": {1: np.zeros(6)}})
    assert s.time_unit(s.task_vector(poses, at_rest)) == 1.0
    w = s.rate_weights(s.task_vector(poses, rates))
    assert list(np.unique(w)) == sorted({1.0, tau, tau * tau})


@pytest.mark.parametrize("topology, m, V, A", [("3R", 3, 1, 1), ("RR-(RR,R,R)", 2, 1, 0)])
def test_a_task_written_in_other_time_units_has_the_same_solutions(topology, m, V, A):
    """Velocities 4 times and accelerations 16 times larger (the task in quarter-units of
    time) give the same mechanisms, from the same starts, with rates 4 and 16 times larger:
    the solver measures the rate rows in the task's own time unit."""
    x, poses, rates, qd, qdd = feasible_mixed_task(compile(topology, m), V, A, seed=2)
    s = compile_mixed(topology, m, rates.velocity_positions, rates.acceleration_positions)
    runs = [solve(s, Task(topology, poses, rates=r), starts=24, jobs=1, seed=5)
            for r in (rates, _in_time(rates, 4.0))]
    assert len(runs[0]) == len(runs[1]) > 0
    for a, b in zip(*(sorted(run.solutions, key=lambda sol: sol.first_start) for run in runs)):
        assert a.first_start == b.first_start
        assert same_mechanism(canonical(s, a.x), canonical(s, b.x), task_scale(poses))
        (qa, qda), (qb, qdb) = s.rate_columns(a.x), s.rate_columns(b.x)
        for k in qa:
            assert np.allclose(qb[k], 4 * qa[k], atol=1e-8)
        for k in qda:
            assert np.allclose(qdb[k], 16 * qda[k], atol=1e-7)


def _largest(entry, key, size):
    """The largest |rate| of a design in a solutions file (slides over the task's size)."""
    return max(abs(v) / (size if sc["kind"] == "P" else 1.0)
               for j in entry["joints"] for sc in j["screws"] for _, v in sc.get(key, []))


@pytest.mark.parametrize("topology, argv, flag, key", [
    ("RR-(RR,R,R)", ["--velocities", "1"], "--max-rate", "rates"),
    ("ER", ["--velocities", "1", "--accelerations", "1", "--positions", "2"],
     "--max-acceleration", "accelerations")])
def test_rate_limits_judge_the_designs_by_their_fastest_joint(topology, argv, flag, key,
                                                                tmp_path, capsys):
    """--max-rate and --max-acceleration (a joint's speed and acceleration limits): each
    design's margin is the limit less its fastest joint's |rate| in the written file
    (slides over the task's size), named by joint and position; those within it first."""
    from treesynth_cas.task import load_task, task_size
    t, s = tmp_path / "t.json", tmp_path / "s.json"
    assert main(["task", topology, *argv, "-o", str(t), "--seed", "1"]) == 0
    assert main(["solve", str(t), "--starts", "24", "--jobs", "1", "-o", str(s)]) == 0
    size = task_size(load_task(str(t)).poses)
    fastest = sorted(_largest(e, key, size) for e in json.loads(s.read_text())["solutions"])
    assert len(fastest) >= 2
    limit = (fastest[0] + fastest[-1]) / 2
    capsys.readouterr()
    assert main(["solve", str(t), "--starts", "24", "--jobs", "1", "-o", str(s),
                 flag, str(limit)]) == 0
    data = json.loads(s.read_text())
    label = flag[2:].replace("-", " ")
    within = sum(v <= limit for v in fastest)
    assert f"{within} of {len(fastest)} design(s) meet them" in capsys.readouterr().out
    for e in data["solutions"]:
        m = e["margins"][label]
        assert m["margin"] == pytest.approx(limit - _largest(e, key, size), abs=1e-12)
        assert e["meets"] == (m["margin"] >= 0) and m["joint"] and m["position"] >= 1
    meets = [e["meets"] for e in data["solutions"]]
    assert meets == sorted(meets, reverse=True) and 0 < sum(meets) < len(meets)


@pytest.mark.parametrize("argv, words", [
    (["--max-rate", "2"], "max rate judges the joints' rates at the task's velocities, and the "
                          "task gives none"),
    (["--max-acceleration", "2"], "the task's accelerations, and the task gives none")])
def test_a_rate_limit_without_the_task_s_rates_is_refused(argv, words, tmp_path, capsys):
    t = tmp_path / "t.json"
    kind = ["--velocities", "1"] if "--max-acceleration" in argv else ["-m", "3"]
    assert main(["task", "RR-(RR,R,R)", *kind, "-o", str(t)]) == 0
    capsys.readouterr()
    assert main(["solve", str(t), "--starts", "2", *argv]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err and str(t) in err


@pytest.mark.parametrize("value, code, words", [
    (1.0, 0, None), (-1, 2, "max rate: the largest rate must be above 0, not -1"),
    ("fast", 2, "max rate: the largest rate must be a finite number, not 'fast'")])
def test_a_task_file_s_rate_limit(value, code, words, tmp_path, capsys):
    """A task file's "conditions": {"max_rate": ...} judges the designs as the option does,
    and a bad one is one line naming the file and the key."""
    t, s = tmp_path / "t.json", tmp_path / "s.json"
    assert main(["task", "RR-(RR,R,R)", "--velocities", "1", "-o", str(t), "--seed", "4"]) == 0
    data = json.loads(t.read_text())
    data["conditions"] = {"max_rate": value}
    t.write_text(json.dumps(data))
    capsys.readouterr()
    assert main(["solve", str(t), "--starts", "8", "--jobs", "1", "-o", str(s)]) == code
    if code:
        err = capsys.readouterr().err
        assert words in err and str(t) in err and "Traceback" not in err
    else:
        assert all("max rate" in e["margins"] for e in json.loads(s.read_text())["solutions"])


def test_a_part_solved_again_carries_its_rates():
    """A root's parts (the wrist RR, the finger RR) are solved again with their joints'
    rates among their columns, and the combinations take each joint's rates with its
    lines: 3 starts give every solution they can, each of which holds the task's rows
    through its written mechanism.  Without the parts, the same starts give 1 or 2."""
    x, poses, rates, _, _ = feasible_mixed_task(compile("RR-(RR,R,R)", 2), 1, 0, seed=0)
    s = compile_mixed("RR-(RR,R,R)", 2, rates.velocity_positions, rates.acceleration_positions)
    L = s.layout
    assert set(L.columns("R1")) >= set(range(L.n_x)[L.rate_track("R1")])
    task = Task("RR-(RR,R,R)", poses, rates=rates)
    alone = solve(s, task, starts=3, jobs=1, seed=0, partners=False, combine=False)
    out = solve(s, task, starts=3, jobs=1, seed=0)
    assert len(out) >= 6 > len(alone)
    assert any(sol.partner for sol in out.solutions) and any(sol.combined for sol in out.solutions)
    tv = s.task_vector(poses, rates)
    for sol in out.solutions:
        back = s.x_from_mechanism(s.mechanism(sol.x))
        assert np.abs(np.asarray(s.residual(back, tv))).max() < 1e-9


def test_designs_are_ranked_and_reported_by_their_fastest_joint(tmp_path, capsys):
    """`rank --by speed` (and `solve --sort speed`) orders a mixed task's designs by their
    fastest joint rate, read from the file's own rates; the report's table has the column;
    a pose task's designs have no rates, and the order is refused by name."""
    from treesynth_cas.task import load_task, task_size
    t, s, page = tmp_path / "t.json", tmp_path / "s.json", tmp_path / "r.html"
    assert main(["task", "RR-(RR,R,R)", "--velocities", "1", "-o", str(t), "--seed", "5"]) == 0
    assert main(["solve", str(t), "--starts", "16", "--jobs", "1", "-o", str(s)]) == 0
    assert main(["rank", str(s), "--by", "speed", "--in-place"]) == 0
    assert "fastest" in capsys.readouterr().out
    size = task_size(load_task(str(t)).poses)
    got = [_largest(e, "rates", size) for e in json.loads(s.read_text())["solutions"]]
    assert got == sorted(got) and got[0] < got[-1]
    assert main(["report", str(s), "-o", str(page)]) == 0
    assert '"key":"fastest_rate"' in page.read_text()
    p, ps = tmp_path / "p.json", tmp_path / "ps.json"
    assert main(["task", "RR-(RR,R,R)", "-o", str(p)]) == 0
    assert main(["solve", str(p), "--starts", "4", "--jobs", "1", "-o", str(ps)]) == 0
    capsys.readouterr()
    assert main(["rank", str(ps), "--by", "speed"]) == 2
    err = capsys.readouterr().err
    assert "speed orders a mixed task's designs by their fastest joint" in err
    assert "Traceback" not in err


def _pinocchio_task(topology, parents, tips, positions, acceleration, seed: int, at=(1,)):
    """A tree built in pinocchio itself: revolute joints about z at random placements, each
    on the joint ``parents`` names (0: the base), tip frames on the joints ``tips`` names,
    in the topology's depth-first order.  Its tips' poses at ``positions`` random
    configurations as 4x4 matrices, and their frame velocities (and classical
    accelerations) in LOCAL_WORLD_ALIGNED at the positions ``at``, from random joint rates:
    (task file data, the generator's lines at position 1, its rates and accelerations there,
    its values at 2..m relative to 1)."""
    pin = pytest.importorskip("pinocchio")
    rng = np.random.default_rng(seed)
    model = pin.Model()

    def placement():
        R = pin.Quaternion(*rng.normal(size=4)).normalized().matrix()
        return pin.SE3(R, rng.uniform(-0.6, 0.6, 3))
    for i, parent in enumerate(parents):
        model.addJoint(parent, pin.JointModelRZ(), placement(), f"j{i + 1}")
    frames = {ee: model.addFrame(pin.Frame(ee, joint, 0, placement(), pin.FrameType.OP_FRAME))
              for ee, joint in tips.items()}
    data = model.createData()
    n = len(parents)
    qs = [rng.uniform(-np.pi, np.pi, n) for _ in range(positions)]
    vs, accs = rng.normal(size=(positions, n)), rng.normal(size=(positions, n))
    poses = {ee: [] for ee in tips}
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    rates = {"velocities": {ee: [] for ee in tips}}
    if acceleration:
        rates["accelerations"] = {ee: [] for ee in tips}
    for k, q in enumerate(qs):
        pin.forwardKinematics(model, data, q, vs[k], accs[k] if acceleration else np.zeros(n))
        pin.updateFramePlacements(model, data)
        for ee, f in frames.items():
            poses[ee].append({"matrix": data.oMf[f].homogeneous.tolist()})
            if k + 1 in at:
                vel = pin.getFrameVelocity(model, data, f, lwa)
                rates["velocities"][ee].append([k + 1, np.concatenate([vel.angular,
                                                                       vel.linear]).tolist()])
                if acceleration:
                    acc = pin.getFrameClassicalAcceleration(model, data, f, lwa)
                    rates["accelerations"][ee].append(
                        [k + 1, np.concatenate([acc.angular, acc.linear]).tolist()])
        if k == 0:
            lines = [(data.oMi[i].rotation[:, 2].copy(),
                      np.cross(data.oMi[i].translation, data.oMi[i].rotation[:, 2]))
                     for i in range(1, n + 1)]
    task = {"format": "treesynth-task/1", "topology": topology, "end_effectors": poses, **rates}
    steps = np.array([(q - qs[0] + np.pi) % (2 * np.pi) - np.pi for q in qs[1:]])
    return task, lines, vs[0], (accs[0] if acceleration else None), steps


def _closest(solutions, lines, v, a, steps) -> float:
    """The largest difference between the generator and the solution nearest it: lines,
    rates, accelerations and values, each line's sign as the generator's."""
    best = np.inf
    for sol in solutions:
        worst = 0.0
        for i, (joint, (sg, s0g)) in enumerate(zip(sol["joints"], lines)):
            sc = joint["screws"][0]
            sign = 1.0 if np.dot(sc["s"], sg) > 0 else -1.0
            worst = max(worst, np.abs(sign * np.asarray(sc["s"]) - sg).max(),
                        np.abs(sign * np.asarray(sc["s0"]) - s0g).max(),
                        abs(sign * dict(sc["rates"])[1] - v[i]),
                        abs(sign * dict(sc["accelerations"])[1] - a[i]) if a is not None else 0,
                        np.abs(np.angle(np.exp(1j * (sign * np.asarray(sc["values"])
                                                     - steps[:, i])))).max())
        best = min(best, worst)
    return best


@pytest.mark.parametrize("topology, parents, tips, positions, acceleration, seed", [
    ("3R", [0, 1, 2], {"E1": 3}, 3, True, 1), ("3R", [0, 1, 2], {"E1": 3}, 3, True, 2),
    ("RR-(RR,R,R)", [0, 1, 2, 3, 2, 2], {"E1": 4, "E2": 5, "E3": 6}, 2, False, 1)])
def test_a_task_pinocchio_writes_gives_back_pinocchio_s_mechanism(topology, parents, tips,
                                                                  positions, acceleration,
                                                                  seed, tmp_path):
    """A mixed task no code of this package wrote: pinocchio's own chain or tree, its tips'
    poses, frame velocities and classical accelerations (3R: 3 poses + 1 + 1 = m;
    RR-(RR,R,R): 2 poses + 1 velocity).  Among the solutions is that mechanism: its lines at
    position 1, its joint rates and accelerations there, and its values at the other
    positions (up to each line's sign)."""
    task, lines, v, a, steps = _pinocchio_task(topology, parents, tips, positions,
                                               acceleration, seed)
    t, s = tmp_path / "t.json", tmp_path / "s.json"
    t.write_text(json.dumps(task))
    assert main(["solve", str(t), "--starts", "128", "--jobs", "2", "-o", str(s)]) == 0
    assert _closest(json.loads(s.read_text())["solutions"], lines, v, a, steps) < 1e-6
