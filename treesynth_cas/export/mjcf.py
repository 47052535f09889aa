"""A solution as MJCF (MuJoCo), to simulate: the bodies and joint names of :mod:`.bodies`,
nested, with the capsules, masses and servos of :mod:`.physical`.

Every body has its capsules as visual and collision geoms and an inertial block, and each
tip is a body ``Ei`` (the task's frame) with a site ``Ei``.  Each joint has a position
actuator (``kp`` and armature of :class:`.physical.Physical`, critically damped:
``dampratio="1"``), and the integrator is ``implicitfast``.  The task positions are
keyframes ``position_1`` ..: qpos and ctrl are the solution's values there (rotations on
the shortest turn from each position to the next, as the motion goes), so
``mj_resetDataKeyframe`` puts every tip on its task pose.

Contacts are excluded, as a robot's collision set-up does (MoveIt's "adjacent" and
"default" pairs), between bodies joined by a joint (through the small bodies of a compound
joint) and between bodies whose capsules already touch at position 1
(:meth:`.physical.Physical.excluded`).  By default (``contacts="task"``) so are the pairs
that touch at any other task position, so that every keyframe is a state MuJoCo holds; the
export names them (the design's links cross there).  ``"apart"`` keeps those pairs in
contact, and ``"none"`` turns off every contact between the mechanism's own bodies.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import numpy as np

from ..motion import path_values
from ..palette import SHARED, rgba
from .bodies import ExportError, body_tree, limits, num, tip_translation
from .physical import DENSITY, TIMESTEP, Physical, adjacent_pairs, body_colours, unit_scale


def _vec(v) -> str:
    return " ".join(num(c) for c in v)


def _inertial(mass, centre, inertia, origin) -> str:
    """Principal moments and axes (MuJoCo's own eigen-solver refuses the full tensor of a
    body of a few milligrams: its moments near 1e-15)."""
    from .. import dualquat as dq
    moments, axes = np.linalg.eigh(inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    return (f'<inertial pos="{_vec(centre - origin)}" quat="{_vec(dq.quat_from_matrix(axes))}" '
            f'mass="{num(mass)}" diaginertia="{_vec(moments)}"/>')


def _geom(p, q, r, origin, colour) -> str:
    p, q = p - origin, q - origin
    if np.linalg.norm(q - p) <= 1e-9 * max(1.0, r):
        return f'<geom type="sphere" size="{num(r)}" pos="{_vec(p)}" rgba="{colour}"/>'
    return f'<geom type="capsule" size="{num(r)}" fromto="{_vec(p)} {_vec(q)}" rgba="{colour}"/>'


CONTACTS = {"task": "bodies joined by a joint, or touching at a task position, do not collide",
            "apart": "bodies joined by a joint, or touching at position 1, do not collide",
            "none": "the mechanism's bodies never collide with one another"}


def mjcf_text(topology, joints: list, tips: dict, name: str = None, reach: float = None,
              radius: float = None, density: float = DENSITY, units: str = None,
              contacts: str = "task", notes: list = None, welds=(), passive=()) -> str:
    """The MJCF text; ``contacts`` one of :data:`CONTACTS`; ``notes`` (a list), if given,
    gets a line naming the pairs of bodies that touch at a task position (excluded from
    contact under ``"task"``; under ``"apart"``, MuJoCo's contacts push the held keyframe
    off).  ``welds``: pairs of joint labels whose bodies an equality constraint welds (a
    loop's main path's last body and its closing path's: :mod:`treesynth_cas.loops.export`);
    ``passive``: joint labels with no actuator (a closing path's)."""
    if contacts not in CONTACTS:
        raise ExportError(f"--contacts {contacts}: one of {', '.join(CONTACTS)}")
    scale = unit_scale(units)
    bodies, ends, body_of = body_tree(topology, joints, tips, "MJCF")
    phys = Physical(topology, joints, tips, bodies, ends, reach, radius, density, scale)
    r = phys.radius
    colours = body_colours(bodies, ends)
    tips_of = {}
    for t in ends:
        tips_of.setdefault(t.parent, []).append(t)
    order, tracks = [], {}
    unit_note = (f"the task's unit {units!r} scaled to metres" if units else
                 "the task names no length unit: its numbers are taken as metres")
    lines = [f"<mujoco model={quoteattr(name or f'treesynth_{topology}')}>",
             f"  <!-- {topology}: a mechanism found by treesynth_cas. Units: metres ({unit_note}), "
             "kilograms, seconds, radians. qpos 0 is task position 1; the keyframes are the task "
             f"positions. Links are capsules of radius {num(r)} m, density {num(density)} kg/m^3 "
             "(the synthesis gives lines; the bodies are a layout, not a design). Gravity is "
             "-z of the task's frame. -->",
             # a body of a few milligrams (a task in mm) has moments below MuJoCo's floor
             '  <compiler angle="radian" autolimits="true" boundmass="1e-9" boundinertia="1e-14"/>',
             f'  <option timestep="{num(TIMESTEP)}" integrator="implicitfast"/>',
             f"  <!-- contacts: {CONTACTS[contacts]} -->"]
    if contacts == "none":      # type 2 meets affinity 1: objects added later, not one another
        lines += ['  <default><geom contype="2" conaffinity="1"/></default>']
    lines += ['  <visual><headlight ambient="0.35 0.35 0.35" diffuse="0.65 0.65 0.65"/></visual>',
              '  <asset><texture type="skybox" builtin="gradient" rgb1="0.9 0.92 0.95" '
              'rgb2="0.55 0.6 0.68" width="256" height="256"/></asset>',
              "  <worldbody>"]

    def tip_lines(parent, origin, indent):
        for t in tips_of.get(parent, []):
            w, x, y, z = (float(c) for c in t.pose[:4])
            pos = tip_translation(t) * scale
            m, c, I = phys.mass[t.name]
            lines.extend([f"{indent}<body name={quoteattr(t.name)} pos="
                          f'"{_vec(pos - origin)}" quat="{_vec([w, x, y, z])}">',
                          # the body's frame turns with the tip: its inertia about world axes
                          f"{indent}  " + _inertial(m, pos, _to_frame(I, t.pose), pos),
                          f'{indent}  <geom type="sphere" size="{num(r / 2)}" '
                          f'rgba="{rgba(colours.get(parent, SHARED))}"/>',
                          f'{indent}  <site name={quoteattr(t.name)} size="{num(r / 4)}"/>',
                          f"{indent}</body>"])

    def body_lines(b, parent_origin, indent):
        origin = b.origin * scale
        values = [v * (scale if b.kind == "P" else 1.0) for v in track[b.name]]
        lo, hi = limits(values[1:])
        tracks[b.joint] = values
        order.append(b.joint)
        kp, armature = phys.gains[b.joint]
        colour = rgba(colours[b.name])
        lines.extend([f"{indent}<body name={quoteattr(b.name)} pos=\"{_vec(origin - parent_origin)}\">",
                      f"{indent}  <joint name={quoteattr(b.joint)} type="
                      f"{quoteattr('hinge' if b.kind == 'R' else 'slide')} axis=\"{_vec(b.axis)}\" "
                      f'range="{num(lo)} {num(hi)}" armature="{num(armature)}"/>',
                      f"{indent}  " + _inertial(*phys.mass[b.name], origin)])
        for p, q in phys.capsules[b.name]:
            lines.append(f"{indent}  " + _geom(p, q, r, origin, colour))
        if b.name in phys.spheres:
            lines.append(f"{indent}  " + _geom(phys.spheres[b.name], phys.spheres[b.name], r,
                                               origin, colour))
        for c in b.children:
            body_lines(c, origin, indent + "  ")
        tip_lines(b.name, origin, indent + "  ")
        lines.append(f"{indent}</body>")

    track = {b.name: path_values({"kind": b.kind, "values": b.values}) for b in bodies}
    for p, q in phys.capsules["base"]:
        lines.append("    " + _geom(p, q, r, np.zeros(3), rgba(SHARED)))
    for b in bodies:
        if b.parent == "base":
            body_lines(b, np.zeros(3), "    ")
    tip_lines("base", np.zeros(3), "    ")
    lines += ["  </worldbody>"]
    if welds:
        # the bodies' frames are world-aligned at qpos 0: the relative pose is an offset
        at = {b.joint: b for b in bodies}
        lines += ["  <!-- each loop closed: its closing path's last body welded to its main "
                  "path's last body, as they are at every task position -->", "  <equality>"]
        for a, b in welds:
            rel = (at[b].origin - at[a].origin) * scale
            lines.append(f"    <weld body1={quoteattr(at[a].name)} body2={quoteattr(at[b].name)} "
                         f'relpose="{_vec(rel)} 1 0 0 0"/>')
        lines += ["  </equality>"]
    off = phys.excluded(adjacent_pairs(bodies))
    m = len(next(iter(track.values()))) if track else 0
    touch = phys.touching_over(joints, m, off) if contacts != "none" else []
    if contacts == "task":
        off += list(dict.fromkeys((a, b) for _, a, b in touch))
    if notes is not None and touch:
        pairs = [f"{a}/{b} at {k}" for k, a, b in touch]
        what = ("excluded from contact so that every keyframe holds (--contacts apart keeps "
                "them)" if contacts == "task" else
                "their contacts push the held mechanism off it (--contacts task excludes them)")
        notes.append(f"{len(touch)} time(s) two bodies touch at a task position, the design's "
                     f"links crossing there; {what}: "
                     + ", ".join(pairs[:6]) + (f" and {len(pairs) - 6} more" if len(pairs) > 6
                                              else ""))
    if contacts != "none":
        lines += ["  <contact>"] + [f"    <exclude body1={quoteattr(a)} body2={quoteattr(c)}/>"
                                    for a, c in off] + ["  </contact>"]
    lines += ["  <actuator>"]
    for b in bodies:
        if b.joint in passive:
            continue
        kp, _ = phys.gains[b.joint]
        lo, hi = limits(tracks[b.joint][1:])
        lines.append(f"    <position name={quoteattr(b.joint)} joint={quoteattr(b.joint)} "
                     f'kp="{num(kp)}" dampratio="1" ctrlrange="{num(lo)} {num(hi)}"/>')
    lines += ["  </actuator>", "  <keyframe>"]
    driven = [j for j in order if j not in passive]
    for k in range(m):
        q = _vec([tracks[j][k] for j in order])
        c = _vec([tracks[j][k] for j in driven])
        lines.append(f'    <key name="position_{k + 1}" qpos="{q}" ctrl="{c}"/>')
    lines += ["  </keyframe>", "</mujoco>"]
    return "\n".join(lines) + "\n"


def _to_frame(I, pose) -> np.ndarray:
    """An inertia about world axes expressed about the axes of the frame ``pose``."""
    from .bodies import rotation_matrix
    R = rotation_matrix(pose)
    return R.T @ I @ R
