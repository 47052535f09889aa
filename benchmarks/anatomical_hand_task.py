"""A constrained-hand task written without the package (numpy only), for held-out checks.

A hand of the anthropomorphic kind (issue 15): three concurrent wrist axes at a random point
near the origin, random directions; five fingers along a palm, each (after a free axis for the
5R ones) an abduction axis about z, tilted at random, then three flexion axes perpendicular to
it and parallel to each other, knuckles 0.35 and 0.25 apart along the finger, the tip 0.2
beyond; joint values uniform in +-0.8 rad at positions 2-11; each fingertip frame a random
rotation at the tip.  Poses P_k = M_k P_1 by plain 4x4 matrices (Rodrigues' formula), written
as unit dual quaternions (r, d = t r / 2, scalar first).

    python benchmarks/anatomical_hand_task.py SEED TASK.json
"""

import json
import math
import sys

import numpy as np

M_POSITIONS = 11
CONSTRAINTS = ["concurrent R1 R2 R3",
               "perpendicular R4 R5", "parallel R5 R6 R7",
               "perpendicular R8 R9", "parallel R9 R10 R11",
               "perpendicular R13 R14", "parallel R14 R15 R16",
               "perpendicular R18 R19", "parallel R19 R20 R21",
               "perpendicular R23 R24", "parallel R24 R25 R26"]


def unit(v):
    return v / np.linalg.norm(v)


def turn(s, p, angle):
    """4x4 rotation by ``angle`` about the line through p along s."""
    s = unit(s)
    K = np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]])
    R = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, (np.eye(3) - R) @ p
    return M


def quaternion(R):
    w = math.sqrt(max(0.0, 1 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    return np.array([w, x, y, z])


def qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def dual_quaternion(M) -> list:
    r = quaternion(M[:3, :3])
    return [float(c) for c in r] + [float(c) for c in 0.5 * qmul(np.array([0, *M[:3, 3]]), r)]


def hand_task(seed: int) -> dict:
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-0.3, 0.3, 3)
    wrist = [(unit(rng.normal(size=3)), centre) for _ in range(3)]
    fingers = []
    for i, n in enumerate([4, 4, 5, 5, 5]):
        base = np.array([0.5, 0.25 * (i - 2), 0.0])          # knuckles along a palm
        joints = []
        if n == 5:
            joints.append((unit(rng.normal(size=3)), base + rng.normal(scale=0.1, size=3)))
        a = unit(np.array([0, 0, 1.0]) + 0.2 * rng.normal(size=3))
        knuckle = base + np.array([0.1, 0, 0])
        f = unit(np.cross(a, rng.normal(size=3)))            # perpendicular to the abduction axis
        along = unit(np.cross(f, a))
        joints.append((a, knuckle))
        for length in (0.0, 0.35, 0.6):
            joints.append((f, knuckle + length * along + 0.02 * rng.normal() * f))
        fingers.append((joints, knuckle + 0.8 * along))
    wrist_values = rng.uniform(-0.8, 0.8, (M_POSITIONS - 1, 3))
    poses = {}
    for e, (joints, tip) in enumerate(fingers, start=1):
        first = np.eye(4)
        Q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        first[:3, :3], first[:3, 3] = Q * np.sign(np.linalg.det(Q)), tip
        out = [dual_quaternion(first)]
        for k in range(M_POSITIONS - 1):
            M = np.eye(4)
            for (s, p), v in zip(wrist, wrist_values[k]):
                M = M @ turn(s, p, v)
            for s, p in joints:
                M = M @ turn(s, p, rng.uniform(-0.8, 0.8))
            out.append(dual_quaternion(M @ first))
        poses[f"E{e}"] = out
    return {"format": "treesynth-task/1", "topology": "3R-(4R,4R,5R,5R,5R)",
            "source": f"benchmarks/anatomical_hand_task.py {seed}",
            "constraints": CONSTRAINTS, "end_effectors": poses}


if __name__ == "__main__":
    with open(sys.argv[2], "w") as fh:
        json.dump(hand_task(int(sys.argv[1])), fh)
