"""The fit's rounds over the motion (issue 30): ``--min-sigma``, ``--optimize sigma`` and
``--link-radius`` held inside the fit as rows at a few points of the motion
(:mod:`.fit_margins`, :mod:`.fit_clearance`), the points moved after each solve to where
the sampled motion is worst -- an active set; ``--link-length`` and ``--optimize size``
on the bodies' normals, their layout (which pairs are taken as parallel) read again
after each solve.

Each round solves from the best design so far, with the singularity margin's points
where the latest round's design is lowest and the clearance's pairs held from every
round (the latest round's closest added; where there are more than the program's
slots, those the last solve left farthest apart let go).  A round moves each unknown at
most ``TRUST`` from the best design (twice that after a gain, a quarter after a loss):
pushed apart in one step, the held pairs let others collide (on 10-frame RR-(RR,R,R)
grasps the first round's design often crossed links the start had 0.6 cm apart), and a
margin's first round, unbounded, ended at up to 23x the error fit's error on 2 of 24.
A round's design is kept only where it gains: less shortfall on the conditions asked for (the sampled singularity margin under
``--min-sigma``, the clearance under twice the radius, the links outside
``--link-length``, over the task's size), or as little and a better objective (a larger
margin for ``--optimize sigma``, less travel for ``--optimize travel``, shorter links for
``--optimize size``).  Where a round ends without a design (Ipopt stopped off its rows),
the next is a smaller step; the design kept is judged as it is: its margins, the best
reached, are in the file.
"""

from __future__ import annotations

import numpy as np

from .fit_clearance import SLOTS as CLEARANCE_SLOTS

ROUNDS = 8           # solves after the error fit, at most
TRUST = 0.1          # the clearance's rounds: each unknown moves at most this (unit frame)
SIGMA_SLACK = 1e-6   # the sampled motion keeps --min-sigma to this


def with_rows(problem, program, size: float, cond, x) -> tuple:
    """(x, r) from the error fit's end ``x``: ``program`` (a FitProgram with the margin's
    and/or the clearance's rows) in rounds (the module's docstring)."""
    from .approximate import onto_hard_rows
    task, objective = problem.task, cond.optimize

    def score(y) -> tuple:
        """(shortfall, objective, the closest pairs' slots, the sampled motion's points
        of lowest margin, the bodies' layout)"""
        short, value, pairs, points, layout = 0.0, 0.0, [], None, None
        if program.sigma:
            z = np.asarray(y, dtype=float) / np.where(program.lengths, size, 1.0)
            points = program.lowest_points(z, task, size)
            sigma = program.margin(y, task, size)
            if cond.min_sigma:
                short += max(0.0, cond.min_sigma - SIGMA_SLACK - sigma)
            if objective == "sigma":
                value = -sigma
        if program.bodies:
            posed, joints = program.posed(problem.system, y, task, size)
            layout = program.body_layout(posed, joints)
            if program.link_lengths:
                lo, hi = cond.link_length
                short += (max(0.0, lo - layout[2].min()) + max(0.0, layout[2].max() - hi)) / size
            if objective == "size":
                value = float(np.sum((layout[2] / size) ** 2))
        if program.clearance:
            pairs, clear = program.worst_pairs(posed, joints)
            short += max(0.0, 2 * cond.link_radius - clear) / size
        if objective == "travel":
            value = program.travel(y, size)
        return short, value, pairs, points, layout

    best, (short, value, pairs, points, layout) = x, score(x)
    held, box = [], TRUST
    for _ in range(ROUNDS):
        if short <= 0 and objective == "error":
            break
        held = (pairs + held)[:CLEARANCE_SLOTS]
        y, status = program(task, size, best, cond, objective=objective, points=points,
                            clear=(held, cond.link_radius) if program.clearance else None,
                            box=box, bodies=layout)
        solved = np.all(np.isfinite(y)) and status in ("Solve_Succeeded",
                                                       "Solved_To_Acceptable_Level")
        if solved:
            s, v, pairs, points, at_y = score(y)
            if program.clearance:   # the pairs held closest at the end first: kept longest
                held = [held[i] for i in np.argsort(program.gaps, kind="stable")]
        if solved and (s < short - 1e-12 or (s <= short and
                                             v < value - 1e-12 * max(1.0, abs(value)))):
            best, short, value, layout = y, s, v, at_y
            box = 2 * box
        else:
            box = box / 4           # a smaller step from the best so far
    return onto_hard_rows(problem, best)[:2]
