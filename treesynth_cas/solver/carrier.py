"""A tree whose runs' places move nothing, solved through its carrier.

:mod:`treesynth_cas.constraints.carrier` finds the runs (three parallel revolutes, three
concurrent ones) and the carrier (each run one planar or spherical pair); here the
carrier's square system is solved like any other, each of its roots is placed back on
the tree (:func:`~treesynth_cas.constraints.carrier.lift`) and verified on the tree's own
equations, design constraints included: what is written is the tree's mechanisms.
"""

from __future__ import annotations

from .multistart import solve
from .solutions import Solution, Solutions
from .verify import SOLUTION_TOL


def carrier_for(system):
    """(the carrier, its compiled system at the same m) of a tree system at its m whose
    runs' axes' places move nothing (:func:`~treesynth_cas.constraints.carrier.carrier`),
    else None.  Compiles the carrier (the command line loads it from the cache)."""
    given = getattr(system, "constraints", None)
    if not given or system.square or not system.exact:
        return None
    from ..constraints.carrier import carrier
    from ..equations import as_plan, compile
    from ..topology import parse
    t = system.topology if not isinstance(system.topology, str) else parse(system.topology)
    car = carrier(t, as_plan(given, t))
    if car is None:
        return None
    other = compile(parse(car.topology), system.m, constraints=car.constraints)
    return (car, other) if other.exact else None


def solve_carried(system, carrier_system, carrier, poses, checkpoint=None,
                  **options) -> Solutions:
    """Solve ``system`` (the tree, at its m) for a task by solving ``carrier_system``
    (its carrier's, same m) with :func:`~treesynth_cas.solver.solve` and the same
    ``options``; returns the tree's :class:`Solutions`."""
    poses = getattr(poses, "poses", poses)

    def lifted_checkpoint(found):
        checkpoint(lifted(found, system, carrier, poses))
    out = solve(carrier_system, poses, checkpoint=lifted_checkpoint if checkpoint else None,
                **options)
    return lifted(out, system, carrier, poses)


def lifted(out: Solutions, system, carrier, poses) -> Solutions:
    """The carrier's solutions as the tree's: each root placed, then kept only where the
    tree's own residual (constraint rows included) is within SOLUTION_TOL."""
    task = system.task_vector(poses)
    from ..constraints.carrier import lift
    made, notes = {}, list(out.notes)
    for sol in out.solutions:
        joints = lift(carrier, out.system.mechanism(sol.x))
        x = system.x_from_mechanism(joints)
        residual = system.max_residual(x, task)
        if not residual <= SOLUTION_TOL:
            notes.append(f"a root of the carrier placed on {carrier.tree} leaves a residual of "
                         f"{residual:.2g} there: not written")
            continue
        made[id(sol)] = Solution(x, residual, sol.jacobian_condition, sol.hits,
                                 sol.first_start, sol.approximate, None, sol.made_at, None)
    for sol in out.solutions:           # provenance, in the tree's joint names
        new = made.get(id(sol))
        if new is None:
            continue
        if sol.combined:
            new.combined = [(tuple(carrier.tree_names(names)), made[id(src)])
                            for names, src in sol.combined if id(src) in made] or None
        if sol.partner is not None and id(sol.partner[1]) in made:
            new.partner = (tuple(carrier.tree_names(sol.partner[0])), made[id(sol.partner[1])])
    kept = sorted((made[id(s)] for s in out.solutions if id(s) in made),
                  key=lambda s: (s.offset(system), s.first_start))
    info = carrier.to_dict()
    info["shape"] = list(out.system.shape)
    made_out = Solutions(system, kept, out.starts, out.converged, out.seconds, out.cpu_seconds,
                         out.method, out.stopped, out.approximate, list(out.first_found_after),
                         notes, out.signal, poses, out.executor, out.workers, info)
    made_out.units = out.units
    return made_out
