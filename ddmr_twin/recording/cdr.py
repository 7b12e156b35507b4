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
CDR of the node's own message types, packed with ``struct`` (the recorder's hot path).

rclpy's ``serialize_message`` converts a message to its C struct first and costs 15-30 us
for a ``Vector3Stamped`` or an ``Odometry``: at 50 Hz over every topic that was most of what
recording cost the publishing thread. These encoders write the same bytes (XCDR1 little
endian with the encapsulation header, as rmw_fastrtps writes; a test compares them with
``serialize_message`` byte for byte) from the message's attributes. :func:`serializer`
returns the encoder of a message class, or ``None`` for any other type (the recorder then
uses rclpy). :func:`decode_joint_state` is the reading side for the bag readers'
``sensor_msgs/msg/JointState`` (:mod:`ddmr_twin.recording.drive_log`).
"""

from __future__ import annotations

import struct
import sys
from typing import Callable

import numpy as np

_HEAD = b'\x00\x01\x00\x00'
_U32 = struct.Struct('<I')
_TIME = struct.Struct('<iI')


class _Out:
    """A CDR byte builder; offsets count from after the encapsulation header."""

    __slots__ = ('parts', 'size')

    def __init__(self) -> None:
        self.parts = [_HEAD]
        self.size = 0

    def align(self, boundary: int) -> None:
        padding = (-self.size) % boundary
        if padding:
            self.parts.append(b'\x00' * padding)
            self.size += padding

    def raw(self, data: bytes) -> None:
        self.parts.append(data)
        self.size += len(data)

    def string(self, text: str) -> None:
        self.align(4)
        data = text.encode('utf-8')
        self.raw(_U32.pack(len(data) + 1) + data + b'\x00')

    def doubles(self, values) -> None:
        self.align(8)
        if getattr(values, 'typecode', '') == 'd' or getattr(values, 'dtype', None) == '<f8':
            data = values.tobytes()         # array.array / numpy float64 of rclpy
        else:
            data = struct.pack(f'<{len(values)}d', *values)
        self.raw(data)

    def double_sequence(self, values) -> None:
        self.align(4)
        self.raw(_U32.pack(len(values)))
        self.doubles(values)        # aligned to 8 even when empty, as Fast CDR does

    def header(self, header) -> None:
        stamp = header.stamp
        self.raw(_TIME.pack(stamp.sec, stamp.nanosec))
        self.string(header.frame_id)

    def result(self) -> bytes:
        return b''.join(self.parts)


CdrOut = _Out      # for the encoders of other modules (ddmr_twin.ros.force_arrows)


def _serialized(message) -> bytes:
    """Return the CDR of a message the node may publish serialised (``~/force_markers``)."""
    if isinstance(message, (bytes, bytearray, memoryview)):
        return bytes(message)
    from rclpy.serialization import serialize_message
    return serialize_message(message)


class _FixedLayouts:
    """
    One ``struct.Struct`` per message layout whose strings are fixed (the frame ids).

    A stamped message of the node has the same frame id every time, so its whole CDR
    (encapsulation header, stamp, frame id, padding, doubles) is one ``pack`` of a Struct
    laid out once per frame id: about a quarter of building it piece by piece.
    """

    LIMIT = 256                 # layouts kept (frame ids of one node: a handful)

    def __init__(self) -> None:
        self._layouts: dict = {}

    def get(self, key, build):
        layout = self._layouts.get(key)
        if layout is None:
            if len(self._layouts) >= self.LIMIT:
                self._layouts.clear()
            layout = self._layouts[key] = build()
        return layout


_LAYOUTS = _FixedLayouts()


def _string_field(text: str, offset: int) -> tuple:
    """(format, values, offset after) of a CDR string at ``offset`` (aligned to 4)."""
    data = text.encode('utf-8') + b'\x00'
    padding = (-offset) % 4
    return f'{padding}xI{len(data)}s', (len(data), data), offset + padding + 4 + len(data)


def _header_layout(frame_id: str, doubles: int):
    """Return the Struct and string values of header (stamp, frame id) + ``doubles`` float64."""
    text_format, text_values, end = _string_field(frame_id, 8)
    return (struct.Struct(f'<4siI{text_format}{(-end) % 8}x{doubles}d'), text_values)


def _stamped(message, doubles: int) -> tuple:
    header = message.header
    frame_id = header.frame_id
    layout, text = _LAYOUTS.get((doubles, frame_id), lambda: _header_layout(frame_id, doubles))
    stamp = header.stamp
    return layout, (_HEAD, stamp.sec, stamp.nanosec, *text)


def _vector3_stamped(message) -> bytes:
    layout, head = _stamped(message, 3)
    v = message.vector
    return layout.pack(*head, v.x, v.y, v.z)


def _wrench_stamped(message) -> bytes:
    layout, head = _stamped(message, 6)
    wrench = message.wrench
    f, t = wrench.force, wrench.torque
    return layout.pack(*head, f.x, f.y, f.z, t.x, t.y, t.z)


def _twist_stamped(message) -> bytes:
    layout, head = _stamped(message, 6)
    twist = message.twist
    v, w = twist.linear, twist.angular
    return layout.pack(*head, v.x, v.y, v.z, w.x, w.y, w.z)


_SIX = struct.Struct('<6d')


def _odometry_layout(frame_id: str, child: str):
    frame_format, frame_values, end = _string_field(frame_id, 8)
    child_format, child_values, end = _string_field(child, end)
    return (struct.Struct(f'<4siI{frame_format}{child_format}{(-end) % 8}x7d'),
            frame_values + child_values)


def _odometry(message) -> bytes:
    header = message.header
    frame_id, child = header.frame_id, message.child_frame_id
    layout, text = _LAYOUTS.get(('odometry', frame_id, child),
                                lambda: _odometry_layout(frame_id, child))
    stamp = header.stamp
    pose, twist = message.pose, message.twist
    p, q = pose.pose.position, pose.pose.orientation
    linear, angular = twist.twist.linear, twist.twist.angular
    return b''.join((
        layout.pack(_HEAD, stamp.sec, stamp.nanosec, *text, p.x, p.y, p.z, q.x, q.y, q.z, q.w),
        pose.covariance.astype('<f8', copy=False).tobytes(),
        _SIX.pack(linear.x, linear.y, linear.z, angular.x, angular.y, angular.z),
        twist.covariance.astype('<f8', copy=False).tobytes()))


def _joint_state(message) -> bytes:
    out = _Out()
    out.header(message.header)
    names = message.name
    out.align(4)
    out.raw(_U32.pack(len(names)))
    for name in names:
        out.string(name)
    for values in (message.position, message.velocity, message.effort):
        out.double_sequence(values)
    return out.result()


def _string(message) -> bytes:
    out = _Out()
    out.string(message.data)
    return out.result()


def tf_message(transforms) -> bytes:
    """
    CDR of a ``tf2_msgs/msg/TFMessage`` from plain tuples (no tf2_msgs needed).

    Each transform: (sec, nanosec, frame_id, child_frame_id, (x, y, z), (qx, qy, qz, qw)).
    """
    out = _Out()
    out.raw(_U32.pack(len(transforms)))
    for sec, nanosec, frame_id, child, translation, rotation in transforms:
        out.align(4)
        out.raw(_TIME.pack(sec, nanosec))
        out.string(frame_id)
        out.string(child)
        out.doubles((*translation, *rotation))
    return out.result()


class TfEncoder:
    """
    ``tf2_msgs/msg/TFMessage`` CDR for a fixed list of (frame_id, child_frame_id).

    Laid out once (the offsets of each transform's stamp and pose do not change); each
    message only writes the stamp and the poses into a copy (:func:`tf_message` for any).
    """

    _POSE = struct.Struct('<7d')

    def __init__(self, frames) -> None:
        out = _Out()
        out.raw(_U32.pack(len(frames)))
        self._offsets = []
        for frame_id, child in frames:
            out.align(4)
            at_stamp = out.size + 4
            out.raw(_TIME.pack(0, 0))
            out.string(frame_id)
            out.string(child)
            out.align(8)
            self._offsets.append((at_stamp, out.size + 4))
            out.doubles((0.0,) * 7)
        self._template = out.result()

    def encode(self, stamp_ns: int, poses) -> bytes:
        """``poses``: per transform (x, y, z, qx, qy, qz, qw), in the order of the frames."""
        buffer = bytearray(self._template)
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        pack_time, pack_pose = _TIME.pack_into, self._POSE.pack_into
        for (at_stamp, at_pose), pose in zip(self._offsets, poses):
            pack_time(buffer, at_stamp, sec, nanosec)
            pack_pose(buffer, at_pose, *pose)
        return bytes(buffer)


_ENCODERS = {
    'geometry_msgs/msg/Vector3Stamped': _vector3_stamped,
    'geometry_msgs/msg/WrenchStamped': _wrench_stamped,
    'geometry_msgs/msg/TwistStamped': _twist_stamped,
    'nav_msgs/msg/Odometry': _odometry,
    'sensor_msgs/msg/JointState': _joint_state,
    'std_msgs/msg/String': _string,
    'visualization_msgs/msg/MarkerArray': _serialized,
}


def message_type_name(message_class) -> str:
    """'pkg/msg/Type' of a generated (rclpy) message class."""
    return f'{message_class.__module__.split(".")[0]}/msg/{message_class.__name__}'


def serializer(type_name: str) -> Callable | None:
    """Return the struct encoder of ``type_name`` ('pkg/msg/Type'), or None."""
    if sys.byteorder != 'little':     # tobytes() of the arrays is native order
        return None
    return _ENCODERS.get(type_name)


# --- decoding ---------------------------------------------------------------------------

class _Stamp:
    __slots__ = ('sec', 'nanosec')


class _Header:
    __slots__ = ('stamp', 'frame_id')


class _JointState:
    """A decoded sensor_msgs/msg/JointState (the fields the calibration reads)."""

    __slots__ = ('header', 'name', 'position', 'velocity', 'effort')


def decode_joint_state(data: bytes):
    """
    Decode a CDR (little-endian XCDR1) sensor_msgs/msg/JointState directly; None otherwise.

    The generic mcap_ros2 decoder walks the schema field by field in Python; this reads the
    fixed layout (header, name[], position[], velocity[], effort[]) with struct and numpy,
    about ten times faster. The tests compare both.
    """
    if len(data) < 12 or data[0] != 0 or data[1] != 1:
        return None
    buf = memoryview(data)[4:]
    sec, nanosec = _TIME.unpack_from(buf, 0)
    length = _U32.unpack_from(buf, 8)[0]
    frame_id = bytes(buf[12:12 + max(length - 1, 0)]).decode('utf-8', 'replace')
    pos = 12 + length
    pos = (pos + 3) & ~3
    count = _U32.unpack_from(buf, pos)[0]
    pos += 4
    names = []
    for _ in range(count):
        pos = (pos + 3) & ~3
        length = _U32.unpack_from(buf, pos)[0]
        text = bytes(buf[pos + 4:pos + 4 + max(length - 1, 0)])
        names.append(text.decode('utf-8', 'replace'))
        pos += 4 + length
    arrays = []
    for _ in range(3):
        pos = (pos + 3) & ~3
        count = _U32.unpack_from(buf, pos)[0]
        pos += 4
        if count:
            pos = (pos + 7) & ~7
            arrays.append(np.frombuffer(buf, '<f8', count, pos))
            pos += 8 * count
        else:
            arrays.append(np.empty(0))
    if pos > len(buf):
        return None
    message = _JointState()
    message.header = _Header()
    message.header.stamp = _Stamp()
    message.header.stamp.sec, message.header.stamp.nanosec = sec, nanosec
    message.header.frame_id = frame_id
    message.name = names
    message.position, message.velocity, message.effort = arrays
    return message
