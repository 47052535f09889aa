"""Making the loops again from a solved tree (Section 5.1: "Afterwards the motion of the
prismatic joint can be used to generate a Sarrus linkage").

A tree solution gives every joint's line and its values at the m positions.  For each loop
the motion it must make is then known at every position: the relative displacement
M_k of its dominant path (trivial) or of its substitute (exceptional), with M_1 = 1 (values
count from position 1).  A path of the loop that the tree does not hold is a serial chain
that reaches the poses M_1 .. M_m from its own first body: a pose task of its own, solved by
the same equations and multistart as the tree (its design constraints those of the loop
within the path, and a "parallel" to a placed joint of the other path as that joint's
direction).  Where that chain's m is the task's, its solutions are finite and all kept as
alternatives (two RR dyads through 3 poses: the Bennett linkage); below it they are a
family, of which one member is placed and the family named.

An exceptional loop gets both paths so; the second is drawn again while the closed loop
moves with more freedoms than its substitute (two Sarrus branches in one plane).  Every
loop is verified at every position by the motion of both of its paths (closure, at most
:data:`CLOSURE` of the task's size).
"""

from __future__ import annotations

import numpy as np

from .. import dualquat as dq
from ..records import record

CLOSURE = 1e-10
TRIES = 6           # draws of a path (seeds) before a loop is given up


class LoopError(ValueError):
    """A loop that cannot be made again from a tree solution (the message says which)."""


@record
class ClosedLoop:
    name: str
    kind: str
    family: bool              # the made path(s) are one member of a family
    alternatives: int         # other paths found that close it too
    closure: float            # max over positions of the two paths' disagreement
    made: list                # graph joint names synthesized here

    def to_dict(self) -> dict:
        return {"name": self.name, "class": self.kind, "family": self.family,
                "alternatives": self.alternatives, "closure": self.closure,
                "synthesized": self.made}


def path_motion(joints: list, m: int) -> list:
    """M_1 .. M_m of a serial chain of solutions-format joints (unit dual quaternions):
    the product of every primitive screw's displacement (:func:`~treesynth_cas.motion.
    primitive_motion`), values 0 at position 1."""
    from ..motion import primitive_motion
    out = []
    for k in range(m):
        D = (1.0, 0, 0, 0, 0, 0, 0, 0)
        for j in joints:
            for sc in j["screws"]:
                D = dq.dqmul(D, primitive_motion(sc, 0.0 if k == 0 else sc["values"][k - 1]))
        out.append(np.array(D, dtype=float))
    return out


def _same(a, b) -> float:
    """The distance between two unit dual quaternions as motions (sign free)."""
    return min(np.abs(a - b).max(), np.abs(a + b).max())


def _renamed(joints: list, names: list) -> list:
    return [dict(j, name=n) for j, n in zip(joints, names)]


def _twists(joints: list) -> list:
    out = []
    for j in joints:
        for sc in j["screws"]:
            s, s0 = np.asarray(sc["s"], float), np.asarray(sc.get("s0", [0, 0, 0]), float)
            out.append(np.concatenate([np.zeros(3), s]) if sc["kind"] == "P" else
                       np.concatenate([s, s0 + sc.get("pitch", 0.0) * s]) if sc["kind"] == "H"
                       else np.concatenate([s, s0]))
    return out


def loop_mobility(path1: list, path2: list) -> int:
    """Freedoms less the numerical rank of the closed loop's closure equations at the
    reference configuration (where the placed lines are)."""
    cols = _twists(path1) + [-t for t in _twists(path2)]
    J = np.array(cols).T
    s = np.linalg.svd(J, compute_uv=False)
    return len(cols) - int(np.sum(s > 1e-8 * max(1.0, s[0])))


def synthesize_path(letters: str, motions: list, constraints=(), seed: int = 0,
                    starts: int = 48, every: bool = True):
    """(solutions-format joint lists, family) of a serial chain ``letters`` that reaches
    the poses ``motions`` from its first body, with ``constraints`` (task-file objects on
    the chain's own joint names); ``every``: all that the starts find, else the first."""
    from .. import constraints as cons
    from ..equations import compile as compile_system
    from ..solver import solve
    from ..task import Task
    chain = letters
    plan = None
    if constraints:
        from ..topology import parse
        plan = cons.resolve(list(constraints), parse(chain))
    m = len(motions)
    system = compile_system(chain, m, constraints=plan)
    task = Task(chain, {"E1": [np.asarray(p, float) for p in motions]})
    from .. import interrupt
    # a family needs one member; finitely many are all wanted (the alternatives)
    out = solve(system, task, starts=starts, jobs=1, seed=seed,
                until_distinct=1 if system.below or not every else None)
    if out.stopped == "interrupted" or interrupt.seen():    # a signal: the whole run stops
        raise interrupt.Interrupted(getattr(out, "signal", None) or interrupt.seen() or 2)
    # exact where the poses are consistent, flagged approximate or not: a chain above its
    # m (a planar 3R through translations) reaches a consistent task exactly too
    tol = CLOSURE * max(1.0, max(float(np.abs(dq.translation(p)).max()) for p in motions))
    found = [system.mechanism(s.x) for s in out.solutions if s.residual <= tol]
    if not found:
        # a motion that is degenerate for the chain (a PP through translations along one
        # line: the chain's plane is free) has a singular Jacobian at every root, which the
        # multistart does not count as a solution; its family is reached all the same
        return _degenerate(system, task, tol, seed, starts), True
    return found, bool(system.below) or system.least_squares


def _degenerate(system, task, tol: float, seed: int, starts: int) -> list:
    """Roots with a singular Jacobian: Levenberg-Marquardt from the multistart's own starts,
    kept where every row vanishes, whatever the Jacobian's condition."""
    from ..solver import lm
    from ..solver.problem import Problem, prepare
    from ..solver.starts import initial_point
    from ..task import task_scale
    compiled, _ = prepare(system)
    problem = Problem(compiled, compiled.task_vector(task.poses))
    for k in range(starts):
        x, r = lm.levenberg_marquardt(problem, initial_point(system, seed, k,
                                                            task_scale(task.poses)))
        if np.all(np.isfinite(r)) and np.abs(r).max() <= tol:
            return [system.mechanism(x)]
    return []


def _carried(loop_plan, path_names: list, chain_names: list, placed: dict) -> list:
    """The loop's constraints that a path's synthesis takes, on the chain's names: those
    within the path, and a parallel to an already placed joint as a direction."""
    from ..constraints import Constraint
    if loop_plan is None:
        return []
    rename = dict(zip(path_names, chain_names))
    out = []
    for c in loop_plan.items:
        inside = [j for j in c.joints if j in rename]
        if not inside:
            continue
        if len(inside) == len(c.joints):
            out.append(c.on(rename[j] for j in c.joints))
            continue
        known = [j for j in c.joints if j in placed]
        if c.kind == "parallel" and known:
            s = placed[known[0]]["screws"][0]["s"]
            for j in inside:
                out.append(Constraint("direction", (rename[j],), vector=tuple(s),
                                      where=c.where))
            continue
        raise LoopError(f"{c.text}: a {c.kind} constraint between a loop's two paths is not "
                        "carried to the synthesis of its second path (parallel is)")
    return out


def close_loops(reduction, tree_joints: list, m: int, plans: dict, scale: float = 1.0,
                seed: int = 0) -> tuple:
    """(graph joints, [ClosedLoop]) of one tree solution (solutions-format joints, the
    tree's names): the graph's mechanism with every loop made again (module doc)."""
    jmap = reduction.joint_map
    by_graph = {}
    for j in tree_joints:
        stands = jmap[j["name"]]
        if not stands.startswith("L"):
            by_graph[stands] = dict(j, name=stands)
    closed = []
    for lp, a in zip(reduction.graph.loops, reduction.loops):
        if a.kind == "partitioned":
            closed.append(ClosedLoop(lp.name, a.kind, False, 0, 0.0, []))
            continue
        if a.kind == "trivial":
            dominant = [by_graph[j.name] for j in lp.paths[a.dominant]]
            target = path_motion(dominant, m)
            todo = [1 - a.dominant]
        else:
            sub = [dict(j) for j in tree_joints if jmap[j["name"]] == lp.name]
            target = path_motion(sub, m)
            todo = [0, 1]
        made, family, alternatives = [], False, 0
        for i in todo:
            path = lp.paths[i]
            names = [j.name for j in path]
            letters = "".join(j.type for j in path)
            chain_names = [f"{j.type}{n + 1}" for n, j in enumerate(path)]
            carried = _carried(plans.get(lp.name), names, chain_names, by_graph)
            choice = None
            for attempt in range(TRIES):
                found, fam = synthesize_path(letters, target, carried, seed=seed + attempt,
                                             every=a.kind == "trivial")
                family |= fam
                other = [by_graph[j.name] for j in lp.paths[1 - i]] \
                    if all(j.name in by_graph for j in lp.paths[1 - i]) else None
                ok = []
                for f in found:
                    cand = _renamed(f, names)
                    if other is not None:
                        if a.kind == "trivial" and _same_lines(cand, other):
                            continue            # the dominant path itself
                        if a.kind == "exceptional" and loop_mobility(other, cand) > a.mobility:
                            continue            # closes, but moves more than it may
                    ok.append(cand)
                if ok:
                    choice = ok[0]
                    alternatives += len(ok) - 1
                    break
            if choice is None:
                raise LoopError(f"{lp.name} {lp.text}: no {letters} path reaches its "
                                f"{'dominant path' if a.kind == 'trivial' else 'substitute'}'s "
                                f"motion at the {m} positions in {TRIES} draws")
            for j in choice:
                by_graph[j["name"]] = j
            made += names
        worst = 0.0
        p1 = path_motion([by_graph[j.name] for j in lp.paths[0]], m)
        p2 = path_motion([by_graph[j.name] for j in lp.paths[1]], m)
        for k in range(m):
            worst = max(worst, _same(p1[k], p2[k]), _same(p1[k], target[k]))
        if worst > CLOSURE * max(1.0, scale):
            raise LoopError(f"{lp.name} {lp.text}: its two paths disagree by {worst:.1e} at "
                            "some position: not closed")
        closed.append(ClosedLoop(lp.name, a.kind, family, 0 if family else alternatives,
                                 float(worst), made))
    joints = [by_graph[j.name] for j in reduction.graph.joints if j.name in by_graph]
    return joints, closed


def _same_lines(a: list, b: list, tol: float = 1e-6) -> bool:
    """Two chains with the same joint lines (either sign) and values."""
    for ja, jb in zip(a, b):
        for sa, sb in zip(ja["screws"], jb["screws"]):
            s1, s2 = np.asarray(sa["s"]), np.asarray(sb["s"])
            m1, m2 = np.asarray(sa.get("s0", [0, 0, 0])), np.asarray(sb.get("s0", [0, 0, 0]))
            if not (np.allclose(s1, s2, atol=tol) and np.allclose(m1, m2, atol=tol)
                    or np.allclose(s1, -s2, atol=tol) and np.allclose(m1, -m2, atol=tol)):
                return False
    return True



def verify_graph(graph, loops: list, joints: list, poses: dict) -> dict:
    """A graph mechanism checked as it will be built, from its own joints: every
    end-effector's poses through each loop's main path (M_k P_1 = P_k), and every loop's
    closure by its two paths at every position.  {"poses": worst, "closure": {loop:
    worst}}."""
    from .export import export_tree
    t, named, stands, _, _ = export_tree(graph, loops, joints)
    by = {j["name"]: j for j in named}
    m = len(next(iter(poses.values())))
    worst = 0.0
    for ee in t.end_effectors:
        what = stands[ee.name]
        if what not in poses:
            continue
        M = path_motion([by[j.name] for j in ee.joints], m)
        P1 = np.asarray(poses[what][0], float)
        for k in range(m):
            worst = max(worst, _same(np.array(dq.dqmul(M[k], P1)), np.asarray(poses[what][k])))
    mine = {j["name"]: j for j in joints}
    closure = {}
    for lp in graph.loops:
        p1 = path_motion([mine[j.name] for j in lp.paths[0]], m)
        p2 = path_motion([mine[j.name] for j in lp.paths[1]], m)
        closure[lp.name] = max(_same(a, b) for a, b in zip(p1, p2))
    return {"poses": worst, "closure": closure}
