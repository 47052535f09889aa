"""Below m (issue 30): fewer positions than the topology's m, a family of designs each
reaching every pose exactly; the motion conditions held and ``--optimize`` choosing
among them inside the fit (solver/fit.py, ``exact``)."""

import json
import math

import numpy as np
import pytest

from treesynth_cas import compile, grasp
from treesynth_cas.cli import main
from treesynth_cas.conditions import make
from treesynth_cas.solver import solve
from treesynth_cas.solver.fit_program import REACH
from treesynth_cas.solver.verify import null_space_dimension
from treesynth_cas.task import feasible_task, task_dict, task_scale

BELOW = [("RR", 2), ("RR-(RR,R,R)", 2), ("3R-(3R,3R,3R)", 6)]


def _exact(system, x, poses) -> float:
    return float(np.max(np.abs(np.asarray(system.residual(x, system.task_vector(poses))))))


@pytest.mark.parametrize("tree, frames", BELOW)
def test_every_design_below_m_reaches_the_task(tree, frames):
    """Every design written reaches every pose to rounding (not a least-squares fit), and
    the family's dimension the counts give (Eq. 28 less Eq. 29 at these positions) is
    the null space of the design equations' Jacobian at each design."""
    s = compile(tree, frames)
    assert s.below and not s.square and not s.exact
    _, poses = feasible_task(s, seed=3)
    out = solve(s, poses, starts=4, jobs=1, seed=0)
    assert out.method == "fit" and not out.approximate and len(out) >= 3
    dim = s.counts.nx(frames) - s.counts.nf(frames)
    assert out.family == {"dimension": dim, "null_space_at_a_design": dim}     # no objective
    assert out.to_dict()["search"]["family"] == out.family
    for sol in out.solutions:
        assert _exact(s, sol.x, poses) <= 1e-10
        assert null_space_dimension(s, sol.x, s.task_vector(poses)) == dim


def test_the_spatial_rr_dyad_at_two_positions_is_a_four_parameter_family():
    """The classical count (Tsai and Roth): two lines (4 parameters each) and a turn of
    each joint, against the 6 conditions of one displacement: 4."""
    s = compile("RR", 2)
    assert s.counts.nx(2) - s.counts.nf(2) == 4


def _travel(system, x) -> float:
    """Half the squared turns' sum (two positions: one step a joint, all revolute)."""
    return 0.5 * float(np.sum(np.asarray(x)[system.layout.n_structural:] ** 2))


def test_optimize_travel_below_m_is_the_least_travel_member():
    """--optimize travel without a tolerance below m: exact designs whose turns are less
    than every plain member's, every line within the reach the fit bounds them to (the
    least travel of a family runs off to lines at infinity: small turns about far axes)."""
    s = compile("RR-(RR,R,R)", 2)
    _, poses = feasible_task(s, seed=3)
    plain = solve(s, poses, starts=6, jobs=1, seed=0).solutions
    least = solve(s, poses, starts=6, jobs=1, seed=0,
                  conditions=make(optimize="travel")).solutions
    assert least and plain
    assert min(_travel(s, d.x) for d in least) < 0.98 * min(_travel(s, d.x) for d in plain)
    far = REACH * task_scale(poses) * (1 + 1e-6)
    for d in least:
        assert _exact(s, d.x, poses) <= 1e-10
        for joint in s.mechanism(d.x):
            assert np.max(np.abs(joint["screws"][0]["s0"])) <= far


def test_ranges_and_steps_are_held_below_m(tmp_path):
    """A human grasp recorded at 6 frames for the 12-joint hand (m = 9): every design
    written reaches the frames exactly and keeps every joint within +-45 degrees of
    position 1 with steps of at most 0.4 rad (bounds of the fit, not a filter)."""
    s = compile("3R-(3R,3R,3R)", 6)
    poses = grasp.grasp_task("3R-(3R,3R,3R)", 6, seed=2)[0]
    out = solve(s, poses, starts=3, jobs=1, seed=0,
                conditions=make([("all", -45, 45)], max_step=0.4)).solutions
    assert out
    L = s.layout
    for d in out:
        assert _exact(s, d.x, poses) <= 1e-10
        for b in L.blocks:
            v = np.concatenate(([0.0], np.asarray(d.x)[L.value_track(b.joint, 0)]))
            assert np.max(np.abs(v)) <= math.radians(45) + 1e-9
            assert np.max(np.abs(np.diff(v))) <= 0.4 + 1e-9


def _sigma(system, x, poses) -> float:
    from treesynth_cas.criteria import criteria
    return criteria(system.topology, system.mechanism(x), poses)["smallest_singular_value"]


def test_optimize_sigma_below_m_widens_the_margin():
    """--optimize sigma below m: the member farthest from a singularity along the motion
    (as the judge measures it), its margin above every plain member's, still exact."""
    s = compile("RR", 2)
    _, poses = feasible_task(s, seed=1)
    plain = solve(s, poses, starts=4, jobs=1, seed=0).solutions
    wide = solve(s, poses, starts=2, jobs=1, seed=0, conditions=make(optimize="sigma")).solutions
    assert wide and plain
    best = max(_sigma(s, d.x, poses) for d in wide)
    assert best > 1.2 * max(_sigma(s, d.x, poses) for d in plain)
    assert all(_exact(s, d.x, poses) <= 1e-10 for d in wide)


def test_cli_below_m(tmp_path, capsys):
    """`treesynth solve` below m: said to be a family, of the dimension the counts give;
    --optimize travel needs no tolerance there, and a tolerance is said to be unused."""
    s = compile("RR-(RR,R,R)", 2)
    task = tmp_path / "t.json"
    task.write_text(json.dumps(task_dict("RR-(RR,R,R)", feasible_task(s, seed=3)[1])))
    out = tmp_path / "s.json"
    code = main(["solve", str(task), "--starts", "3", "--jobs", "1", "--optimize", "travel",
                 "--tolerance", "0.1", "-o", str(out)])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    assert "the designs that reach it form a family" in cap.err
    assert "--tolerance 0.1 is not used below m" in cap.err
    assert "one of a family of 12 parameters" in cap.out and "APPROXIMATE" not in cap.out
    assert "ordered by the joint travel" in cap.out
    data = json.loads(out.read_text())
    family = data["search"]["family"]
    assert family["dimension"] == family["null_space_at_a_design"] == 12
    # the least travel runs to far axes: said, with how many designs the bound holds
    assert 0 < family["at_reach_bound"] <= len(data["solutions"])
    assert f"{family['at_reach_bound']} of them with a line held at the reach bound" in cap.out
    assert not data["search"]["approximate"] and all(e["meets"] for e in data["solutions"])
    assert main(["check", "RR-(RR,R,R)", str(task), str(out)]) == 0
