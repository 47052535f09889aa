"""Velocity and acceleration specifications of a mixed task (Section 6.1, ref. [45];
issue 32): what the task file says, checked, and the spatial twists the equations take.

In the task file, beside ``end_effectors``::

    "velocities":    {"E1": [[k, [wx, wy, wz, vx, vy, vz]], ...], ...}
    "accelerations": {"E1": [[k, [ax, ay, az, lx, ly, lz]], ...], ...}

``k`` a task position (1-based).  A velocity is the end-effector's angular velocity w and
the linear velocity v of its frame's origin, both in the base frame (pinocchio's
LOCAL_WORLD_ALIGNED); an acceleration is the angular acceleration and the classical
linear acceleration (the second time derivative) of that origin, base frame.  Every
end-effector is given the same positions, and an acceleration at k needs a velocity at k.

The design equations take them as the spatial twist and its time derivative, both about
the base's origin (:func:`spatial_twist`, :func:`spatial_acceleration`): with p the
frame's origin at position k, the origin-point velocity is ``v - w x p`` and its derivative
``a - alpha x p - w x v``.
"""

from __future__ import annotations

import json
import math

import numpy as np

from .records import field, record

KEYS = ("velocities", "accelerations")


class TwistError(ValueError):
    """A velocity or acceleration entry that cannot be used, and where."""


@record
class Rates:
    """The mixed part of a task: per end-effector, k -> the six numbers given."""

    velocities: dict = field(default_factory=dict)      # ee -> {k: (w, v)}
    accelerations: dict = field(default_factory=dict)   # ee -> {k: (alpha, a)}

    @property
    def velocity_positions(self) -> list:
        """The task positions (1-based) with a velocity, ascending."""
        return sorted(next(iter(self.velocities.values()), {}))

    @property
    def acceleration_positions(self) -> list:
        return sorted(next(iter(self.accelerations.values()), {}))

    def __bool__(self) -> bool:
        return bool(self.velocities or self.accelerations)

    def to_dict(self) -> dict:
        out = {}
        for key, table in (("velocities", self.velocities), ("accelerations", self.accelerations)):
            if table:
                out[key] = {ee: [[k, [float(c) for c in v]] for k, v in sorted(per.items())]
                            for ee, per in table.items()}
        return out


def _six(value, where: str) -> np.ndarray:
    if not isinstance(value, list) or len(value) != 6:
        raise TwistError(f"{where}: six numbers [wx, wy, wz, vx, vy, vz], not "
                         f"{json.dumps(value)[:60]}")
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise TwistError(f"{where}: entry {i + 1} is {json.dumps(v)[:30]}, not a finite number")
    return np.array(value, dtype=float)


def from_task(data: dict, ees: list, m: int, where: str = "") -> Rates:
    """The ``velocities`` and ``accelerations`` of a task file's ``data`` for the
    end-effectors ``ees`` at m positions, checked; each fault names the key, the
    end-effector and the entry."""
    out = Rates()
    for key in KEYS:
        if key not in data:
            continue
        table = data[key]
        w = f"{where}{key}"
        if not isinstance(table, dict):
            raise TwistError(f"{w}: an object {{\"E1\": [[k, [six numbers]], ...], ...}}")
        missing = [e for e in ees if e not in table]
        extra = [e for e in table if e not in ees]
        if extra:
            raise TwistError(f"{w}: no end-effector {', '.join(map(str, extra))} (the task's: "
                             f"{', '.join(ees)})")
        if missing:
            raise TwistError(f"{w}: {', '.join(missing)} missing: every end-effector is given "
                             f"the same positions ({', '.join(e for e in ees if e in table)} "
                             "have some)")
        parsed = {}
        for ee in ees:
            entries = table[ee]
            if not isinstance(entries, list):
                raise TwistError(f"{w}: {ee}: a list of [k, [six numbers]]")
            per = {}
            for n, item in enumerate(entries, start=1):
                at = f"{w}: {ee}, entry {n}"
                if not isinstance(item, list) or len(item) != 2:
                    raise TwistError(f"{at}: [k, [six numbers]], not {json.dumps(item)[:60]}")
                k = item[0]
                if isinstance(k, bool) or not isinstance(k, int):
                    raise TwistError(f"{at}: k is {json.dumps(k)[:20]}, not a whole number")
                if not 1 <= k <= m:
                    raise TwistError(f"{at}: k = {k}, but the task has positions 1 to {m}")
                if k in per:
                    raise TwistError(f"{at}: position {k} given twice")
                per[k] = _six(item[1], at)
            parsed[ee] = per
        first = set(parsed[ees[0]])
        for ee in ees[1:]:
            if set(parsed[ee]) != first:
                raise TwistError(f"{w}: {ee} is given positions {sorted(parsed[ee])} and "
                                 f"{ees[0]} {sorted(first)}: every end-effector the same")
        setattr(out, key, parsed)
    if out.accelerations:
        lacking = sorted(set(out.acceleration_positions) - set(out.velocity_positions))
        if lacking:
            raise TwistError(f"{where}accelerations: position {lacking[0]} has an acceleration "
                             "and no velocity (an acceleration at k needs the velocity at k)")
    return out


def spatial_twist(w, v, p) -> np.ndarray:
    """(w, v of the frame's origin p) -> the spatial twist (w, v - w x p) about the base
    origin: the six numbers 2 dQ/dt conj(Q) of the dual quaternion equations."""
    w, v, p = (np.asarray(a, dtype=float) for a in (w, v, p))
    return np.concatenate([w, v - np.cross(w, p)])


def spatial_acceleration(alpha, a, w, v, p) -> np.ndarray:
    """The time derivative of :func:`spatial_twist`: (alpha, a - alpha x p - w x v)."""
    alpha, a, w, v, p = (np.asarray(x, dtype=float) for x in (alpha, a, w, v, p))
    return np.concatenate([alpha, a - np.cross(alpha, p) - np.cross(w, v)])


def frame_velocity(twist, p) -> tuple:
    """The inverse of :func:`spatial_twist`: (w, v of the point p)."""
    t = np.asarray(twist, dtype=float)
    return t[:3], t[3:] + np.cross(t[:3], p)


def frame_acceleration(twist, dtwist, p) -> tuple:
    """The inverse of :func:`spatial_acceleration` given the twist: (alpha, a of p)."""
    w, v = frame_velocity(twist, p)
    d = np.asarray(dtwist, dtype=float)
    return d[:3], d[3:] + np.cross(d[:3], p) + np.cross(w, v)
