"""Exports that simulate (issue 31): bodies with capsules, masses and inertias, a site per
tip, servos and keyframes, checked by the libraries a designer takes them to: MuJoCo (its
MJCF, its own URDF import, its own inertia of the geoms), pinocchio and yourdfpy."""

import io
import json
import re

import numpy as np
import pytest

from treesynth_cas import compile
from treesynth_cas.cli import main
from treesynth_cas.export.bodies import primitive_labels
from treesynth_cas.export.dh import matrix_of
from treesynth_cas.export.mjcf import mjcf_text
from treesynth_cas.export.physical import DENSITY, capsule_mass
from treesynth_cas.export.urdf import urdf_text
from treesynth_cas.motion import values_at
from treesynth_cas.task import feasible_task, task_size

mujoco = pytest.importorskip("mujoco")
yourdfpy = pytest.importorskip("yourdfpy")
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")   # yourdfpy on trimesh

TOPOLOGIES = ["RR-(RR,R,R)", "PR-(R,P)", "CTSE", "(RR,R-(P,C))", "3R-(3R,3R,3R)"]


def _mechanism(topology, seed=1, m=3):
    s = compile(topology, m)
    x, poses = feasible_task(s, seed=seed)
    joints = s.mechanism(x)
    return s, joints, poses, {ee: p[0] for ee, p in poses.items()}


def _id(model, kind, name):
    return mujoco.mj_name2id(model, getattr(mujoco.mjtObj, f"mjOBJ_{kind}"), name)


def test_a_capsule_has_the_textbook_mass_and_inertia():
    """A capsule of length L and radius r: a cylinder and a sphere (two hemispheres);
    the axial moment is the cylinder's m r^2/2 plus the sphere's 2/5 m r^2, and a sphere
    (p = q) is isotropic."""
    r, L, rho = 0.1, 1.0, 1000.0
    m, c, I = capsule_mass([0, 0, 0], [0, 0, L], r, rho)
    mc, ms = rho * np.pi * r * r * L, rho * 4 / 3 * np.pi * r ** 3
    assert m == pytest.approx(mc + ms) and np.allclose(c, [0, 0, L / 2])
    assert I[2, 2] == pytest.approx(mc * r * r / 2 + ms * 2 / 5 * r * r)
    assert I[0, 0] == pytest.approx(I[1, 1]) and I[0, 0] > I[2, 2]
    m, _, I = capsule_mass([1, 2, 3], [1, 2, 3], r, rho)
    assert m == pytest.approx(ms) and np.allclose(I, 2 / 5 * ms * r * r * np.eye(3))


@pytest.mark.parametrize("topology", TOPOLOGIES)
def test_masses_and_inertias_are_mujocos_own_of_the_geoms(topology):
    """The written inertial blocks against MuJoCo computing them from the same geoms at
    the same density (the blocks taken out, inertiafromgeom on)."""
    s, joints, poses, tips = _mechanism(topology)
    text = mjcf_text(s.topology, joints, tips, reach=task_size(poses))
    ours = mujoco.MjModel.from_xml_string(text)
    bare = re.sub(r"\s*<inertial [^>]*/>", "", text).replace(
        '<compiler angle="radian" autolimits="true" boundmass="1e-9" boundinertia="1e-14"/>',
        f'<compiler angle="radian" autolimits="true" boundmass="1e-9" boundinertia="1e-14" inertiafromgeom="true"/>'
        f'<default><geom density="{DENSITY}"/></default>')
    theirs = mujoco.MjModel.from_xml_string(bare)
    assert ours.nbody == theirs.nbody > 1
    for b in range(1, ours.nbody):
        assert ours.body_mass[b] == pytest.approx(theirs.body_mass[b], rel=1e-9)
        assert np.allclose(ours.body_ipos[b], theirs.body_ipos[b], atol=1e-9)
        assert np.allclose(np.sort(ours.body_inertia[b]), np.sort(theirs.body_inertia[b]),
                           rtol=1e-7, atol=1e-12 * ours.body_mass[b])


@pytest.mark.parametrize("topology", TOPOLOGIES + ["3R-(4R,4R,5R,5R,5R)"])
def test_every_library_loads_every_body_and_tip(topology):
    """yourdfpy (visual and collision), pinocchio (model, collision geometry, and its
    forward kinematics to each tip frame at every position), MuJoCo's MJCF (a site per tip,
    an actuator per joint, a keyframe per position) and MuJoCo's own URDF import (the tips
    kept)."""
    pin = pytest.importorskip("pinocchio")
    s, joints, poses, tips = _mechanism(topology)
    ees = s.layout.end_effectors
    urdf = urdf_text(s.topology, joints, tips, reach=task_size(poses))
    robot = yourdfpy.URDF.load(io.StringIO(urdf), build_scene_graph=True,
                               build_collision_scene_graph=True, load_meshes=False,
                               load_collision_meshes=False)
    assert all(ee in robot.link_map for ee in ees)
    assert all(link.inertial is not None and link.inertial.mass > 0 for link in robot.robot.links)
    assert all(link.collisions for link in robot.robot.links if link.name != "base")

    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    geom = pin.buildGeomFromUrdfString(model, urdf, pin.GeometryType.COLLISION)
    assert len(geom.geometryObjects) == sum(len(link.collisions) for link in robot.robot.links)
    labels = {label: (j["name"], n) for j in joints
              for n, label in enumerate(primitive_labels(j))}
    for k in range(1, s.m + 1):
        v = values_at(joints, k)
        q = np.zeros(model.nq)
        for i in range(1, model.njoints):
            q[model.joints[i].idx_q] = v[labels[model.names[i]]]
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        for ee in ees:
            M = data.oMf[model.getFrameId(ee)]
            assert np.allclose(M.homogeneous, matrix_of(poses[ee][k - 1]), atol=1e-9), (ee, k)

    mj = mujoco.MjModel.from_xml_string(mjcf_text(s.topology, joints, tips,
                                                  reach=task_size(poses)))
    assert mj.nu == mj.njnt == sum(len(j["screws"]) for j in joints)
    assert mj.nkey == s.m and mj.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert all(_id(mj, "SITE", ee) >= 0 for ee in ees)
    imported = mujoco.MjModel.from_xml_string(urdf)
    assert all(_id(imported, "BODY", ee) >= 0 for ee in ees)
    assert imported.njnt == mj.njnt


def _hold(text, poses, scale=1.0, steps=1000):
    """The largest distance of a tip site from its task position after ``steps`` steps
    from each keyframe with its controls, and the contacts seen at each."""
    model = mujoco.MjModel.from_xml_string(text)
    data = mujoco.MjData(model)
    worst, contacts = 0.0, {}
    for k in range(model.nkey):
        mujoco.mj_resetDataKeyframe(model, data, k)
        mujoco.mj_forward(model, data)
        contacts[k + 1] = data.ncon
        for _ in range(steps):
            mujoco.mj_step(model, data)
        for ee, ps in poses.items():
            target = matrix_of(ps[k])[:3, 3] * scale
            worst = max(worst, float(np.linalg.norm(data.site_xpos[_id(model, "SITE", ee)] - target)))
    return worst, contacts


@pytest.mark.parametrize("topology", ["RR-(RR,R,R)", "PR-(R,P)", "CTSE", "3R-(3R,3R,3R)"])
def test_mujoco_holds_every_keyframe_within_a_millimetre(topology):
    """Each keyframe held by the position servos for 1000 steps (2 s) under gravity: every
    tip stays within 1e-3 of its task position (lengths in m).  With contacts between
    bodies that touch at a task position (``--contacts apart``), the export says which,
    and MuJoCo finds contacts there and nowhere else."""
    for seed in (1, 2):
        s, joints, poses, tips = _mechanism(topology, seed)
        text = mjcf_text(s.topology, joints, tips, reach=task_size(poses))
        worst, _ = _hold(text, poses)
        assert worst < 1e-3, (seed, worst)
        notes = []
        text = mjcf_text(s.topology, joints, tips, reach=task_size(poses), notes=notes,
                         contacts="apart")
        positions = {int(k) for k in re.findall(r" at (\d+)", " ".join(notes))}
        worst, contacts = _hold(text, poses, steps=0)
        assert {k for k, n in contacts.items() if n} <= positions
        if not notes:
            assert _hold(text, poses)[0] < 1e-3


def test_units_scale_every_length_to_metres():
    """A task in cm: every length in the file is the task's times 0.01, the masses at
    one density 1e-6 of those of the same numbers taken as metres."""
    s, joints, poses, tips = _mechanism("RR-(RR,R,R)")
    size = task_size(poses)
    in_m = mujoco.MjModel.from_xml_string(mjcf_text(s.topology, joints, tips, reach=size))
    in_cm = mujoco.MjModel.from_xml_string(mjcf_text(s.topology, joints, tips, reach=size,
                                                     units="cm"))
    assert np.allclose(in_cm.body_pos, 0.01 * in_m.body_pos, atol=1e-15)
    assert np.allclose(in_cm.body_mass, 1e-6 * in_m.body_mass, rtol=1e-9)
    assert _hold(mjcf_text(s.topology, joints, tips, reach=size, units="cm"),
                 poses, scale=0.01)[0] < 1e-3 * 0.01 * size


def test_the_command_takes_units_radius_density_and_contacts(tmp_path, capsys):
    task, mech = tmp_path / "t.json", tmp_path / "t.mechanism.json"
    assert main(["task", "RR-(RR,R,R)", "-o", str(task), "--seed", "3"]) == 0
    data = json.loads(mech.read_text())
    data["task"] = json.loads(task.read_text())
    data["task"]["units"] = "mm"
    (tmp_path / "s.json").write_text(json.dumps(data))
    out = tmp_path / "m.xml"
    assert main(["export", str(tmp_path / "s.json"), "--format", "mjcf", "-o", str(out),
                 "--link-radius", "0.05", "--density", "2700", "--contacts", "none"]) == 0
    said = capsys.readouterr().out
    assert "lengths in metres (mm scaled)" in said
    text = out.read_text()
    assert 'size="5e-05"' in text and 'contype="2" conaffinity="1"' in text
    assert "density 2700.0 kg/m^3" in text
    model = mujoco.MjModel.from_xml_string(text)
    assert model.nkey == 3
    assert main(["export", str(tmp_path / "s.json"), "--format", "urdf", "-o", str(out),
                 "--units", "m"]) == 0
    assert "lengths in metres (m scaled)" in capsys.readouterr().out
    for bad, msg in ((["--density", "-1"], "a density above 0"),
                     (["--units", "furlong"], "invalid choice: 'furlong'"),
                     (["--contacts", "some"], "invalid choice: 'some'")):
        with pytest.raises(SystemExit) as e:
            main(["export", str(tmp_path / "s.json"), "--format", "mjcf", "-o", str(out), *bad])
        assert e.value.code == 2 and msg in capsys.readouterr().err


def test_the_task_s_units_travel_through_solve_to_the_export(tmp_path, capsys):
    """A task file that says "units": "cm" (as `treesynth task --grasp` writes it): the
    solutions file carries them, and the export scales to metres without being told."""
    task = tmp_path / "t.json"
    assert main(["task", "RR", "-o", str(task), "--seed", "1"]) == 0
    data = json.loads(task.read_text())
    data["units"] = "cm"
    task.write_text(json.dumps(data))
    sols = tmp_path / "s.json"
    assert main(["solve", str(task), "--starts", "8", "--jobs", "1", "-o", str(sols)]) == 0
    assert json.loads(sols.read_text())["task"]["units"] == "cm"
    capsys.readouterr()
    assert main(["export", str(sols), "--format", "urdf", "-o", str(tmp_path / "m.urdf")]) == 0
    assert "lengths in metres (cm scaled)" in capsys.readouterr().out
    assert "the task's unit 'cm' scaled to metres" in (tmp_path / "m.urdf").read_text()
