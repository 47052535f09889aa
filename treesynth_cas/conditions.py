"""Motion conditions on a design: what a designer needs of a mechanism that must be built
and driven through the task (issue 30; the paper's Section 10 names the pass from the
finite positions to a continuous motion as its limit).

=================== ============================================ =========================
condition           holds when                                   its margin (>= 0: met)
=================== ============================================ =========================
joint range         every value of the joint along the motion,   degrees (R, H), length (P)
 ``J LO HI``        relative to position 1, is within [LO, HI]
                    (rotations on the shortest turn, ``all``:
                    every joint)
max step            no joint steps by more than this between     rad (P: over the task's
                    neighbouring positions (one assembly         size)
                    branch)
min sigma           the smallest singular value along the        its own unit
                    motion (twists at the end-effectors) is at
                    least this
link length         every link (common normal) is within         length
 ``MIN MAX``        [MIN, MAX]
link radius         links as capsules of this radius do not      length
                    cross along the motion: the clearance of
                    their segments is at least twice it
max rate            no joint moves faster than this at a         rad per time unit (P:
                    velocity position (a mixed task's rates)     the task's size per unit)
max acceleration    no joint accelerates by more than this at    rad per time unit^2 (P:
                    an acceleration position                     the task's size per unit^2)
tolerance           every pose reached within this distance      length
                    (more positions than m: the designs'
                    worst position error)
=================== ============================================ =========================

At the topology's m the designs are a finite set: the conditions filter them, and each
rejected design is reported with the conditions it fails and by how much.  Each margin is
read off the design's criteria (:mod:`~treesynth_cas.criteria`), whose motion is sampled
16 times a step.
"""

from __future__ import annotations

import math

from .motion import path_values
from .records import field, record


class ConditionError(ValueError):
    """A condition that cannot be used; the message says which and where."""


@record
class Conditions:
    joint_ranges: list = field(default_factory=list)    # (joint or "all", lo, hi)
    max_step: float = None
    min_sigma: float = None
    link_length: tuple = None                           # (min, max)
    link_radius: float = None
    tolerance: float = None
    max_rate: float = None                              # a mixed task's joint rates
    max_acceleration: float = None                      # and joint accelerations
    # what the fit above m minimises within the other conditions (solver/fit.py):
    # "error" (the poses'), "travel" (the steps' squares, the RMS error <= tolerance) or
    # "sigma" (the largest singularity margin, the RMS error <= tolerance)
    optimize: str = "error"

    def __bool__(self) -> bool:
        return bool(self.joint_ranges) or self.optimize != "error" or any(
            v is not None for v in (self.max_step, self.min_sigma, self.link_length,
                                    self.link_radius, self.tolerance, self.max_rate,
                                    self.max_acceleration))

    def to_dict(self) -> dict:
        out = {}
        if self.joint_ranges:
            out["joint_ranges"] = [[j, lo, hi] for j, lo, hi in self.joint_ranges]
        for key in ("max_step", "min_sigma", "link_radius", "tolerance", "max_rate",
                    "max_acceleration"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        if self.link_length is not None:
            out["link_length"] = list(self.link_length)
        if self.optimize != "error":
            out["optimize"] = self.optimize
        return out

    def describe(self) -> str:
        parts = [f"{j} within [{lo:g}, {hi:g}]" for j, lo, hi in self.joint_ranges]
        if self.max_step is not None:
            parts.append(f"steps <= {self.max_step:g}")
        if self.min_sigma is not None:
            parts.append(f"sigma >= {self.min_sigma:g}")
        if self.link_length is not None:
            parts.append(f"links in [{self.link_length[0]:g}, {self.link_length[1]:g}]")
        if self.link_radius is not None:
            parts.append(f"capsules of radius {self.link_radius:g} apart")
        if self.max_rate is not None:
            parts.append(f"rates <= {self.max_rate:g}")
        if self.max_acceleration is not None:
            parts.append(f"accelerations <= {self.max_acceleration:g}")
        if self.tolerance is not None and self.optimize not in BUDGETED:
            parts.append(f"every pose within {self.tolerance:g}")
        if self.optimize != "error":
            what = {"sigma": "the largest sigma", "size": "the shortest links"}.get(
                self.optimize, f"the least {self.optimize}")
            parts.append(f"{what} (RMS error <= {self.tolerance:g})" if self.tolerance is not None
                         else f"{what} of the family (every design exact)")
        return ", ".join(parts)


def _finite(v, what: str, where: str, low=None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConditionError(f"{where}: {what} must be a finite number, not {v!r}")
    if low is not None and not v > low:
        raise ConditionError(f"{where}: {what} must be above {low:g}, not {v:g}")
    return float(v)


OBJECTIVES = ("error", "travel", "sigma", "size")
# the objectives optimised within an RMS position error of --tolerance: for them the
# tolerance is that budget, and a design is judged on its RMS error, not its worst pose
BUDGETED = ("travel", "sigma", "size")


def make(joint_ranges=(), max_step=None, min_sigma=None, link_length=None, link_radius=None,
         joints=None, where: str = "", tolerance=None, optimize: str = "error",
         max_rate=None, max_acceleration=None) -> Conditions:
    """Conditions checked: numbers finite, ranges ordered, joints those of the topology
    (``joints``: their names) or ``all``."""
    ranges = []
    for i, item in enumerate(joint_ranges):
        w = f"{where}joint range {i + 1}"
        if not isinstance(item, (list, tuple)) or len(item) != 3 or not isinstance(item[0], str):
            raise ConditionError(f"{w}: a joint (or 'all'), then the lowest and highest value, "
                                 f"not {item!r}")
        j, lo, hi = item[0], _finite(item[1], "the lowest value", w), \
            _finite(item[2], "the highest value", w)
        if joints is not None and j != "all" and j not in joints:
            raise ConditionError(f"{w}: no joint {j} (the joints: {', '.join(joints)}, or all)")
        if not lo <= 0 <= hi:
            raise ConditionError(f"{w}: [{lo:g}, {hi:g}] must hold 0, the joint's value at "
                                 "position 1 (values are taken from there)")
        ranges.append((j, lo, hi))
    out = Conditions(ranges)
    if max_step is not None:
        out.max_step = _finite(max_step, "the largest step", f"{where}max step", 0.0)
    if min_sigma is not None:
        out.min_sigma = _finite(min_sigma, "the smallest singular value", f"{where}min sigma", 0.0)
    if link_length is not None:
        w = f"{where}link length"
        if not isinstance(link_length, (list, tuple)) or len(link_length) != 2:
            raise ConditionError(f"{w}: the shortest and the longest length")
        lo, hi = (_finite(v, "a length", w) for v in link_length)
        if not 0 <= lo <= hi:
            raise ConditionError(f"{w}: 0 <= shortest <= longest, not [{lo:g}, {hi:g}]")
        out.link_length = (lo, hi)
    if link_radius is not None:
        out.link_radius = _finite(link_radius, "the radius", f"{where}link radius", 0.0)
    if tolerance is not None:
        out.tolerance = _finite(tolerance, "the distance", f"{where}tolerance", 0.0)
    if max_rate is not None:
        out.max_rate = _finite(max_rate, "the largest rate", f"{where}max rate", 0.0)
    if max_acceleration is not None:
        out.max_acceleration = _finite(max_acceleration, "the largest acceleration",
                                       f"{where}max acceleration", 0.0)
    if optimize not in OBJECTIVES:
        raise ConditionError(f"{where}optimize: one of {', '.join(OBJECTIVES)}, not {optimize!r}")
    out.optimize = optimize
    return out


def require_budget(conditions, below: bool, where: str = "") -> None:
    """``--optimize travel|sigma|size`` trades the poses' error for its objective: it needs
    the tolerance, the RMS error it may cost -- except below the topology's m, where every
    design of the family reaches the task exactly and the objective chooses among them."""
    if conditions is None or below or conditions.optimize not in BUDGETED or \
            conditions.tolerance is not None:
        return
    what = {"travel": "least travel", "sigma": "largest sigma",
            "size": "shortest links"}[conditions.optimize]
    raise ConditionError(f"{where}optimize {conditions.optimize}: give the tolerance, the RMS "
                         f"position error the {what} may cost")


def from_dict(data, joints=None, where: str = "") -> Conditions:
    """A task file's ``"conditions"`` object (the keys of :meth:`Conditions.to_dict`)."""
    if not isinstance(data, dict):
        raise ConditionError(f"{where}'conditions' must be an object")
    known = {"joint_ranges", "max_step", "min_sigma", "link_length", "link_radius", "tolerance",
             "optimize", "max_rate", "max_acceleration"}
    extra = sorted(set(data) - known)
    if extra:
        raise ConditionError(f"{where}conditions: no key {extra[0]!r} (the keys: "
                             + ", ".join(sorted(known)) + ")")
    ranges = data.get("joint_ranges", [])
    if not isinstance(ranges, list):
        raise ConditionError(f"{where}conditions: 'joint_ranges' must be a list")
    return make(ranges, data.get("max_step"), data.get("min_sigma"), data.get("link_length"),
                data.get("link_radius"), joints, f"{where}conditions: ", data.get("tolerance"),
                data.get("optimize", "error"), data.get("max_rate"), data.get("max_acceleration"))


def margins(conditions: Conditions, joints: list, crit: dict, size: float,
            errors: dict = None) -> dict:
    """Each condition's margin for a design (its ``joints`` and its criteria ``crit``):
    positive where it is met, by how much; negative where it fails, by how much.
    ``size``: the task's size, by which slides' steps are divided (as the criteria's);
    ``errors``: an approximate design's pose errors
    (:func:`~treesynth_cas.solver.approximate.pose_errors`; None: it reaches every pose)."""
    out = {}
    if conditions.tolerance is not None and conditions.optimize in BUDGETED:
        # the budget the objective was optimised within: the RMS position error
        rms = (errors or {}).get("all", {}).get("position_rms", 0.0)
        out["tolerance"] = {"margin": conditions.tolerance - rms, "measure": "RMS"}
    elif conditions.tolerance is not None:
        worst, at = 0.0, None
        for ee, e in (errors or {}).items():
            if ee != "all" and e["position_worst"] > worst:
                worst, at = e["position_worst"], ee
        out["tolerance"] = {"margin": conditions.tolerance - worst,
                            **({"end_effector": at} if at else {})}
    for name, lo, hi in conditions.joint_ranges:
        worst, at, unit = math.inf, None, ""
        for j in joints:
            if name != "all" and j["name"] != name:
                continue
            for n, sc in enumerate(j["screws"]):
                scale = 1.0 if sc["kind"] == "P" else 180.0 / math.pi
                vals = [v * scale for v in path_values(sc)]
                m = min(min(v - lo, hi - v) for v in vals)
                if m < worst:
                    label = j["name"] + (f".{sc['kind']}{n + 1}" if len(j["screws"]) > 1 else "")
                    worst, at, unit = m, label, "" if sc["kind"] == "P" else " deg"
        out[f"range {name}"] = {"margin": worst, "joint": at, "unit": unit if at else ""}
    if conditions.max_step is not None:
        out["max step"] = {"margin": conditions.max_step - crit["largest_step"],
                           **(crit.get("largest_step_at") or {})}
    if conditions.min_sigma is not None:
        out["min sigma"] = {"margin": crit["smallest_singular_value"] - conditions.min_sigma,
                            **(crit.get("smallest_singular_value_at") or {})}
    if conditions.link_length is not None:
        lo, hi = conditions.link_length
        out["link length"] = {"margin": min(crit["shortest_link"] - lo, hi - crit["largest_link"])}
    for key, name, label in (("max_rate", "fastest_rate", "max rate"),
                             ("max_acceleration", "fastest_acceleration", "max acceleration")):
        if getattr(conditions, key) is not None:
            out[label] = {"margin": getattr(conditions, key) - crit.get(name, 0.0),
                          **(crit.get(f"{name}_at") or {})}
    if conditions.link_radius is not None:
        clear = crit["clearance"]
        out["link radius"] = {"margin": (math.inf if clear is None else
                                         clear - 2 * conditions.link_radius),
                              **(crit.get("clearance_at") or {})}
    return out


def failed(m: dict) -> dict:
    """The conditions a design fails, with by how much (> 0)."""
    return {k: -v["margin"] for k, v in m.items() if v["margin"] < 0}


def explain(m: dict) -> list:
    """What a design fails, one phrase a condition, with where (the joint, the position)."""
    out = []
    for k, v in m.items():
        if v["margin"] >= 0:
            continue
        where = ", ".join(f"{key.replace('_', '-')} {v[key]}" for key in
                          ("joint", "end_effector", "position") if v.get(key) is not None)
        unit = v.get("unit", " rad" if k == "max step" else "")
        out.append(f"{k} by {-v['margin']:.3g}{unit}" + (f" ({where})" if where else ""))
    return out


def judge(conditions: Conditions, entries: list, size: float) -> tuple:
    """(order, margins) of a solutions file's entries (with their ``criteria``): the
    designs that meet every condition first, then those that do not, the least failing
    first, each group in its given order; nothing is dropped, so what the entries name
    (combinations, partners) stays in the file.  ``margins``: per entry, as
    :func:`margins` gives them."""
    ms = [margins(conditions, e["joints"], e["criteria"], size, e.get("errors")) for e in entries]
    short = [sum(failed(m).values()) for m in ms]
    order = sorted(range(len(entries)), key=lambda i: (short[i] > 0, short[i] if short[i] > 0
                                                       else 0.0, i))
    return order, ms
