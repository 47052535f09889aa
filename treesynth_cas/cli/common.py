"""What the commands share: the one-line user error, argument types, loading a task or a system."""

from __future__ import annotations

import argparse
import math
import sys

from .. import topology as topo
from ..files import FileError, check_writable, warn


EXAMPLE_TOPOLOGY = "3R-(4R,4R,5R,5R,5R)"
FREEZE = False          # the command runs as the process (console): gc.freeze() is its own


class UsageError(Exception):
    """A user error the CLI reports in one line."""


def _compile(topology: str, m, plan=None):
    from ..equations import compile as compile_system
    try:
        return compile_system(topo.parse(topology), m, constraints=plan)
    except ValueError as err:
        raise UsageError(str(err)) from None


def _loaded(topology: str, m, plan=None, rates=None, where: str = None):
    """The design system: from the cache when it holds one built from these sources (no
    CasADi graph, no counts: the hand's in 0.1 s against 3 s), else compiled.  ``rates``
    (a mixed task's :class:`~treesynth_cas.twists.Rates`): its mixed system, the same way;
    ``where`` names the task in an error."""
    from ..codegen import cached
    V, A = (rates.velocity_positions, rates.acceleration_positions) if rates else ((), ())
    try:
        system = cached(topology, m, plan=plan, velocities=V, accelerations=A)
    except ValueError as err:
        raise UsageError(str(err)) from None
    if system is not None:
        return system
    if not V:
        return _compile(topology, m, plan)
    from ..equations.mixed import compile_mixed
    try:
        return compile_mixed(topology, m, V, A, constraints=plan)
    except ValueError as err:
        raise UsageError(f"{where}: {err}" if where else str(err)) from None


def _plan(topology: str, given=None, task=None):
    """The design constraints of a command: the task file's, then each ``--constraint``
    (one the task file already states is taken once); None when there are none."""
    items = list(task.constraints or []) if task is not None else []
    if not items and not given:
        return None             # (and the constraints' modules stay unimported)
    from .. import constraints as cons
    try:
        for i, text in enumerate(given or []):
            c = cons.parse(text, f"--constraint {i + 1}")
            if not any(c == d for d in items):
                items.append(c)
        # (a topology with loops: its graph's joints, which its constraints name)
        from ..task import _parsed
        return cons.resolve(items, _parsed(topology)) if items else None
    except cons.ConstraintError as err:
        raise UsageError(str(err)) from None


def _writable(path):
    try:
        return check_writable(path)
    except FileError as err:
        raise UsageError(str(err)) from None


def _load_task(path, topology=None):
    from ..task import TaskError, load_task
    try:
        return load_task(path, topology)
    except TaskError as err:
        raise UsageError(str(err)) from None


def _system_for(task, topology_text, method="auto", plan=None, system=None):
    """The design system for a task's number of positions, with a warning when that
    is not the topology's m (least squares, approximate results).  Loaded from the
    cache when it holds the compiled system (Ipopt needs the CasADi graph itself), or
    ``system``, one already loaded."""
    if system is None:
        system = _loaded(topology_text, task.m, plan) if method != "ipopt" else \
            _compile(topology_text, task.m, plan)
        # the fit off m builds its program on the graph (solver/fit_program.py), which a system
        # loaded from the cache has not; a run at the topology's m derives nothing here
        if method in ("auto", "fit", "fit-continued") and not system.square and \
                not system.exact and getattr(system, "library", None) is not None:
            system = _compile(topology_text, task.m, plan)
    try:
        system.check_task(task.poses)
    except ValueError as err:
        raise UsageError(f"{task.file or 'the task'}: {err}") from None
    if not system.square:
        from ..counts import fmt
        m = topology_m(topology_text, plan)
        if m == task.m:
            free = system.layout.undetermined
            what = ("; moving nothing: " + ", ".join(f"{name} ({d})" for name, d in free)
                    + (" -- fix structural ones with constraints (direction, through, line)"
                       if any(not name.endswith(".q") for name, _ in free) else "")) if free else ""
            warn(f"{system.topology} keeps a gauge at m = {task.m} that no normalization "
                  f"removed ({system.shape[0]} rows, {system.shape[1]} unknowns{what}): "
                  "solutions reach the task exactly but are not isolated, and one mechanism "
                  "may be listed more than once")
        elif system.below:
            warn(f"the task has {task.m} positions and the topology takes m = {fmt(m)} "
                  "positions (Eq. 42): the designs that reach it form a family; each one "
                  "written reaches every pose exactly, the motion conditions and --optimize "
                  "choosing among them")
        else:
            warn(f"the task has {task.m} positions and the topology takes m = {fmt(m)} "
                  "positions (Eq. 42): solving in the least-squares sense; the results are "
                  "approximate")
    return system


_TOPOLOGY_M = {}


def topology_m(topology_text: str, plan=None):
    """The topology's m with its design constraints (Eq. 42, an exact fraction), derived
    once a process: the least-squares warning and the subsets of frames both ask."""
    key = (topology_text, plan.key if plan else "")
    if key not in _TOPOLOGY_M:
        from ..counts import tree_counts
        _TOPOLOGY_M[key] = tree_counts(topo.parse(topology_text), plan).m
    return _TOPOLOGY_M[key]


def _fmt_vec(v, width=7, prec=3):
    return "(" + ", ".join(f"{float(c):{width}.{prec}f}" for c in v) + ")"


def _whole(lo: int, hi: int, what: str):
    """An argparse type: a whole number from lo to hi, said in the message."""
    def parse(text: str) -> int:
        t = text.strip()
        if len(t.lstrip("+-")) > 20:
            raise argparse.ArgumentTypeError(f"{what} from {lo} to {hi}, not a number of "
                                             f"{len(t)} characters")
        try:
            v = int(t)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{what} from {lo} to {hi}, not {v}")
        return v
    return parse


def _positive(hi: float, what: str, zero: bool = False):
    """An argparse type: a finite number > 0 (``zero``: >= 0) and at most hi."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not (math.isfinite(v) and (0 <= v if zero else 0 < v) and v <= hi):
            raise argparse.ArgumentTypeError(f"{what} {'from' if zero else 'above'} 0 "
                                             f"{'to' if zero else 'and at most'} {hi:g}, "
                                             f"not {text!r}")
        return v
    return parse


def _nonempty(what: str):
    def parse(text: str) -> str:
        if not text.strip():
            raise argparse.ArgumentTypeError(f"{what} is empty")
        return text
    return parse


class _Parser(argparse.ArgumentParser):
    """argparse with its errors in one line (the usage is one --help away)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _stdout_to_null() -> None:
    import os
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second complaint at exit


def _conditions(args, task):
    """The motion conditions of a run: the task file's, then the command line's (which
    replace the file's of the same kind; joint ranges add to them); None without any."""
    from .. import conditions as cond
    from .. import topology as topo_
    given = task.conditions.to_dict() if task.conditions is not None else {}
    try:
        for j, lo, hi in args.joint_range or []:
            given.setdefault("joint_ranges", []).append(
                [j, _number(lo, f"--joint-range {j}"), _number(hi, f"--joint-range {j}")])
        if args.link_length:
            given["link_length"] = [_number(v, "--link-length") for v in args.link_length]
        for key in ("max_step", "min_sigma", "link_radius", "tolerance", "optimize", "max_rate",
                    "max_acceleration"):
            if getattr(args, key, None) is not None:
                given[key] = getattr(args, key)
        if not given:
            return None
        rates = getattr(task, "rates", None)
        for key, what in (("max_rate", "velocities"), ("max_acceleration", "accelerations")):
            if key in given and not (rates is not None and getattr(rates, what)):
                raise cond.ConditionError(
                    f"{task.file or 'the task'}: {key.replace('_', ' ')} judges the joints' "
                    f"rates at the task's {what}, and the task gives none")
        return cond.from_dict(given, [j.name for j in topo_.parse(task.topology).joints])
    except cond.ConditionError as err:
        raise UsageError(str(err)) from None


def _number(text: str, where: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise UsageError(f"{where}: {text!r} is not a number") from None
    if not math.isfinite(v) or abs(v) > 1e6:
        raise UsageError(f"{where}: {text!r} is not a finite number within 1e6")
    return v

