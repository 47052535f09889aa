"""Task files (DESIGN.md section 3) and random feasible tasks; the solutions file, which
carries its task, is :mod:`treesynth_cas.solutions_file`.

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
from pathlib import Path

import numpy as np

from . import dualquat as dq
from .files import FileError, read_json, write_json  # noqa: F401  (the task files' I/O)
from .records import record


def task_scale(poses: dict) -> float:
    """The size of a task: its largest translation, at least 1 (the starts' box, the
    merge tolerance and the criteria's lengths are measured in it)."""
    t = [np.linalg.norm(dq.translation(p)) for ps in poses.values() for p in ps]
    return max(1.0, float(max(t)))


def task_size(poses: dict) -> float:
    """The size of a task whatever its origin and units: the largest distance between
    two of its positions (over every end-effector), 1 where they are all one point.  The
    criteria measure moments and slides in it, so that a design's margins do not change
    when the task is written about another origin, or in cm instead of m (the starts'
    :func:`task_scale` is about the base, which is at the origin)."""
    t = np.array([dq.translation(p) for ps in poses.values() for p in ps], dtype=float)
    d = float(np.max(np.linalg.norm(t[:, None] - t[None], axis=-1))) if len(t) else 0.0
    return d if d > 1e-12 * max(1.0, float(np.max(np.abs(t)))) else 1.0


TASK_FORMAT = "treesynth-task/1"
SOLUTIONS_FORMAT = "treesynth-solutions/1"
UNIT_TOLERANCE = 1e-2
_INFO_KEYS = {"source", "convention", "description", "name", "notes", "units"}
_TASK_KEYS = {"format", "topology", "end_effectors", "constraints", "conditions",
              "velocities", "accelerations"} | _INFO_KEYS


# Bounds on what is accepted (README, "Interruptions, bad input and bounds"): beyond them
# a system would take the machine's memory or numbers would overflow in the kinematics.
MAX_POSITIONS = 100
MAX_COORDINATE = 1e6


class TaskError(FileError):
    """A task or solutions file that cannot be used, and where."""


def _numbers(values, n, where):
    if not isinstance(values, list) or len(values) != n:
        raise TaskError(f"{where}: expected a list of {n} numbers")
    out = []
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise TaskError(f"{where}: entry {i + 1} is {json.dumps(v)}, not a number")
        if not math.isfinite(v):
            raise TaskError(f"{where}: entry {i + 1} is not finite ({v})")
        if abs(v) > MAX_COORDINATE:
            raise TaskError(f"{where}: entry {i + 1} is {v:.6g}: beyond the bound of "
                            f"{MAX_COORDINATE:g} on a coordinate")
        out.append(float(v))
    return np.array(out)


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
            return np.array(dq.from_rotation_translation(dq.quat_from_matrix(U @ Vt), M[:3, 3]))
        extra = sorted(keys - {"quaternion", "translation", "matrix"})
        raise TaskError(f"{where}: a pose object has the keys quaternion and translation, or "
                        f"matrix; got {', '.join(map(_printable, sorted(keys))) or 'none'}"
                        + (f" (unknown: {', '.join(map(_printable, extra))})" if extra else ""))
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


@record
class Task:
    """Absolute poses per end-effector (unit dual quaternions), m of each."""

    topology: str
    poses: dict
    source: str = None
    constraints: list = None     # design constraints (treesynth_cas.constraints), or None
    file: str = None             # the file it was read from
    conditions: object = None    # motion conditions (treesynth_cas.conditions), or None
    units: str = None            # the length unit the task says it is written in ("cm")
    rates: object = None         # velocities and accelerations (treesynth_cas.twists), or None

    @property
    def m(self) -> int:
        return len(next(iter(self.poses.values())))


def _read(path, what: str) -> dict:
    try:
        return read_json(path, what)
    except TaskError:
        raise
    except FileError as err:
        raise TaskError(str(err)) from None


def _topology_of(data: dict, path, key: str = "topology"):
    """The topology a file names, as a Topology; faults name the file."""
    from .parse import TopologyError
    text = data[key]
    if not isinstance(text, str):
        raise TaskError(f"{path}: {key} must be a topology string such as \"RR-(RR,R,R)\", "
                        f"not {json.dumps(text)[:40]}")
    try:
        return _parsed(text)
    except TopologyError as err:
        raise TaskError(f"{path}: {key}: {err}") from None


def _parsed(text: str):
    """A Topology, or for a text with kinematic loops its :class:`~treesynth_cas.loops.
    LinkageGraph` (the graph's joints, which constraints name, and its end-effectors)."""
    from .topology import parse as parse_topology
    if "[" in text:
        from .parse import has_loops, parse_branches
        if has_loops(parse_branches(text)):
            from .loops import LinkageGraph
            return LinkageGraph(text)
    return parse_topology(text)


def load_task(path, topology=None) -> Task:
    """Read and check a task file against a topology (text or Topology); a solutions
    file written by ``solve`` gives the task it solved."""
    data = _read(path, "task file")
    if data.get("format") == SOLUTIONS_FORMAT:      # a solutions file carries its task
        if not isinstance(data.get("task"), dict):
            raise TaskError(f"{path}: a solutions file that does not carry its task")
        data = data["task"]
    unknown = sorted(set(data) - _TASK_KEYS)
    if unknown:
        raise TaskError(f"{path}: unknown key {', '.join(map(repr, unknown))} (a task has "
                        f"{', '.join(sorted(_TASK_KEYS - _INFO_KEYS))})")
    if data.get("format", TASK_FORMAT) != TASK_FORMAT:
        raise TaskError(f"{path}: format is {repr(data['format'])[:60]}, expected "
                        f"{TASK_FORMAT!r}")
    if topology is None:
        if "topology" not in data:
            raise TaskError(f"{path}: the task names no topology; give one")
        t = _topology_of(data, path)
    else:
        t = _parsed(topology) if isinstance(topology, str) else topology
        if "topology" in data and _topology_of(data, path) != t:
            raise TaskError(f"{path}: the task is for {data['topology']}, not {t}")
    ees = data.get("end_effectors")
    if not isinstance(ees, dict):
        raise TaskError(f"{path}: end_effectors must be an object {{\"E1\": [poses], ...}}")
    want = [ee.name for ee in t.end_effectors]
    missing, extra = [n for n in want if n not in ees], [n for n in ees if n not in want]
    if missing or extra:
        raise TaskError(f"{path}: {t} has end-effectors {', '.join(want)}; "
                        + "; ".join(filter(None, [
                            f"missing {', '.join(missing)}" if missing else "",
                            f"unknown {', '.join(map(_printable, extra))}" if extra else ""])))
    poses, m = {}, None
    for name in want:
        lst = ees[name]
        if not isinstance(lst, list) or not lst:
            raise TaskError(f"{path}: {name}: expected a list of poses")
        if m is None:
            m = len(lst)
            if m > MAX_POSITIONS:
                raise TaskError(f"{path}: {name} has {m} poses; at most {MAX_POSITIONS} "
                                "positions are accepted")
        elif len(lst) != m:
            raise TaskError(f"{path}: {name} has {len(lst)} poses but {want[0]} has {m}: "
                            "every end-effector needs the same number of positions")
        poses[name] = [pose_to_dq(p, f"{path}: {name}, pose {k + 1}") for k, p in enumerate(lst)]
    if m < 2:
        raise TaskError(f"{path}: {m} position; synthesis needs at least 2")
    source = data.get("source")
    constraints = None
    if data.get("constraints"):
        from .constraints import ConstraintError, load_list, resolve
        try:
            constraints = load_list(data["constraints"], str(path))
            resolve(constraints, t)
        except ConstraintError as err:
            raise TaskError(str(err)) from None
    conditions = None
    if "conditions" in data:
        from .conditions import ConditionError, from_dict
        try:
            conditions = from_dict(data["conditions"], [j.name for j in t.joints], f"{path}: ")
        except ConditionError as err:
            raise TaskError(str(err)) from None
    rates = None
    if "velocities" in data or "accelerations" in data:
        from .twists import TwistError, from_task
        try:
            rates = from_task(data, want, m, f"{path}: ") or None
        except TwistError as err:
            raise TaskError(str(err)) from None
    units = data.get("units")
    return Task(str(t), poses, source if isinstance(source, str) else None,
                constraints, str(path), conditions, units if isinstance(units, str) else None,
                rates)


def _printable(text) -> str:
    return json.dumps(str(text))[1:-1][:40]


def builtin_task() -> Task:
    """The paper's Table 5 task for RR-(RR,R,R), shipped inside the package."""
    # beside this module (importlib.resources would cost 70 ms of imports for it)
    return load_task(Path(__file__).resolve().parent / "data" / "table5_task.json")


def task_dict(topology: str, poses: dict, **info) -> dict:
    return {"format": TASK_FORMAT, "topology": topology, **info,
            "end_effectors": {k: [[float(c) for c in p] for p in v] for k, v in poses.items()}}


def random_unit_dq(rng, scale: float) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return np.array(dq.from_rotation_translation(q, rng.uniform(-scale, scale, 3)))


def random_mechanism(system, rng, scale: float = 1.0) -> np.ndarray:
    """x of a random mechanism: lines through points in a box of size ``scale``; with
    design constraints, moved onto them (:func:`onto_constraints`)."""
    from .joints import JOINTS
    joints = {}
    for b in system.layout.blocks:
        model = JOINTS[b.type].model
        u = model.random(rng, scale)
        joints[b.joint] = (u, [model.random_values(rng, scale, u) for _ in range(system.m - 1)])
    x = system.x_vector(joints)
    if system.layout.constraints:
        x = onto_constraints(system, x)[0]
    return x


def onto_constraints(system, x, iterations: int = 40):
    """(x, its largest structural row): the structural unknowns moved by minimum-norm
    Gauss-Newton until every row on them alone vanishes -- the joints' own, the design
    constraints, the gauge rows -- the nearest constrained mechanism, roughly."""
    L = system.layout
    rows = np.flatnonzero(np.asarray(L.r_position) == 0)
    cols = np.arange(L.n_structural)
    poses = 8 * L.m * len(L.end_effectors)     # (a mixed task's rate targets after: 0)
    task = np.concatenate([np.tile([1.0, 0, 0, 0, 0, 0, 0, 0], poses // 8),
                           np.zeros(L.n_task - poses)])
    x = np.array(x, dtype=float)
    e = np.inf
    for _ in range(iterations):
        r, J = system.jacobian(x, task)
        r = np.asarray(r).ravel()[rows]
        e = float(np.max(np.abs(r))) if r.size else 0.0
        if not e > 1e-13:
            break
        A = np.asarray(J[rows.tolist(), cols.tolist()].full())
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(r))):
            return x, np.inf        # far off: another draw, or the caller's message
        try:
            x[cols] -= np.linalg.lstsq(A, r, rcond=None)[0]
        except np.linalg.LinAlgError:
            return x, np.inf
    return x, e


def smooth_values(system, x, rng, scale: float = 1.0) -> np.ndarray:
    """``x`` with every joint value moving smoothly from position 1 to m: a ramp to a
    random end (angles within 1 rad, slides within ``scale``) plus a random half sine of
    a third of that -- a motion a mechanism makes, as a recorded grasp is, where the
    random values of :func:`random_mechanism` jump from position to position."""
    L, m = system.layout, system.m
    x = np.array(x, dtype=float)
    u = np.arange(1, m) / (m - 1)
    for b in L.blocks:
        for i in range(b.per_position):
            a, c = rng.uniform(-1, 1, 2) * scale ** (b.type == "P")
            x[L.value_track(b.joint, i)] = a * u + (c / 3) * np.sin(np.pi * u)
    return x


def feasible_task(system, seed: int = 0, scale: float = 1.0, smooth: bool = False):
    """A random mechanism and the task it reaches exactly: (x, poses).

    Each end-effector's first pose is random; pose k is ``Q_k P_1`` with
    ``Q_k`` the mechanism's relative displacement (Eq. 27, ``P_1k = P_k P_1^-1``).
    ``smooth``: the joint values move smoothly through the positions
    (:func:`smooth_values`) instead of at random.
    """
    rng = np.random.default_rng(seed)
    L = system.layout
    for _ in range(NORMALIZATION_DRAWS):
        x = random_mechanism(system, rng, scale)
        if smooth:
            x = smooth_values(system, x, rng, scale)
        if L.normalization and not L.constraints:
            # the gauge rows are rows on the structural unknowns too: a mechanism put on
            # them first makes a task that needs no walk along its gauge afterwards
            x = onto_constraints(system, x)[0]
        if (L.constraints or L.normalization) and not onto_constraints(system, x, 1)[1] <= 1e-12:
            continue        # the constraints or gauge rows were not reached from this draw
        Q = np.asarray(system.fk(x))
        m = system.m
        poses = {}
        for i, ee in enumerate(system.layout.end_effectors):
            P1 = random_unit_dq(rng, scale)
            poses[ee] = [P1] + [np.array(dq.dqmul(Q[:, i * (m - 1) + k], P1))
                                for k in range(m - 1)]
        if not L.normalization:
            return x, poses
        task = system.task_vector(poses)
        if np.max(np.abs(np.asarray(system.residual(x, task)))) <= 1e-10:
            return x, poses
        y = _onto_normalization(system, x, task)    # (a joint's rows at each position moved)
        if y is not None:
            return y, poses
    raise ValueError(f"{system.topology}: {NORMALIZATION_DRAWS} random mechanisms could not "
                     "be written on its " + ("design constraints and " if system.layout.constraints
                                             else "") + "gauge-removing rows")


# random mechanisms drawn for a task of a normalized system until one is written on its
# rows (the continuation that moves it along its gauge can fail; another draw is as good)
NORMALIZATION_DRAWS = 10


def _onto_normalization(system, x, task):
    """The same mechanism written to satisfy the gauge-removing rows (only they are
    nonzero at a random mechanism): along its gauge, by :func:`~.normalize.onto`; or
    None."""
    from .normalize import onto

    def f(y, t):
        r, J = system.jacobian(y, t)
        return np.asarray(r).ravel(), np.asarray(J.full())
    return onto(f, x, task)
