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
``can_msgs/msg/Frame`` in CDR, encoded directly (raw CAN is logged at thousands of frames/s).

The layout is fixed (XCDR1 little endian, the ``cdr`` of rosbag2): a 4-byte encapsulation
header, ``header.stamp`` (int32 sec, uint32 nanosec), ``header.frame_id`` (uint32 length
including the NUL, the bytes, NUL), padding to 4, uint32 ``id``, the bools ``is_rtr``,
``is_extended``, ``is_error``, uint8 ``dlc`` and the 8 bytes of ``data``. A test checks it
against the generic encoder of mcap_ros2 built from the schema.
"""

from __future__ import annotations

import struct

_ENCAPSULATION = b'\x00\x01\x00\x00'
_STAMP = struct.Struct('<iI')
_TAIL = struct.Struct('<I???B8s')


def encode_can_frame(stamp_ns: int, frame_id: str, arbitration_id: int, is_remote: bool,
                     is_extended: bool, is_error: bool, dlc: int, data: bytes) -> bytes:
    """Return the CDR of one ``can_msgs/msg/Frame`` (``data`` padded/cut to 8 bytes)."""
    name = frame_id.encode('utf-8') + b'\x00'
    head = _ENCAPSULATION + _STAMP.pack(stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000) \
        + struct.pack('<I', len(name)) + name
    padding = (-(len(head) - 4)) % 4
    return head + b'\x00' * padding + _TAIL.pack(
        arbitration_id & 0xFFFFFFFF, bool(is_remote), bool(is_extended), bool(is_error),
        dlc & 0xFF, bytes(data[:8]))


_LAYOUTS: dict = {}


def _layout(frame_id: str) -> tuple:
    """Return (struct, name bytes) of the whole message for one frame_id (cached)."""
    layout = _LAYOUTS.get(frame_id)
    if layout is None:
        name = frame_id.encode('utf-8') + b'\x00'
        padding = (-(12 + len(name))) % 4
        layout = (struct.Struct(f'<4siII{len(name)}s{padding}xI???B8s'), name)
        _LAYOUTS[frame_id] = layout
    return layout


def frame_to_cdr(frame, frame_id: str = 'can') -> bytes:
    """Encode a python-can ``can.Message`` (bus timestamp in seconds) as a Frame."""
    stamp_ns = int(round(frame.timestamp * 1e9)) if frame.timestamp else 0
    layout, name = _LAYOUTS.get(frame_id) or _layout(frame_id)
    return layout.pack(_ENCAPSULATION, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000,
                       len(name), name, frame.arbitration_id & 0xFFFFFFFF,
                       frame.is_remote_frame, frame.is_extended_id, frame.is_error_frame,
                       frame.dlc & 0xFF, bytes(frame.data[:8]))
