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
The ``cmd_vel`` publisher check: one WARN when a publisher cannot reach the node.

A ``geometry_msgs/msg/Twist`` publisher (teleop_twist_keyboard's default) on a
``TwistStamped`` ``cmd_vel`` (or the reverse) is not matched by DDS: its commands never
arrive, and nothing says why. :class:`TwistTypeWatch` looks at the publishers of the topic
in the ROS graph (``Node.get_publishers_info_by_topic``) and returns one warning per
foreign type, naming both types, the publishing nodes and the parameter that changes ours.
Discovery may show a publisher before its node's name (``_NODE_NAME_UNKNOWN_``): the warning
then waits up to ``NAME_WAIT`` checks for the name.

The same check warns once per node about a best-effort publisher: the node's subscription
is reliable, so DDS does not match them (the warning rclpy's default QoS event handler would
give; the node's cmd_vel subscription has none, see
:mod:`ddmr_twin.ros.subscription_thread`).
"""

from __future__ import annotations

from typing import Iterable

TWIST = 'geometry_msgs/msg/Twist'
TWIST_STAMPED = 'geometry_msgs/msg/TwistStamped'
UNKNOWN = '_NODE_NAME_UNKNOWN_'
NAME_WAIT = 3


def _node_name(info) -> str:
    """Return the publishing node's full name (namespace/name) of a graph entry."""
    namespace = getattr(info, 'node_namespace', '') or ''
    return f"{namespace.rstrip('/')}/{info.node_name}"


class TwistTypeWatch:
    """Remembers which foreign types on ``cmd_vel`` were reported (each once)."""

    def __init__(self, topic: str, use_stamped_vel: bool) -> None:
        self.topic = topic
        self.use_stamped_vel = use_stamped_vel
        self.expected = TWIST_STAMPED if use_stamped_vel else TWIST
        self.reported: set = set()
        self._waited: dict = {}     # type -> checks that saw only unnamed publishers
        self.reported_best_effort: set = set()     # node names

    def check(self, publishers: Iterable) -> list:
        """Return the new warnings for ``publishers`` (objects with topic_type, node_name)."""
        foreign: dict = {}
        for info in publishers:
            if info.topic_type != self.expected and info.topic_type not in self.reported:
                name = _node_name(info) if info.node_name != UNKNOWN else ''
                foreign.setdefault(info.topic_type, []).append(name)
        warnings = []
        for info in publishers:
            reliability = getattr(getattr(info, 'qos_profile', None), 'reliability', None)
            if getattr(reliability, 'name', str(reliability)).upper() != 'BEST_EFFORT' or \
                    info.node_name == UNKNOWN or info.topic_type != self.expected:
                continue
            name = _node_name(info)
            if name not in self.reported_best_effort:
                self.reported_best_effort.add(name)
                warnings.append(
                    f'{self.topic}: {name} publishes with best-effort reliability, but this '
                    'node subscribes reliable: DDS does not match them, those commands are '
                    'not received; publish reliable (the ROS 2 default)')
        for kind in sorted(foreign):
            names = [name for name in foreign[kind] if name]
            if not names:
                self._waited[kind] = self._waited.get(kind, 0) + 1
                if self._waited[kind] <= NAME_WAIT:
                    continue            # the node's name may still be on its way
                names = ['a publisher (node name unknown)']
            foreign[kind] = names
            self.reported.add(kind)
            other = not self.use_stamped_vel
            hint = (f'set use_stamped_vel: {str(other).lower()} to take {kind}'
                    if kind in (TWIST, TWIST_STAMPED) else f'publish {self.expected}')
            warnings.append(
                f'{self.topic}: {", ".join(sorted(foreign[kind]))} publishes {kind}, but this '
                f'node subscribes {self.expected} (use_stamped_vel: '
                f'{str(self.use_stamped_vel).lower()}): those commands are not received; '
                f'{hint}')
        return warnings
