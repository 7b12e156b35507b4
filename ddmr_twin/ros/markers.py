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
``~/force_markers`` (visualization_msgs/MarkerArray) and ``robot_description`` of the node.

The geometry and colours are :func:`ddmr_twin.ros.force_arrows.force_arrows` (no ROS);
this class encodes each tick's arrows as MarkerArray CDR
(:class:`ddmr_twin.ros.force_arrows.MarkerArrayEncoder`) and hands the bytes to
:meth:`TwinNode.publish` (rclpy publishes serialised messages as they are). Marker ids
are stable (namespace per wheel or caster, id per force), every marker is ``frame_locked``
with a lifetime of a few publish periods (stale arrows vanish when the node stops
publishing), and the first array after activation or an odometry reset starts with a
DELETEALL. ``robot_description`` (std_msgs/String, transient
local, depth 1: late subscribers get it) is the URDF of
:func:`ddmr_twin.ros.robot_description.urdf_from_robot` with the node's joint and frame
names, published once at configure.
"""

from __future__ import annotations

from ddmr_twin.ros import force_arrows as fa
from ddmr_twin.ros.robot_description import DescriptionNames, urdf_from_robot
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

MARKERS_TOPIC = '~/force_markers'
DESCRIPTION_TOPIC = 'robot_description'
# what robot_state_publisher offers on robot_description
DESCRIPTION_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)


def description_names(settings) -> DescriptionNames:
    """Return the URDF names of the node's settings (joint names, frames.*, base_frame_id)."""
    names, frames = settings.names, settings.names.frames
    return DescriptionNames(
        names.wheel_joints, names.caster_swivel_joints, names.caster_wheel_joints,
        (frames.wheel_left_contact, frames.wheel_right_contact),
        (frames.caster_left_king_pin, frames.caster_right_king_pin), settings.base_frame_id)


class ForceMarkers:
    """Publishes ``~/force_markers`` and ``robot_description`` for a configured TwinNode."""

    def __init__(self, node, publisher_options: dict) -> None:
        self.node = node
        settings = node.settings
        self.geometry = fa.MarkerGeometry.of_robot(node.robot)
        frames = node.frames
        self.frame_ids = (*frames.wheel_contacts, *frames.caster_king_pins, frames.base)
        self.urdf = urdf_from_robot(node.robot, description_names(settings))
        node._topic_publishers[MARKERS_TOPIC] = node.create_publisher(
            MarkerArray, MARKERS_TOPIC, 10, **publisher_options)
        node._topic_publishers[DESCRIPTION_TOPIC] = node.create_publisher(
            String, DESCRIPTION_TOPIC, DESCRIPTION_QOS, **publisher_options)
        node.publish(DESCRIPTION_TOPIC, String(data=self.urdf))
        lifetime = fa.marker_lifetime(settings.publish_rate)
        arrows, _ = fa.force_arrows([0.0] * 64, (0.0, 0.0), (0.0, 0.0), self.geometry, 1.0,
                                    0.0)
        self._encoder = fa.MarkerArrayEncoder(arrows, self.frame_ids, lifetime,
                                              self.geometry.shaft_diameter)
        self._pending_delete = True

    def reset(self) -> None:
        """Start the next array with a DELETEALL (activation, odometry reset)."""
        self._pending_delete = True

    def publish(self, stamp, values, caster_angles, wheel_torques) -> None:
        """Publish the arrows of one model sample (the publishing thread), as CDR bytes."""
        settings = self.node.settings
        visual = settings.visual
        if not visual.markers_enabled:
            return
        arrows, text = fa.force_arrows(values, caster_angles, wheel_torques, self.geometry,
                                       visual.newtons_per_metre,
                                       settings.thresholds.traction_margin_warn)
        delete_all, self._pending_delete = self._pending_delete, False
        self.node.publish(MARKERS_TOPIC, self._encoder.encode(
            arrows, text, stamp.sec * 1_000_000_000 + stamp.nanosec, delete_all))

    def clear(self, stamp) -> None:
        """Publish a DELETEALL alone (deactivation: the arrows go at once)."""
        if MARKERS_TOPIC not in self.node._topic_publishers:
            return
        marker = Marker(action=Marker.DELETEALL)
        marker.header.stamp = stamp
        marker.header.frame_id = self.frame_ids[fa.BASE]
        self.node.publish(MARKERS_TOPIC, MarkerArray(markers=[marker]))
        self._pending_delete = True
