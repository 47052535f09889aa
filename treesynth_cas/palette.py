"""One colour per end-effector path, the same in every picture, report and export: a body
that only one end-effector's path runs through takes that end-effector's colour, a body
shared by several paths (the wrist, the palm) is grey.  (Tableau 10, in its order.)"""

PATHS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
         "#17becf", "#bcbd22", "#7f7f7f"]
SHARED = "#555555"
TARGET = ("#c0392b", "#27ae60", "#2471a3")     # a task frame's x, y, z


def path_colour(i: int) -> str:
    """The colour of end-effector ``i`` (0-based: E1 is 0)."""
    return PATHS[i % len(PATHS)]


def rgba(colour: str, alpha: float = 1.0) -> str:
    """'#rrggbb' as MJCF's and URDF's 'r g b a' in [0, 1]."""
    c = colour.lstrip("#")
    return " ".join(f"{int(c[i:i + 2], 16) / 255:.3f}" for i in (0, 2, 4)) + f" {alpha:g}"
