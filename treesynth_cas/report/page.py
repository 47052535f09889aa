"""``treesynth report``: every design of a solutions file on one self-contained HTML page.

A sortable, filterable table of the designs and their criteria (and errors, for
approximate designs), a thumbnail of each, and a 3D view (plotly.js's 3D bundle, vendored
under its MIT licence in ``vendor/`` and written into the page: nothing is fetched when it
is viewed): clicking a row shows that design, a slider and a play button move it through
the task positions and the motion between them, and a second view shows another design
beside it.  The page's own script and style are the files beside this module.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

from .. import __version__
from ..palette import PATHS, SHARED, TARGET
from .scene import frames, scene, targets

HERE = Path(__file__).resolve().parent

# (key, heading, which is better, what it is): the table's columns, those a design has
COLUMNS = [
    ("residual", "residual", "low", "largest residual of the design equations on the task"),
    ("position_rms", "RMS error", "low", "RMS fingertip position error (task units)"),
    ("position_rms_percent", "RMS %", "low", "RMS position error, % of the task's size"),
    ("position_worst", "worst error", "low", "worst position error (task units)"),
    ("orientation_rms_degrees", "RMS deg", "low", "RMS orientation error (degrees)"),
    ("largest_offset", "max |s0|", "low", "largest moment of a joint line (depends on the origin)"),
    ("largest_link", "largest link", "low", "longest common normal"),
    ("total_link_length", "sum of links", "low", "all common normals"),
    ("joint_travel", "travel", "low", "sum of every joint's steps over the task (rad)"),
    ("largest_step", "largest step", "low", "largest step of one joint between positions (rad)"),
    ("largest_range", "largest range", "low", "largest spread of one joint over the task"),
    ("smallest_singular_value", "min sigma", "high",
     "smallest singular value of a tip's Jacobian along the motion (near 0: a singularity)"),
    ("clearance", "clearance", "high", "least distance between links not joined (0: they cross)"),
    ("fastest_rate", "fastest joint", "low",
     "a mixed task: the fastest joint rate at a velocity position (rad per time unit)"),
    ("fastest_acceleration", "fastest acc.", "low",
     "a mixed task: the largest joint acceleration (rad per time unit squared)"),
    ("meets", "meets", "high", "meets the motion conditions asked for"),
]


def plotly_js() -> str:
    """plotly.js's 3D bundle, vendored beside this module (``vendor/README.md``)."""
    return (HERE / "vendor" / "plotly-gl3d.min.js").read_text(encoding="utf-8")


def values_of(sol: dict) -> dict:
    out = {"residual": sol.get("residual")}
    out.update({k: v for k, v in (sol.get("errors") or {}).get("all", {}).items()})
    c = sol.get("criteria") or {}
    out.update({k: c.get(k) for k, *_ in COLUMNS if k in c})
    if "meets" in sol:
        out["meets"] = 1 if sol["meets"] else 0
    return {k: (None if v is None else float(v)) for k, v in out.items()}


def report_data(topology, m: int, poses: dict, solutions: list, title: str,
                source: str = None, units: str = None, names: dict = None,
                text: str = None) -> dict:
    """The page's data: ``solutions`` are (file entry, joints) of each design, or (file
    entry, joints, its own poses of every tip) where tips move with the design (a loop's
    closing end, :mod:`treesynth_cas.loops.export`); ``poses`` then holds the task's tips
    alone, the ones with task frames, ``names`` says what each tip is shown as and ``text``
    what the topology is written as (a graph's own text)."""
    tips = [ee.name for ee in topology.end_effectors]
    ees = [(names or {}).get(e, e) for e in tips]
    framed = [i for i, e in enumerate(tips) if e in poses]
    ks = frames(m)
    designs = []
    for n, (sol, joints, *own) in enumerate(solutions, start=1):
        designs.append({"n": n, "values": values_of(sol),
                        **scene(topology, joints, own[0] if own else poses, ks)})
    present = [c for c in COLUMNS if any(d["values"].get(c[0]) is not None for d in designs)]
    return {"title": title, "topology": text or str(topology), "m": m, "ks": ks, "ees": ees,
            "colours": PATHS, "shared": SHARED, "axes_colours": list(TARGET),
            "targets": targets(poses, [tips[i] for i in framed]), "framed": framed,
            "units": units, "source": source,
            "columns": [{"key": k, "label": h, "better": b, "title": t} for k, h, b, t in present],
            "designs": designs,
            "made": f"treesynth_cas {__version__}, {time.strftime('%Y-%m-%d %H:%M')}"}


def report_html(data: dict) -> str:
    css = (HERE / "report.css").read_text()
    js = (HERE / "report.js").read_text()
    page = (HERE / "report.html").read_text()
    blob = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    parts = {"title": _escape(data["title"]), "style": css, "data": blob, "script": js,
             "plotly": plotly_js().replace("</script", "<\\/script")}
    # one pass over the template: nothing inserted is read for a placeholder again
    return re.sub(r"\{\{(\w+)\}\}", lambda m: parts[m.group(1)], page)


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
