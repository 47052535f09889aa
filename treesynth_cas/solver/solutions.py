"""What a multistart run gives: its solutions, each with its residual, condition, hits."""

from __future__ import annotations

import numpy as np

from ..records import field, record


def largest_offset(system, x) -> float:
    """max |s0| (and |p|) over the joints: how far the mechanism's lines reach."""
    best = 0.0
    for b in system.layout.blocks:
        for name, start, size in b.structural:
            if name.startswith("s0") or name == "p":
                best = max(best, float(np.linalg.norm(x[start:start + size])))
    return best


@record
class Solution:
    x: np.ndarray
    residual: float
    jacobian_condition: float
    hits: int = 1
    first_start: int = 0
    approximate: bool = False
    # a combination of others (:mod:`.combine`): (joint names, the solution they came
    # from) for each run of joints; None for a start's own root
    combined: list = None
    made_at: int = 0                  # starts done when a combination was first made
    # another root of a part of a start's root (:mod:`.partners`): (the part's joint
    # names, that root's Solution); it counts no hit until a start reaches it itself
    partner: tuple = None

    def offset(self, system) -> float:
        return largest_offset(system, self.x)


@record
class Solutions:
    """What a multistart run found, with its statistics."""

    system: object
    solutions: list = field(default_factory=list)
    starts: int = 0
    converged: int = 0
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    method: str = "oriented"
    # starts | time limit | distinct | interrupted | workers died | scheduler lost | running
    stopped: str = "starts"
    approximate: bool = False
    first_found_after: list = field(default_factory=list)   # starts done when each appeared
    notes: list = field(default_factory=list)     # what happened on the way (a worker died ...)
    signal: int = None                            # the signal that stopped it, if any
    poses: dict = None                            # the task it solved (written with it)
    executor: str = "serial"                      # where the starts ran
    workers: int = 1                              # on how many workers (at the end)
    # solved through a carrier (:mod:`.carrier`): what it was and how its roots were placed
    carrier: dict = None
    # below m: the family's dimension (the counts' and the Jacobian's, :func:`.multistart.family`)
    family: dict = None
    units: str = None                             # the task's length unit, where it says one
    rates: object = None                          # a mixed task's velocities and accelerations

    def __len__(self):
        return len(self.solutions)

    def sources(self, sol) -> list:
        """What a combination is made of: (joint names, number of the solution they came
        from, 1 = the first listed) per source; [] for a start's own root."""
        if not sol.combined or sol.hits:
            return []
        number = {id(s): n for n, s in enumerate(self.solutions, start=1)}
        return [(names, number[id(src)]) for names, src in sol.combined]

    def partner_of(self, sol):
        """(joint names, number of the solution whose part they solve again) for a
        part's other root that no start reached itself, else None."""
        if sol.partner is None or sol.hits:
            return None
        number = {id(s): n for n, s in enumerate(self.solutions, start=1)}
        names, src = sol.partner
        return (names, number[id(src)]) if id(src) in number else None

    def to_dict(self) -> dict:
        from ..solutions_file import solutions_dict
        from ..task import task_dict
        s = self.system
        def entry(sol):
            out = {"residual": sol.residual, "jacobian_condition": sol.jacobian_condition,
                   "hits": sol.hits, "approximate": sol.approximate}
            if self.sources(sol):                 # which joints of which solution (1 = first)
                out["combined"] = [{"joints": list(names), "solution": n}
                                   for names, n in self.sources(sol)]
            if self.partner_of(sol):              # a part of that solution solved again
                names, n = self.partner_of(sol)
                out["partner"] = {"joints": list(names), "solution": n}
            out["joints"] = s.mechanism(sol.x)
            return out
        out = solutions_dict(str(s.topology), s.m, [entry(sol) for sol in self.solutions])
        out["search"] = {"method": self.method, "starts": self.starts, "converged": self.converged,
                         "seconds": round(self.seconds, 3), "cpu_seconds": round(self.cpu_seconds, 3),
                         "stopped": self.stopped, "approximate": self.approximate,
                         "executor": self.executor, "workers": self.workers,
                         "notes": self.notes}
        if self.carrier:
            out["carrier"] = self.carrier
        if self.family is not None:
            out["search"]["family"] = self.family
        if self.poses is not None:      # what was solved: the file is enough to use the results
            info = {"constraints": s.constraints} if getattr(s, "constraints", None) else {}
            if self.units:
                info["units"] = self.units
            out["task"] = task_dict(str(s.topology), self.poses, **info)
            if self.rates:
                out["task"].update(self.rates.to_dict())
        return out

