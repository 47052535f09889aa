"""Human grasps as tasks: a hand model of human joint axes and proportions closing a
grasp, its fingertip frames the task of a wrist-and-fingers tree (issue 30).

The random tasks of :mod:`~treesynth_cas.task` come from a mechanism of the topology
itself, so an exact (or exact-in-the-least-squares-sense) fit always exists.  A recorded
grasp does not: the human finger has four joints (abduction and flexion at the
knuckle, PIP, and a DIP that follows the PIP, about 2/3 of its angle), the thumb four
independent ones, the wrist axes do not quite meet, and the recording has noise.  Only
an approximate design of ``3R-(3R,3R,3R)`` reaches it, and the generating hand is the
reference a designer compares against: it stays within its own joint ranges (at most
1.6 rad a joint over the grasp) and moves a little at each frame.

The model (lengths in cm, palm frame at the wrist: x towards the fingers, y towards
the thumb, z out of the back of the hand; the open hand is the reference
configuration, task position 1):

===========  ===============================================================
wrist        flexion about y, deviation about z 0.3-0.6 cm further, pronation
             about x: three axes that nearly meet
finger       knuckle (MCP) at the palm's end; abduction about the palm's
             normal, flexion about the finger's lateral axis, PIP and DIP
             parallel to it at the proximal and middle phalanx's ends; the tip
             frame at the distal phalanx's end, x along it
thumb        CMC two skew axes (flexion, abduction) at the thumb's base, MCP and
             IP flexion
===========  ===============================================================

Each hand is drawn from a seed: an overall size (0.85-1.15 of an adult hand, whose
middle finger is 9.3 cm), every segment's proportion (+-10 %), every axis tilted a few
degrees; the grasp closes each joint from 0 to a closed value along a smooth step with
a small delay per joint (proximal joints first), the wrist flexing and turning a
little.  Noise: each recorded position off by ``noise`` (cm, standard deviation a
coordinate), each orientation by ``noise / 5`` rad about a random axis (a marker frame
of 5 cm).
"""

from __future__ import annotations

import math

import numpy as np

from . import dualquat as dq

# (name, knuckle x, knuckle y, phalanges in cm, splay in degrees, closed MCP, PIP)
FINGERS = {
    "index": (9.4, 2.2, (4.1, 2.4, 1.9), 6.0, 1.25, 1.45),
    "middle": (9.7, 0.3, (4.5, 2.8, 2.0), 0.0, 1.30, 1.50),
    "ring": (9.3, -1.6, (4.2, 2.6, 1.9), -5.0, 1.30, 1.45),
    "little": (8.5, -3.3, (3.4, 1.9, 1.7), -11.0, 1.25, 1.40),
}
THUMB = (2.6, 2.4, (4.6, 3.2, 2.6))      # CMC x, y; metacarpal, proximal, distal
DIP_OF_PIP = 2.0 / 3.0                   # the DIP follows the PIP (the human coupling)
NOISE = 0.02                             # cm: a motion-capture marker's noise
ORIENTATION_LEVER = 5.0                  # cm: orientation noise = noise / this, rad

# which fingers a tree's branches are, by their number (the thumb last)
HANDS = {1: ["index"], 2: ["index", "thumb"], 3: ["index", "middle", "thumb"],
         4: ["index", "middle", "ring", "thumb"],
         5: ["index", "middle", "ring", "little", "thumb"]}


class GraspError(ValueError):
    """A topology that is not a wrist and fingers; the message says why."""


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _tilt(rng, s, degrees: float) -> np.ndarray:
    """``s`` turned by a random small angle (normal, ``degrees`` standard deviation)."""
    return _unit(np.asarray(s) + math.radians(degrees) * rng.normal(size=3))


def _rz(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _axis(s, p) -> dict:
    s = _unit(s)
    return {"s": s, "s0": np.cross(np.asarray(p, dtype=float), s)}


def hand(n_fingers: int, seed: int = 0) -> dict:
    """A human hand of ``n_fingers`` branches (the thumb last): {"wrist": [axes],
    "fingers": [{"name", "axes", "tip" (4x4 at the open hand), "closed" (values),
    "coupled" (index of the DIP, or None)}], "size"}; each axis a line {s, s0}."""
    if n_fingers not in HANDS:
        raise GraspError(f"a hand of {n_fingers} fingers: the model has 1 to 5 "
                         "(index, middle, ring, little, then the thumb)")
    rng = np.random.default_rng(seed)
    size = rng.uniform(0.85, 1.15)
    prop = lambda: size * rng.uniform(0.9, 1.1)              # noqa: E731
    tilt = 3.0
    off = rng.uniform(0.3, 0.6) * size
    wrist = [_axis(_tilt(rng, (0, 1, 0), tilt), (0, 0, 0)),
             _axis(_tilt(rng, (0, 0, 1), tilt), (off, 0, 0.2 * rng.normal())),
             _axis(_tilt(rng, (1, 0, 0), tilt), (0, 0.2 * rng.normal(), 0))]
    fingers = []
    for name in HANDS[n_fingers]:
        if name == "thumb":
            fingers.append(_thumb(rng, size, prop, tilt))
            continue
        kx, ky, phal, splay, mcp, pip = FINGERS[name]
        R = _rz(splay + rng.normal(scale=2.0))
        along, lateral, normal = R[:, 0], R[:, 1], R[:, 2]
        knuckle = size * np.array([kx, ky, 0.0]) + 0.2 * size * rng.normal(size=3) * [1, 1, 0.5]
        lengths = [prop() * v for v in phal]
        flex = _tilt(rng, lateral, tilt)
        pts = [knuckle, knuckle + lengths[0] * along, knuckle + (lengths[0] + lengths[1]) * along]
        axes = [_axis(_tilt(rng, normal, tilt), knuckle + 0.3 * size * along * rng.uniform())]
        axes += [_axis(_tilt(rng, flex, 1.5), p) for p in pts]
        tip = np.eye(4)
        tip[:3, :3] = R
        tip[:3, 3] = pts[2] + lengths[2] * along
        closed = [rng.normal(scale=0.12), mcp * rng.uniform(0.85, 1.05),
                  pip * rng.uniform(0.85, 1.05)]
        closed.append(DIP_OF_PIP * closed[2])
        fingers.append({"name": name, "axes": axes, "tip": tip, "closed": closed,
                        "coupled": 3})
    return {"wrist": wrist, "wrist_closed": [rng.uniform(0.15, 0.35), rng.uniform(-0.15, 0.05),
                                              rng.uniform(0.1, 0.35)],
            "fingers": fingers, "size": size}


def _thumb(rng, size, prop, tilt) -> dict:
    """The thumb: two skew CMC axes at its base, MCP and IP flexion."""
    bx, by, phal = THUMB
    base = size * np.array([bx, by, -1.0])
    along = _unit([0.55, 0.75, -0.35] + 0.05 * rng.normal(size=3))
    side = _unit(np.cross([0, 0, 1.0], along))
    up = np.cross(along, side)
    lengths = [prop() * v for v in phal]
    cmc_flex = _tilt(rng, up, 5.0)
    cmc_abd = _tilt(rng, _unit(side + 0.3 * up), 5.0)
    mcp = base + lengths[0] * along
    ip = mcp + lengths[1] * along
    axes = [_axis(cmc_flex, base), _axis(cmc_abd, base + 0.4 * size * along),
            _axis(_tilt(rng, side, tilt), mcp), _axis(_tilt(rng, side, tilt), ip)]
    tip = np.eye(4)
    tip[:3, :3] = np.column_stack([along, side, up])
    tip[:3, 3] = ip + lengths[2] * along
    closed = [rng.uniform(0.4, 0.7), rng.uniform(0.3, 0.6), rng.uniform(0.3, 0.6),
              rng.uniform(0.4, 0.8)]
    # each joint turns the way that brings the tip across the palm (opposition)
    palm = size * np.array([6.5, 0.5, -4.0])
    for i, a in enumerate(axes):
        moved = [np.asarray(dq.translation(dq.dqmul(_motion(a, v), dq.from_rotation_translation(
            (1.0, 0, 0, 0), tip[:3, 3])))) for v in (0.1, -0.1)]
        if np.linalg.norm(moved[1] - palm) < np.linalg.norm(moved[0] - palm):
            closed[i] = -closed[i]
    return {"name": "thumb", "axes": axes, "tip": tip, "closed": closed, "coupled": None}


def _smooth_step(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


def closing(closed, frames: int, rng, delays=None) -> np.ndarray:
    """(frames, joints) values from 0 to ``closed`` along smooth steps, each joint
    starting a little later than the one before it (proximal first)."""
    u = np.linspace(0.0, 1.0, frames)
    n = len(closed)
    delays = np.sort(rng.uniform(0.0, 0.15, n)) if delays is None else delays
    return np.column_stack([c * _smooth_step((u - d) / (1 - d)) for c, d in zip(closed, delays)])


def grasp_task(topology, frames: int, seed: int = 0, noise: float = NOISE) -> tuple:
    """(poses, hand_joints, info): a human grasp of ``frames`` frames as the task of
    ``topology`` (a wrist and fingers: a root chain and one branch a finger), the
    generating hand as solutions-format joints (its own tree, each finger with its
    four joints, the DIP moving with the PIP), and a summary."""
    from .topology import parse
    t = parse(topology) if isinstance(topology, str) else topology
    n = t.b
    if frames < 2:
        raise GraspError("a grasp needs at least 2 frames")
    H = hand(n, seed)
    rng = np.random.default_rng([seed, 1])
    noise_rng = np.random.default_rng([seed, 2])    # the same hand and grasp at any noise
    wrist_values = closing(H["wrist_closed"], frames, rng)
    poses, joints, names = {}, [], iter(range(1, 10 ** 6))
    for axis, vals in zip(H["wrist"], wrist_values.T):
        joints.append(_joint(next(names), axis, vals))
    W = [dq.dqprod([_motion(a, v) for a, v in zip(H["wrist"], wrist_values[k])])
         for k in range(frames)]
    for i, f in enumerate(H["fingers"], start=1):
        values = closing(f["closed"], frames, rng)
        if f["coupled"] is not None:
            values[:, f["coupled"]] = DIP_OF_PIP * values[:, f["coupled"] - 1]
        tip = dq.from_rotation_translation(dq.quat_from_matrix(f["tip"][:3, :3]), f["tip"][:3, 3])
        out = []
        for k in range(frames):
            M = dq.dqprod([W[k]] + [_motion(a, v) for a, v in zip(f["axes"], values[k])])
            P = np.array(dq.dqmul(M, tip))
            out.append(_noisy(P, noise_rng, noise))
        poses[f"E{i}"] = out
        joints += [_joint(next(names), a, v) for a, v in zip(f["axes"], values.T)]
    hand_tree = "3R-(" + ",".join(f"{len(f['axes'])}R" for f in H["fingers"]) + ")"
    info = {"fingers": [f["name"] for f in H["fingers"]], "hand_size_cm": round(9.3 * H["size"], 3),
            "noise_cm": noise, "hand_topology": hand_tree,
            "largest_travel_rad": float(max(max(abs(v) for v in j["screws"][0]["values"])
                                            for j in joints))}
    return poses, joints, info


def _motion(axis: dict, value: float):
    return dq.screw_motion(axis["s"], axis["s0"], math.cos(value / 2), math.sin(value / 2))


def _joint(n: int, axis: dict, values) -> dict:
    """A solutions-format R joint: its line at position 1 and its values at 2..m."""
    return {"name": f"R{n}", "type": "R",
            "screws": [{"kind": "R", "s": [float(c) for c in axis["s"]],
                        "s0": [float(c) for c in axis["s0"]],
                        "values": [float(v) for v in np.asarray(values)[1:]]}]}


def _noisy(P, rng, noise: float) -> np.ndarray:
    """A recorded pose: ``P`` moved by ``noise`` (cm a coordinate) and turned by
    ``noise / ORIENTATION_LEVER`` rad about a random axis."""
    if noise <= 0:
        return P
    t = np.asarray(dq.translation(P)) + rng.normal(scale=noise, size=3)
    a = _unit(rng.normal(size=3)) * rng.normal(scale=noise / ORIENTATION_LEVER)
    th = float(np.linalg.norm(a))
    e = np.concatenate(([math.cos(th / 2)], math.sin(th / 2) * a / th)) if th > 0 \
        else np.array([1.0, 0, 0, 0])
    q = np.array(dq.qmul(e, P[:4]))
    return np.array(dq.from_rotation_translation(q, t))
