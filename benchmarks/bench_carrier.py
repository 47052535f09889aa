"""The constrained hand's carrier problem (issue 15): why reach decides.

The anthropomorphic hand ``3R-(4R,4R,5R,5R,5R)`` with its directions given (wrist axes along
x, y, z and concurrent, every flexion axis along y through given points, abduction axes
perpendicular to them, the 5R fingers' first axes along x): c = 80, m = 7.  With its axes
given, a planar 3R reaches every planar motion its links can stretch to, so its equations
see the flexion axes only through that limit: the hand's roots are the roots of the
*carrier* -- the same tree with each planar 3R written R P P (a rotation about its first
flexion axis, then slides along x and z) -- at which every finger's two-link inverse
kinematics has a solution at every position.

For each seed: a feasible task of the hand (``feasible_task``); the generating mechanism
written as the carrier (a root of it, checked); the carrier solved by the package
(``oriented``, 2 processes, BUDGET seconds); every carrier root's reach (per finger and
position, (|q - p1| - |l1 - l2|) / (l1 + l2 - |l1 - l2|), 0..1 within reach, with q where
the planar motion takes the third flexion point); the roots within reach lifted (both
elbows) and verified on the hand's own equations.

Writes benchmarks/results/carrier.json (a run of 20 s writes it too: check the budget).   python benchmarks/bench_carrier.py [SEEDS] [BUDGET]
"""

from __future__ import annotations

import sys
import time

from _common import HAND, header, ints, write_results

import numpy as np  # noqa: E402

from treesynth_cas import compile, solve  # noqa: E402
from treesynth_cas.solver import prepare  # noqa: E402
from treesynth_cas.task import feasible_task  # noqa: E402

CARRIER = "3R-(2R2P,2R2P,3R2P,3R2P,3R2P)"
FINGERS = [(4, 4), (8, 4), (12, 5), (17, 5), (22, 5)]      # first joint, joints


def flexion_points(i: int) -> list:
    """Where finger i's three flexion axes cross y = 0.3 (i - 3) at the reference."""
    y, x0 = 0.3 * (i - 3), 1.0 - 0.05 * (i - 3) ** 2
    return [np.array(p) for p in ((x0, y, 0.0), (x0 + 0.4 - 0.02 * i, y, 0.1),
                                  (x0 + 0.7 - 0.03 * i, y, 0.25))]


def constraints(carrier: bool) -> list:
    out = ["concurrent R1 R2 R3", "direction R1 1 0 0", "direction R2 0 1 0",
           "direction R3 0 0 1"]
    for i, (j0, n) in enumerate(FINGERS, start=1):
        ab, fl = j0 + n - 4, j0 + n - 3
        pts = flexion_points(i)
        if n == 5:
            out.append(f"direction R{j0} 1 0 0")
        out += [f"perpendicular R{ab} R{fl}", f"direction R{fl} 0 1 0"]
        if carrier:
            out += ["through R%d %g %g %g" % (fl, *pts[0]),
                    f"direction P{fl + 1} 1 0 0", f"direction P{fl + 2} 0 0 1"]
        else:
            out.append(f"parallel R{fl} R{fl + 1} R{fl + 2}")
            out += ["through R%d %g %g %g" % (fl + r, *pts[r]) for r in range(3)]
    return out


def screw(kind, s, s0, v) -> np.ndarray:
    """The 4 x 4 displacement of one primitive screw of the solutions format."""
    s, s0, M = np.asarray(s, float), np.asarray(s0, float), np.eye(4)
    if kind == "P":
        M[:3, 3] = v * s
        return M
    c = np.cross(s, s0)
    K = np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]])
    R = np.eye(3) + np.sin(v) * K + (1 - np.cos(v)) * K @ K
    M[:3, :3], M[:3, 3] = R, c - R @ c
    return M


def _plane(s):
    e1 = np.cross(s, [1.0, 0, 0]) if abs(s[0]) < 0.9 else np.cross(s, [0, 0, 1.0])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(s, e1)


def reach(G, pts, s) -> float:
    e1, e2 = _plane(s)
    P = lambda x: np.array([x @ e1, x @ e2])  # noqa: E731
    q = P(G[:3, :3] @ pts[2] + G[:3, 3])
    p1, p2, p3 = (P(p) for p in pts)
    l1, l2 = np.linalg.norm(p2 - p1), np.linalg.norm(p3 - p2)
    return (np.linalg.norm(q - p1) - abs(l1 - l2)) / (l1 + l2 - abs(l1 - l2))


def two_link(G, pts, s) -> list:
    """(theta1, theta2, theta3) about the parallel lines through ``pts`` along ``s`` whose
    product is the planar motion G: both elbows, or [] out of reach."""
    e1, e2 = _plane(s)
    P = lambda x: np.array([x @ e1, x @ e2])  # noqa: E731
    q = P(G[:3, :3] @ pts[2] + G[:3, 3])
    p1, p2, p3 = (P(p) for p in pts)
    l1, l2, d = p2 - p1, p3 - p2, q - p1
    A, B = 2 * (l1 @ l2), 2 * (l1[1] * l2[0] - l1[0] * l2[1])
    C = d @ d - l1 @ l1 - l2 @ l2
    rho = np.hypot(A, B)
    if rho < 1e-15 or abs(C) > rho:
        return []
    base, delta = np.arctan2(B, A), np.arccos(np.clip(C / rho, -1, 1))
    phi = np.arctan2((G[:3, :3] @ e1) @ e2, (G[:3, :3] @ e1) @ e1)
    out = []
    for t2 in (base + delta, base - delta):
        w = l1 + np.array([np.cos(t2) * l2[0] - np.sin(t2) * l2[1],
                           np.sin(t2) * l2[0] + np.cos(t2) * l2[1]])
        t1 = np.arctan2(w[0] * d[1] - w[1] * d[0], w @ d)
        out.append((t1, t2, phi - t1 - t2))
    return out


def planar_motions(joints: dict, fl: int, m: int, carrier: bool) -> list:
    names = [f"R{fl}", f"P{fl + 1}", f"P{fl + 2}"] if carrier else [f"R{fl + r}" for r in range(3)]
    out = []
    for k in range(m - 1):
        G = np.eye(4)
        for n in names:
            sc = joints[n]["screws"][0]
            G = G @ screw(sc["kind"], sc["s"], sc["s0"], sc["values"][k])
        out.append(G)
    return out


def to_carrier(joints: list, m: int) -> list:
    """A hand mechanism written as the carrier (angle sum, then the slides)."""
    J, out = {j["name"]: j for j in joints}, []
    for j in joints:
        idx = int(j["name"][1:])
        f = next(((j0, n) for j0, n in FINGERS if j0 + n - 3 <= idx <= j0 + n - 1), None)
        if f is None:
            out.append(j)
            continue
        fl = f[0] + f[1] - 3
        if idx != fl:
            continue
        first = J[f"R{fl}"]["screws"][0]
        psi, a, b = [], [], []
        for k, G in enumerate(planar_motions(J, fl, m, False)):
            ang = sum(J[f"R{fl + r}"]["screws"][0]["values"][k] for r in range(3))
            T = np.linalg.solve(screw("R", first["s"], first["s0"], ang), G)
            psi.append(float(ang))
            a.append(float(T[0, 3]))
            b.append(float(T[2, 3]))
        out.append({"name": f"R{fl}", "type": "R", "screws": [dict(first, values=psi)]})
        for name, axis, vals in ((f"P{fl + 1}", [1.0, 0, 0], a), (f"P{fl + 2}", [0, 0, 1.0], b)):
            out.append({"name": name, "type": "P", "screws": [
                {"kind": "P", "s": axis, "s0": [0.0, 0.0, 0.0], "values": vals}]})
    return out


def lift(joints: list, m: int, elbow: int):
    """A carrier mechanism as the hand (every finger's two-link inverse kinematics), or None."""
    J, out = {j["name"]: j for j in joints}, []
    angles = {}
    for i, (j0, n) in enumerate(FINGERS, start=1):
        fl = j0 + n - 3
        s = np.asarray(J[f"R{fl}"]["screws"][0]["s"], float)
        per_k = []
        for G in planar_motions(J, fl, m, True):
            b = two_link(G, flexion_points(i), s)
            if not b:
                return None
            per_k.append(b[elbow])
        for r in range(3):
            pnt = flexion_points(i)[r]
            angles[f"R{fl + r}"] = {"kind": "R", "s": s.tolist(), "s0": np.cross(pnt, s).tolist(),
                                    "values": [float(v[r]) for v in per_k]}
    for j in joints:
        if j["name"] in angles:
            out.append({"name": j["name"], "type": "R", "screws": [angles[j["name"]]]})
        elif j["type"] != "P":
            out.append(j)
    out += [{"name": f"R{int(n[1:])}", "type": "R", "screws": [sc]}
            for n, sc in angles.items() if n not in J]
    return sorted(out, key=lambda j: int(j["name"][1:]))


def one_task(seed: int, budget: float) -> dict:
    hand, _ = prepare(compile(HAND, 7, constraints=constraints(False)), "oriented")
    carrier = compile(CARRIER, 7, constraints=constraints(True))
    c_sys, _ = prepare(carrier, "oriented")
    x_true, poses = feasible_task(hand, seed=seed)
    m, task_h, task_c = 7, hand.task_vector(poses), c_sys.task_vector(poses)
    true_as_carrier = c_sys.x_from_mechanism(to_carrier(hand.mechanism(x_true), m))
    back = [lift(c_sys.mechanism(true_as_carrier), m, e) for e in (0, 1)]
    back = [hand.max_residual(hand.x_from_mechanism(j), task_h) for j in back if j is not None]
    t0 = time.perf_counter()
    sols = solve(c_sys, poses, starts=10 ** 6, time_limit=budget, jobs=2, seed=1)
    wall = time.perf_counter() - t0
    roots, lifted = [], 0
    for s in sols.solutions:
        J = {j["name"]: j for j in c_sys.mechanism(s.x)}
        ratios = [reach(G, flexion_points(i), np.asarray(J[f"R{j0 + n - 3}"]["screws"][0]["s"]))
                  for i, (j0, n) in enumerate(FINGERS, start=1)
                  for G in planar_motions(J, j0 + n - 3, m, True)]
        res = []
        for elbow in (0, 1):
            joints = lift(list(J.values()), m, elbow)
            if joints is not None:
                res.append(hand.max_residual(hand.x_from_mechanism(joints), task_h))
        lifted += bool(res)
        roots.append({"reach_min": round(min(ratios), 3), "reach_max": round(max(ratios), 3),
                      "lifted_residuals": res})
    return {"seed": seed, "generating_mechanism_as_carrier_residual":
            float(f"{c_sys.max_residual(true_as_carrier, task_c):.3g}"),
            "generating_mechanism_lifted_back_residuals": [float(f"{v:.3g}") for v in back],
            "carrier_starts": sols.starts, "carrier_converged": sols.converged,
            "carrier_roots": len(roots), "within_reach": lifted, "wall_seconds": round(wall, 1),
            "cpu_seconds": round(sols.cpu_seconds, 1), "roots": roots}


def main():
    seeds = ints(sys.argv[1]) if len(sys.argv) > 1 else [1]
    budget = float(sys.argv[2]) if len(sys.argv) > 2 else 240.0
    rows = []
    for seed in seeds:
        rows.append(one_task(seed, budget))
        r = rows[-1]
        print(f"seed {seed}: {r['carrier_roots']} carrier roots from {r['carrier_starts']} starts, "
              f"{r['within_reach']} within reach; generating mechanism as carrier: "
              f"|r| {r['generating_mechanism_as_carrier_residual']}, lifted back: "
              f"{r['generating_mechanism_lifted_back_residuals']}", flush=True)
    write_results("carrier", {**header("the constrained hand's carrier problem"),
                                   "hand": HAND, "carrier": CARRIER,
                                   "hand_constraints": constraints(False),
                                   "carrier_constraints": constraints(True),
                                   "budget_seconds": budget, "tasks": rows})


if __name__ == "__main__":
    main()
