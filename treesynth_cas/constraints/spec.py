"""Constraints as data: the kinds, the text and task-file forms, their errors."""

from __future__ import annotations

import json
import math

from ..records import field, record

@record(frozen=True)
class Kind:
    low: int                 # joints, at least
    high: int                # joints, at most (None: any number)
    axis: str                # "line": only joints whose axis is a line; "direction": any axis
    numbers: tuple = ()      # (key, how many) in the order they are written


KINDS = {
    "parallel": Kind(2, None, "direction"),
    "perpendicular": Kind(2, 2, "direction"),
    "intersect": Kind(2, 2, "line"),
    "concurrent": Kind(2, None, "line"),
    "direction": Kind(1, 1, "direction", (("vector", 3),)),
    "through": Kind(1, 1, "line", (("point", 3),)),
    "line": Kind(1, 1, "line", (("point", 3), ("vector", 3))),
    "distance": Kind(2, 2, "line", (("value", 1),)),
    "angle": Kind(2, 2, "direction", (("degrees", 1),)),
}

TOL = 1e-9     # numbers closer than this (relative) are taken as equal: 90 degrees, parallel vectors


class ConstraintError(ValueError):
    """A constraint that cannot be used; the message names it and where it came from."""


@record(frozen=True)
class Constraint:
    kind: str
    joints: tuple
    point: tuple = None
    vector: tuple = None
    value: float = None      # a distance, or an angle in degrees
    where: str = field(default="", compare=False)

    @property
    def text(self) -> str:
        nums = []
        for key, _ in KINDS[self.kind].numbers:
            v = getattr(self, "value" if key in ("value", "degrees") else key)
            nums += [f"{c:g}" for c in (v if isinstance(v, tuple) else (v,))]
        return " ".join((self.kind,) + self.joints + tuple(nums))

    def on(self, joints) -> "Constraint":
        """The same constraint on other joints (a loop's path renamed as a chain of its
        own, a graph's joints as the tree's)."""
        return Constraint(self.kind, tuple(joints), self.point, self.vector, self.value,
                          self.where)

    def to_dict(self) -> dict:
        out = {"kind": self.kind, "joints": list(self.joints)}
        for key, _ in KINDS[self.kind].numbers:
            if key in ("value", "degrees"):
                out[key] = self.value
            else:
                out[key] = list(getattr(self, key))
        return out

    def error(self, why: str) -> ConstraintError:
        return ConstraintError(f"constraint '{self.text}'{_at(self.where)}: {why}")


def _at(where: str) -> str:
    return f" ({where})" if where else ""


# the bound on a constraint's numbers, the task files' on a coordinate
# (treesynth_cas.task.MAX_COORDINATE): a direction of 1e200 overflowed to NaN when
# normalised, a distance of 1e300 broke the least squares that place a random mechanism
MAX_NUMBER = 1e6


def _number(token, what: str, where: str, text: bool = False) -> float:
    """A finite number within MAX_NUMBER; ``text``: written on the command line (a task
    file's numbers are JSON numbers, never strings or true/false)."""
    if not text and (isinstance(token, bool) or not isinstance(token, (int, float))):
        raise ConstraintError(f"{where}: {what} must be a number, not {json.dumps(token)[:40]}")
    try:
        v = float(token)
    except (TypeError, ValueError, OverflowError):
        raise ConstraintError(f"{where}: {what} must be a number, not {token!r}") from None
    if not math.isfinite(v):
        raise ConstraintError(f"{where}: {what} must be finite, not {token!r}")
    if abs(v) > MAX_NUMBER:
        raise ConstraintError(f"{where}: {what} {v:.6g} is beyond the bound of "
                              f"{MAX_NUMBER:g} on a constraint's numbers (as on a task's)")
    return v


def _build(kind: str, joints, numbers: dict, where: str) -> Constraint:
    if kind not in KINDS:
        raise ConstraintError(f"{where}: unknown kind {kind!r}; the kinds are "
                              + ", ".join(KINDS))
    k = KINDS[kind]
    joints = tuple(joints)
    if len(joints) < k.low or (k.high is not None and len(joints) > k.high):
        want = (f"{k.low}" if k.high == k.low else
                f"at least {k.low}" if k.high is None else f"{k.low} to {k.high}")
        raise ConstraintError(f"{where}: {kind} takes {want} joint(s), not {len(joints)}")
    seen = set()
    for j in joints:
        if j in seen:
            raise ConstraintError(f"{where}: {kind} names joint {j} twice")
        seen.add(j)
    c = Constraint(kind, joints, where=where,
                   point=tuple(numbers["point"]) if "point" in numbers else None,
                   vector=tuple(numbers["vector"]) if "vector" in numbers else None,
                   value=numbers.get("value", numbers.get("degrees")))
    if c.vector is not None and math.hypot(*c.vector) < TOL:
        raise c.error("the vector is zero")
    if kind == "distance" and c.value < 0:
        raise c.error("a distance cannot be negative")
    if kind == "angle" and not 0 <= c.value <= 180:
        raise c.error("the angle between two axes is between 0 and 180 degrees")
    return c


def parse(text: str, where: str = "") -> Constraint:
    """``"parallel R4 R5 R6"``, ``"direction R1 0 0 1"``: kind, joint names, numbers."""
    where = where or "--constraint"
    tokens = str(text).replace(",", " ").split()
    if not tokens:
        raise ConstraintError(f"{where}: empty constraint; write the kind, the joints, then "
                              "any numbers, e.g. 'parallel R4 R5' or 'direction R1 0 0 1'")
    kind, rest = tokens[0].lower(), tokens[1:]
    if kind not in KINDS:
        raise ConstraintError(f"{where}: unknown kind {tokens[0]!r} in {text!r}; the kinds are "
                              + ", ".join(KINDS))
    spec = KINDS[kind].numbers
    n_numbers = sum(n for _, n in spec)
    joints, nums = rest[:len(rest) - n_numbers], rest[len(rest) - n_numbers:] if n_numbers else []
    if n_numbers and len(rest) < n_numbers + KINDS[kind].low:
        keys = " ".join(f"{key}({n})" for key, n in spec)
        raise ConstraintError(f"{where}: {text!r}: {kind} takes its joint(s), then {keys}: "
                              f"{n_numbers} number(s)")
    for j in joints:
        if _is_number(j):
            raise ConstraintError(f"{where}: {text!r}: {j!r} is not a joint name; {kind} takes "
                                  + (f"{n_numbers} number(s) after its joints" if n_numbers
                                     else "no numbers"))
    numbers, i = {}, 0
    for key, n in spec:
        vals = [_number(t, key, f"{where}: {text!r}", text=True) for t in nums[i:i + n]]
        numbers[key] = vals if n > 1 else vals[0]
        i += n
    return _build(kind, joints, numbers, where)


def _is_number(token: str) -> bool:
    try:
        float(token)
        return True
    except ValueError:
        return False


def from_dict(obj, where: str) -> Constraint:
    """A task file's ``{"kind": ..., "joints": [...], "vector": [...], ...}``."""
    if isinstance(obj, str):
        return parse(obj, where)
    if not isinstance(obj, dict):
        raise ConstraintError(f"{where}: a constraint is an object with a 'kind' and "
                              f"'joints' (or a string such as 'parallel R4 R5'), not {obj!r}")
    kind = obj.get("kind")
    if not isinstance(kind, str):
        raise ConstraintError(f"{where}: no 'kind' (one of {', '.join(KINDS)})")
    kind = kind.lower()
    if kind not in KINDS:
        raise ConstraintError(f"{where}: unknown kind {kind!r}; the kinds are " + ", ".join(KINDS))
    if "joint" in obj and "joints" in obj:
        raise ConstraintError(f"{where}: both 'joint' and 'joints'; give one of them")
    joints = obj.get("joints", [obj["joint"]] if "joint" in obj else None)
    if not isinstance(joints, list) or not all(isinstance(j, str) for j in joints):
        raise ConstraintError(f"{where}: 'joints' must be a list of joint names")
    allowed = {"kind", "joints", "joint"} | {key for key, _ in KINDS[kind].numbers}
    extra = sorted(set(obj) - allowed)
    if extra:
        raise ConstraintError(f"{where}: {kind} has no key {extra[0]!r} (it takes "
                              + ", ".join(sorted(allowed - {"kind", "joint"})) + ")")
    numbers = {}
    for key, n in KINDS[kind].numbers:
        if key not in obj:
            raise ConstraintError(f"{where}: {kind} needs {key!r}"
                                  + (f" ({n} numbers)" if n > 1 else ""))
        v = obj[key]
        if n > 1:
            if not isinstance(v, list) or len(v) != n:
                raise ConstraintError(f"{where}: {key!r} must be a list of {n} numbers")
            numbers[key] = [_number(t, key, where) for t in v]
        else:
            numbers[key] = _number(v, key, where)
    return _build(kind, joints, numbers, where)


def load_list(items, where: str) -> list:
    """The ``constraints`` list of a task file or manifest."""
    if items is None:
        return []
    if not isinstance(items, list):
        raise ConstraintError(f"{where}: 'constraints' must be a list")
    return [from_dict(item, f"{where} constraints[{i}]") for i, item in enumerate(items)]
