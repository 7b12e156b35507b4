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
MCAP bags in rosbag2's layout, written and read without rclpy: the writer and the readers.

Writing: ``bag`` (:class:`BagWriter`: MCAP files, rotation, crash-safe flushing),
``rosbag2_metadata`` (``metadata.yaml`` and QoS profiles), ``queue`` (:class:`QueuedWriter`,
a writer thread), ``definitions`` (message schemas), ``cdr`` and ``can_frame`` (encoders).
Reading: ``bag_messages`` (any bag, MCAP, rosbag2 sqlite3 or ROS 1, as one message stream),
``drive_log`` (a bag's drive wheels as arrays, for ``replay`` and ``calibrate``),
``can_currents`` (motor currents from recorded CAN frames), ``reading`` (``log info``,
``log recover``); ``cli`` is the ``log`` command.

Knows MCAP and rosbag2 but not the node: the node's recorder (``ddmr_twin.ros.recorder``)
hands :class:`BagWriter` ``(topic, type, message, stamp)``; offline tools (``replay``,
``calibrate``) use it without rclpy by passing plain dict trees.
"""

from ddmr_twin.recording.bag import BagWriter
from ddmr_twin.recording.can_frame import encode_can_frame, frame_to_cdr
from ddmr_twin.recording.definitions import CAN_FRAME, message_definition, \
    type_description_hash
from ddmr_twin.recording.queue import QueuedWriter
from ddmr_twin.recording.rosbag2_metadata import qos_profile

__all__ = ['BagWriter', 'CAN_FRAME', 'encode_can_frame', 'frame_to_cdr', 'message_definition',
           'QueuedWriter', 'qos_profile', 'type_description_hash']
