"""Velocity and acceleration kernels (issue 32): each end-effector's twist and its time
derivative from the pose kernel by forward derivatives, checked against finite differences
of the motion (rotation matrices and positions, numpy) and against pinocchio's frame
velocity and classical acceleration (LOCAL_WORLD_ALIGNED) on the URDF export; the mixed
counts; the task file's keys and their errors."""

import json

import numpy as np
import pytest

from treesynth_cas import compile
from treesynth_cas import dualquat as dq
from treesynth_cas.cli import main
from treesynth_cas.counts import mixed_positions
from treesynth_cas.equations.rates import path_rate_functions, rate_ranks
from treesynth_cas.export.bodies import primitive_labels
from treesynth_cas.export.dh import matrix_of
from treesynth_cas.task import random_mechanism, random_unit_dq
from treesynth_cas.twists import (TwistError, frame_acceleration, frame_velocity, from_task,
                                  spatial_acceleration, spatial_twist)

TOPOLOGIES = ["RR", "3R", "RR-(RR,R,R)", "PR-(R,P)", "CTSE", "HR", "3R-(3R,3R,3R)"]


def _point(topology, seed):
    s = compile(topology, 2)
    rng = np.random.default_rng(seed)
    x = random_mechanism(s, rng)
    L = s.layout
    q, qd, qdd = (rng.uniform(-1.5, 1.5, L.n_q), rng.normal(size=L.n_q), rng.normal(size=L.n_q))
    tips = {ee: np.array(random_unit_dq(rng, 1.0)) for ee in L.end_effectors}
    return s, x, q, qd, qdd, tips


def _kernels(s, x, q, qd, qdd):
    """Per end-effector: (Q at q as a function of time along q + t qd + t^2/2 qdd, the
    twist and its derivative from the kernels)."""
    import casadi as ca
    u = x[:s.layout.n_structural]
    out = []
    for u_index, q_rows, fns in path_rate_functions(s):
        twist, dtwist = fns.twist, fns.dtwist
        from treesynth_cas.equations.kernels import _chain_motion, path_blocks
        _, _, local = path_blocks(s.layout, s.topology.end_effectors[len(out)])
        uu, qq = ca.SX.sym("u", len(u_index)), ca.SX.sym("q", len(q_rows))
        fk = ca.Function("fk", [uu, qq], [ca.vertcat(*_chain_motion(local, uu, qq, ca.cos, ca.sin))])
        args = (u[u_index], q[q_rows], qd[q_rows])

        def motion(t, fk=fk, u_i=u[u_index], rows=q_rows):
            return np.asarray(fk(u_i, q[rows] + t * qd[rows] + t * t / 2 * qdd[rows])).ravel()
        out.append((motion, np.asarray(twist(*args)).ravel(),
                    np.asarray(dtwist(*args, qdd[q_rows])).ravel()))
    return out


@pytest.mark.parametrize("topology", TOPOLOGIES)
def test_twists_and_accelerations_are_the_motion_s_derivatives(topology):
    """Finite differences (h = 1e-4, central) of the tip's rotation matrix and origin along
    q(t) = q + t qd + t^2/2 qdd: w from dR/dt R^T, v and a of the origin, alpha from dw/dt."""
    s, x, q, qd, qdd, tips = _point(topology, 3)
    h = 1e-4
    for (motion, xi, dxi), ee in zip(_kernels(s, x, q, qd, qdd), s.layout.end_effectors):
        T = {t: matrix_of(dq.dqmul(motion(t), tips[ee])) for t in (-2 * h, -h, 0, h, 2 * h)}

        def omega(t):
            dR = (T[t + h][:3, :3] - T[t - h][:3, :3]) / (2 * h)
            W = dR @ T[t][:3, :3].T
            return np.array([W[2, 1], W[0, 2], W[1, 0]])
        p = T[0][:3, 3]
        v = (T[h][:3, 3] - T[-h][:3, 3]) / (2 * h)
        a = (T[h][:3, 3] - 2 * p + T[-h][:3, 3]) / h ** 2
        alpha = (omega(h) - omega(-h)) / (2 * h)
        w_k, v_k = frame_velocity(xi, p)
        assert np.allclose(w_k, omega(0), atol=1e-6) and np.allclose(v_k, v, atol=1e-6), ee
        al_k, a_k = frame_acceleration(xi, dxi, p)
        assert np.allclose(al_k, alpha, atol=1e-4) and np.allclose(a_k, a, atol=1e-4), ee
        assert np.allclose(spatial_twist(w_k, v_k, p), xi, atol=1e-12)
        assert np.allclose(spatial_acceleration(al_k, a_k, w_k, v_k, p), dxi, atol=1e-12)


# (E's values are its angle and a slide in its plane, not its primitive screws' values:
# pinocchio's joints are the screws, so E is checked by the finite differences above only)
@pytest.mark.parametrize("topology", ["RR-(RR,R,R)", "PR-(R,P)", "CTS", "3R-(3R,3R,3R)"])
def test_pinocchio_gives_the_same_frame_velocity_and_classical_acceleration(topology):
    pin = pytest.importorskip("pinocchio")
    from treesynth_cas.export.urdf import urdf_text
    s, x, q, qd, qdd, tips = _point(topology, 5)
    joints = s.mechanism(x)
    model = pin.buildModelFromXML(urdf_text(s.topology, joints, tips))
    data = model.createData()
    L = s.layout
    index = {}
    for b in L.blocks:
        for i, label in enumerate(primitive_labels(next(j for j in joints if j["name"] == b.joint))):
            index[label] = b.q_offset + i
    qv, vv, av = np.zeros(model.nq), np.zeros(model.nv), np.zeros(model.nv)
    for i in range(1, model.njoints):
        k = index[model.names[i]]
        qv[model.joints[i].idx_q], vv[model.joints[i].idx_v], av[model.joints[i].idx_v] = \
            q[k], qd[k], qdd[k]
    pin.forwardKinematics(model, data, qv, vv, av)
    pin.updateFramePlacements(model, data)
    frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for (motion, xi, dxi), ee in zip(_kernels(s, x, q, qd, qdd), L.end_effectors):
        f = model.getFrameId(ee)
        p = data.oMf[f].translation
        assert np.allclose(p, dq.translation(dq.dqmul(motion(0), tips[ee])), atol=1e-9)
        vel = pin.getFrameVelocity(model, data, f, frame)
        acc = pin.getFrameClassicalAcceleration(model, data, f, frame)
        w, v = frame_velocity(xi, p)
        alpha, a = frame_acceleration(xi, dxi, p)
        assert np.allclose(w, vel.angular, atol=1e-9) and np.allclose(v, vel.linear, atol=1e-9)
        assert np.allclose(alpha, acc.angular, atol=1e-9) and np.allclose(a, acc.linear, atol=1e-9)


@pytest.mark.parametrize("topology, V, A, positions", [
    ("3R", 2, 0, 3), ("3R", 0, 0, 5), ("3R", 1, 1, 3), ("RR-(RR,R,R)", 1, 0, 2),
    ("3R-(3R,3R,3R)", 3, 3, 3), ("RR", 1, 0, 2), ("ER", 1, 1, 2), ("3R", 1, 2, None),
    ("3R", 4, 0, None),
    ("R", 1, 0, None)])
def test_the_mixed_counts_by_rank(topology, V, A, positions):
    """m_p + V + A = m where each specification adds what a position adds (the authors'
    3R: 3 poses + 2 twists; the 12-joint tree: 3 + 3 + 3 = 9); none where the
    specifications do not fit (R: 4/5 is no whole number of positions)."""
    s = compile(topology, 2)
    rates = rate_ranks(s)
    c = s.counts
    assert rates["velocity"] == {"equations": c.d, "rates": c.nj} == rates["acceleration"]
    got, why = mixed_positions(c, V, A, rates)
    assert got == positions and (why is None) == (positions is not None)


def test_analyze_prints_the_positions_that_remain(capsys):
    assert main(["analyze", "3R", "--velocities", "2"]) == 0
    out = capsys.readouterr().out
    assert "a velocity adds 6 equations and 3 independent rates" in out
    assert "positions: 3 (3 + 2 + 0 = m = 5)" in out
    assert main(["analyze", "3R", "--velocities", "1", "--accelerations", "2", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)["mixed"]
    assert data["positions"] is None and "needs the velocity there" in data["why"]


GOOD = [[1, [0, 0, 1, 0.1, 0, 0]], [2, [0, 0, 1, 0, 0.1, 0]]]


@pytest.mark.parametrize("data, words", [
    ({"velocities": {"E1": GOOD}, "accelerations": {"E1": [[3, [0] * 6]]}}, "position 3 has an acceleration and no velocity"),
    ({"velocities": {"E1": [[4, [0] * 6]]}}, "k = 4, but the task has positions 1 to 3"),
    ({"velocities": {"E1": [[1, [0] * 5]]}}, "E1, entry 1: six numbers"),
    ({"velocities": {"E1": [[1, [0, 0, 0, 0, 0, "x"]]]}}, "entry 6 is \"x\""),
    ({"velocities": {"E1": [[1.5, [0] * 6]]}}, "k is 1.5, not a whole number"),
    ({"velocities": {"E1": [[1, [0] * 6], [1, [0] * 6]]}}, "position 1 given twice"),
    ({"velocities": {"E1": GOOD, "E9": GOOD}}, "no end-effector E9"),
    ({"velocities": []}, "velocities: an object"),
])
def test_bad_rate_entries_name_the_key_and_the_index(data, words):
    with pytest.raises(TwistError, match=None) as e:
        from_task(data, ["E1"], 3, "t.json: ")
    assert words in str(e.value) and str(e.value).startswith("t.json: ")


def test_every_end_effector_is_given_the_same_positions():
    with pytest.raises(TwistError) as e:
        from_task({"velocities": {"E1": GOOD}}, ["E1", "E2"], 3)
    assert "E2 missing" in str(e.value)
    with pytest.raises(TwistError) as e:
        from_task({"velocities": {"E1": GOOD, "E2": GOOD[:1]}}, ["E1", "E2"], 3)
    assert "E2 is given positions [1] and E1 [1, 2]" in str(e.value)
    r = from_task({"velocities": {"E1": GOOD, "E2": GOOD},
                   "accelerations": {"E1": GOOD[1:], "E2": GOOD[1:]}}, ["E1", "E2"], 3)
    assert r.velocity_positions == [1, 2] and r.acceleration_positions == [2]
    assert from_task(r.to_dict(), ["E1", "E2"], 3).to_dict() == r.to_dict()


@pytest.mark.parametrize("topology, argv", [("3R", ["--positions", "3", "--velocities", "2"]),
                                            ("RR-(RR,R,R)", ["--velocities", "1"]),
                                            ("3R-(3R,3R,3R)", ["--velocities", "3",
                                                               "--accelerations", "3"])])
def test_a_written_mixed_task_is_what_pinocchio_gives_its_mechanism(topology, argv, tmp_path,
                                                                    capsys):
    """`treesynth task TOPO --velocities V --accelerations A`: the file loads, and its
    mechanism, written beside it with each screw's rates, exported as URDF and moved by
    pinocchio at each velocity's position with those rates, has the task's velocities and
    classical accelerations at every tip, to 1e-9."""
    import importlib.util
    from pathlib import Path
    from treesynth_cas.task import load_task
    spec = importlib.util.spec_from_file_location("helpers", Path(__file__).with_name("helpers.py"))
    helpers = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(helpers)
    out = tmp_path / "t.json"
    assert main(["task", topology, "-o", str(out), "--seed", "2", *argv]) == 0
    task = load_task(out)
    mech = json.loads((tmp_path / "t.mechanism.json").read_text())["solutions"][0]["joints"]
    assert helpers.pinocchio_rate_error(topology, task, mech) < 1e-9


def test_a_mixed_task_with_no_square_count_is_refused(tmp_path, capsys):
    assert main(["task", "3R", "--velocities", "4", "-o", str(tmp_path / "t.json")]) == 2
    err = capsys.readouterr().err
    assert "--velocities 4" in err and "give the positions with -m" in err
    assert not (tmp_path / "t.json").exists()


@pytest.mark.parametrize("topology, m, V, A", [
    ("RR-(RR,R,R)", 2, [1], []), ("3R", 3, [1, 3], [3]), ("RP-(C,R)", 2, [1, 2], [2]),
    ("ER", 2, [1], [1]), ("PR-(R,P)", 2, [1, 2], [1]), ("CTSE", 2, [2], [2])])
def test_the_assembled_rate_jacobian_is_casadi_s_own(topology, m, V, A):
    """The mixed Jacobian is assembled row by row from the rate kernels' own JT (as the
    pose kernels' is); CasADi's algorithmic derivative of the whole residual is the known
    answer, at a random point (every column, the planar joint's constraint rates too)."""
    import casadi as ca
    from treesynth_cas.equations.mixed import compile_mixed
    s = compile_mixed(topology, m, V, A)
    rng = np.random.default_rng(7)
    x, task = rng.normal(size=s.layout.n_x), rng.normal(size=s.layout.n_task)
    r, J = s.jacobian(x, task)
    xs = ca.MX.sym("x", s.layout.n_x)
    ref = ca.Function("ref", [xs], [ca.jacobian(s.residual(xs, task), xs)])(x)
    assert np.abs(np.asarray(r) - np.asarray(s.residual(x, task))).max() == 0
    assert np.allclose(np.asarray(ca.densify(J)), np.asarray(ca.densify(ref)),
                       rtol=1e-12, atol=1e-12)
