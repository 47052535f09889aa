"""Task and solutions files (DESIGN.md section 3), and random feasible tasks.

A task gives, for each end-effector, m absolute poses: a unit dual quaternion
``[w,x,y,z,dw,dx,dy,dz]``, ``{"quaternion": [w,x,y,z], "translation": [x,y,z]}``
or ``{"matrix": 4x4}``.  Every fault is a :class:`TaskError` that names the
file, the end-effector and the pose (1-based, as the paper numbers positions).
Poses within :data:`UNIT_TOLERANCE` of a unit dual quaternion are normalised
(the paper prints 3 decimals); beyond it they are refused.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from . import dualquat as dq

TASK_FORMAT = "treesynth-task/1"
SOLUTIONS_FORMAT = "treesynth-solutions/1"
UNIT_TOLERANCE = 1e-2
_INFO_KEYS = {"source", "convention", "description", "name", "notes", "units"}
_TASK_KEYS = {"format", "topology", "end_effectors"} | _INFO_KEYS


class TaskError(ValueError):
    """A task or solutions file that cannot be used, and where."""


def write_json(path, data) -> None:
    """Write a JSON file whole or not at all (a temporary file renamed into place)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)     # mkstemp makes it private; a result file is not
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=2)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_json(path, what: str = "file") -> dict:
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise TaskError(f"{path}: no such {what}") from None
    except OSError as err:
        raise TaskError(f"{path}: cannot read the {what}: {err.strerror}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise TaskError(f"{path}: not valid JSON: line {err.lineno} column {err.colno}: "
                        f"{err.msg}") from None
    if not isinstance(data, dict):
        raise TaskError(f"{path}: a {what} is a JSON object, not {type(data).__name__}")
    return data


def _numbers(values, n, where):
    if not isinstance(values, list) or len(values) != n:
        raise TaskError(f"{where}: expected a list of {n} numbers")
    out = []
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise TaskError(f"{where}: entry {i + 1} is {json.dumps(v)}, not a number")
        if not math.isfinite(v):
            raise TaskError(f"{where}: entry {i + 1} is not finite ({v})")
        out.append(float(v))
    return np.array(out)


def _quat_from_matrix(R):
    # Shepperd's method: stable for every rotation
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0] * 4
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    return np.array(q)


def pose_to_dq(pose, where: str) -> np.ndarray:
    """Any of the three pose forms -> a unit dual quaternion (normalised within tolerance)."""
    if isinstance(pose, dict):
        keys = set(pose)
        if keys == {"quaternion", "translation"}:
            q = _numbers(pose["quaternion"], 4, f"{where}: quaternion")
            t = _numbers(pose["translation"], 3, f"{where}: translation")
            nq = np.linalg.norm(q)
            if abs(nq - 1) > UNIT_TOLERANCE:
                raise TaskError(f"{where}: the quaternion has norm {nq:.6g}, not 1 "
                                f"(tolerance {UNIT_TOLERANCE})")
            return np.array(dq.from_rotation_translation(q / nq, t))
        if keys == {"matrix"}:
            M = pose["matrix"]
            if not (isinstance(M, list) and len(M) == 4):
                raise TaskError(f"{where}: matrix: expected 4 rows of 4 numbers")
            M = np.vstack([_numbers(row, 4, f"{where}: matrix row {i + 1}") for i, row in enumerate(M)])
            if np.abs(M[3] - [0, 0, 0, 1]).max() > UNIT_TOLERANCE:
                raise TaskError(f"{where}: matrix: the last row must be [0, 0, 0, 1]")
            R = M[:3, :3]
            err = np.abs(R.T @ R - np.eye(3)).max()
            if err > UNIT_TOLERANCE or np.linalg.det(R) < 0:
                raise TaskError(f"{where}: matrix: the upper-left 3x3 block is not a rotation "
                                f"(|R^T R - I| = {err:.3g}, det {np.linalg.det(R):.3g})")
            U, _, Vt = np.linalg.svd(R)
            return np.array(dq.from_rotation_translation(_quat_from_matrix(U @ Vt), M[:3, 3]))
        extra = sorted(keys - {"quaternion", "translation", "matrix"})
        raise TaskError(f"{where}: a pose object has the keys quaternion and translation, or "
                        f"matrix; got {', '.join(sorted(keys)) or 'none'}"
                        + (f" (unknown: {', '.join(extra)})" if extra else ""))
    P = _numbers(pose, 8, f"{where}: dual quaternion [w,x,y,z,dw,dx,dy,dz]")
    r, d = P[:4], P[4:]
    nr = np.linalg.norm(r)
    if abs(nr - 1) > UNIT_TOLERANCE:
        raise TaskError(f"{where}: not a unit dual quaternion: the real part has norm "
                        f"{nr:.6g} (tolerance {UNIT_TOLERANCE})")
    r, d = r / nr, d / nr
    study = r @ d
    if abs(study) > UNIT_TOLERANCE * max(1.0, np.linalg.norm(d)):
        raise TaskError(f"{where}: not a unit dual quaternion: real . dual = {study:.6g}, "
                        f"not 0 (tolerance {UNIT_TOLERANCE})")
    return np.concatenate([r, d - study * r])


@dataclass
class Task:
    """Absolute poses per end-effector (unit dual quaternions), m of each."""

    topology: str
    poses: dict
    source: str = None

    @property
    def m(self) -> int:
        return len(next(iter(self.poses.values())))


def load_task(path, topology=None) -> Task:
    """Read and check a task file against a topology (text or Topology)."""
    from .topology import format_topology
    from .topology import parse as parse_topology

    data = read_json(path, "task file")
    unknown = sorted(set(data) - _TASK_KEYS)
    if unknown:
        raise TaskError(f"{path}: unknown key {', '.join(map(repr, unknown))} (a task has "
                        f"{', '.join(sorted(_TASK_KEYS - _INFO_KEYS))})")
    if data.get("format", TASK_FORMAT) != TASK_FORMAT:
        raise TaskError(f"{path}: format is {data['format']!r}, expected {TASK_FORMAT!r}")
    if topology is None:
        if "topology" not in data:
            raise TaskError(f"{path}: the task names no topology; give one")
        topology = data["topology"]
    t = parse_topology(topology) if isinstance(topology, str) else topology
    if "topology" in data and parse_topology(data["topology"]) != t:
        raise TaskError(f"{path}: the task is for {data['topology']}, not {format_topology(t)}")
    ees = data.get("end_effectors")
    if not isinstance(ees, dict):
        raise TaskError(f"{path}: end_effectors must be an object {{\"E1\": [poses], ...}}")
    want = [ee.name for ee in t.end_effectors]
    missing, extra = [n for n in want if n not in ees], [n for n in ees if n not in want]
    if missing or extra:
        raise TaskError(f"{path}: {format_topology(t)} has end-effectors {', '.join(want)}; "
                        + "; ".join(filter(None, [
                            f"missing {', '.join(missing)}" if missing else "",
                            f"unknown {', '.join(extra)}" if extra else ""])))
    poses, m = {}, None
    for name in want:
        lst = ees[name]
        if not isinstance(lst, list) or not lst:
            raise TaskError(f"{path}: {name}: expected a list of poses")
        if m is None:
            m = len(lst)
        elif len(lst) != m:
            raise TaskError(f"{path}: {name} has {len(lst)} poses but {want[0]} has {m}: "
                            "every end-effector needs the same number of positions")
        poses[name] = [pose_to_dq(p, f"{path}: {name}, pose {k + 1}") for k, p in enumerate(lst)]
    if m < 2:
        raise TaskError(f"{path}: {m} position; synthesis needs at least 2")
    return Task(format_topology(t), poses, data.get("source"))


def builtin_task() -> Task:
    """The paper's Table 5 task for RR-(RR,R,R), shipped inside the package."""
    path = resources.files("treesynth_cas").joinpath("data").joinpath("table5_task.json")
    with resources.as_file(path) as p:
        return load_task(p)


def task_dict(topology: str, poses: dict, **info) -> dict:
    return {"format": TASK_FORMAT, "topology": topology, **info,
            "end_effectors": {k: [[float(c) for c in p] for p in v] for k, v in poses.items()}}


def solutions_dict(topology: str, m: int, solutions: list) -> dict:
    return {"format": SOLUTIONS_FORMAT, "topology": topology, "positions": m,
            "solutions": solutions}


def random_unit_dq(rng, scale: float) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return np.array(dq.from_rotation_translation(q, rng.uniform(-scale, scale, 3)))


def random_mechanism(system, rng, scale: float = 1.0) -> np.ndarray:
    """x of a random mechanism: lines through points in a box of size ``scale``."""
    from .joints import JOINTS
    joints = {}
    for b in system.layout.blocks:
        model = JOINTS[b.type].model
        u = model.random(rng, scale)
        joints[b.joint] = (u, [model.random_values(rng, scale, u) for _ in range(system.m - 1)])
    return system.x_vector(joints)


def feasible_task(system, seed: int = 0, scale: float = 1.0):
    """A random mechanism and the task it reaches exactly: (x, poses).

    Each end-effector's first pose is random; pose k is ``Q_k P_1`` with
    ``Q_k`` the mechanism's relative displacement (Eq. 27, ``P_1k = P_k P_1^-1``).
    """
    rng = np.random.default_rng(seed)
    x = random_mechanism(system, rng, scale)
    Q = np.asarray(system.fk(x))
    m = system.m
    poses = {}
    for i, ee in enumerate(system.layout.end_effectors):
        P1 = random_unit_dq(rng, scale)
        poses[ee] = [P1] + [np.array(dq.dqmul(Q[:, i * (m - 1) + k], P1)) for k in range(m - 1)]
    return x, poses
