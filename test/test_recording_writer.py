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
The bag writer: files that the independent readers (rosbags, mcap, mcap_ros2) open.

Everything is read back through readers that share no code with the writer: ``rosbags``
(its own metadata.yaml parser, CDR decoder and message-definition parser) and ``mcap`` /
``mcap_ros2`` (record level and the generic decoder built from the schema text).
"""

import os
from pathlib import Path
import struct
import time

from ddmr_twin.errors import LogError
from ddmr_twin.recording import BagWriter, CAN_FRAME, encode_can_frame, message_definition, \
    type_description_hash
from ddmr_twin.recording.definitions import _header_description, type_hash_of_description
from geometry_msgs.msg import TwistStamped
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader
import yaml

T0 = 1_700_000_000_000_000_000
VECTOR = 'geometry_msgs/msg/Vector3Stamped'
TWIST = 'geometry_msgs/msg/TwistStamped'


def _vector(i: int) -> dict:
    return {'header': {'stamp': {'sec': 1, 'nanosec': i}, 'frame_id': 'base_link'},
            'vector': {'x': 0.5 * i, 'y': -1.0, 'z': 2.0 * i}}


def _twist(i: int) -> TwistStamped:
    message = TwistStamped()
    message.header.frame_id = 'base_link'
    message.twist.linear.x = 0.01 * i
    message.twist.angular.z = -0.02 * i
    return message


def _write_bag(directory, name='bag', count=50, **options) -> BagWriter:
    writer = BagWriter(directory, name, metadata={'robot': 'name: test'}, **options)
    for i in range(count):
        stamp = T0 + i * 20_000_000
        writer.write('/cmd_vel', TWIST, _twist(i), stamp, stamp - 1000)
        writer.write('/ddmr_twin/chassis', VECTOR, _vector(i), stamp)
        writer.write('/ddmr_twin/can/rx', CAN_FRAME, encode_can_frame(
            stamp, 'can0', 0x100 + i, False, i % 2 == 1, False, 4, bytes([i % 256, 1, 2, 3])),
            stamp)
    return writer


def test_rosbags_reads_the_bag_with_counts_types_and_values(tmp_path):
    _write_bag(tmp_path, count=50).close()
    bag = tmp_path / 'bag'
    assert sorted(p.name for p in bag.iterdir()) == ['bag_0.mcap', 'metadata.yaml']
    with Reader(bag) as reader:         # metadata.yaml parsed by rosbags (version <= 9)
        assert reader.message_count == 150
        assert reader.duration == 49 * 20_000_000 + 1
        topics = {c.topic: c for c in reader.connections}
        assert topics['/cmd_vel'].msgcount == 50
        assert topics['/cmd_vel'].digest == type_description_hash(TWIST)
        assert topics['/cmd_vel'].ext.offered_qos_profiles[0].depth == 10
    with AnyReader([bag]) as reader:
        seen = {}
        for connection, stamp, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            seen.setdefault(connection.topic, []).append((stamp, message))
    twists = seen['/cmd_vel']
    assert [round(m.twist.linear.x, 12) for _, m in twists] == [
        round(0.01 * i, 12) for i in range(50)]
    assert twists[3][0] == T0 + 3 * 20_000_000
    chassis = seen['/ddmr_twin/chassis'][7][1]
    assert (chassis.vector.x, chassis.vector.z, chassis.header.frame_id) == (3.5, 14.0,
                                                                             'base_link')
    frame = seen['/ddmr_twin/can/rx'][5][1]
    assert (frame.id, frame.is_extended, frame.dlc, list(frame.data)) == (
        0x105, True, 4, [5, 1, 2, 3, 0, 0, 0, 0])
    assert frame.header.stamp.sec * 10**9 + frame.header.stamp.nanosec == T0 + 5 * 20_000_000


def test_mcap_records_follow_the_ros2_profile(tmp_path):
    _write_bag(tmp_path, count=5).close()
    with open(tmp_path / 'bag' / 'bag_0.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        assert header.profile == 'ros2'
        schemas = {s.name: s for s in summary.schemas.values()}
        assert {s.encoding for s in schemas.values()} == {'ros2msg'}
        assert schemas[TWIST].data.decode() == message_definition(TWIST)
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            qos = yaml.safe_load(channel.metadata['offered_qos_profiles'])
            assert qos[0]['reliability'] == 'reliable' and qos[0]['history'] == 'keep_last'
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
        publish_times = [(m.log_time, m.publish_time) for _, c, m in reader.iter_messages(
            topics=['/cmd_vel'])]
        assert publish_times[0] == (T0, T0 - 1000)
        decoded = [d for _, _, _, d in reader.iter_decoded_messages(topics=['/cmd_vel'])]
        assert decoded[4].twist.angular.z == pytest.approx(-0.08)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        assert metadata['ddmr_twin'] == {'robot': 'name: test'}
        stored = yaml.safe_load(metadata['rosbag2']['serialized_metadata'])
        assert stored['version'] == 9 and stored['message_count'] == 15


def test_schema_text_is_rosbag2_concatenation():
    text = message_definition(TWIST)
    sections = text.split('\n' + '=' * 80 + '\n')
    # the root file, then the dependencies depth first in sorted order, each once
    assert [s.split('\n', 1)[0] for s in sections[1:]] == [
        'MSG: geometry_msgs/Twist', 'MSG: geometry_msgs/Vector3', 'MSG: std_msgs/Header',
        'MSG: builtin_interfaces/Time']
    # the installed file, found as the ament index finds it: the first prefix that has it
    # (under colcon test the package's own install prefix comes first)
    installed = [Path(prefix, 'share', 'geometry_msgs', 'msg', 'TwistStamped.msg')
                 for prefix in os.environ['AMENT_PREFIX_PATH'].split(os.pathsep) if prefix]
    installed = [path for path in installed if path.is_file()]
    assert installed, 'geometry_msgs is not in the ament index'
    assert sections[0] == installed[0].read_text()


def test_can_frame_hash_rule_reproduces_installed_hashes():
    # the rule that computes can_msgs/msg/Frame's hash reproduces rosidl's installed hash of
    # std_msgs/msg/Header from a description built the same way
    assert type_hash_of_description(_header_description()) == type_description_hash(
        'std_msgs/msg/Header')
    assert type_description_hash(CAN_FRAME).startswith('RIHS01_')


def test_can_frame_encoder_matches_the_generic_cdr_encoder():
    from mcap_ros2._dynamic import serialize_dynamic
    encode = serialize_dynamic(CAN_FRAME, message_definition(CAN_FRAME))[CAN_FRAME]
    for frame_id in ('', 'c', 'can0', 'vcan12'):    # every string padding case
        message = {'header': {'stamp': {'sec': 12, 'nanosec': 345}, 'frame_id': frame_id},
                   'id': 0x1ABCDEF, 'is_rtr': False, 'is_extended': True, 'is_error': False,
                   'dlc': 8, 'data': list(range(8))}
        assert encode_can_frame(12_000_000_345, frame_id, 0x1ABCDEF, False, True, False, 8,
                                bytes(range(8))) == encode(message)


def test_rotation_by_size_and_by_duration(tmp_path):
    _write_bag(tmp_path, 'sized', count=800, max_size_mb=0.05, compression='none').close()
    with Reader(tmp_path / 'sized') as reader:
        assert len(list((tmp_path / 'sized').glob('*.mcap'))) >= 3
        assert reader.message_count == 2400
    for path in (tmp_path / 'sized').glob('*.mcap'):
        # the data section (up to the footer's summary_start) stays within the limit; the
        # summary (indexes, repeated schemas) follows it
        summary_start = struct.unpack('<Q', path.read_bytes()[-28:-20])[0]
        assert summary_start <= 0.05 * 1024 * 1024
    # 0.5 s per file, 50 messages per topic over 0.98 s: files 0 and 1
    _write_bag(tmp_path, 'timed', count=50, max_duration=0.5).close()
    names = sorted(p.name for p in (tmp_path / 'timed').glob('*.mcap'))
    assert names == ['timed_0.mcap', 'timed_1.mcap']
    with AnyReader([tmp_path / 'timed']) as reader:
        assert sum(1 for _ in reader.messages()) == 150


def test_flush_period_puts_data_on_disk_before_close(tmp_path):
    writer = BagWriter(tmp_path, 'live', flush_period=0.05)
    writer.write('/x', VECTOR, _vector(0), T0)
    time.sleep(0.06)
    writer.write('/x', VECTOR, _vector(1), T0 + 1)      # due: closes the chunk
    with open(writer.files[0], 'rb') as stream:         # unfinished file, no summary
        messages = []
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Message):
                    messages.append(record)
        except Exception:  # noqa: B902 - the reader stops at the unfinished end
            pass
    assert len(messages) == 2
    writer.close()


def test_bad_names_and_existing_bags_are_refused(tmp_path):
    for name in ('', '..', 'a/b'):
        with pytest.raises(LogError, match='plain name'):
            BagWriter(tmp_path, name)
    BagWriter(tmp_path, 'once').close()
    with pytest.raises(LogError, match='exists already'):
        BagWriter(tmp_path, 'once')
    with pytest.raises(LogError, match='compression'):
        BagWriter(tmp_path, 'z', compression='gzip')


def test_fast_message_path_writes_the_same_bytes_as_mcap_add_message():
    import io
    from mcap.writer import CompressionType, Writer
    from ddmr_twin.recording.bag import _message_appender
    outputs = []
    for fast in (False, True):
        stream = io.BytesIO()
        writer = Writer(stream, compression=CompressionType.NONE, chunk_size=2000)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema(CAN_FRAME, 'ros2msg', b'uint32 id')
        channels = [writer.register_channel(f'/t{i}', 'cdr', schema) for i in range(3)]
        add = _message_appender(writer) if fast else writer.add_message
        assert (add != writer.add_message) == fast        # the fast path is in use
        for i in range(300):     # several chunks; log times out of order within a chunk
            add(channels[i % 3], T0 + (i * 7919) % 1000, bytes([i % 256]) * (i % 40),
                T0 + i)
        writer.finish()
        outputs.append(stream.getvalue())
    assert outputs[0] == outputs[1]


def test_python_can_frames_encode_like_the_field_by_field_encoder():
    import can
    for frame_id in ('', 'c', 'can0', 'vcan12'):
        frame = can.Message(timestamp=1700000000.123456789, arbitration_id=0x1ABCDEF,
                            is_extended_id=True, is_remote_frame=False, dlc=3,
                            data=b'\x01\x02\x03', channel=frame_id)
        from ddmr_twin.recording import frame_to_cdr
        assert frame_to_cdr(frame, frame_id) == encode_can_frame(
            int(round(frame.timestamp * 1e9)), frame_id, 0x1ABCDEF, False, True, False, 3,
            b'\x01\x02\x03')


def test_struct_encoders_decode_like_rclpy_serialisation():
    # rclpy leaves its padding bytes uninitialised: compare lengths and what rclpy decodes
    import random
    from geometry_msgs.msg import TwistStamped, Vector3Stamped, WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    from ddmr_twin.recording.cdr import serializer
    rng = random.Random(8)
    value = lambda: rng.uniform(-1e4, 1e4)  # noqa: E731
    messages = []
    for frame in ('', 'a', 'ab', 'abc', 'abcd', 'robot_2/base_link'):   # every padding
        vector = Vector3Stamped()
        vector.header.frame_id = frame
        vector.header.stamp.sec, vector.header.stamp.nanosec = -3, 999_999_999
        vector.vector.x, vector.vector.z = value(), -0.0
        wrench = WrenchStamped()
        wrench.header.frame_id = frame
        wrench.wrench.force.y, wrench.wrench.torque.z = value(), value()
        twist = TwistStamped()
        twist.header.frame_id = frame
        twist.header.stamp.sec = 1_797_000_000
        twist.twist.linear.x, twist.twist.angular.z = value(), value()
        messages += [vector, wrench, twist]
        for child in ('', 'x', 'base_link'):
            odom = Odometry()
            odom.header.frame_id, odom.child_frame_id = frame, child
            odom.pose.pose.position.x, odom.pose.pose.orientation.w = value(), 1.0
            odom.pose.covariance[7] = odom.twist.covariance[35] = value()
            odom.twist.twist.angular.z = value()
            messages.append(odom)
        for names, count in (([], 0), (['w'], 1), (['wheel_left_joint', 'ab', 'abc'], 3)):
            joints = JointState()
            joints.header.frame_id = frame
            joints.name = names
            joints.position = [value() for _ in range(count)]
            joints.velocity = [value()] * (count % 2)
            messages.append(joints)
    for message in messages:
        kind = type(message)
        name = f'{kind.__module__.split(".")[0]}/msg/{kind.__name__}'
        ours = serializer(name)(message)
        assert len(ours) == len(serialize_message(message)), name
        assert deserialize_message(ours, kind) == message, name
