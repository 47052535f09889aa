"""URDF and MJCF exports loaded by real robotics libraries (yourdfpy, MuJoCo): forward
kinematics at the solution's values of every position puts each Ei at the task's pose."""

import io
import json

import numpy as np
import pytest

from treesynth_cas import compile
from treesynth_cas.cli import main
from treesynth_cas.export.bodies import primitive_labels
from treesynth_cas.export.dh import matrix_of
from treesynth_cas.export.mjcf import mjcf_text
from treesynth_cas.export.urdf import urdf_text
from treesynth_cas.task import feasible_task

yourdfpy = pytest.importorskip("yourdfpy")
mujoco = pytest.importorskip("mujoco")

TOPOLOGIES = ["RR-(RR,R,R)", "PR-(R,P)", "CT", "SR", "ER", "(RR,R-(P,C))", "3R-(4R,4R,5R,5R,5R)"]


def _values(joints, k):
    return {label: (0.0 if k == 1 else sc["values"][k - 2])
            for j in joints for label, sc in zip(primitive_labels(j), j["screws"])}


def _urdf_poses(text, joints, m, ees):
    robot = yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=True, load_meshes=False)
    for k in range(1, m + 1):
        robot.update_cfg(_values(joints, k))
        yield k, {ee: robot.get_transform(ee, "base") for ee in ees}


def _mjcf_poses(text, joints, m, ees):
    model = mujoco.MjModel.from_xml_string(text)
    data = mujoco.MjData(model)
    for k in range(1, m + 1):
        data.qpos[:] = 0
        for label, v in _values(joints, k).items():
            data.qpos[model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, label)]] = v
        mujoco.mj_kinematics(model, data)
        out = {}
        for ee in ees:
            b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ee)
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = data.xmat[b].reshape(3, 3), data.xpos[b]
            out[ee] = T
        yield k, out


@pytest.mark.parametrize("fmt", ["urdf", "mjcf"])
@pytest.mark.parametrize("topology", TOPOLOGIES)
def test_forward_kinematics_reaches_every_task_pose(topology, fmt):
    s = compile(topology, 3)
    for seed in range(2):
        x, poses = feasible_task(s, seed=seed)
        joints = s.mechanism(x)
        tips = {ee: p[0] for ee, p in poses.items()}
        text = (urdf_text if fmt == "urdf" else mjcf_text)(s.topology, joints, tips)
        fk = _urdf_poses if fmt == "urdf" else _mjcf_poses
        for k, got in fk(text, joints, s.m, s.layout.end_effectors):
            for ee, T in got.items():
                assert np.allclose(T, matrix_of(poses[ee][k - 1]), atol=1e-9), (ee, k)


def test_joint_names_follow_the_topology():
    s = compile("CTSE", 2)
    x, poses = feasible_task(s, seed=1)
    text = urdf_text(s.topology, s.mechanism(x), {"E1": poses["E1"][0]})
    robot = yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=True, load_meshes=False)
    moving = [j for j in robot.robot.joints if j.type != "fixed"]
    assert [j.name for j in moving] == ["C1.R", "C1.P", "T2.R1", "T2.R2", "S3.R1", "S3.R2",
                                        "S3.R3", "E4.P1", "E4.P2", "E4.R3"]
    assert [j.type for j in moving][:2] == ["revolute", "prismatic"]
    assert "E1" in robot.link_map


def test_the_table_5_solutions_export_through_the_command(tmp_path, capsys):
    sols = tmp_path / "s.json"
    assert main(["solve", "--starts", "48", "--jobs", "1", "-o", str(sols)]) == 0
    data = json.loads(sols.read_text())
    s = compile("RR-(RR,R,R)")
    from treesynth_cas.solutions_file import load_solutions
    from treesynth_cas.task import load_task
    task = load_task(sols)
    for n, x in enumerate(load_solutions(sols, s), start=1):
        for fmt, fk in (("urdf", _urdf_poses), ("mjcf", _mjcf_poses)):
            out = tmp_path / f"m{n}.{fmt}"
            assert main(["export", str(sols), "--solution", str(n), "--format", fmt,
                         "-o", str(out)]) == 0
            joints = data["solutions"][n - 1]["joints"]
            for k, got in fk(out.read_text(), joints, 3, ["E1", "E2", "E3"]):
                for ee, T in got.items():
                    assert np.allclose(T, matrix_of(task.poses[ee][k - 1]), atol=1e-9)


@pytest.mark.parametrize("fmt", ["urdf", "mjcf"])
def test_a_helical_joint_is_refused_by_name(fmt, tmp_path, capsys):
    task = tmp_path / "t.json"
    assert main(["task", "HR", "-m", "3", "-o", str(task)]) == 0
    sols = tmp_path / "s.json"
    assert main(["solve", str(task), "--starts", "2", "--jobs", "1", "-o", str(sols)]) == 0
    capsys.readouterr()
    out = tmp_path / f"m.{fmt}"
    assert main(["export", str(sols), "--format", fmt, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "H1 is a helical joint" in err and fmt.upper() in err and not out.exists()
