"""The local methods, by name: what one start does.

Each is a function ``(problem, x0) -> [(x, r), ...]`` of a :class:`~.problem.Problem`
and a start, giving its candidate roots (``staged`` can give several from one start;
a failed one gives r = [inf] or nothing) for :func:`~.verify.verified` to judge.  A
method knows nothing of processes or of the other starts.  The registry names each
method's module, imported the first time the method is used (Ipopt's plugin and the
staged machinery are not loaded for a run that does not need them).
"""

from __future__ import annotations

import importlib

# name: (module, function, what it is: shown by `treesynth solve --help`)
REGISTRY = {
    "oriented": ("lm", "oriented", "LM on the rotation rows first, then on everything"),
    "lm": ("lm", "lm", "Levenberg-Marquardt on every row"),
    "ipopt": ("ipopt", "ipopt", "Ipopt through CasADi nlpsol"),
    "continuation": ("continuation", "continuation",
                     "parameter continuation from a random mechanism's own task"),
    "staged": ("staged", "staged", "position by position through underdetermined systems"),
    "fit": ("fit", "fit", "more positions than m: Ipopt's constrained least squares, every "
                          "line a line, the joint ranges and steps as bounds"),
    "fit-continued": ("fit", "fit_continued", "the fit by continuation from fewer positions "
                                              "to all"),
}
METHODS = tuple(REGISTRY)


def check_method(name: str) -> None:
    if name not in REGISTRY:
        raise ValueError(f"unknown method {name!r}; choose from {', '.join(METHODS)}")


def local_method(name: str):
    """The function of method ``name``."""
    check_method(name)
    module, function, _ = REGISTRY[name]
    return getattr(importlib.import_module(f"{__package__}.{module}"), function)
