"""Shared test helpers (imported by path from the tests)."""

import math

import numpy as np


def run_cli(argv, capsys):
    """(exit status, captured output) of a ``treesynth`` command run in this process;
    argparse's own errors (SystemExit) included."""
    from treesynth_cas.cli import main
    try:
        code = main(argv)
    except SystemExit as e:
        code = e.code
    return code, capsys.readouterr()


def table6_x(system, table6):
    """x of the paper's Table 6 mechanism (its own JSON layout: s, s0, dtheta per joint)."""
    joints = {j["name"]: ({"s": j["s"], "s0": j["s0"]}, [[v] for v in j["dtheta"]])
              for j in table6["joints"]}
    return system.x_vector(joints)


def table5_poses(table5):
    from treesynth_cas.task import pose_to_dq
    return {ee: [pose_to_dq(p, f"{ee} {k + 1}") for k, p in enumerate(ps)]
            for ee, ps in table5["end_effectors"].items()}


def newton(system, x, task, iterations=10, tol=1e-12):
    """Plain Newton on the square system; returns (x, residual history)."""
    history = []
    for _ in range(iterations):
        r, J = system.jacobian(x, task)
        r = np.asarray(r).ravel()
        history.append(float(np.abs(r).max()))
        if history[-1] <= tol:
            break
        x = x - np.linalg.solve(np.asarray(J.full()), r)
    return x, history


def revolute(s, s0, angle):
    """The 4x4 motion of a turn about the line (s, s0), by Rodrigues' formula."""
    s = np.asarray(s, dtype=float) / np.linalg.norm(s)
    K = np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]])
    R = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, (np.eye(3) - R) @ np.cross(s, s0)
    return M


def dq_matrix(q):
    """The 4x4 matrix of a unit dual quaternion r + eps d: R from r, t = 2 d r*."""
    w, v, d = q[0], np.asarray(q[1:4]), np.asarray(q[4:])
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    M = np.eye(4)
    M[:3, :3] = np.eye(3) + 2 * w * K + 2 * K @ K
    M[:3, 3] = 2 * (-d[0] * v + w * d[1:] - np.cross(d[1:], v))
    return M


def primitive_matrix(sc: dict, value: float) -> np.ndarray:
    """The 4x4 motion of one primitive screw of a solutions file (R: a turn about its
    line, P: a slide along its direction), by plain matrices."""
    if sc["kind"] == "P":
        M = np.eye(4)
        M[:3, 3] = value * np.asarray(sc["s"], dtype=float) / np.linalg.norm(sc["s"])
        return M
    assert sc["kind"] == "R", sc["kind"]
    return revolute(sc["s"], sc["s0"], value)


def reaches(system, poses, sol, tol=1e-9) -> bool:
    """Every end-effector's displacement from pose 1 by the product of its path's
    primitive 4x4 motions (Eq. 3 written with matrices, not with this code's algebra)."""
    joints = {j["name"]: j for j in system.mechanism(sol.x)}
    for ee in system.topology.end_effectors:
        P1 = dq_matrix(poses[ee.name][0])
        for k in range(2, system.m + 1):
            M = np.eye(4)
            for j in ee.joints:
                for sc in joints[j.name]["screws"]:
                    M = M @ primitive_matrix(sc, sc["values"][k - 2])
            if np.abs(M @ P1 - dq_matrix(poses[ee.name][k - 1])).max() > tol:
                return False
    return True


def line_distance_angle(s1, m1, s2, m2):
    """Distance and angle between two lines in Plücker coordinates (unit s, moment m):
    a link's length and twist along their common normal."""
    c = np.cross(s1, s2)
    angle = np.arccos(np.clip(abs(s1 @ s2), 0, 1))
    dist = abs(s1 @ m2 + s2 @ m1) / np.linalg.norm(c)
    return dist, angle


def assert_bennett(a1, b1, a2, b2, ratio: bool = True):
    """The loop a1-b1-b2-a2 of four lines (each (s, s0)) is a Bennett linkage: opposite
    links of equal length and twist, and (``ratio``) Bennett's sin(twist) / length alike."""
    import pytest
    l1, t1 = line_distance_angle(*a1, *b1)
    l3, t3 = line_distance_angle(*a2, *b2)
    l2, t2 = line_distance_angle(*b1, *b2)
    l4, t4 = line_distance_angle(*a1, *a2)
    assert l1 == pytest.approx(l3, rel=1e-6) and t1 == pytest.approx(t3, rel=1e-6)
    assert l2 == pytest.approx(l4, rel=1e-6) and t2 == pytest.approx(t4, rel=1e-6)
    if ratio:
        assert np.sin(t1) / l1 == pytest.approx(np.sin(t2) / l2, rel=1e-5)


def pinocchio_rate_error(topology, task, joints) -> float:
    """The largest difference between a mixed task's velocities and classical accelerations
    and pinocchio's (LOCAL_WORLD_ALIGNED) at every tip, for ``joints`` (solutions format,
    with each screw's rates) exported as URDF and moved at each velocity's position."""
    import pytest
    pin = pytest.importorskip("pinocchio")
    from treesynth_cas.equations import compile
    from treesynth_cas.export.bodies import primitive_labels
    from treesynth_cas.export.urdf import urdf_text
    tips = {ee: p[0] for ee, p in task.poses.items()}
    model = pin.buildModelFromXML(urdf_text(compile(topology, task.m).topology, joints, tips))
    data = model.createData()
    by_label = {label: sc for j in joints for label, sc in zip(primitive_labels(j), j["screws"])}
    frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    worst = 0.0
    for k in task.rates.velocity_positions:
        q, v, a = np.zeros(model.nq), np.zeros(model.nv), np.zeros(model.nv)
        for i in range(1, model.njoints):
            sc = by_label[model.names[i]]
            q[model.joints[i].idx_q] = 0.0 if k == 1 else sc["values"][k - 2]
            v[model.joints[i].idx_v] = dict(sc["rates"])[k]
            if k in task.rates.acceleration_positions:
                a[model.joints[i].idx_v] = dict(sc["accelerations"])[k]
        pin.forwardKinematics(model, data, q, v, a)
        for ee in task.poses:
            f = model.getFrameId(ee)
            vel = pin.getFrameVelocity(model, data, f, frame)
            worst = max(worst, np.abs(np.concatenate([vel.angular, vel.linear])
                                      - task.rates.velocities[ee][k]).max())
            if k in task.rates.acceleration_positions:
                acc = pin.getFrameClassicalAcceleration(model, data, f, frame)
                worst = max(worst, np.abs(np.concatenate([acc.angular, acc.linear])
                                          - task.rates.accelerations[ee][k]).max())
    return worst
