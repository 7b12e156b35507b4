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
The replay's output as the node publishes it: messages for a bag, or a Foxglove stream.

:func:`replay_messages` turns a :class:`~ddmr_twin.calibration.replay.ReplayResult` into
the node's messages (plain dicts, the types and fields of
``ddmr_twin.ros.interface.TOPICS``) for a bag writer (``replay --out``).

:func:`stream_replay` (``replay BAG --foxglove``) streams them to the Foxglove app: the
messages of :func:`replay_messages` (odometry, joint_states, the force topics with the
measured and the model drive forces and their residual), plus ``~/force_markers``
(:func:`ddmr_twin.ros.force_arrows.force_arrows` on the recomputed sample),
``robot_description``, ``/tf_static`` and ``/tf``, served by
:class:`ddmr_twin.ros.foxglove_server.FoxgloveStream`. They go out at the bag's pace
(``rate`` times real time) stamped and logged with the bag's time, which is also the
server time: Foxglove's timeline follows the bag. Streaming starts when the first client
subscribes, so nothing is missed while the user connects. No rclpy: the CDR comes from
the recorder's encoders and mcap_ros2.
"""

from __future__ import annotations

import math
import time

from ddmr_twin.calibration.replay import ReplayResult, resolve_topic
from ddmr_twin.ros import force_arrows as fa

MARKERS = '~/force_markers'
DESCRIPTION = 'robot_description'
TF_MESSAGE = 'tf2_msgs/msg/TFMessage'


def _stamp(ns: int) -> dict:
    return {'sec': int(ns // 1_000_000_000), 'nanosec': int(ns % 1_000_000_000)}


def _set(message: dict, path: str, value) -> None:
    *parents, leaf = path.split('.')
    node = message
    for parent in parents:
        node = node.setdefault(parent, {})
    node[leaf] = value


def replay_messages(result: ReplayResult, namespace: str = '', node: str = 'ddmr_twin',
                    base_frame: str = 'base_link', odom_frame: str = 'odom'):
    """
    Yield (topic, type name, dict message, stamp ns) for every row, like the node publishes.

    Topics are those of ``ddmr_twin.ros.interface.TOPICS`` the node publishes in hardware
    mode (no ground truth, /diagnostics, /tf, markers or robot description), resolved under
    ``namespace``.
    """
    from ddmr_twin.ros.interface import TOPICS

    topics = [t for t in TOPICS if t.direction == 'pub' and not t.sim_only
              and t.name not in ('/diagnostics', '/tf', '~/force_markers', 'robot_description')]
    from ddmr_twin.model.channels import channel_index
    setters = {t.name: [(f.path, channel_index(f.channel), f.sign) for f in t.fields
                        if f.channel] for t in topics}
    log = result.log
    for i in range(result.time.size):
        stamp_ns = log.start_ns + int(round(result.time[i] * 1e9))
        stamp = _stamp(stamp_ns)
        values = result.channels[i]
        x, y, yaw, linear, angular = (float(v) for v in result.pose[i])
        for topic in topics:
            message: dict = {'header': {'stamp': stamp, 'frame_id': base_frame}}
            for path, index, sign in setters[topic.name]:
                _set(message, path, sign * float(values[index]))
            name = topic.name
            if topic.type == 'nav_msgs/msg/Odometry':
                message['header']['frame_id'] = odom_frame
                message['child_frame_id'] = base_frame
                message['pose'] = {'pose': {
                    'position': {'x': x, 'y': y, 'z': 0.0},
                    'orientation': {'x': 0.0, 'y': 0.0, 'z': math.sin(0.5 * yaw),
                                    'w': math.cos(0.5 * yaw)}},
                    'covariance': [0.0] * 36}
                message['twist'] = {'twist': {'linear': {'x': linear, 'y': 0.0, 'z': 0.0},
                                              'angular': {'x': 0.0, 'y': 0.0, 'z': angular}},
                                    'covariance': [0.0] * 36}
            elif topic.type == 'sensor_msgs/msg/JointState':
                message['name'] = ['wheel_left_joint', 'wheel_right_joint',
                                   'caster_left_swivel_joint', 'caster_right_swivel_joint']
                message['position'] = [float(log.position[i, 0]), float(log.position[i, 1]),
                                       *(float(c) for c in result.caster_angles[i])]
                message['velocity'] = [float(log.velocity[i, 0]), float(log.velocity[i, 1]),
                                       math.nan, math.nan]
                message['effort'] = [float(log.effort[i, 0]), float(log.effort[i, 1]),
                                     math.nan, math.nan]
            elif name == '~/traction_margin':
                message['vector']['z'] = min(message['vector']['x'], message['vector']['y'])
            elif name == '~/drive_force_measured':
                message['vector'] = {'x': float(result.measured_force[i, 0]),
                                     'y': float(result.measured_force[i, 1]), 'z': 0.0}
            elif name == '~/drive_force_residual':
                message['vector'] = {'x': float(result.residual[i, 0]),
                                     'y': float(result.residual[i, 1]), 'z': 0.0}
            elif name == '~/power':
                message['vector']['y'] = float(result.electrical_power[i])
                message['vector']['z'] = float(result.mechanical_power[i])
            elif name == '~/energy':
                message['vector'] = {'x': float(result.energy[i, 0]),
                                     'y': float(result.energy[i, 1]), 'z': 0.0}
            for key in ('vector', 'wrench'):
                if key in message and key == 'vector':
                    message['vector'] = {a: message['vector'].get(a, 0.0) for a in 'xyz'}
            if 'wrench' in message:
                for part in ('force', 'torque'):
                    message['wrench'][part] = {a: message['wrench'].get(part, {}).get(a, 0.0)
                                               for a in 'xyz'}
            yield resolve_topic(name, namespace, node), topic.type, message, stamp_ns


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


__all__ = ['replay_messages', 'stream_replay']
