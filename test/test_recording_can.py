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
Raw CAN into bags: a CanDrive talking to the CAN emulator over python-can's virtual bus.

In the node (hardware mode, ``can.emulator: true``): the bag of a driven robot holds its
ODrive frames on ``~/can/rx`` / ``~/can/tx`` beside odom. Below the node:

The drive's frame tap feeds :class:`QueuedWriter` (the node recorder's queue and writer
thread) on ``~/can/rx`` / ``~/can/tx``; a second, independent tap keeps the python-can
frames themselves. rosbags reads the bag back: the same frames, in order, with the bus
timestamps. A writer that falls behind drops (counted) instead of blocking the bus thread.
"""

import struct
import threading
import time

from ddmr_twin.config import load_robot
from ddmr_twin.drive.can import odrive
from ddmr_twin.drive.can.emulator import CanEmulator
from ddmr_twin.drive.can.settings import CanSettings
from ddmr_twin.drive.hardware import CanDrive
from ddmr_twin.recording import BagWriter, CAN_FRAME, QueuedWriter
from nav_msgs.msg import Odometry
from rosbags.highlevel import AnyReader

from node_harness import Harness, overrides  # noqa: I100 - the test helpers

TOPICS = {'rx': '/ddmr_twin/can/rx', 'tx': '/ddmr_twin/can/tx'}


def test_frames_of_a_can_drive_are_recorded_as_can_msgs_frame(tmp_path):
    robot = load_robot('nico_bot')
    settings = CanSettings(interface='virtual', channel='test_recording_can')
    emulator = CanEmulator(robot, 'virtual', settings.channel, settings)
    emulator.start()
    drive = CanDrive(robot, settings)
    queued = QueuedWriter(BagWriter(tmp_path, 'can', flush_period=0.2))
    seen = {'rx': [], 'tx': []}
    lock = threading.Lock()

    def keep(direction, frame):
        with lock:
            seen[direction].append(frame)
    drive.add_frame_tap(lambda direction, frame: queued.put_frame(TOPICS[direction], frame))
    drive.add_frame_tap(keep)
    try:
        drive.open()
        drive.start()
        end = time.monotonic() + 0.6
        while time.monotonic() < end:
            drive.set_wheel_velocities(2.0, 2.0)
            time.sleep(0.01)
    finally:
        drive.close()
        emulator.stop()
        queued.stop()
    assert queued.dropped == 0
    with AnyReader([tmp_path / 'can']) as reader:
        assert {c.msgtype for c in reader.connections} == {CAN_FRAME}
        recorded = {'rx': [], 'tx': []}
        for connection, log_time, raw in reader.messages():
            direction = connection.topic.rsplit('/', 1)[-1]
            recorded[direction].append((log_time, reader.deserialize(raw, CAN_FRAME)))
    for direction in ('rx', 'tx'):
        frames = seen[direction]
        assert len(frames) > 30, direction           # encoder feedback and set-points
        assert len(recorded[direction]) == len(frames)
        for frame, (log_time, message) in zip(frames, recorded[direction]):
            assert message.id == frame.arbitration_id
            assert message.is_extended == frame.is_extended_id
            assert message.is_rtr == frame.is_remote_frame and message.dlc == frame.dlc
            data = bytes(frame.data)        # empty for the remote (RTR) requests
            assert bytes(message.data) == data + bytes(8 - len(data))
            stamp = message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec
            assert abs(stamp - frame.timestamp) < 1e-6     # the bus timestamp, to the ns
            assert abs(log_time * 1e-9 - frame.timestamp) < 1e-6


def test_a_writer_that_falls_behind_drops_and_counts_without_blocking(tmp_path):
    stalled = threading.Event()
    release = threading.Event()

    def slow_disk():                # the writer thread stalls before draining
        stalled.set()
        release.wait(5.0)
    queued = QueuedWriter(BagWriter(tmp_path, 'slow'), max_queue=10, before_drain=slow_disk)
    assert stalled.wait(5.0)
    start = time.monotonic()
    for i in range(100):
        header = {'stamp': {'sec': i, 'nanosec': 0}, 'frame_id': ''}
        queued.put(('/x', 'std_msgs/msg/Header', header, 1_000 + i, None))
    assert time.monotonic() - start < 0.5          # never waits for the writer
    release.set()
    queued.stop()
    assert queued.dropped == 90
    with AnyReader([tmp_path / 'slow']) as reader:
        stamps = [reader.deserialize(raw, c.msgtype).stamp.sec
                  for c, _, raw in reader.messages()]
    assert stamps == list(range(10))               # the first ten, the rest dropped


def test_hardware_node_records_raw_can_with_its_topics(tmp_path):
    harness = Harness(overrides(mode='hardware', robot_preset='nico_bot', can__emulator=True,
                                enable_odom_tf=False, log__enabled=True,
                                log__directory=str(tmp_path), log__flush_period=0.2,
                                log__topics=['odom', '~/can/*', '/cmd_vel']),
                      topics={'odom': Odometry})
    try:
        assert harness.started, harness.node.configure_error
        assert harness.wait_for_subscriber()
        harness.drive(0.3, 0.0, 1.5)
        assert harness.recorder.messages['odom'][-1].twist.twist.linear.x > 0.05
    finally:
        harness.close()                 # destroy_node finishes the bag
    bag = next(tmp_path.iterdir())
    ids = {'rx': set(), 'tx': set()}
    counts = {}
    sent = []                           # (node, command, data) in order
    with AnyReader([bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for connection, _, raw in reader.messages():
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.msgtype == CAN_FRAME:
                direction = connection.topic.rsplit('/', 1)[-1]
                frame = reader.deserialize(raw, CAN_FRAME)
                ids[direction].add(frame.id)
                if direction == 'tx' and not frame.is_rtr:
                    sent.append((frame.id >> 5, frame.id & 0x1F, bytes(frame.data)))
    # the bag covers the whole activation: the arming frames and the final zero and IDLE
    closed_loop = struct.pack('<I4x', odrive.CLOSED_LOOP_CONTROL)
    for node_id in (0, 1):
        assert (node_id, odrive.SET_CONTROLLER_MODE, struct.pack('<II', 2, 1)) in sent
        assert (node_id, odrive.SET_AXIS_STATE, closed_loop) in sent
    assert sent[-4:] == [(0, odrive.SET_INPUT_VEL, bytes(8)), (1, odrive.SET_INPUT_VEL, bytes(8)),
                         (0, odrive.SET_AXIS_STATE, struct.pack('<I4x', odrive.IDLE)),
                         (1, odrive.SET_AXIS_STATE, struct.pack('<I4x', odrive.IDLE))]
    # log.topics: table names, patterns and resolved names select; nothing else is recorded
    assert set(types) == {'/odom', '/cmd_vel', TOPICS['rx'], TOPICS['tx']}
    assert types[TOPICS['rx']] == types[TOPICS['tx']] == CAN_FRAME
    assert counts['/odom'] > 40 and counts[TOPICS['rx']] > 100 and counts[TOPICS['tx']] > 50
    for node_id in (0, 1):              # ODrive CAN Simple: id = node_id << 5 | command
        assert node_id << 5 | odrive.GET_ENCODER_ESTIMATES in ids['rx']
        assert node_id << 5 | odrive.SET_INPUT_VEL in ids['tx']
