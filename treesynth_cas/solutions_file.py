"""The solutions file (DESIGN.md section 3): every solution's x read and checked, what a
combination or a partner names, the file's entries reordered.

A solutions file is read whole by every command that uses it (``check``, ``rank``,
``export``, ``plot``): a joint that is not a line of the topology's type, a direction that
is not a unit vector, a reference to no solution or no joint is a :class:`TaskError`
naming the file, the solution, the joint and the screw.
"""

from __future__ import annotations

import json
import math

import numpy as np

from .task import (SOLUTIONS_FORMAT, UNIT_TOLERANCE, TaskError, _numbers, _printable,  # noqa: F401
                   _read, _topology_of)


def _screw_numbers(screw: dict, key: str, n: int, where: str) -> list:
    if key not in screw:
        raise TaskError(f"{where}: no {key!r}")
    return [float(v) for v in _numbers(screw[key], n, f"{where}: {key}")]


def _unit_direction(s: list, where: str) -> list:
    """A screw's direction as read, refused unless |s| is 1 within the files' tolerance
    (DESIGN.md section 1; the paper's Table 6, printed to three decimals, is within 4e-4):
    a direction of length 0 (or 1e-300, or 1e6) describes no joint, and every consumer --
    plot, rank, the exports -- would divide by it."""
    n = math.sqrt(sum(c * c for c in s))
    if not abs(n - 1) <= UNIT_TOLERANCE:
        raise TaskError(f"{where}: s = [{', '.join(f'{c:.6g}' for c in s)}] is not a unit "
                        f"direction (|s| = "
                        f"{n:.3g}; a joint's axis has |s| = 1): not a mechanism")
    return s


def _reference(part, where: str, count: int, joints) -> None:
    """A combination's or partner's ``{"joints": [...], "solution": n}``."""
    if not isinstance(part, dict) or set(part) - {"joints", "solution"}:
        raise TaskError(f"{where}: an object {{\"joints\": [joint names], \"solution\": n}}, "
                        f"not {_printable(json.dumps(part))}")
    n = part.get("solution")
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= count:
        raise TaskError(f"{where}: 'solution' must be a solution number from 1 to {count}, "
                        f"not {_printable(json.dumps(n))}")
    names = part.get("joints")
    if not isinstance(names, list) or not names or \
            not all(isinstance(j, str) and j in joints for j in names):
        raise TaskError(f"{where}: 'joints' must be a list of the topology's joint names "
                        f"({', '.join(joints)}), not {_printable(json.dumps(names))}")


def _references(solution, where: str, count: int, joints) -> None:
    """What a solution says it is made of (DESIGN.md section 3): checked, as every
    command that reorders or prints the file reads it."""
    if not isinstance(solution, dict):
        return              # (solution_x says what a solution is)
    if "combined" in solution:
        parts = solution["combined"]
        if not isinstance(parts, list) or not parts:
            raise TaskError(f"{where}: 'combined' must be a list of parts, not "
                            f"{_printable(json.dumps(parts))}")
        for i, part in enumerate(parts, start=1):
            _reference(part, f"{where}: combined part {i}", count, joints)
    if "partner" in solution:
        _reference(solution["partner"], f"{where}: partner", count, joints)


def solution_x(system, solution, where: str) -> np.ndarray:
    """x of one solution of a solutions file (DESIGN.md section 3), every fault named:
    the joints of the topology, each once, each with the primitive screws of its type
    (the joint registry), lines of 3 finite numbers, one value per position k = 2..m."""
    from .joints import JOINTS
    if not isinstance(solution, dict) or not isinstance(solution.get("joints"), list):
        raise TaskError(f"{where}: a solution is an object with a list 'joints'")
    L = system.layout
    by_name = {}
    for i, joint in enumerate(solution["joints"], start=1):
        if not isinstance(joint, dict) or not isinstance(joint.get("name"), str):
            raise TaskError(f"{where}: joint {i}: an object with a 'name' string")
        name = joint["name"]
        if name in by_name:
            raise TaskError(f"{where}: joint {_printable(name)} appears twice")
        try:
            block = L.block(name)
        except (KeyError, ValueError, StopIteration):
            raise TaskError(f"{where}: {system.topology} has no joint {_printable(name)} "
                            f"(its joints: {', '.join(b.joint for b in L.blocks)})") from None
        jt = JOINTS[block.type]
        if joint.get("type", block.type) != block.type:
            raise TaskError(f"{where}: {name} is a {block.type} joint in {system.topology}, "
                            f"not {_printable(joint.get('type'))}")
        screws = joint.get("screws")
        if not isinstance(screws, list) or len(screws) != len(jt.primitives):
            raise TaskError(f"{where}: {name}: a {jt.name} joint has {len(jt.primitives)} "
                            f"primitive screw(s) ({', '.join(jt.primitives)}) in 'screws'")
        clean = []
        for k, (sc, kind) in enumerate(zip(screws, jt.primitives), start=1):
            w = f"{where}: {name}, screw {k}"
            if not isinstance(sc, dict):
                raise TaskError(f"{w}: an object with kind, s, s0 and values")
            if sc.get("kind", kind) != kind:
                raise TaskError(f"{w}: kind must be {kind!r}, not {_printable(sc.get('kind'))}")
            c = {"kind": kind, "s": _unit_direction(_screw_numbers(sc, "s", 3, w), w),
                 "s0": _screw_numbers(sc, "s0", 3, w) if "s0" in sc or kind != "P" else [0.0] * 3,
                 "values": _screw_numbers(sc, "values", system.m - 1, w)}
            if kind == "H":
                c["pitch"] = _screw_numbers({"pitch": [sc.get("pitch")]} if "pitch" in sc else {},
                                            "pitch", 1, w)[0]
            if L.n_specs:                   # a mixed task's: each screw's rates (issue 32)
                for key in ("rates", "accelerations"):
                    if key in sc:
                        c[key] = _rate_list(sc[key], f"{w}: {key}")
            clean.append(c)
        by_name[name] = {"name": name, "type": block.type, "screws": clean}
    missing = [b.joint for b in L.blocks if b.joint not in by_name]
    if missing:
        raise TaskError(f"{where}: no joint {', '.join(missing)}")
    try:
        x = system.x_from_mechanism([by_name[b.joint] for b in L.blocks])
    except KeyError as err:             # a mixed task's rate that the file does not give
        raise TaskError(f"{where}: {err.args[0]}") from None
    except (ValueError, np.linalg.LinAlgError) as err:
        raise TaskError(f"{where}: {err}") from None
    if not np.all(np.isfinite(x)):
        raise TaskError(f"{where}: the joints do not describe a mechanism (not finite)")
    return x


def load_solutions(path, system) -> list:
    """The x of every solution in a solutions file for ``system`` (its topology and
    number of positions), every fault a TaskError naming the file and the solution."""
    data = _read(path, "solutions file")
    if data.get("format") != SOLUTIONS_FORMAT:
        raise TaskError(f"{path}: format is {repr(data.get('format'))[:60]}, expected "
                        f"{SOLUTIONS_FORMAT!r}: not a solutions file")
    if "topology" in data and _topology_of(data, path) != system.topology:
        raise TaskError(f"{path}: the solutions are for {data['topology']}, not {system.topology}")
    if "positions" in data and data["positions"] != system.m:
        raise TaskError(f"{path}: the solutions are for {json.dumps(data['positions'])[:20]} "
                        f"positions, the task has {system.m}")
    sols = data.get("solutions")
    if not isinstance(sols, list):
        raise TaskError(f"{path}: 'solutions' must be a list")
    if not sols:
        raise TaskError(f"{path}: the file lists no solutions")
    for key in ("search", "carrier"):
        if key in data and not isinstance(data[key], dict):
            raise TaskError(f"{path}: {key!r} must be an object, not "
                            f"{_printable(json.dumps(data[key]))}")
    joints = [b.joint for b in system.layout.blocks]
    for n, sol in enumerate(sols, start=1):
        _references(sol, f"{path}: solution {n}", len(sols), joints)
    return [solution_x(system, sol, f"{path}: solution {n}") for n, sol in enumerate(sols, start=1)]


def _rate_list(value, where: str) -> list:
    """``[[k, number], ...]`` of a screw's rates or accelerations, checked."""
    ok = isinstance(value, list) and all(
        isinstance(e, list) and len(e) == 2 and isinstance(e[0], int) and not isinstance(e[0], bool)
        and isinstance(e[1], (int, float)) and not isinstance(e[1], bool) and np.isfinite(e[1])
        for e in value)
    if not ok:
        raise TaskError(f"{where}: a list of [k, number], not {_printable(json.dumps(value))}")
    return [[int(k), float(v)] for k, v in value]


def solutions_dict(topology: str, m: int, solutions: list) -> dict:
    return {"format": SOLUTIONS_FORMAT, "topology": topology, "positions": m,
            "solutions": solutions}


def reordered(solutions: list, ranked: list) -> list:
    """The entries of a solutions file's ``solutions`` in the order ``ranked`` (old
    indices, 0-based), each combination's and partner's ``"solution": n`` renumbered to
    where that solution now stands (1 = the first listed): the file and the text name
    the same solutions whatever the order.  Entries are copied, not changed in place."""
    now = {old + 1: new for new, old in enumerate(ranked, start=1)}

    def renumbered(part):
        if isinstance(part, dict) and isinstance(part.get("solution"), int) \
                and part["solution"] in now:
            return dict(part, solution=now[part["solution"]])
        return part
    out = []
    for i in ranked:
        sol = dict(solutions[i])
        if isinstance(sol.get("combined"), list):
            sol["combined"] = [renumbered(part) for part in sol["combined"]]
        if "partner" in sol:
            sol["partner"] = renumbered(sol["partner"])
        out.append(sol)
    return out
