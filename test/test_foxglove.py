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
The node's Foxglove server and force markers, through a real WebSocket client.

The client (``websockets``, subprotocol ``foxglove.sdk.v1`` as the Foxglove app speaks it)
reads ``serverInfo`` and ``advertise``, subscribes and decodes the CDR payloads with rclpy
(an independent decoder: rmw's C deserialiser) and mcap_ros2 (``TFMessage``, no tf2_msgs
here). One in-process node (module fixture) serves every check; the SIGINT check runs the
node as a process of its own. Servers listen on 127.0.0.1 on free ports (port 0).
"""

import json
import math
import re
import signal
import socket
import threading
import time

import pytest
import rclpy

from node_harness import Harness, overrides, REPO, start_node_process  # noqa: I100

from ddmr_twin.config import load_robot  # noqa: I100
from ddmr_twin.recording.definitions import message_definition
from ddmr_twin.ros import force_arrows as fa
from ddmr_twin.ros.interface import TOPICS
from ddmr_twin.ros.robot_description import joint_transform, urdf_joints
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message

SUBPROTOCOL = 'foxglove.sdk.v1'
NEWTONS_PER_METRE = 400.0


def _port_is_free(port: int, timeout: float = 5.0) -> bool:
    """Return True when a server can listen on ``port`` again (SO_REUSEADDR, as servers do)."""
    end = time.monotonic() + timeout
    while True:
        with socket.socket() as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                probe.bind(('127.0.0.1', port))
                probe.listen()
                return True
            except OSError:
                if time.monotonic() >= end:
                    return False
        time.sleep(0.05)


class FoxgloveClient:
    """A Foxglove WebSocket client: serverInfo, advertise, subscribe, binary messages."""

    def __init__(self, port: int, receive_buffer: int = 0, max_queue: int = 1024) -> None:
        from websockets.sync.client import connect
        sock = socket.socket()
        if receive_buffer:      # before connect: the TCP window the server sees
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer)
        sock.settimeout(10.0)
        sock.connect(('127.0.0.1', port))
        # entered here, closed by close(): the connection outlives this constructor
        self.ws = connect(f'ws://127.0.0.1:{port}', sock=sock, subprotocols=[SUBPROTOCOL],
                          max_queue=max_queue, open_timeout=10.0).__enter__()
        self.info = json.loads(self.ws.recv(timeout=10.0))
        self.channels = {}
        while not self.channels:
            frame = self.ws.recv(timeout=10.0)
            if not isinstance(frame, str):      # the server time may come first
                continue
            message = json.loads(frame)
            if message['op'] == 'advertise':
                self.channels = {c['topic']: c for c in message['channels']}
        self.by_id = {c['id']: c for c in self.channels.values()}
        self.messages: dict = {}        # topic -> [(log time ns, payload)]
        self.times: list = []
        self.closed = threading.Event()
        self._thread = None

    def subscribe(self, topics) -> None:
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': self.channels[t]['id'], 'channelId': self.channels[t]['id']}
            for t in topics]}))

    def start(self) -> None:
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        from websockets.exceptions import ConnectionClosed
        try:
            for frame in self.ws:
                if isinstance(frame, str):
                    continue
                if frame[0] == 1:
                    topic = self.by_id[int.from_bytes(frame[1:5], 'little')]['topic']
                    self.messages.setdefault(topic, []).append(
                        (int.from_bytes(frame[5:13], 'little'), frame[13:]))
                elif frame[0] == 2:
                    self.times.append(int.from_bytes(frame[1:9], 'little'))
        except ConnectionClosed:
            pass
        finally:
            self.closed.set()

    def wait_for(self, topic: str, count: int, timeout: float = 10.0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if len(self.messages.get(topic, ())) >= count:
                return True
            time.sleep(0.02)
        return False

    def close(self) -> None:
        self.ws.close()
        if self._thread is not None:
            self._thread.join(5.0)


def _decode(topic_messages, message_type) -> list:
    return [deserialize_message(payload, message_type) for _, payload in topic_messages]


def _decode_tf(payloads) -> list:
    from mcap_ros2._dynamic import generate_dynamic
    decoder = generate_dynamic('tf2_msgs/msg/TFMessage',
                               message_definition('tf2_msgs/msg/TFMessage'))[
        'tf2_msgs/msg/TFMessage']
    return [decoder(payload) for _, payload in payloads]


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@pytest.fixture(scope='module')
def twin():
    raw: list = []
    harness = Harness(overrides(foxglove__enabled=True, foxglove__port=0,
                                foxglove__address='127.0.0.1', enable_odom_tf=True,
                                markers__newtons_per_metre=NEWTONS_PER_METRE), topics={})
    try:
        assert harness.started, harness.node.configure_error
        harness.client.create_subscription(Odometry, 'odom', raw.append, 1000, raw=True)
        harness.raw_odom = raw
        stream = harness.node.foxglove.stream
        assert stream is not None, harness.node.foxglove.error
        harness.port = stream.port
        yield harness
    finally:
        harness.close()


def _spin_while(harness, client, predicate, timeout=15.0, linear=0.0, angular=0.0) -> bool:
    end = time.monotonic() + timeout
    next_send = 0.0
    while time.monotonic() < end:
        if predicate():
            return True
        if linear or angular:
            if time.monotonic() >= next_send:
                harness.send(linear, angular)
                next_send = time.monotonic() + 0.05
        harness.executor.spin_once(timeout_sec=0.005)
    return predicate()


def test_server_info_and_advertised_topics(twin):
    client = FoxgloveClient(twin.port)
    try:
        # time only: no clientPublish, services or parameters (nobody drives the robot)
        assert client.info['op'] == 'serverInfo'
        assert client.info['capabilities'] == ['time']
        assert client.info['supportedEncodings'] == ['cdr']
        node = twin.node
        expected = {node.resolve_topic_name(t.name): t.type for t in TOPICS
                    if t.direction == 'pub' and t.name in node._topic_publishers}
        expected['/tf'] = expected['/tf_static'] = 'tf2_msgs/msg/TFMessage'
        assert '/ddmr_twin/force_markers' in expected and '/robot_description' in expected
        assert {t: c['schemaName'] for t, c in client.channels.items()} == expected
        for topic, channel in client.channels.items():
            assert channel['encoding'] == 'cdr' and channel['schemaEncoding'] == 'ros2msg'
            assert channel['schema'] == message_definition(channel['schemaName']), topic
    finally:
        client.close()


def test_drive_arrow_colours_follow_the_traction_margin_on_a_slope(twin):
    from geometry_msgs.msg import Vector3Stamped
    from sensor_msgs.msg import JointState
    topics = ['/ddmr_twin/force_markers', '/ddmr_twin/traction_margin', '/joint_states']
    node = twin.node
    colours, lowest = {}, {}
    for slope in (0.0, 0.45):
        node.set_parameters([rclpy.parameter.Parameter('sim.slope_secondary', value=slope)])
        twin.spin_for(0.5)          # the robot settles on its slope (it holds or slides)
        client = FoxgloveClient(twin.port)
        try:
            client.subscribe(topics)
            client.start()
            assert _spin_while(twin, client, lambda: len(
                client.messages.get('/ddmr_twin/force_markers', ())) >= 25)
        finally:
            client.close()
        margins = {_ns(m.header.stamp): m for m in _decode(
            client.messages['/ddmr_twin/traction_margin'], Vector3Stamped)}
        states = {_ns(m.header.stamp): m for m in _decode(client.messages['/joint_states'],
                                                          JointState)}
        seen = []
        for array in _markers_at(client):
            drive = [m for m in array.markers if m.ns == 'wheel_left' and m.id == fa.DRIVE][0]
            stamp = _ns(drive.header.stamp)
            if stamp not in margins or stamp not in states:
                continue
            geometry = node.markers.geometry
            expected = fa.drive_colour(margins[stamp].vector.x, states[stamp].effort[0],
                                       0.2, geometry.nominal_torque, geometry.peak_torque)
            colour = (drive.color.r, drive.color.g, drive.color.b, drive.color.a)
            assert colour == pytest.approx(expected, abs=1e-6)
            seen.append(expected)
        assert len(seen) >= 10
        colours[slope] = set(seen)
        lowest[slope] = min(m.vector.z for m in margins.values())
    node.set_parameters([rclpy.parameter.Parameter('sim.slope_secondary', value=0.0)])
    # at rest on the flat (the node has not moved yet): ample margin; holding on 26 deg: the
    # margin drops and the arrow turns amber, magenta or red
    assert colours[0.0] == {fa.GREEN} and lowest[0.0] > 0.99
    assert fa.GREEN not in colours[0.45] and lowest[0.45] < 0.5


def test_drive_colour_bands():
    nominal, peak = 256.0, 768.0
    assert fa.drive_colour(0.9, 10.0, 0.2, nominal, peak) == fa.GREEN
    assert fa.drive_colour(0.19, 10.0, 0.2, nominal, peak) == fa.AMBER     # low margin
    assert fa.drive_colour(0.9, -300.0, 0.2, nominal, peak) == fa.AMBER    # above nominal
    assert fa.drive_colour(0.9, -768.0, 0.2, nominal, peak) == fa.MAGENTA  # saturated
    assert fa.drive_colour(-0.01, 768.0, 0.2, nominal, peak) == fa.RED     # slipping wins


def test_caster_arrows_split_the_king_pin_force_at_the_contact():
    import numpy as np
    from ddmr_twin.model.channels import channel_index
    robot = load_robot('archie_junior')
    geometry = fa.MarkerGeometry.of_robot(robot)
    values = np.zeros(64)
    values[channel_index('F9')] = -300.0            # +backward: 300 N forward on the chassis
    values[channel_index('F11')] = 120.0            # +right
    values[channel_index('N3')] = 2000.0
    theta = 0.7
    arrows, _ = fa.force_arrows(values, (theta, 0.0), (0.0, 0.0), geometry, 100.0, 0.2)
    left = {a.id: a for a in arrows if a.namespace == 'caster_left'}
    start = left[fa.ROLLING].start
    trail = robot.casters.trail
    assert start == pytest.approx((-trail * math.cos(theta), -trail * math.sin(theta),
                                   -geometry.king_pin_height))
    total = [sum(left[i].end[k] - left[i].start[k] for i in (fa.ROLLING, fa.LATERAL))
             for k in range(3)]
    assert total == pytest.approx((3.0, -1.2, 0.0))         # (-F9, -F11) / 100 N/m
    rolling = [left[fa.ROLLING].end[k] - start[k] for k in range(2)]
    assert rolling[0] * math.sin(theta) == pytest.approx(rolling[1] * math.cos(theta))
    assert left[fa.NORMAL].end[2] - start[2] == pytest.approx(20.0)


def test_odom_over_the_socket_equals_odom_over_ros_message_for_message(twin):
    client = FoxgloveClient(twin.port)
    second = FoxgloveClient(twin.port)
    try:
        for c in (client, second):
            c.subscribe(['/odom'])
            c.start()
        twin.raw_odom.clear()
        assert _spin_while(twin, client, lambda: len(client.messages.get('/odom', ())) >= 60
                           and len(second.messages.get('/odom', ())) >= 60, linear=0.4,
                           angular=0.1)
        twin.spin_for(0.3)
    finally:
        client.close()
        second.close()
    ros = {_ns(deserialize_message(m, Odometry).header.stamp): m for m in twin.raw_odom}
    sockets = [{_ns(deserialize_message(p, Odometry).header.stamp): p
                for _, p in c.messages['/odom']} for c in (client, second)]
    for received in sockets:
        # the stamps both saw: from the later first to the earlier last, every one in both
        low = max(min(ros), min(received))
        high = min(max(ros), max(received))
        ros_window = {s: m for s, m in ros.items() if low <= s <= high}
        socket_window = {s: m for s, m in received.items() if low <= s <= high}
        assert len(socket_window) >= 40
        assert socket_window.keys() == ros_window.keys()
        for stamp, payload in socket_window.items():
            assert payload == ros_window[stamp]     # the same CDR bytes
    # a second client gets the same data
    common = sockets[0].keys() & sockets[1].keys()
    assert len(common) >= 40
    assert all(sockets[0][s] == sockets[1][s] for s in common)
    moving = deserialize_message(next(iter(sockets[0].values())), Odometry)
    assert moving.header.frame_id == 'odom' and moving.child_frame_id == 'base_link'


def _markers_at(client):
    from visualization_msgs.msg import MarkerArray
    return _decode(client.messages['/ddmr_twin/force_markers'], MarkerArray)


def test_markers_start_at_the_contact_points_and_match_the_forces(twin):
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    topics = ['/ddmr_twin/force_markers', '/tf_static', '/robot_description',
              '/joint_states', '/ddmr_twin/wheel_left/wrench', '/ddmr_twin/wheel_right/wrench',
              '/ddmr_twin/drive_force_measured', '/ddmr_twin/drive_force_residual', '/tf',
              '/odom']
    client = FoxgloveClient(twin.port)
    try:
        client.subscribe(topics)
        client.start()
        assert _spin_while(twin, client, lambda: len(
            client.messages.get('/ddmr_twin/force_markers', ())) >= 50, linear=0.5,
            angular=0.15)
    finally:
        client.close()
    robot = load_robot('archie_junior')
    urdf = _decode(client.messages['/robot_description'], String)[0].data
    assert urdf == twin.node.markers.urdf and '<robot name="archie_junior">' in urdf
    joints = {j.name: j for j in urdf_joints(urdf)}
    # /tf_static places the contact frames where the robot file says (latched: one message)
    static = _decode_tf(client.messages['/tf_static'])
    assert len(static) == 1
    placed = {t.child_frame_id: t for t in static[0].transforms}
    half = robot.drive_wheels.half_track
    for name, y in (('wheel_left_contact', half), ('wheel_right_contact', -half)):
        t = placed[name]
        assert t.header.frame_id == 'base_link'
        assert (t.transform.translation.x, t.transform.translation.y,
                t.transform.translation.z) == pytest.approx((0.0, y, 0.0), abs=1e-6)
    arrays = _markers_at(client)
    wrenches = {side: {_ns(m.header.stamp): m for m in _decode(
        client.messages[f'/ddmr_twin/wheel_{side}/wrench'], WrenchStamped)}
        for side in ('left', 'right')}
    states = {_ns(m.header.stamp): m for m in _decode(client.messages['/joint_states'],
                                                      JointState)}
    # /tf: odom -> base_link as odom says, each joint turned as joint_states says
    odoms = {_ns(m.header.stamp): m for m in _decode(client.messages['/odom'], Odometry)}
    turned = based = 0
    for message in _decode_tf(client.messages['/tf']):
        for t in message.transforms:
            stamp = _ns(t.header.stamp)
            r = t.transform.rotation
            if t.child_frame_id == 'base_link' and stamp in odoms:
                based += 1
                pose = odoms[stamp].pose.pose
                assert (t.transform.translation.x, t.transform.translation.y) == \
                    pytest.approx((pose.position.x, pose.position.y), abs=1e-12)
                assert (r.z, r.w) == pytest.approx((pose.orientation.z, pose.orientation.w))
            elif t.child_frame_id == 'caster_left_swivel_link' and stamp in states:
                state = states[stamp]
                angle = state.position[state.name.index('caster_left_swivel_joint')]
                assert t.header.frame_id == 'caster_left_king_pin'
                assert (r.x, r.y, r.z, r.w) == pytest.approx(
                    (0.0, 0.0, math.sin(0.5 * angle), math.cos(0.5 * angle)), abs=1e-12)
                turned += 1
    assert turned >= 20 and based >= 20
    # the server time (Foxglove's timeline): stamps of odom, at most every 0.1 s (10 Hz)
    times = client.times
    # (the last may have gone out just before the client closed, its odom not)
    assert len(times) >= 5 and set(times[:-1]) <= set(odoms), times
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert min(gaps) >= 100_000_000 and max(gaps) < 1_000_000_000, gaps
    from geometry_msgs.msg import Vector3Stamped
    measured, residual = ({_ns(m.header.stamp): m.vector for m in _decode(
        client.messages[f'/ddmr_twin/drive_force_{name}'], Vector3Stamped)}
        for name in ('measured', 'residual'))
    evaluated = [s for s, r in residual.items() if math.isfinite(r.x) and s in measured
                 and s in wrenches['left']]
    assert len(evaluated) >= 10                     # moving: the residual is evaluated
    for stamp in evaluated:
        assert residual[stamp].x == pytest.approx(
            measured[stamp].x - wrenches['left'][stamp].wrench.force.x, abs=1e-9)
        assert residual[stamp].y == pytest.approx(
            measured[stamp].y - wrenches['right'][stamp].wrench.force.x, abs=1e-9)
    identities = None
    checked = 0
    for array in arrays[1:]:
        markers = [m for m in array.markers if m.action != 3]
        keys = [(m.ns, m.id) for m in markers]
        identities = identities or keys
        assert keys == identities                       # stable ids, message to message
        assert all(m.frame_locked and _ns(m.lifetime) > 0 for m in markers)
        by_key = {(m.ns, m.id): m for m in markers}
        stamp = _ns(markers[0].header.stamp)
        if stamp not in wrenches['left'] or stamp not in states:
            continue
        for side in ('left', 'right'):
            wrench = wrenches[side][stamp].wrench.force
            drive = by_key[(f'wheel_{side}', fa.DRIVE)]
            assert drive.header.frame_id == f'wheel_{side}_contact'
            start, end = drive.points
            assert (start.x, start.y, start.z) == (0.0, 0.0, 0.0)   # at the contact point
            assert end.x == pytest.approx(wrench.x / NEWTONS_PER_METRE, rel=1e-9, abs=1e-12)
            normal = by_key[(f'wheel_{side}', fa.NORMAL)].points[1]
            assert normal.z == pytest.approx(wrench.z / NEWTONS_PER_METRE, rel=1e-9)
            lateral = by_key[(f'wheel_{side}', fa.LATERAL)].points[1]
            assert lateral.y == pytest.approx(wrench.y / NEWTONS_PER_METRE, rel=1e-9,
                                              abs=1e-12)
            # the caster's arrows start at its wheel's contact point: king pin frame, turned
            # by the swivel angle of joint_states, then the URDF's contact joint
            state = states[stamp]
            swivel = state.position[state.name.index(f'caster_{side}_swivel_joint')]
            (cx, cy, cz), _ = joint_transform(joints[f'caster_{side}_contact_joint'])
            c, s = math.cos(swivel), math.sin(swivel)
            expected = (c * cx - s * cy, s * cx + c * cy, cz)
            caster = by_key[(f'caster_{side}', fa.NORMAL)]
            assert caster.header.frame_id == f'caster_{side}_king_pin'
            point = caster.points[0]
            assert (point.x, point.y, point.z) == pytest.approx(expected, abs=1e-9)
        checked += 1
    assert checked >= 20
    assert any(abs(m.points[1].x) > 0.05 for m in arrays[-1].markers if m.ns == 'wheel_left'
               and m.id == fa.DRIVE)                # the robot was pushed: a visible arrow
    text = [m for m in arrays[-1].markers if m.type == 9]
    assert len(text) == 1 and 'traction margin' in text[0].text
    assert text[0].header.frame_id == 'base_link'


def test_a_stalled_client_neither_stops_the_node_nor_the_other_clients(twin):
    # a client with a 4 KiB receive window that subscribes to everything and never reads
    stalled = FoxgloveClient(twin.port, receive_buffer=4096, max_queue=1)
    reader = FoxgloveClient(twin.port)
    try:
        stalled.subscribe(list(stalled.channels))
        reader.subscribe(['/odom'])
        reader.start()
        twin.raw_odom.clear()
        twin.spin_for(4.0)
        ros = [_ns(deserialize_message(m, Odometry).header.stamp) for m in twin.raw_odom]
        stamps = [_ns(deserialize_message(p, Odometry).header.stamp)
                  for _, p in reader.messages['/odom']]
        # the node went on publishing, and the reading client got all of it meanwhile
        assert len(ros) >= 100
        window = {s for s in ros if min(stamps) <= s <= max(stamps)}
        assert len(window) >= 100 and window <= set(stamps)
        # reading again, the stalled client gets what its queue kept, then live data (the
        # SDK drops the oldest queued message of a client that stays behind; the benchmark
        # measures the node's lateness meanwhile)
        stalled.start()
        assert stalled.wait_for('/odom', 10)
        assert stalled.wait_for('/ddmr_twin/force_markers', 10)
    finally:
        stalled.close()
        reader.close()


def test_diagnostics_report_the_port(twin):
    reports = {r.name: r for r in twin.node.diagnostic_reports()}
    values = dict(reports['foxglove'].values)
    assert values['port'] == str(twin.port) and values['address'] == '127.0.0.1'
    assert reports['foxglove'].message == f'serving ws://127.0.0.1:{twin.port}'


def test_deactivate_closes_the_server_and_frees_the_port(twin):
    from visualization_msgs.msg import MarkerArray
    node = twin.node
    arrays: list = []
    twin.client.create_subscription(MarkerArray, 'ddmr_twin/force_markers', arrays.append, 100)
    twin.spin_for(0.5)
    client = FoxgloveClient(twin.port)
    client.subscribe(['/odom'])
    client.start()
    try:
        node.trigger_deactivate()
        assert client.closed.wait(10.0)
        assert _port_is_free(twin.port)
        twin.spin_for(0.3)
        # deactivation: a DELETEALL alone, the arrows go at once (RViz and Foxglove)
        assert [m.action for m in arrays[-1].markers] == [3]
        count = len(arrays)
        node.trigger_activate()
        stream = node.foxglove.stream
        assert stream is not None and node._active
        again = FoxgloveClient(stream.port)
        again.subscribe(['/ddmr_twin/force_markers'])
        again.start()
        assert _spin_while(twin, again, lambda: again.messages.get('/ddmr_twin/force_markers'))
        again.close()
        # the first array after activation starts with a DELETEALL, the next ones ADD only
        assert twin.spin_until(lambda: len(arrays) >= count + 2, 5.0)
        first = arrays[count].markers
        assert first[0].action == 3 and all(m.action == 0 for m in first[1:])
        assert all(m.action == 0 for m in arrays[count + 1].markers)
    finally:
        client.close()


def test_sigint_closes_the_server_of_a_node_process():
    process = start_node_process('--params-file', str(REPO / 'config' / 'nico_bot.yaml'),
                                 '-r', '__ns:=/foxglove_sigint', '-p', 'foxglove.enabled:=true',
                                 '-p', 'foxglove.port:=0')
    lines: list = []
    reader = threading.Thread(target=lambda: lines.extend(process.stderr), daemon=True)
    reader.start()
    try:
        port = None
        end = time.monotonic() + 90.0
        while port is None and time.monotonic() < end and process.poll() is None:
            found = [re.search(r'Foxglove server: ws://127\.0\.0\.1:(\d+)', line)
                     for line in list(lines)]
            found = [m for m in found if m]
            port = int(found[0].group(1)) if found else None
            time.sleep(0.1)
        assert port is not None, ''.join(lines)
        client = FoxgloveClient(port)
        client.subscribe(['/foxglove_sigint/odom'])
        client.start()
        assert client.wait_for('/foxglove_sigint/odom', 5)
        process.send_signal(signal.SIGINT)
        assert process.wait(15.0) == 0
        assert client.closed.wait(5.0)
        assert _port_is_free(port)
        client.close()
    finally:
        if process.poll() is None:
            process.kill()
        process.wait(5.0)
        reader.join(5.0)


def test_replay_streams_a_bag_with_the_bag_time(tmp_path):
    from geometry_msgs.msg import WrenchStamped
    from visualization_msgs.msg import MarkerArray
    from test_calibration_bag import write_bag
    from ddmr_twin.calibration.bag import read_drive_log
    from ddmr_twin.ros.replay_output import stream_replay
    from ddmr_twin.calibration.replay import replay
    bag, (t, *_) = write_bag(tmp_path, 'drive', n=100)
    log = read_drive_log(bag)
    result = replay(log, load_robot('archie_junior'))
    ready: list = []
    outcome: dict = {}
    thread = threading.Thread(target=lambda: outcome.setdefault('rows', stream_replay(
        result, port=0, rate=10.0, on_ready=ready.append)), daemon=True)
    thread.start()
    end = time.monotonic() + 20.0
    while not ready and time.monotonic() < end:
        time.sleep(0.02)
    assert ready, 'the replay server did not start'
    port = int(re.search(r'ws://localhost:(\d+)', ready[0]).group(1))
    client = FoxgloveClient(port)
    try:
        assert client.info['capabilities'] == ['time']
        client.subscribe(['/ddmr_twin/wheel_left/wrench', '/ddmr_twin/force_markers',
                          '/tf_static', '/robot_description'])
        client.start()
        thread.join(30.0)
        assert not thread.is_alive() and outcome['rows'] == t.size
        assert client.closed.wait(5.0)              # the server stops with the stream
    finally:
        client.close()
    stamps = [log.start_ns + int(round(v * 1e9)) for v in t]
    # the timeline follows the bag: server time and log times are the bag's stamps
    assert client.times == stamps
    wrenches = client.messages['/ddmr_twin/wheel_left/wrench']
    assert [time_ for time_, _ in wrenches] == stamps
    decoded = _decode(wrenches, WrenchStamped)
    assert [_ns(m.header.stamp) for m in decoded] == stamps
    assert [m.wrench.force.x for m in decoded] == pytest.approx(
        list(result.channels[:, 0]), rel=1e-12, nan_ok=True)
    arrays = _decode(client.messages['/ddmr_twin/force_markers'], MarkerArray)
    assert len(arrays) == t.size and arrays[0].markers[0].action == 3
    drive = [m for m in arrays[-1].markers if m.ns == 'wheel_left' and m.id == fa.DRIVE][0]
    assert drive.points[1].x == pytest.approx(result.channels[-1, 0] / 500.0)
    assert len(client.messages['/tf_static']) == 1


def test_replay_rate_only_with_foxglove(tmp_path, capsys):
    from test_calibration_bag import write_bag
    from ddmr_twin.ros.replay_command import replay_main
    bag, _ = write_bag(tmp_path, 'drive', n=20)
    with pytest.raises(SystemExit) as exit_info:
        replay_main([str(bag), '--robot', 'archie_junior', '--rate', '2'])
    assert exit_info.value.code == 2
    assert 'only with --foxglove' in capsys.readouterr().err


def _fields_of(type_name: str) -> dict:
    """{type: {field: field type}} of a ros2msg schema (the one the server sends)."""
    text = message_definition(type_name)
    sections, current = {}, type_name
    for line in text.splitlines():
        if line.startswith('MSG: '):
            current = line[5:].strip()
            continue
        line = line.split('#', 1)[0].strip()
        if not line or line.startswith('===') or '=' in line.split()[-1] or \
                len(line.split()) < 2 or '=' in line:
            continue
        kind, name = line.split()[:2]
        sections.setdefault(current.replace('/msg/', '/'), {})[name] = kind
    return sections


def layout_errors(document: dict) -> list:
    """Return what in a layout names a topic or a field that does not exist (empty: none)."""
    from ddmr_twin.ros.foxglove_layout import resolved
    topics = {resolved(t.name): t.type for t in TOPICS if t.direction == 'pub'}
    topics['/tf_static'] = 'tf2_msgs/msg/TFMessage'
    errors, paths = [], []
    for panel in document['configById'].values():
        paths += [p['value'] for p in panel.get('paths', ())]
        paths += list(panel.get('topics', {}))
        paths += [layer['topic'] for layer in panel.get('layers', {}).values()
                  if 'topic' in layer]
        paths += [panel['topicToRender']] if 'topicToRender' in panel else []
    for path in paths:
        topic = max((t for t in topics if path == t or path.startswith(t + '.')), key=len,
                    default=None)
        if topic is None:
            errors.append(f'{path}: no such topic')
            continue
        type_name = topics[topic]
        schema = _fields_of(type_name)
        current = type_name.replace('/msg/', '/')
        for segment in filter(None, path[len(topic) + 1:].split('.')):
            fields = schema.get(current, {})
            name = re.sub(r'\[.*\]$', '', segment)
            if name not in fields:
                errors.append(f'{path}: {current} has no field {name}')
                break
            kind = re.sub(r'\[.*\]$', '', fields[name])
            package = current.split('/')[0]
            current = kind if '/' in kind else f'{package}/{kind}'
    return errors


def test_the_shipped_layout_is_generated_and_names_only_what_exists():
    from ddmr_twin.ros.foxglove_layout import layout, layout_text
    shipped = (REPO / 'config' / 'foxglove_layout.json').read_text(encoding='utf-8')
    assert shipped == layout_text(), ('config/foxglove_layout.json is not current: run '
                                      'python -m ddmr_twin.ros.foxglove_layout --write')
    document = json.loads(shipped)
    assert layout_errors(document) == []
    scene = document['configById']['3D!robot']
    assert scene['followTf'] == 'base_link' and '/ddmr_twin/force_markers' in scene['topics']
    # the check fails on a field or a topic that does not exist
    broken = json.loads(shipped)
    plot = broken['configById']['Plot!chassis']['paths']
    plot[0]['value'] = '/ddmr_twin/chassis.vector.w'
    plot[1]['value'] = '/ddmr_twin/chassis_load.vector.x'
    assert layout_errors(broken) == [
        '/ddmr_twin/chassis.vector.w: geometry_msgs/Vector3 has no field w',
        '/ddmr_twin/chassis_load.vector.x: no such topic']
    with pytest.raises(KeyError):
        from ddmr_twin.ros.foxglove_layout import message_path
        message_path('~/chassis', 'vector.w')
    assert layout() == document


def test_marker_cdr_is_what_rmw_and_mcap_ros2_write():
    import numpy as np
    from mcap_ros2._dynamic import serialize_dynamic
    from rclpy.serialization import serialize_message
    from visualization_msgs.msg import MarkerArray
    geometry = fa.MarkerGeometry.of_robot(load_robot('nico_bot'))
    frames = ('robot1/wheel_left_contact', 'robot1/wheel_right_contact', 'kp_l', 'kp_r',
              'robot1/base_link')
    values = np.linspace(-500.0, 800.0, 64)
    template, _ = fa.force_arrows(values, (0.0, 0.0), (0.0, 0.0), geometry, 1.0, 0.2)
    encoder = fa.MarkerArrayEncoder(template, frames, 0.5, geometry.shaft_diameter)
    name = 'visualization_msgs/msg/MarkerArray'
    reference = serialize_dynamic(name, message_definition(name))[name]
    for delete_all, heading in ((False, 0.4), (True, -2.0)):
        values = values[::-1].copy()
        arrows, text = fa.force_arrows(values, (heading, 0.1), (3.0, -40.0), geometry,
                                       120.0, 0.2)
        ours = encoder.encode(arrows, text, 1_700_000_001_250_000_000, delete_all)
        as_dict = fa.marker_array_dict(arrows, text, frames, {'sec': 1_700_000_001,
                                                              'nanosec': 250_000_000},
                                       0.5, geometry.shaft_diameter, delete_all)
        assert ours == reference(as_dict)
        # rclpy reads it back to the same markers (its own bytes differ in padding only)
        decoded = deserialize_message(ours, MarkerArray)
        assert len(decoded.markers) == len(arrows) + 1 + delete_all
        again = deserialize_message(serialize_message(decoded), MarkerArray)
        assert again == decoded
        arrow = decoded.markers[int(delete_all)]
        assert (arrow.ns, arrow.id, arrow.header.frame_id) == (
            'wheel_left', fa.DRIVE, 'robot1/wheel_left_contact')
        assert arrow.points[1].x == pytest.approx(arrows[0].end[0])
        assert decoded.markers[-1].text == text.text


def test_demo_refuses_a_bad_foxglove_port(capsys):
    from ddmr_twin import demo
    with pytest.raises(SystemExit) as exit_info:
        demo.main(['--foxglove', '--foxglove-port', '70000'])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count('error:') == 1 and '--foxglove-port' in err and 'Traceback' not in err


def test_bad_foxglove_parameters_name_the_parameter():
    from ddmr_twin.errors import ConfigError
    from ddmr_twin.ros.parameters import PARAMETERS, settings_from_values
    values = {spec.name: (math.nan if spec.default is None else spec.default)
              for spec in PARAMETERS}
    for name, value in (('foxglove.port', 70000), ('foxglove.port', 1.5),
                        ('foxglove.address', ' '), ('markers.newtons_per_metre', 0.0),
                        ('foxglove.enabled', 'yes')):
        with pytest.raises(ConfigError, match=re.escape(name)):
            settings_from_values({**values, name: value})
    visual = settings_from_values(values).visual
    assert (visual.foxglove_enabled, visual.foxglove_port, visual.foxglove_address,
            visual.markers_enabled) == (False, 8765, '127.0.0.1', True)
