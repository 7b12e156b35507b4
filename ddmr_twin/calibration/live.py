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
``replay BAG --foxglove``: the recomputed estimates streamed to the Foxglove app.

The messages are those :func:`ddmr_twin.calibration.replay.replay_messages` writes to a bag
(odometry, joint_states, the force topics with the measured and the model drive forces and
their residual), plus ``~/force_markers`` (:func:`ddmr_twin.ros.force_arrows.force_arrows`
on the recomputed sample), ``robot_description``, ``/tf_static`` and ``/tf``, served by
:class:`ddmr_twin.ros.foxglove_server.FoxgloveStream`. They go out at the bag's pace
(``rate`` times real time) stamped and logged with the bag's time, which is also the
server time: Foxglove's timeline follows the bag. Streaming starts when the first client
subscribes, so nothing is missed while the user connects. No rclpy: the CDR comes from
the recorder's encoders and mcap_ros2.
"""

from __future__ import annotations

import math
import time

from ddmr_twin.ros import force_arrows as fa

MARKERS = '~/force_markers'
DESCRIPTION = 'robot_description'
TF_MESSAGE = 'tf2_msgs/msg/TFMessage'


class _Encoders:
    """CDR of plain-dict messages (mcap_ros2), one encoder per type."""

    def __init__(self) -> None:
        self._encoders: dict = {}

    def __call__(self, type_name: str, message: dict) -> bytes:
        encoder = self._encoders.get(type_name)
        if encoder is None:
            from mcap_ros2._dynamic import serialize_dynamic
            from ddmr_twin.recording.definitions import message_definition
            encoder = serialize_dynamic(type_name, message_definition(type_name))[type_name]
            self._encoders[type_name] = encoder
        return encoder(message)


def _rows(messages):
    """Group ``replay_messages`` output by row (one stamp): [(stamp, [(topic, type, msg)])]."""
    row, current = [], None
    for topic, type_name, message, stamp in messages:
        if current is not None and stamp != current:
            yield current, row
            row = []
        current = stamp
        row.append((topic, type_name, message))
    if row:
        yield current, row


def stream_replay(result, namespace: str = '', address: str = '127.0.0.1', port: int = 8765,
                  rate: float = 1.0, newtons_per_metre: float = 500.0, margin_warn: float = 0.2,
                  on_ready=print, wait_for_client: bool = True, stop=None,
                  linger: float = 1.0) -> int:
    """
    Serve ``result`` (a :class:`ReplayResult`) to Foxglove; return the rows streamed.

    ``on_ready(text)`` gets the line with the URL once the server listens; ``stop()``, when
    given, ends the stream early when it returns True. After the last row the server stays
    up ``linger`` seconds, for the clients' queues to drain, then closes.
    """
    from ddmr_twin.calibration.replay import replay_messages, resolve_topic
    from ddmr_twin.ros.foxglove_server import FoxgloveStream, TransformTree
    from ddmr_twin.ros.robot_description import urdf_from_robot

    robot = result.robot
    encode = _Encoders()
    stream = FoxgloveStream(address, port, 'ddmr_twin replay')
    try:
        rows = list(_rows(replay_messages(result, namespace)))
        channels = {}
        for topic, type_name, _ in rows[0][1] if rows else ():
            channels[topic] = stream.add_channel(topic, type_name)
        markers_topic = resolve_topic(MARKERS, namespace)
        markers = stream.add_channel(markers_topic, 'visualization_msgs/msg/MarkerArray')
        tf_channel = stream.add_channel('/tf', TF_MESSAGE)
        urdf = urdf_from_robot(robot)
        tree = TransformTree(urdf)
        first = rows[0][0] if rows else time.time_ns()
        stream.latch(stream.add_channel('/tf_static', TF_MESSAGE), tree.static_message(first),
                     first)
        stream.latch(stream.add_channel(resolve_topic(DESCRIPTION, namespace),
                                        'std_msgs/msg/String'),
                     encode('std_msgs/msg/String', {'data': urdf}), first)
        on_ready(f'Foxglove: open the Foxglove app, Open connection, Foxglove WebSocket, '
                 f'{stream.url.replace("ws://127.0.0.1:", "ws://localhost:")}'
                 + ('; streaming starts when it subscribes' if wait_for_client else ''))
        while wait_for_client and stream.subscribed_clients == 0:
            if stop is not None and stop():
                return 0
            time.sleep(0.05)
        if wait_for_client:
            time.sleep(0.5)             # the app subscribes its panels' topics in a burst
        geometry = fa.MarkerGeometry.of_robot(robot)
        frames = ('wheel_left_contact', 'wheel_right_contact', 'caster_left_king_pin',
                  'caster_right_king_pin', 'base_link')
        lifetime = fa.marker_lifetime(1.0 / max(1e-3, _period(rows)))
        start_wall = time.monotonic()
        streamed = 0
        for index, (stamp, row) in enumerate(rows):
            if stop is not None and stop():
                break
            delay = start_wall + (stamp - first) * 1e-9 / rate - time.monotonic()
            if delay > 0.0:
                time.sleep(delay)
            stream.broadcast_time(stamp)
            sec, nanosec = divmod(stamp, 1_000_000_000)
            for topic, type_name, message in row:
                channel = channels.get(topic)
                if channel is None:
                    continue
                if type_name == 'nav_msgs/msg/Odometry':
                    pose = message['pose']['pose']
                    q = pose['orientation']
                    tf_channel.log(tree.odometry_message(
                        stamp, 'odom', 'base_link', pose['position']['x'],
                        pose['position']['y'], 2.0 * math.atan2(q['z'], q['w'])),
                        log_time=stamp)
                elif type_name == 'sensor_msgs/msg/JointState':
                    tf_channel.log(tree.joint_message(stamp, message['name'],
                                                      message['position']), log_time=stamp)
                if channel.has_sinks():
                    channel.log(encode(type_name, message), log_time=stamp)
            arrows, text = fa.force_arrows(result.channels[index], result.caster_angles[index],
                                           result.log.effort[index], geometry,
                                           newtons_per_metre, margin_warn)
            if markers.has_sinks():
                markers.log(encode('visualization_msgs/msg/MarkerArray', fa.marker_array_dict(
                    arrows, text, frames, {'sec': sec, 'nanosec': nanosec}, lifetime,
                    geometry.shaft_diameter, delete_all=index == 0)), log_time=stamp)
            streamed += 1
        time.sleep(linger)
        return streamed
    finally:
        stream.stop()


def _period(rows) -> float:
    """Mean interval of the rows [s] (0.02 when there are fewer than two)."""
    if len(rows) < 2:
        return 0.02
    return (rows[-1][0] - rows[0][0]) * 1e-9 / (len(rows) - 1)


__all__ = ['stream_replay']
