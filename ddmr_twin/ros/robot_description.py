# Copyright 2026 ddmr_twin developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
A URDF of the robot file, so robot_state_publisher + joint_states place every frame.

``python -m ddmr_twin urdf --robot NAME [-o FILE]``. The tree (REP-103 axes, ``base_link``
at point A on the ground, the midpoint between the drive wheel contacts)::

    base_link
    +- chassis                      fixed: the body's mass M_G at G (d1, -L1, h1)
    +- wheel_left_link              wheel_left_joint, continuous about y, at (0, L2, r1)
    +- wheel_left_contact           fixed at (0, L2, 0): ~/wheel_left/wrench
    +- caster_left_king_pin         fixed at (d3, L3, h_k): ~/caster_left/wrench
    |  +- caster_left_swivel_link   caster_left_swivel_joint, continuous about z (theta_5)
    |     +- caster_left_wheel_link caster_left_wheel_joint, about y, at (-d4, 0, r_c - h_k)
    |     +- caster_left_contact    fixed at (-d4, 0, -h_k)
    +- ... the same on the right (y = -L2, -L3; theta_6)

The thesis gives neither the caster wheel radius r_c (``robot.casters.wheel_radius``;
0: 0.4 r1) nor the king pin height h_k (2 r_c), the wheel widths (0.3 r1, 0.3 r_c) or the
masses of wheels and casters: a drive wheel's mass is 2 I_W / r1^2 (a disc), each caster
wheel and swivel 0.5 % of M_G; these are ASSUMPTIONS of the drawing, not of the model. The
chassis carries the rest of M_G, placed so that the whole robot's centre of mass is G, and
its yaw inertia is I_G less the other links' share about G; its roll and pitch inertias are
those of a uniform box over the wheel base, track and twice h1 (ASSUMPTION).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from xml.sax.saxutils import quoteattr

from ddmr_twin.config import RobotParameters

CASTER_MASS_FRACTION = 0.005    # each caster wheel and each swivel link, of M_G


def caster_wheel_radius(robot: RobotParameters) -> float:
    """r_c [m]: ``robot.casters.wheel_radius``, or 0.4 r1 when that is 0 (ASSUMPTION)."""
    radius = robot.casters.wheel_radius
    return radius if radius > 0.0 else 0.4 * robot.drive_wheels.radius


@dataclass(frozen=True)
class DescriptionNames:
    """Joint and frame names of the description (the node's defaults)."""

    wheel_joints: tuple = ('wheel_left_joint', 'wheel_right_joint')
    caster_swivel_joints: tuple = ('caster_left_swivel_joint', 'caster_right_swivel_joint')
    caster_wheel_joints: tuple = ('caster_left_wheel_joint', 'caster_right_wheel_joint')
    wheel_contacts: tuple = ('wheel_left_contact', 'wheel_right_contact')
    caster_king_pins: tuple = ('caster_left_king_pin', 'caster_right_king_pin')
    base_frame: str = 'base_link'


def _f(value: float) -> str:
    return '0' if abs(value) < 1e-12 else f'{value:.6g}'


def _xyz(x: float, y: float, z: float) -> str:
    return f'{_f(x)} {_f(y)} {_f(z)}'


def _inertial(mass: float, com: tuple, ixx: float, iyy: float, izz: float) -> str:
    return (f'    <inertial>\n      <origin xyz="{_xyz(*com)}" rpy="0 0 0"/>\n'
            f'      <mass value="{_f(mass)}"/>\n'
            f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" '
            f'izz="{_f(izz)}"/>\n    </inertial>\n')


def _cylinder_y(radius: float, width: float) -> str:
    """Return a visual + collision cylinder with its axis along y."""
    geometry = (f'<origin xyz="0 0 0" rpy="{_f(math.pi / 2)} 0 0"/>'
                f'<geometry><cylinder radius="{_f(radius)}" length="{_f(width)}"/></geometry>')
    return f'    <visual>{geometry}</visual>\n    <collision>{geometry}</collision>\n'


def _disc_inertia(mass: float, radius: float, width: float) -> tuple:
    """(ixx, iyy, izz) of a solid cylinder with its axis along y."""
    axial = 0.5 * mass * radius ** 2
    diametral = mass * (3 * radius ** 2 + width ** 2) / 12.0
    return diametral, axial, diametral


def _link(name: str, body: str = '') -> str:
    return f'  <link name={quoteattr(name)}>\n{body}  </link>\n'


def _joint(name: str, kind: str, parent: str, child: str, xyz: tuple,
           axis: str | None = None) -> str:
    text = (f'  <joint name={quoteattr(name)} type="{kind}">\n'
            f'    <parent link={quoteattr(parent)}/>\n    <child link={quoteattr(child)}/>\n'
            f'    <origin xyz="{_xyz(*xyz)}" rpy="0 0 0"/>\n')
    if axis:
        text += f'    <axis xyz="{axis}"/>\n'
    return text + '  </joint>\n'


def urdf_from_robot(robot: RobotParameters, names: DescriptionNames | None = None) -> str:
    """Return the URDF text of ``robot`` (see the module docstring for the tree)."""
    names = names or DescriptionNames()
    body, wheels, casters = robot.body, robot.drive_wheels, robot.casters
    r1, l2 = wheels.radius, wheels.half_track
    d3, l3, d4 = casters.wheel_base, casters.half_track, casters.trail
    rc = caster_wheel_radius(robot)
    h_k = 2.0 * rc
    total = body.mass
    com = (body.com_x, body.com_y, body.com_height)
    wheel_width, caster_width = 0.3 * r1, 0.3 * rc
    wheel_mass = min(2.0 * wheels.inertia / r1 ** 2, 0.1 * total) if wheels.inertia > 0 \
        else 0.02 * total
    caster_mass = CASTER_MASS_FRACTION * total
    # the other links: (mass, position of their centre in base_link)
    parts = []
    for side, sign in ((0, 1.0), (1, -1.0)):
        parts.append((wheel_mass, (0.0, sign * l2, r1)))
        parts.append((caster_mass, (d3 - 0.5 * d4, sign * l3, h_k - 0.5 * rc)))  # swivel
        parts.append((caster_mass, (d3 - d4, sign * l3, rc)))           # caster wheel
    chassis_mass = total - sum(m for m, _ in parts)
    chassis_com = tuple((total * com[i] - sum(m * p[i] for m, p in parts)) / chassis_mass
                        for i in range(3))
    wheel_inertia = _disc_inertia(wheel_mass, r1, wheel_width)
    caster_inertia = _disc_inertia(caster_mass, rc, caster_width)
    others_izz = sum(m * ((p[0] - com[0]) ** 2 + (p[1] - com[1]) ** 2) for m, p in parts) \
        + 2 * wheel_inertia[2] + 2 * caster_inertia[2]
    length = d3 + d4 + r1
    width = 2.0 * max(l2, l3)
    height = 2.0 * body.com_height if body.com_height > 0 else r1
    box = (chassis_mass * (width ** 2 + height ** 2) / 12.0,
           chassis_mass * (length ** 2 + height ** 2) / 12.0)
    chassis_izz = body.yaw_inertia - others_izz - chassis_mass * (
        (chassis_com[0] - com[0]) ** 2 + (chassis_com[1] - com[1]) ** 2)
    if chassis_izz <= 0.0:      # an I_G below the wheels' share: keep the URDF valid
        chassis_izz = chassis_mass * (length ** 2 + width ** 2) / 12.0
    base = names.base_frame
    out = ['<?xml version="1.0"?>\n',
           # no double hyphen inside an XML comment
           f'<!-- Generated from the robot file {robot.name} by the urdf command of ddmr_twin\n'
           '     (python -m ddmr_twin urdf): do not edit. Lengths in m, masses in kg. -->\n',
           f'<robot name={quoteattr(robot.name)}>\n',
           _link(base),
           _link('chassis', _inertial(chassis_mass, chassis_com, box[0], box[1], chassis_izz)
                 + f'    <visual><origin xyz="{_xyz(0.5 * (d3 - r1), 0.0, 0.5 * height)}" '
                 f'rpy="0 0 0"/><geometry><box size="{_xyz(length, width, 0.5 * height)}"/>'
                 '</geometry></visual>\n'),
           _joint('chassis_joint', 'fixed', base, 'chassis', (0.0, 0.0, 0.0))]
    for side, sign, label in ((0, 1.0, 'left'), (1, -1.0, 'right')):
        wheel_link = f'wheel_{label}_link'
        out.append(_link(wheel_link, _inertial(wheel_mass, (0.0, 0.0, 0.0), *wheel_inertia)
                         + _cylinder_y(r1, wheel_width)))
        out.append(_joint(names.wheel_joints[side], 'continuous', base, wheel_link,
                          (0.0, sign * l2, r1), '0 1 0'))
        out.append(_link(names.wheel_contacts[side]))
        out.append(_joint(f'{names.wheel_contacts[side]}_joint', 'fixed', base,
                          names.wheel_contacts[side], (0.0, sign * l2, 0.0)))
        king_pin = names.caster_king_pins[side]
        swivel = f'caster_{label}_swivel_link'
        caster_wheel = f'caster_{label}_wheel_link'
        contact = f'caster_{label}_contact'
        out.append(_link(king_pin))
        out.append(_joint(f'{king_pin}_joint', 'fixed', base, king_pin,
                          (d3, sign * l3, h_k)))
        small = caster_mass * rc ** 2 / 6.0
        out.append(_link(swivel, _inertial(caster_mass, (-0.5 * d4, 0.0, -0.5 * rc), small,
                                           small, small)))     # as in parts above
        out.append(_joint(names.caster_swivel_joints[side], 'continuous', king_pin, swivel,
                          (0.0, 0.0, 0.0), '0 0 1'))
        out.append(_link(caster_wheel, _inertial(caster_mass, (0.0, 0.0, 0.0), *caster_inertia)
                         + _cylinder_y(rc, caster_width)))
        out.append(_joint(names.caster_wheel_joints[side], 'continuous', swivel, caster_wheel,
                          (-d4, 0.0, rc - h_k), '0 1 0'))
        out.append(_link(contact))
        out.append(_joint(f'{contact}_joint', 'fixed', swivel, contact, (-d4, 0.0, -h_k)))
    out.append('</robot>\n')
    return ''.join(out)


@dataclass(frozen=True)
class UrdfJoint:
    """A joint of a URDF: what robot_state_publisher needs to place its child link."""

    name: str
    kind: str                   # 'fixed', 'continuous', 'revolute', ...
    parent: str
    child: str
    origin: tuple               # xyz [m] (this package writes rpy = 0)
    axis: tuple                 # unit axis of a moving joint


def urdf_joints(text: str) -> list:
    """Return the joints of a URDF text (origins with rpy are not supported: rpy 0)."""
    import xml.etree.ElementTree as ElementTree
    joints = []
    for element in ElementTree.fromstring(text).iter('joint'):
        origin = element.find('origin')
        axis = element.find('axis')
        xyz = tuple(float(v) for v in origin.get('xyz', '0 0 0').split()) \
            if origin is not None else (0.0, 0.0, 0.0)
        direction = tuple(float(v) for v in axis.get('xyz').split()) \
            if axis is not None else (1.0, 0.0, 0.0)
        joints.append(UrdfJoint(element.get('name'), element.get('type'),
                                element.find('parent').get('link'),
                                element.find('child').get('link'), xyz, direction))
    return joints


def joint_transform(joint: UrdfJoint, position: float = 0.0) -> tuple:
    """
    Return (translation, quaternion x y z w) of the joint's child in its parent.

    A continuous or revolute joint turns by ``position`` [rad] about its axis after the
    origin; any other joint is its origin.
    """
    if joint.kind in ('continuous', 'revolute') and math.isfinite(position):
        half = 0.5 * position
        norm = math.sqrt(sum(a * a for a in joint.axis)) or 1.0
        s = math.sin(half) / norm
        return joint.origin, (joint.axis[0] * s, joint.axis[1] * s, joint.axis[2] * s,
                              math.cos(half))
    return joint.origin, (0.0, 0.0, 0.0, 1.0)
