import json

import numpy as np
import pytest

from treesynth_cas import dualquat as dq
from treesynth_cas.task import TaskError, builtin_task, load_task, pose_to_dq, write_json


def _write(tmp_path, data, name="task.json"):
    p = tmp_path / name
    p.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return p


def test_builtin_is_table_5(table5):
    t = builtin_task()
    assert t.topology == "RR-(RR,R,R)" and t.m == 3
    for ee, poses in table5["end_effectors"].items():
        for got, printed in zip(t.poses[ee], poses):
            assert np.abs(got - np.array(printed)).max() < 5e-3      # normalised from 3 decimals
            assert abs(np.linalg.norm(got[:4]) - 1) < 1e-14 and abs(got[:4] @ got[4:]) < 1e-14


def test_pose_forms_agree():
    rng = np.random.default_rng(0)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    t = rng.normal(size=3)
    P = np.array(dq.from_rotation_translation(q, t))
    w, x, y, z = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, t
    a = pose_to_dq(P.tolist(), "p")
    b = pose_to_dq({"quaternion": q.tolist(), "translation": t.tolist()}, "p")
    c = pose_to_dq({"matrix": M.tolist()}, "p")
    for other in (b, c):
        assert np.abs(other * np.sign(other[0] * a[0]) - a).max() < 1e-12
    assert np.allclose(dq.translation(a), t)


@pytest.mark.parametrize("data,words", [
    ("{not json", "not valid JSON: line 1 column 2"),
    ([1, 2], "a task file is a JSON object"),
    ({"end_effectors": {}, "colour": 1}, "unknown key 'colour'"),
    ({"format": "other/1", "end_effectors": {}}, "format is 'other/1'"),
    ({"topology": "RR-(R,R)", "end_effectors": {}}, "is for RR-(R,R), not RR-(RR,R,R)"),
    ({"end_effectors": {"E1": [], "E2": []}}, "missing E3"),
    ({"end_effectors": {"E1": [[1, 0, 0, 0, 0, 0, 0, 0]] * 2, "E2": [[1, 0, 0, 0, 0, 0, 0, 0]] * 2,
                        "E3": [[1, 0, 0, 0, 0, 0, 0, 0]] * 3}}, "E3 has 3 poses but E1 has 2"),
    ({"end_effectors": {"E1": [[1, 0, 0, 0, 0, 0, 0, 0], [2, 0, 0, 0, 0, 0, 0, 0]],
                        "E2": [[1, 0, 0, 0, 0, 0, 0, 0]] * 2, "E3": [[1, 0, 0, 0, 0, 0, 0, 0]] * 2}},
     "E1, pose 2: not a unit dual quaternion"),
    ({"end_effectors": {"E1": [[1, 0, 0, 0, 0, 0, 0, 0]] * 2, "E2": [[1, 0, 0, 0, 0, 0, 0, 0]] * 2,
                        "E3": [[1, 0, 0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0, "x", 0]]}},
     "E3, pose 2: dual quaternion [w,x,y,z,dw,dx,dy,dz]: entry 7 is \"x\""),
    ({"end_effectors": {"E1": [[1, 0, 0, 0, 0, 0, 0, 0]] * 2, "E2": [[1, 0, 0, 0, 0, 0, 0]] * 2,
                        "E3": [[1, 0, 0, 0, 0, 0, 0, 0]] * 2}}, "E2, pose 1: dual quaternion"),
    ({"end_effectors": {"E1": [[1, 0, 0, 0, 0, 0, 0, 0]] * 2, "E2": [[1, 0, 0, 0, 0, 0, 0, 0]] * 2,
                        "E3": [{"quaternion": [1, 0, 0, 0], "translaton": [0, 0, 0]}] * 2}},
     "E3, pose 1: a pose object has the keys quaternion and translation, or matrix"),
    ({"end_effectors": {"E1": [[1, 0, 0, 0, 0, 0, 0, 0]] * 2, "E2": [[1, 0, 0, 0, 0, 0, 0, 0]] * 2,
                        "E3": [{"matrix": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}] * 2}},
     "E3, pose 1: matrix: the upper-left 3x3 block is not a rotation"),
])
def test_task_errors_say_what_and_where(tmp_path, data, words):
    p = _write(tmp_path, data)
    with pytest.raises(TaskError) as info:
        load_task(p, "RR-(RR,R,R)")
    assert str(info.value).startswith(str(p))
    assert words in str(info.value)


def test_nan_is_refused(tmp_path):
    p = _write(tmp_path, '{"end_effectors": {"E1": [[NaN, 0, 0, 0, 0, 0, 0, 0], [1,0,0,0,0,0,0,0]]}}')
    with pytest.raises(TaskError, match="E1, pose 1: .*entry 1 is not finite"):
        load_task(p, "R")


def test_missing_file(tmp_path):
    with pytest.raises(TaskError, match="no such task file"):
        load_task(tmp_path / "nope.json", "R")


def test_write_json_is_whole_or_nothing(tmp_path):
    p = tmp_path / "out.json"
    write_json(p, {"a": 1})
    with pytest.raises(TypeError):
        write_json(p, {"a": object()})          # fails while writing
    assert json.loads(p.read_text()) == {"a": 1}
    assert [f.name for f in tmp_path.iterdir()] == ["out.json"]


@pytest.mark.parametrize("factor, accepted", [(1.005, True), (1.03, False), (0.97, False)])
def test_a_pose_is_unit_within_one_percent(factor, accepted):
    """Poses within UNIT_TOLERANCE (1 %) of a unit quaternion are normalised, beyond it
    refused; the solutions file's directions keep the same tolerance."""
    from treesynth_cas.solutions_file import UNIT_TOLERANCE as directions
    from treesynth_cas.task import UNIT_TOLERANCE
    assert UNIT_TOLERANCE == directions == 1e-2
    pose = {"quaternion": [factor, 0, 0, 0], "translation": [0, 0, 0]}
    if accepted:
        assert abs(np.linalg.norm(pose_to_dq(pose, "E1 1")[:4]) - 1) < 1e-14
    else:
        with pytest.raises(TaskError, match="E1 1: the quaternion has norm"):
            pose_to_dq(pose, "E1 1")
