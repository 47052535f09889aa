"""A solution as URDF (ROS): one link per rigid body, joints named as in the topology,
tip links ``E1``..``Eb`` whose frames are the task's frames (:mod:`.bodies`)."""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

from .bodies import body_tree, limits, num, rotation_matrix, rpy, size_of, tip_translation, z_to


def _vec(v) -> str:
    return " ".join(num(c) for c in v)


def urdf_text(topology, joints: list, tips: dict, name: str = None) -> str:
    bodies, ends, body_of = body_tree(topology, joints, tips, "URDF")
    r = size_of(bodies, ends)
    robot = name or f"treesynth_{topology}"
    out = ['<?xml version="1.0"?>',
           f"<!-- {topology}: a mechanism found by treesynth_cas; joint values 0 are task "
           "position 1 -->",
           f"<robot name={quoteattr(robot)}>",
           '  <link name="base"/>']
    inertial = ('    <inertial><mass value="0.001"/><inertia ixx="1e-06" ixy="0" ixz="0" '
                'iyy="1e-06" iyz="0" izz="1e-06"/></inertial>')

    def origin_of(parent):
        return [0.0, 0.0, 0.0] if parent == "base" else body_of[parent].origin

    for b in bodies:
        lo, hi = limits(b.values)
        roll, pitch, yaw = rpy(z_to(b.axis))
        out += [f"  <link name={quoteattr(b.name)}>", inertial,
                f'    <visual><origin xyz="0 0 0" rpy="{num(roll)} {num(pitch)} {num(yaw)}"/>'
                f'<geometry><cylinder radius="{num(r / 3)}" length="{num(r * 2)}"/></geometry>'
                "</visual>",
                "  </link>",
                f"  <joint name={quoteattr(b.joint)} type="
                f"{quoteattr('revolute' if b.kind == 'R' else 'prismatic')}>",
                f"    <parent link={quoteattr(b.parent)}/>",
                f"    <child link={quoteattr(b.name)}/>",
                f'    <origin xyz="{_vec(b.origin - origin_of(b.parent))}" rpy="0 0 0"/>',
                f'    <axis xyz="{_vec(b.axis)}"/>',
                f'    <limit lower="{num(lo)}" upper="{num(hi)}" effort="1" velocity="1"/>',
                "  </joint>"]
    for t in ends:
        roll, pitch, yaw = rpy(rotation_matrix(t.pose))
        out += [f"  <link name={quoteattr(t.name)}/>",
                f"  <joint name={quoteattr(t.name + '_fixed')} type=\"fixed\">",
                f"    <parent link={quoteattr(t.parent)}/>",
                f"    <child link={quoteattr(t.name)}/>",
                f'    <origin xyz="{_vec(tip_translation(t) - origin_of(t.parent))}" '
                f'rpy="{num(roll)} {num(pitch)} {num(yaw)}"/>',
                "  </joint>"]
    out.append("</robot>")
    return "\n".join(out) + "\n"
