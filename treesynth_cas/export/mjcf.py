"""A solution as MJCF (MuJoCo): the bodies and joint names of :mod:`.bodies`, nested;
angles in radians; each tip a body ``Ei`` whose frame is the task's frame."""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import numpy as np

from .bodies import body_tree, limits, num, size_of, tip_translation


def _vec(v) -> str:
    return " ".join(num(c) for c in v)


def mjcf_text(topology, joints: list, tips: dict, name: str = None) -> str:
    bodies, ends, body_of = body_tree(topology, joints, tips, "MJCF")
    r = size_of(bodies, ends)
    tips_of = {}
    for t in ends:
        tips_of.setdefault(t.parent, []).append(t)
    lines = [f"<mujoco model={quoteattr(name or f'treesynth_{topology}')}>",
             f"  <!-- {topology}: a mechanism found by treesynth_cas; qpos 0 is task position 1 -->",
             '  <compiler angle="radian" autolimits="true"/>',
             "  <worldbody>"]

    def tip_lines(parent, origin, indent):
        for t in tips_of.get(parent, []):
            w, x, y, z = (float(c) for c in t.pose[:4])
            lines.append(f"{indent}<body name={quoteattr(t.name)} pos="
                         f'"{_vec(tip_translation(t) - origin)}" quat="{_vec([w, x, y, z])}"/>')

    def body_lines(b, parent_origin, indent):
        lo, hi = limits(b.values)
        a = b.axis * r
        lines.extend([f"{indent}<body name={quoteattr(b.name)} pos=\"{_vec(b.origin - parent_origin)}\">",
                  f"{indent}  <joint name={quoteattr(b.joint)} type="
                  f"{quoteattr('hinge' if b.kind == 'R' else 'slide')} axis=\"{_vec(b.axis)}\" "
                  f'range="{num(lo)} {num(hi)}"/>',
                  f'{indent}  <inertial pos="0 0 0" mass="0.001" diaginertia="1e-06 1e-06 1e-06"/>',
                  f'{indent}  <geom type="cylinder" size="{num(r / 3)}" fromto="{_vec(-a)} {_vec(a)}" '
                  'contype="0" conaffinity="0"/>'])
        for c in b.children:
            body_lines(c, b.origin, indent + "  ")
        tip_lines(b.name, b.origin, indent + "  ")
        lines.append(f"{indent}</body>")

    for b in bodies:
        if b.parent == "base":
            body_lines(b, np.zeros(3), "    ")
    tip_lines("base", np.zeros(3), "    ")
    lines += ["  </worldbody>", "</mujoco>"]
    return "\n".join(lines) + "\n"
