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
The force arrows of ``~/force_markers`` as plain geometry: no ROS, no message types.

:func:`force_arrows` turns one model sample (the channels of
:mod:`ddmr_twin.model.channels`), the caster swivel angles and the wheel torques into
arrows and one text, each in the frame of its point of application, the frames of the
force topics (``ddmr_twin.ros.interface``): a drive wheel's contact point (W1, W2) and a
caster's king pin (C1, C2), axes parallel to ``base_link`` (REP-103: x forward, y left,
z up). The node (:mod:`ddmr_twin.ros.markers`) and ``replay --foxglove`` draw the same.

Every arrow starts where its force acts and points the way the ground pushes the robot;
its length is the force over ``newtons_per_metre``:

* drive wheel W1/W2, at its contact point: the drive force F1/F2 (traction, along x), the
  lateral ground force -F5/-F6 (along y, +left) and the normal load N1/N2 (up);
* caster C1/C2, at its wheel's contact point, (-d4 cos theta_5, -d4 sin theta_5, -h_k) from
  the king pin (the trail d4 behind it along the swivel heading, h_k below; see
  :mod:`ddmr_twin.ros.robot_description`): the king pin force that the caster passes to the
  chassis (-F9, -F11 in base_link axes, the ``~/caster_*/wrench`` force) split into its
  rolling part along the caster wheel's heading (cos theta_5, sin theta_5) and its lateral
  part across it, and the normal load N3/N4 (up).

Colours: a drive force arrow is green while the traction margin 1 - |F|/(mu N) is ample,
amber below ``margin_warn`` (``diagnostics.traction_margin_warn``, 0.2) or with the wheel
torque above the motor's nominal torque, magenta when the motor is saturated (the torque at
its peak), red when the wheel slips (margin < 0; red wins over magenta). Normal loads are
blue, lateral and caster forces grey.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import struct
from typing import NamedTuple

from ddmr_twin.model.channels import channel_index

# RGBA in [0, 1]
GREEN = (0.1, 0.75, 0.2, 1.0)
AMBER = (1.0, 0.65, 0.0, 1.0)
RED = (0.9, 0.1, 0.1, 1.0)
MAGENTA = (0.85, 0.2, 0.9, 1.0)
BLUE = (0.2, 0.45, 1.0, 0.9)
GREY = (0.75, 0.75, 0.75, 0.9)
WHITE = (1.0, 1.0, 1.0, 1.0)

# marker namespaces and ids: stable from message to message
WHEELS = ('wheel_left', 'wheel_right')
CASTERS = ('caster_left', 'caster_right')
DRIVE, LATERAL, NORMAL = 0, 1, 2            # ids within a wheel's namespace
ROLLING = 0                                 # caster: rolling, LATERAL, NORMAL
SUMMARY = 'summary'

_C = {name: channel_index(name) for name in (
    'drive_force_left', 'drive_force_right', 'wheel_lateral_force_left',
    'wheel_lateral_force_right', 'normal_load_drive_left', 'normal_load_drive_right',
    'caster_longitudinal_force_left', 'caster_longitudinal_force_right',
    'caster_lateral_force_left', 'caster_lateral_force_right', 'normal_load_caster_left',
    'normal_load_caster_right', 'traction_margin_left', 'traction_margin_right',
    'chassis_shear_force', 'chassis_splay_force')}
_WHEEL_CHANNELS = tuple(
    (name, _C[f'drive_force_{label}'], _C[f'wheel_lateral_force_{label}'],
     _C[f'normal_load_drive_{label}'], _C[f'traction_margin_{label}'])
    for name, label in zip(WHEELS, ('left', 'right')))
_CASTER_CHANNELS = tuple(
    (name, _C[f'caster_longitudinal_force_{label}'], _C[f'caster_lateral_force_{label}'],
     _C[f'normal_load_caster_{label}'])
    for name, label in zip(CASTERS, ('left', 'right')))


@dataclass(frozen=True)
class MarkerGeometry:
    """What the arrows need of the robot (lengths in m, torques at the wheel in N m)."""

    caster_trail: float             # d4
    king_pin_height: float          # h_k above the ground
    wheel_base: float               # d3, for the sizes of heads and text
    text_height: float              # height of the text above base_link
    nominal_torque: float
    peak_torque: float

    @classmethod
    def of_robot(cls, robot) -> 'MarkerGeometry':
        from ddmr_twin.ros.robot_description import caster_wheel_radius
        king_pin = 2.0 * caster_wheel_radius(robot)     # as the generated URDF
        height = max(2.0 * robot.body.com_height, 2.0 * robot.drive_wheels.radius)
        return cls(robot.casters.trail, king_pin, robot.casters.wheel_base,
                   height + 0.1 * robot.casters.wheel_base,
                   robot.motor.wheel_nominal_torque, robot.motor.wheel_peak_torque)

    @property
    def shaft_diameter(self) -> float:
        return max(0.01, 0.012 * self.wheel_base)


class Arrow(NamedTuple):
    """One force: from ``start`` to ``end`` [m] in ``frame`` (an index, see FRAMES)."""

    namespace: str
    id: int  # noqa: A003 - the marker id
    frame: int                      # 0, 1: wheel contacts; 2, 3: king pins; 4: base
    start: tuple
    end: tuple
    colour: tuple
    force: float                    # the magnitude it stands for [N]


class Text(NamedTuple):
    """The numbers over the robot, in the base frame."""

    namespace: str
    id: int  # noqa: A003
    position: tuple
    text: str


BASE = 4


def drive_colour(margin: float, torque: float, margin_warn: float, nominal: float,
                 peak: float) -> tuple:
    """Colour of a drive force arrow (see the module docstring); NaN margin: grey."""
    if margin < 0.0:
        return RED
    if abs(torque) >= peak * (1.0 - 1e-6):
        return MAGENTA
    if margin < margin_warn or abs(torque) > nominal:
        return AMBER
    if math.isnan(margin):
        return GREY
    return GREEN


def _finite(value) -> float:
    value = float(value)
    return value if math.isfinite(value) else 0.0


def force_arrows(values, caster_angles, wheel_torques, geometry: MarkerGeometry,
                 newtons_per_metre: float, margin_warn: float) -> tuple:
    """
    Return (arrows, text) of one sample.

    ``values``: the model's channels (array indexed by ``channel_index``); ``caster_angles``:
    theta_5, theta_6 [rad]; ``wheel_torques``: the drive wheels' torques [N m] (measured, or
    applied in sim). Non-finite forces are drawn as zero length.
    """
    scale = 1.0 / newtons_per_metre
    arrows = []
    origin = (0.0, 0.0, 0.0)
    for side, (name, drive_at, lateral_at, normal_at, margin_at) in enumerate(_WHEEL_CHANNELS):
        drive = _finite(values[drive_at])
        lateral = -_finite(values[lateral_at])     # +left
        normal = _finite(values[normal_at])
        margin = float(values[margin_at])
        colour = drive_colour(margin, float(wheel_torques[side]), margin_warn,
                              geometry.nominal_torque, geometry.peak_torque)
        arrows += (Arrow(name, DRIVE, side, origin, (drive * scale, 0.0, 0.0), colour,
                         abs(drive)),
                   Arrow(name, LATERAL, side, origin, (0.0, lateral * scale, 0.0), GREY,
                         abs(lateral)),
                   Arrow(name, NORMAL, side, origin, (0.0, 0.0, normal * scale), BLUE,
                         abs(normal)))
    trail, height = geometry.caster_trail, geometry.king_pin_height
    for side, (name, longitudinal_at, lateral_at, normal_at) in enumerate(_CASTER_CHANNELS):
        theta = _finite(caster_angles[side])
        c, s = math.cos(theta), math.sin(theta)
        x0, y0, z0 = -trail * c, -trail * s, -height
        contact = (x0, y0, z0)
        fx = -_finite(values[longitudinal_at])     # +forward
        fy = -_finite(values[lateral_at])          # +left
        rolling = fx * c + fy * s
        across = -fx * s + fy * c
        normal = _finite(values[normal_at])
        frame = 2 + side
        arrows += (Arrow(name, ROLLING, frame, contact,
                         (x0 + rolling * c * scale, y0 + rolling * s * scale, z0), GREY,
                         abs(rolling)),
                   Arrow(name, LATERAL, frame, contact,
                         (x0 - across * s * scale, y0 + across * c * scale, z0), GREY,
                         abs(across)),
                   Arrow(name, NORMAL, frame, contact, (x0, y0, z0 + normal * scale), BLUE,
                         abs(normal)))
    margins = [float(values[_C['traction_margin_left']]),
               float(values[_C['traction_margin_right']])]
    smallest = min(margins)
    text = (f'drive F1 {_finite(values[_C["drive_force_left"]]):.0f} N  '
            f'F2 {_finite(values[_C["drive_force_right"]]):.0f} N\n'
            f'traction margin min {smallest:.2f}'
            + (' SLIPPING' if smallest < 0.0 else '') + '\n'
            f'chassis shear F17 {_finite(values[_C["chassis_shear_force"]]):.0f} N  '
            f'splay F18 {_finite(values[_C["chassis_splay_force"]]):.0f} N')
    summary = Text(SUMMARY, 0, (0.5 * geometry.wheel_base, 0.0, geometry.text_height), text)
    return arrows, summary


ARROW, TEXT_VIEW_FACING = 0, 9             # visualization_msgs/msg/Marker types
ADD, DELETEALL = 0, 3                       # actions (ADD and MODIFY are the same value)


def marker_lifetime(publish_rate: float) -> float:
    """Lifetime of an arrow [s]: five publish periods, at least 0.5 s (then it vanishes)."""
    return max(0.5, 5.0 / publish_rate)


_I3 = struct.Struct('<3i')
_F4 = struct.Struct('<4f')
_TIME = struct.Struct('<iI')
_U32 = struct.Struct('<I')
_POINTS = struct.Struct('<6d')
_POSITION = struct.Struct('<3d')


def _marker_cdr(out, frame: str, stamp: tuple, namespace: str, ident: int, kind: int,
                action: int, position: tuple, scale: tuple, colour: tuple, life: tuple,
                points=(), text: str = '') -> tuple:
    """
    Write one visualization_msgs/Marker (no colors, texture, uv or mesh) as rmw does.

    Return the offsets (from the start of the result) of its stamp, colour and points.
    """
    at_stamp, at_colour, at_points, _ = _marker_head(out, frame, stamp, namespace, ident,
                                                     kind, action, position, scale, colour,
                                                     life, points)
    _marker_tail(out, text)
    return at_stamp, at_colour, at_points


def _marker_head(out, frame: str, stamp: tuple, namespace: str, ident: int, kind: int,
                 action: int, position: tuple, scale: tuple, colour: tuple, life: tuple,
                 points=()) -> tuple:
    """Write a Marker up to its text (:func:`_marker_cdr`); offsets incl. the position's."""
    out.align(4)
    at_stamp = out.size + 4
    out.raw(_TIME.pack(*stamp))
    out.string(frame)
    out.string(namespace)
    out.align(4)
    out.raw(_I3.pack(ident, kind, action))
    out.align(8)
    at_position = out.size + 4
    out.doubles((*position, 0.0, 0.0, 0.0, 1.0, *scale))
    at_colour = out.size + 4
    out.raw(_F4.pack(*colour))
    out.raw(_TIME.pack(*life))
    out.raw(b'\x01')                                   # frame_locked
    out.align(4)
    out.raw(_U32.pack(len(points)))
    at_points = None
    for point in points:
        out.doubles(point)
        at_points = at_points or out.size + 4 - 24
    out.align(4)
    out.raw(b'\x00\x00\x00\x00')                         # colors: none
    out.string('')                                      # texture_resource
    out.align(4)
    out.raw(_TIME.pack(0, 0))                           # texture: header.stamp
    out.string('')                                      # texture.header.frame_id
    out.string('')                                      # texture.format
    out.align(4)
    out.raw(b'\x00\x00\x00\x00')                         # texture.data: empty
    out.raw(b'\x00\x00\x00\x00')                         # uv_coordinates: none
    return at_stamp, at_colour, at_points, at_position


def _marker_tail(out, text: str) -> None:
    """Write a Marker from its text on (:func:`_marker_cdr`)."""
    out.string(text)
    out.string('')                                      # mesh_resource
    out.string('')                                      # mesh_file.filename
    out.align(4)
    out.raw(b'\x00\x00\x00\x00')                         # mesh_file.data
    out.raw(b'\x00')                                   # mesh_use_embedded_materials


class MarkerArrayEncoder:
    """
    CDR of the ``visualization_msgs/msg/MarkerArray`` of :func:`marker_array_dict`.

    The node publishes these bytes (``Publisher.publish`` takes serialised messages): the
    same bytes go to DDS, the recorder and the Foxglove server, and no message object is
    filled at 50 Hz. The arrows' markers are laid out once (their offsets do not change:
    the text, whose length does, comes last); each sample only writes the stamps, colours
    and points into a copy. A test compares the bytes with mcap_ros2's encoder and rclpy.
    """

    def __init__(self, arrows, frames, lifetime: float, shaft: float) -> None:
        from ddmr_twin.recording.cdr import CdrOut
        self._out = CdrOut
        self.frames = frames
        self.shaft = shaft
        self.life = (int(lifetime), int(round((lifetime % 1.0) * 1e9)))
        self._layout = [(a.namespace, a.id, a.frame) for a in arrows]
        self._templates = {flag: self._template(arrows, flag) for flag in (False, True)}

    def _template(self, arrows, delete_all: bool) -> tuple:
        out = self._out()
        out.raw(_U32.pack(len(arrows) + 1 + int(delete_all)))
        origin = (0.0, 0.0, 0.0)
        stamps = []
        if delete_all:
            stamps.append(_marker_cdr(out, self.frames[BASE], (0, 0), '', 0, ARROW,
                                      DELETEALL, origin, origin, (0.0, 0.0, 0.0, 0.0),
                                      self.life)[0])
        head = (self.shaft, 2.0 * self.shaft, 3.0 * self.shaft)
        offsets = []
        for arrow in arrows:
            offsets.append(_marker_cdr(out, self.frames[arrow.frame], (0, 0), arrow.namespace,
                                       arrow.id, ARROW, ADD, origin, head, arrow.colour,
                                       self.life, (arrow.start, arrow.end)))
        # the text marker up to its text (its position written per sample)
        at_text_stamp, _, _, at_text_position = _marker_head(
            out, self.frames[BASE], (0, 0), SUMMARY, 0, TEXT_VIEW_FACING, ADD, origin,
            (0.0, 0.0, 6.0 * self.shaft), WHITE, self.life)
        stamps.append(at_text_stamp)
        return out.result(), out.size, stamps, offsets, at_text_position

    def encode(self, arrows, text: Text, stamp_ns: int, delete_all: bool = False) -> bytes:
        """Return the CDR of one sample's arrows (in :func:`force_arrows` order) and text."""
        template, size, stamps, offsets, at_text_position = self._templates[delete_all]
        buffer = bytearray(template)
        stamp = divmod(int(stamp_ns), 1_000_000_000)
        pack_time, pack_colour, pack_points = _TIME.pack_into, _F4.pack_into, _POINTS.pack_into
        for at in stamps:
            pack_time(buffer, at, *stamp)
        for (at_stamp, at_colour, at_points), arrow in zip(offsets, arrows):
            pack_time(buffer, at_stamp, *stamp)
            pack_colour(buffer, at_colour, *arrow.colour)
            pack_points(buffer, at_points, *arrow.start, *arrow.end)
        _POSITION.pack_into(buffer, at_text_position, *text.position)
        out = self._out()
        out.parts = [bytes(buffer)]
        out.size = size
        _marker_tail(out, text.text)
        return out.result()


def marker_array_dict(arrows, text: Text, frames, stamp: dict, lifetime: float,
                      shaft: float, delete_all: bool = False) -> dict:
    """
    ``visualization_msgs/msg/MarkerArray`` as a plain dict (``replay --foxglove``).

    ``frames``: the five frame ids (wheel contacts, king pins, base); ``stamp``:
    ``{'sec', 'nanosec'}``; ``delete_all`` puts a DELETEALL marker first (a reset).
    """
    life = {'sec': int(lifetime), 'nanosec': int(round((lifetime % 1.0) * 1e9))}
    markers = []
    if delete_all:
        markers.append(_marker_dict('', 0, DELETEALL, 0, frames[BASE], stamp, life,
                                    (0.0, 0.0, 0.0)))
    for arrow in arrows:
        marker = _marker_dict(arrow.namespace, arrow.id, ADD, ARROW, frames[arrow.frame], stamp,
                              life, (shaft, 2.0 * shaft, 3.0 * shaft), arrow.colour)
        marker['points'] = [dict(zip('xyz', arrow.start)), dict(zip('xyz', arrow.end))]
        markers.append(marker)
    marker = _marker_dict(text.namespace, text.id, ADD, TEXT_VIEW_FACING, frames[BASE], stamp,
                          life, (0.0, 0.0, 6.0 * shaft), WHITE)
    marker['pose']['position'] = dict(zip('xyz', text.position))
    marker['text'] = text.text
    markers.append(marker)
    return {'markers': markers}


def _marker_dict(namespace, ident, action, kind, frame, stamp, life, scale,
                 colour=(0.0, 0.0, 0.0, 0.0)) -> dict:
    return {
        'header': {'stamp': stamp, 'frame_id': frame}, 'ns': namespace, 'id': ident,
        'type': kind, 'action': action,
        'pose': {'position': {'x': 0.0, 'y': 0.0, 'z': 0.0},
                 'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}},
        'scale': dict(zip('xyz', scale)), 'color': dict(zip('rgba', colour)),
        'lifetime': life, 'frame_locked': True, 'points': [], 'colors': [],
        'texture_resource': '',
        'texture': {'header': {'stamp': {'sec': 0, 'nanosec': 0}, 'frame_id': ''},
                    'format': '', 'data': b''},
        'uv_coordinates': [], 'text': '', 'mesh_resource': '',
        'mesh_file': {'filename': '', 'data': b''}, 'mesh_use_embedded_materials': False}


__all__ = ['Arrow', 'BASE', 'drive_colour', 'force_arrows', 'marker_array_dict',
           'MarkerArrayEncoder',
           'marker_lifetime', 'MarkerGeometry', 'Text']
