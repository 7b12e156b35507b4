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
The built-in Foxglove WebSocket server (foxglove-sdk): live topics without a ROS install.

:class:`FoxgloveStream` (no rclpy) is one server on its own foxglove-sdk context: channels
with ``cdr`` encoding and the ``ros2msg`` schema that rosbag2 would record
(:func:`ddmr_twin.recording.definitions.message_definition`), latched messages sent again to
each new subscriber (``robot_description``, ``/tf_static``), the server time
(``Capability.Time``: Foxglove's timeline follows the node's clock, sim time included).
Clients cannot publish, call services or set parameters: no other capability is offered.

:class:`TransformTree` is robot_state_publisher's work for the socket: ``/tf_static`` from
the URDF's fixed joints, ``/tf`` from ``joint_states`` (wheels, caster swivels and wheels)
and odometry (odom -> base_link, whatever ``enable_odom_tf`` says: a Foxglove client has no
other source of TF), encoded as ``tf2_msgs/msg/TFMessage`` without tf2_msgs: one message per
publishing tick, odom -> base_link first. The server time goes out at 10 Hz of the node's
clock (every call into the SDK costs the publishing thread a GIL hand-over).

:class:`FoxgloveBridge` serves a TwinNode from activation to deactivation: a publish tap
(:meth:`TwinNode.add_publish_tap`) serialises each message the node publishes (the
recorder's struct encoders, rclpy for other types) only when a client subscribes to it, and
hands the bytes to the SDK, whose per-client queues (``message_backlog_size``) drop the
oldest message for a slow client: the node's threads never wait for a socket.
"""

from __future__ import annotations

import ipaddress
import logging
import math
import time

from ddmr_twin.control.diagnostics import DiagnosticLevel, StatusReport
from ddmr_twin.recording.cdr import message_type_name, serializer, tf_message, TfEncoder
from ddmr_twin.recording.definitions import message_definition, TF_MESSAGE
from ddmr_twin.ros.robot_description import joint_transform, urdf_joints

BACKLOG = 1024              # messages queued per client before the oldest is dropped
TIME_PERIOD_NS = 100_000_000    # the server time (Foxglove's timeline) at 10 Hz


def is_loopback(address: str) -> bool:
    """Return True for 127.0.0.0/8, ::1 and localhost: nobody else can connect."""
    if address == 'localhost':
        return True
    try:
        return ipaddress.ip_address(address).is_loopback
    except ValueError:
        return False


class _RateLimit(logging.Filter):
    """Let one record of each kind through per ``period`` (a vanished client logs per send)."""

    def __init__(self, period: float) -> None:
        super().__init__()
        self.period = period
        self._last: dict = {}

    def filter(self, record) -> bool:  # noqa: A003 - logging's name
        key = (record.name, record.levelno, str(record.msg)[:24])
        now = time.monotonic()
        if now - self._last.get(key, -self.period) < self.period:
            return False
        self._last[key] = now
        return True


def _sdk_logging() -> None:
    """
    Route foxglove-sdk's log records (Rust, through Python logging) to stderr, rate-limited.

    Only WARNING and above reach Python (the SDK skips the levels its logger does not
    enable, without taking the GIL); a client that vanishes makes the SDK log an error for
    every message it could not send: one line per kind and 10 s is kept.
    """
    logger = logging.getLogger('foxglove')
    if getattr(logger, 'ddmr_twin_configured', False):
        return
    handler = logging.StreamHandler()
    handler.setFormatter(logging.Formatter('[foxglove-sdk] %(levelname)s %(message)s'))
    handler.addFilter(_RateLimit(10.0))
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING)
    logger.propagate = False
    logger.ddmr_twin_configured = True


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class FoxgloveStream:
    """One foxglove-sdk WebSocket server with ROS 2 channels (no rclpy)."""

    def __init__(self, address: str = '127.0.0.1', port: int = 8765,
                 name: str = 'ddmr_twin') -> None:
        import foxglove
        from foxglove import Capability
        from foxglove.websocket import ServerListener
        _sdk_logging()
        self._foxglove = foxglove
        self._latched: dict = {}            # channel id -> (channel, bytes, log time)
        self._clients: dict = {}            # client id -> subscriptions
        stream = self

        class _Listener(ServerListener):

            def on_subscribe(self, client, channel) -> None:
                stream._clients[client.id] = stream._clients.get(client.id, 0) + 1
                latched = stream._latched.get(channel.id)
                if latched is not None:
                    latched[0].log(latched[1], log_time=latched[2], sink_id=client.id)

            def on_unsubscribe(self, client, channel) -> None:
                count = stream._clients.get(client.id, 0) - 1
                if count > 0:
                    stream._clients[client.id] = count
                else:
                    stream._clients.pop(client.id, None)

        self.context = foxglove.Context()
        self.server = foxglove.start_server(
            name=name, host=address, port=port, capabilities=[Capability.Time],
            server_listener=_Listener(), supported_encodings=['cdr'], context=self.context,
            message_backlog_size=BACKLOG)
        self.address = address
        self.port = self.server.port
        self.channels: dict = {}            # topic -> channel

    @property
    def url(self) -> str:
        host = f'[{self.address}]' if ':' in self.address else self.address
        return f'ws://{host}:{self.port}'

    @property
    def subscribed_clients(self) -> int:
        return len(self._clients)

    def add_channel(self, topic: str, type_name: str):
        """Advertise ``topic`` (resolved name) with the ros2msg schema of ``type_name``."""
        foxglove = self._foxglove
        schema = foxglove.Schema(name=type_name, encoding='ros2msg',
                                 data=message_definition(type_name).encode('utf-8'))
        channel = foxglove.Channel(topic, schema=schema, message_encoding='cdr',
                                   context=self.context)
        self.channels[topic] = channel
        return channel

    def latch(self, channel, data: bytes, log_time_ns: int) -> None:
        """Send ``data`` now and to every client that subscribes later."""
        self._latched[channel.id()] = (channel, data, int(log_time_ns))
        channel.log(data, log_time=int(log_time_ns))

    def broadcast_time(self, nanoseconds: int) -> None:
        self.server.broadcast_time(int(nanoseconds))

    def stop(self) -> None:
        """Close every connection and free the port."""
        self.server.stop()
        for channel in self.channels.values():
            channel.close()
        self.channels = {}
        self._latched = {}
        self._clients = {}


class TransformTree:
    """``/tf_static`` and ``/tf`` of a URDF (joints), as TFMessage CDR (no tf2_msgs)."""

    def __init__(self, urdf: str, prefix: str = '') -> None:
        joints = urdf_joints(urdf)
        self.prefix = prefix
        self.fixed = [j for j in joints if j.kind == 'fixed']
        self.moving = {j.name: j for j in joints if j.kind != 'fixed'}
        self._order = None              # (joint, index in joint_states) of the last names
        self._names = None
        self._frames = None
        self._encoder = None
        self._odometry_frames = None
        self._odometry_encoder = None

    def static_message(self, stamp_ns: int) -> bytes:
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        p = self.prefix
        return tf_message([(sec, nanosec, p + j.parent, p + j.child, *joint_transform(j))
                           for j in self.fixed])

    def joint_message(self, stamp_ns: int, names, positions, odometry=None) -> bytes:
        """
        TF of the moving joints named in a joint_states message.

        ``odometry``: (frame, child, x, y, yaw) of odom -> base_link to put first in the same
        message (the node's tick: one TF message for the socket, not two).
        """
        frames = None if odometry is None else odometry[:2]
        if self._names is None or list(names) != self._names or frames != self._frames:
            self._names = list(names)
            self._frames = frames
            order = [(self.moving[n], i) for i, n in enumerate(self._names)
                     if n in self.moving]
            p = self.prefix
            pairs = [(p + j.parent, p + j.child) for j, _ in order]
            self._encoder = TfEncoder(([frames] if frames is not None else []) + pairs)
            self._order = []
            for joint, index in order:     # the unit axis, from joint_transform at pi
                _, (ax, ay, az, _) = joint_transform(joint, math.pi)
                self._order.append((index, joint.origin, ax, ay, az))
        poses = []
        if odometry is not None:
            half = 0.5 * odometry[4]
            poses.append((odometry[2], odometry[3], 0.0, 0.0, 0.0, math.sin(half),
                          math.cos(half)))
        sin, cos = math.sin, math.cos
        for index, (x, y, z), ax, ay, az in self._order:
            half = 0.5 * float(positions[index])
            if half != half:        # NaN: the joint at its origin
                half = 0.0
            s = sin(half)
            poses.append((x, y, z, ax * s, ay * s, az * s, cos(half)))
        return self._encoder.encode(stamp_ns, poses)

    def odometry_message(self, stamp_ns: int, frame: str, child: str, x: float, y: float,
                         yaw: float) -> bytes:
        """TF odom -> base_link of a pose (x, y [m], yaw [rad])."""
        if self._odometry_frames != (frame, child):
            self._odometry_frames = (frame, child)
            self._odometry_encoder = TfEncoder([(frame, child)])
        half = 0.5 * yaw
        return self._odometry_encoder.encode(
            stamp_ns, [(x, y, 0.0, 0.0, 0.0, math.sin(half), math.cos(half))])


class FoxgloveBridge:
    """Serves a TwinNode's topics over a FoxgloveStream while the node is active."""

    def __init__(self, node) -> None:
        self.node = node
        self.stream = None
        self.error = ''
        self.settings = None
        self._channels: dict = {}       # node topic name -> (channel, encoder)
        self._tf_channel = None
        self._tree = None
        self._last_ns = 0
        self._time_sent_ns = 0          # the last server time sent
        self._odometry = None           # odom -> base_link of the last odom message
        node.add_publish_tap(self._on_published)

    def configure(self, settings, topic_table) -> None:
        self.settings = settings
        self._types = {t.name: t.type for t in topic_table}

    def start(self, urdf: str) -> None:
        """Start the server (activation) when ``foxglove.enabled``; an error is reported."""
        settings = self.settings
        if settings is None or not settings.visual.foxglove_enabled or self.stream is not None:
            return
        visual = settings.visual
        node = self.node
        logger = node.get_logger()
        try:
            stream = FoxgloveStream(visual.foxglove_address, visual.foxglove_port,
                                    node.get_fully_qualified_name())
        except ImportError as err:
            self.error = (f'foxglove.enabled: foxglove-sdk is not installed ({err}); '
                          'pip install foxglove-sdk')
            logger.error(self.error)
            return
        except Exception as err:  # noqa: B902 - the SDK raises RuntimeError and others
            self.error = (f'foxglove server on {visual.foxglove_address}:'
                          f'{visual.foxglove_port} did not start: {err}')
            logger.error(self.error)
            return
        self.error = ''
        from rclpy.serialization import serialize_message
        channels = {}
        for name, publisher in node._topic_publishers.items():
            type_name = self._types.get(name) or message_type_name(publisher.msg_type)
            if type_name == TF_MESSAGE:
                continue
            encoder = serializer(type_name) or serialize_message
            channels[name] = (stream.add_channel(node.resolve_topic_name(name), type_name),
                              encoder)
        now = node.now_ns()
        self._tree = TransformTree(urdf, node.frame_prefix)
        self._tf_channel = stream.add_channel('/tf', TF_MESSAGE)
        stream.latch(stream.add_channel('/tf_static', TF_MESSAGE),
                     self._tree.static_message(now), now)
        description = channels.get('robot_description')
        if description is not None:
            from std_msgs.msg import String
            stream.latch(description[0], description[1](String(data=urdf)), now)
        self._last_ns = now
        self._time_sent_ns = 0
        self._odometry = None
        self._channels = channels
        self.stream = stream
        where = '' if is_loopback(visual.foxglove_address) else \
            ' (not loopback: anyone who reaches this address can watch every topic)'
        logger.info(f'Foxglove server: {stream.url} (port {stream.port}), '
                    f'{len(channels) + 2} topics{where}')

    def stop(self) -> None:
        """Stop the server (deactivation, shutdown): connections close, the port is free."""
        stream, self.stream = self.stream, None
        self._channels = {}
        if stream is not None:
            stream.stop()
            self.node.get_logger().info(f'Foxglove server on port {stream.port} stopped')

    # the publish tap: the node's threads; never blocks (the SDK queues per client) ---------
    def _on_published(self, topic: str, message, data=None) -> None:
        stream = self.stream
        if stream is None:
            return
        entry = self._channels.get(topic)
        if entry is None:
            return
        header = getattr(message, 'header', None)
        if header is not None:
            stamp_ns = _ns(header.stamp)
        elif topic == '/clock':
            stamp_ns = _ns(message.clock)
        else:
            stamp_ns = self._last_ns
        if topic == 'odom':
            self._last_ns = stamp_ns
            if stamp_ns - self._time_sent_ns >= TIME_PERIOD_NS or stamp_ns < self._time_sent_ns:
                self._time_sent_ns = stamp_ns
                stream.broadcast_time(stamp_ns)
            # odom -> base_link goes out with the joints of the same tick (joint_states
            # follows odom): the socket's only TF source, whatever enable_odom_tf says
            pose = message.pose.pose
            q = pose.orientation
            self._odometry = (message.header.frame_id, message.child_frame_id,
                              pose.position.x, pose.position.y, 2.0 * math.atan2(q.z, q.w))
        elif topic == 'joint_states' and self._tf_channel.has_sinks():
            self._tf_channel.log(self._tree.joint_message(stamp_ns, message.name,
                                                          message.position, self._odometry),
                                 log_time=stamp_ns)
        channel, encoder = entry
        if channel.has_sinks():
            channel.log(encoder(message) if data is None else data, log_time=stamp_ns)

    def report(self) -> StatusReport | None:
        """Return the ``foxglove`` status of /diagnostics (None when not enabled)."""
        settings = self.settings
        if settings is None or not settings.visual.foxglove_enabled:
            return None
        visual = settings.visual
        stream = self.stream
        values = (('address', visual.foxglove_address),
                  ('port', str(stream.port if stream is not None else visual.foxglove_port)),
                  ('subscribed_clients', str(stream.subscribed_clients if stream else 0)))
        if self.error:
            return StatusReport('foxglove', DiagnosticLevel.ERROR, self.error, values)
        if stream is None:
            return StatusReport('foxglove', DiagnosticLevel.OK, 'stopped (node inactive)',
                                values)
        return StatusReport('foxglove', DiagnosticLevel.OK, f'serving {stream.url}', values)


__all__ = ['FoxgloveBridge', 'FoxgloveStream', 'is_loopback', 'TransformTree']
