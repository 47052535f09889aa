"""The ``fit`` local method: more or fewer positions than m, the motion conditions inside
(issue 30).

Each start runs the program of :mod:`.fit_program` (Ipopt, every line a line, the ranges and
steps as bounds) for the poses' error from the joints at rest; then, where asked, the
same program with the margin's, the bodies' and the clearance's rows in rounds
(:mod:`.fit_rounds`), or for the least travel within the error budget.  Below m the error
fit's end reaches the task and the objective chooses within the family: the design rows
are equality constraints there (``exact``) and the lines are kept within ``REACH`` times
the task's reach of the base.
"""

from __future__ import annotations

import numpy as np

from .fit_clearance import revolute_only
from .fit_program import REACH, FitProgram


def at_rest(layout, x0) -> np.ndarray:
    """``x0`` with every joint at its position-1 value at every position."""
    x = np.array(x0, dtype=float)
    x[layout.n_structural:] = 0.0
    return x


def extrapolated(program, x, upto: int) -> np.ndarray:
    """``x`` with each joint's values beyond position ``upto`` continued along the line of
    its last two fitted values (the continuation's next stage starts there)."""
    x = np.array(x, dtype=float)
    for _, _, _, idx in program.tracks:        # idx: positions 2..m
        known = upto - 1                        # values at 2..upto
        if known < 1:
            continue
        last = x[idx[known - 1]]
        slope = last - (x[idx[known - 2]] if known >= 2 else 0.0)
        x[idx[known:]] = last + slope * np.arange(1, len(idx) - known + 1)
    return x


def fit(problem, x0) -> list:
    """The local method: one start's conditioned fit (the module's docstring)."""
    return _fit(problem, x0, [])


def fit_continued(problem, x0) -> list:
    """The fit by continuation: first the design rows of positions 2..M/4+1 alone, then
    2..M/2+1, then all, each stage started where the last ended, the values beyond it
    continued along their last step (:func:`extrapolated`).  On smooth consistent
    RR-(RR,R,R) tasks at 12 frames (seeds 1-6, 8 starts each) it found the generating
    mechanism on 5 of 6 against the direct fit's 4 of 6, at 3x its CPU
    (docs/approximate.md)."""
    M = problem.system.m
    return _fit(problem, x0, [k for k in (M // 4 + 1, M // 2 + 1) if 3 <= k < M])


def _fit(problem, x0, stages) -> list:
    from ..task import task_scale, task_size
    from .approximate import (HARD_TOL, constrained_polish, design_cost, hard_residual,
                              onto_hard_rows)
    from .fit_rounds import with_rows
    cond = problem.conditions
    # below m a family: every design exact, the objective choosing among them from the
    # error fit's end (which reaches the task; as a start of the exact program, Ipopt's
    # feasibility phase from a random start left 1 in 8 off it)
    exact = problem.below
    budget = cond is not None and cond.optimize == "travel" and not exact
    program = problem.memo("fit_budget" if budget else "fit",
                           lambda: FitProgram(problem.graph or problem.system, budget=budget))
    problem.conditioned = True
    size = problem.memo("fit_size", lambda: task_size(_poses_of(problem)))
    x = at_rest(problem.system.layout, x0)
    for upto in stages + [problem.system.m]:
        x, _ = program(problem.task, size, x, cond, upto)
        if upto < problem.system.m:
            x = extrapolated(program, x, upto)
    if not np.all(np.isfinite(x)):
        return []
    revolute = revolute_only(problem.system.layout)
    clearance = bool(cond is not None and cond.link_radius and revolute)
    lengths = bool(cond is not None and cond.link_length is not None and revolute)
    least_size = bool(cond is not None and cond.optimize == "size" and revolute)
    sigma = bool(cond is not None and (cond.min_sigma or cond.optimize == "sigma"))
    if cond is not None and cond.optimize == "travel" and not (clearance or lengths):
        if exact:
            program = problem.memo("fit_exact", lambda: FitProgram(
                problem.graph or problem.system, exact=True))
            program.reach = REACH * task_scale(_poses_of(problem))
        return [_least_travel(problem, program, size, cond, x)]
    if sigma or clearance or lengths or least_size:
        asked = (("sigma", sigma), ("clearance", clearance), ("lengths", lengths),
                 ("size", least_size))
        key = "fit_rows" + "".join(f"_{k}" for k, on in asked if on)
        key += "_exact" if exact else ""
        rows = problem.memo(key, lambda: FitProgram(
            problem.graph or problem.system, sigma=sigma,
            budget=cond.optimize != "error" and not exact, clearance=clearance,
            link_lengths=lengths, least_size=least_size, exact=exact))
        if exact:
            rows.reach = REACH * task_scale(_poses_of(problem))
        return [with_rows(problem, rows, size, cond, x)]
    x, r, _ = onto_hard_rows(problem, x)
    # Gauss-Newton on the KKT system from there: to rounding where the fit is exact (a
    # consistent task), kept only where it stays within the bounds
    y, ry, _ = constrained_polish(problem, x)
    if hard_residual(problem, ry) <= HARD_TOL and design_cost(problem, ry) <= design_cost(problem, r) \
            and program.within(y, cond, size):
        x, r = y, ry
    return [(x, r)]


def _least_travel(problem, program, size, cond, x) -> tuple:
    """``--optimize travel`` from the error fit's end ``x``: the least squared steps within
    the error budget; the error fit's own design where it is over budget (the travel
    program could not be met), so that it is judged, and reported, as it is."""
    from .approximate import onto_hard_rows
    y, status = program(problem.task, size, x, cond, objective="travel")
    if np.all(np.isfinite(y)) and status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        x = y
    return onto_hard_rows(problem, x)[:2]


def _poses_of(problem) -> dict:
    """The task's poses per end-effector, from the problem's task vector."""
    L = problem.system.layout
    m = problem.system.m
    t = np.asarray(problem.task, dtype=float)
    return {ee: [t[8 * (m * i + k):8 * (m * i + k + 1)] for k in range(m)]
            for i, ee in enumerate(L.end_effectors)}
