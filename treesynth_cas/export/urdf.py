"""A solution as URDF (ROS): one link per rigid body, joints named as in the topology,
tip links ``E1``..``Eb`` whose frames are the task's frames (:mod:`.bodies`), with the
capsules, masses and inertias of :mod:`.physical`.

URDF has no capsule: each is a cylinder and a sphere at each end, as visual and as
collision geometry.  Every link, the base and the tips included, has an inertial block (a
tip link without one is given 1 kg by pybullet).  A ``<mujoco>`` element asks MuJoCo's own
URDF import to keep the fixed tip links and the visuals (it fuses fixed bodies away
otherwise); other readers ignore it.  The joints' ``effort`` is ten times the gravity load
the servo gains of :class:`.physical.Physical` hold, their ``velocity`` 1: the synthesis
knows nothing of either.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import numpy as np

from ..motion import path_values
from ..palette import SHARED, rgba
from .bodies import body_tree, limits, num, rotation_matrix, rpy, tip_translation, z_to
from .physical import DENSITY, HOLD, Physical, body_colours, capsule_mass, combined, unit_scale


def _vec(v) -> str:
    return " ".join(num(c) for c in v)


def _inertial(mass, centre, I, origin, indent="    ") -> str:
    return (f'{indent}<inertial><origin xyz="{_vec(centre - origin)}" rpy="0 0 0"/>'
            f'<mass value="{num(mass)}"/><inertia ixx="{num(I[0, 0])}" ixy="{num(I[0, 1])}" '
            f'ixz="{num(I[0, 2])}" iyy="{num(I[1, 1])}" iyz="{num(I[1, 2])}" '
            f'izz="{num(I[2, 2])}"/></inertial>')


def _shapes(p, q, r, origin, material) -> list:
    """Visual and collision elements of one capsule (a sphere where p = q)."""
    p, q = np.asarray(p) - origin, np.asarray(q) - origin
    L = float(np.linalg.norm(q - p))
    parts = [(f'<origin xyz="{_vec(c)}" rpy="0 0 0"/>', f'<sphere radius="{num(r)}"/>')
             for c in ((p, q) if L > 1e-9 * max(1.0, r) else (p,))]
    if L > 1e-9 * max(1.0, r):
        roll, pitch, yaw = rpy(z_to((q - p) / L))
        parts.append((f'<origin xyz="{_vec((p + q) / 2)}" rpy="{num(roll)} {num(pitch)} '
                      f'{num(yaw)}"/>', f'<cylinder radius="{num(r)}" length="{num(L)}"/>'))
    out = []
    for origin_el, geometry in parts:
        out.append(f"    <visual>{origin_el}<geometry>{geometry}</geometry>"
                   f"<material name={quoteattr(material)}/></visual>")
        out.append(f"    <collision>{origin_el}<geometry>{geometry}</geometry></collision>")
    return out


def urdf_text(topology, joints: list, tips: dict, name: str = None, reach: float = None,
              radius: float = None, density: float = DENSITY, units: str = None) -> str:
    scale = unit_scale(units)
    bodies, ends, body_of = body_tree(topology, joints, tips, "URDF")
    phys = Physical(topology, joints, tips, bodies, ends, reach, radius, density, scale)
    r = phys.radius
    colours = body_colours(bodies, ends)
    robot = name or f"treesynth_{topology}"
    unit_note = (f"the task's unit {units!r} scaled to metres" if units else
                 "the task names no length unit: its numbers are taken as metres")
    materials = sorted(set(colours.values()) | {SHARED})
    out = ['<?xml version="1.0"?>',
           f"<!-- {topology}: a mechanism found by treesynth_cas. Units: metres ({unit_note}), "
           "kilograms, radians. Joint values 0 are task position 1. Links are capsules "
           f"(a cylinder and two spheres) of radius {num(r)} m, density {num(density)} kg/m^3: "
           "the synthesis gives lines; the bodies are a layout, not a design. -->",
           f"<robot name={quoteattr(robot)}>",
           '  <mujoco><compiler discardvisual="false" fusestatic="false"/></mujoco>']
    out += [f'  <material name="{c}"><color rgba="{rgba(c)}"/></material>' for c in materials]

    def origin_of(parent):
        return np.zeros(3) if parent == "base" else body_of[parent].origin * scale

    base = phys.capsules["base"]
    out.append('  <link name="base">')
    if base:
        out.append(_inertial(*combined([capsule_mass(p, q, r, density) for p, q in base]),
                             np.zeros(3)))
        for p, q in base:
            out += _shapes(p, q, r, np.zeros(3), SHARED)
    out.append("  </link>")
    for b in bodies:
        origin = b.origin * scale
        values = [v * (scale if b.kind == "P" else 1.0)
                  for v in path_values({"kind": b.kind, "values": b.values})]
        lo, hi = limits(values[1:])
        kp, _ = phys.gains[b.joint]
        out += [f"  <link name={quoteattr(b.name)}>", _inertial(*phys.mass[b.name], origin)]
        for p, q in phys.capsules[b.name]:
            out += _shapes(p, q, r, origin, colours[b.name])
        if b.name in phys.spheres:
            out += _shapes(phys.spheres[b.name], phys.spheres[b.name], r, origin, colours[b.name])
        out += ["  </link>",
                f"  <joint name={quoteattr(b.joint)} type="
                f"{quoteattr('revolute' if b.kind == 'R' else 'prismatic')}>",
                f"    <parent link={quoteattr(b.parent)}/>",
                f"    <child link={quoteattr(b.name)}/>",
                f'    <origin xyz="{_vec(origin - origin_of(b.parent))}" rpy="0 0 0"/>',
                f'    <axis xyz="{_vec(b.axis)}"/>',
                f'    <limit lower="{num(lo)}" upper="{num(hi)}" effort="{num(10 * kp * HOLD)}" '
                'velocity="1"/>',
                "  </joint>"]
    for t in ends:
        roll, pitch, yaw = rpy(rotation_matrix(t.pose))
        pos = tip_translation(t) * scale
        m, _, I = phys.mass[t.name]
        out += [f"  <link name={quoteattr(t.name)}>",
                _inertial(m, np.zeros(3), I, np.zeros(3)),
                *[line for line in _shapes(np.zeros(3), np.zeros(3), r / 2, np.zeros(3),
                                           colours.get(t.parent, SHARED))],
                "  </link>",
                f"  <joint name={quoteattr(t.name + '_fixed')} type=\"fixed\">",
                f"    <parent link={quoteattr(t.parent)}/>",
                f"    <child link={quoteattr(t.name)}/>",
                f'    <origin xyz="{_vec(pos - origin_of(t.parent))}" '
                f'rpy="{num(roll)} {num(pitch)} {num(yaw)}"/>',
                "  </joint>"]
    out.append("</robot>")
    return "\n".join(out) + "\n"
