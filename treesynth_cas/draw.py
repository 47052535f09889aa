"""Pictures of a topology: the contracted rooted tree as in the paper's Fig. 4.

Vertices V1..Vv (the root drawn as a square), edges e1..ee labelled with their
chain and joints, end-effectors E1..Eb under their vertices, each in its path's colour
(:mod:`~treesynth_cas.palette`, as in the mechanism's pictures).  The layout is the
depth-first order of the tree: leaves left to right as the topology is written,
each inner vertex above the middle of its children, one row per depth.  Drawn
with matplotlib's Agg backend (no display, no Graphviz), an optional extra:
``pip install "treesynth_cas[plot]"``.
"""

from __future__ import annotations

import io

from .files import write_bytes

FORMATS = ("png", "svg", "pdf")


class PlotError(ValueError):
    """A picture that cannot be made as asked (format, missing matplotlib)."""


def pyplot():
    """matplotlib.pyplot on the Agg backend, or a PlotError that says how to install it."""
    try:
        import matplotlib
    except ImportError:
        raise PlotError('pictures need matplotlib: pip install "treesynth_cas[plot]"') from None
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    return plt


def picture_format(path) -> str:
    fmt = str(path).rsplit(".", 1)[-1].lower() if "." in str(path) else ""
    if fmt not in FORMATS:
        raise PlotError(f"{path}: a picture is written as {', '.join('.' + f for f in FORMATS)}")
    return fmt


def tree_layout(t) -> dict:
    """(x, y) of every vertex: leaves at x = 0, 1, ... in order, parents above the
    middle of their children, y = -depth."""
    children = {v: [] for v in t.vertices}
    for e in t.edges:
        children[e.tail].append(e.head)
    pos, next_x = {}, [0.0]

    def place(v, depth):
        if not children[v]:
            pos[v] = (next_x[0], -depth)
            next_x[0] += 1.0
        else:
            for c in children[v]:
                place(c, depth + 1)
            xs = [pos[c][0] for c in children[v]]
            pos[v] = ((min(xs) + max(xs)) / 2, -depth)
    place(t.root, 0)
    return pos


def tree_figure(t):
    """A matplotlib Figure of the rooted tree ``t``."""
    plt = pyplot()
    pos = tree_layout(t)
    width = max(4.0, 1.9 * max(1, t.b))
    depth = max(-y for _, y in pos.values())
    fig, ax = plt.subplots(figsize=(width, 1.6 + 1.5 * depth))
    for e in t.edges:
        (x0, y0), (x1, y1) = pos[e.tail], pos[e.head]
        ax.plot([x0, x1], [y0, y1], color="0.35", lw=1.6, zorder=1)
        names = [j.name for j in e.joints]
        joints = " ".join(names) if len(names) <= 2 else f"{names[0]}..{names[-1]}"
        # nearer the child than the parent: sibling labels stand apart
        ax.text(x0 + 0.62 * (x1 - x0), y0 + 0.62 * (y1 - y0), f"{e.name}: {e.chain}\n{joints}",
                ha="center", va="center", fontsize=8,
                bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": "0.7"}, zorder=3)
    from .palette import path_colour
    ee_at = {ee.vertex: ee.name for ee in t.end_effectors}
    ee_colour = {ee.vertex: path_colour(i) for i, ee in enumerate(t.end_effectors)}
    for v, (x, y) in pos.items():
        root = v == t.root
        ax.scatter([x], [y], s=420, marker="s" if root else "o", zorder=2,
                   c="#f2b134" if root else (ee_colour[v] if v in ee_at else "#d5d8dc"),
                   edgecolors="0.2")
        ax.text(x, y, v, ha="center", va="center", fontsize=8, zorder=4,
                color="white" if v in ee_at else "black")
        if root:
            ax.text(x, y + 0.28, f"root ({t.root_origin})", ha="center", va="bottom", fontsize=8)
        if v in ee_at:
            ax.text(x, y - 0.3, ee_at[v], ha="center", va="top", fontsize=9, weight="bold",
                    color=ee_colour[v])
    ax.set_title(f"{t}: {len(t.joints)} joints, {len(t.edges)} edges, {t.b} end-effectors",
                 fontsize=9)
    xs = [p[0] for p in pos.values()]
    ax.set_xlim(min(xs) - 0.7, max(xs) + 0.7)
    ax.set_ylim(-depth - 0.75, 0.75)
    ax.axis("off")
    fig.tight_layout()
    return fig


def save(fig, path) -> None:
    """Write a figure whole or not at all, in the format its name ends with."""
    plt = pyplot()
    fmt = picture_format(path)
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format=fmt, dpi=120)
    finally:
        plt.close(fig)
    write_bytes(path, buf.getvalue())


def draw_tree(t, path) -> None:
    """Draw the rooted tree of topology ``t`` into ``path`` (.png, .svg or .pdf)."""
    picture_format(path)
    save(tree_figure(t), path)
