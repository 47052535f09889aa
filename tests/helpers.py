"""Shared test helpers (imported by path from the tests)."""

import numpy as np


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
