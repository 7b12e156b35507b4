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

"""Reading drive logs from real MCAP bags (ddmr_twin.calibration.bag) and the YAML editor."""

import math
from pathlib import Path
import subprocess
import sys

from ddmr_twin.calibration.bag import iter_messages, read_drive_log
from ddmr_twin.calibration.robot_file import replace_values, yaml_float
from ddmr_twin.config import load_robot
from ddmr_twin.errors import CalibrationError, LogError
from ddmr_twin.recording import BagWriter
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
START = 1_700_000_000_000_000_000
JOINT_STATE = 'sensor_msgs/msg/JointState'


def joint_state(stamp_ns, names, position, velocity, effort):
    return {'header': {'stamp': {'sec': stamp_ns // 10**9, 'nanosec': stamp_ns % 10**9},
                       'frame_id': ''},
            'name': list(names), 'position': list(position), 'velocity': list(velocity),
            'effort': list(effort)}


def rows(n=200, period=0.02):
    t = np.arange(n) * period
    position = np.column_stack([np.sin(t), 2.0 * t])
    velocity = np.column_stack([np.cos(t), np.full(n, 2.0)])
    effort = np.column_stack([10.0 + t, -5.0 - t])
    return t, position, velocity, effort


def write_bag(directory, name, n=200, names=('wheel_right_joint', 'extra', 'wheel_left_joint'),
              topic='/joint_states', current_offset=None, flush_period=1.0, velocity=True):
    t, position, speed, effort = rows(n)
    writer = BagWriter(directory, name, flush_period=flush_period)
    for i in range(n):
        stamp = START + int(round(t[i] * 1e9))
        order = {'wheel_left_joint': 0, 'wheel_right_joint': 1}
        values = [(position[i, order[j]], speed[i, order[j]], effort[i, order[j]])
                  if j in order else (99.0, 99.0, 99.0) for j in names]
        writer.write(topic, JOINT_STATE, joint_state(
            stamp, names, [v[0] for v in values], [v[1] for v in values] if velocity else [],
            [v[2] for v in values]), stamp + 3_000_000)      # logged 3 ms after the stamp
        writer.write('/unrelated', 'geometry_msgs/msg/Vector3Stamped',
                     {'header': {'stamp': {'sec': 0, 'nanosec': 0}, 'frame_id': ''},
                      'vector': {'x': 1.0, 'y': 2.0, 'z': 3.0}}, stamp)
        if current_offset is not None:
            # currents stamped on their own clock, between the JointState rows
            cs = stamp + current_offset
            ct = (cs - START) * 1e-9
            writer.write('/ddmr_twin/motor_current', 'geometry_msgs/msg/Vector3Stamped',
                         {'header': {'stamp': {'sec': cs // 10**9, 'nanosec': cs % 10**9},
                                     'frame_id': ''},
                          'vector': {'x': 2.0 * ct, 'y': -3.0 * ct, 'z': 0.0}}, cs + 10**6)
    writer.close()
    return Path(directory) / name, (t, position, speed, effort)


def test_joint_states_read_back_exactly_in_any_joint_order(tmp_path):
    bag, (t, position, velocity, effort) = write_bag(tmp_path, 'drive', current_offset=7_000_000)
    log = read_drive_log(bag)
    assert log.topic == '/joint_states' and log.start_ns == START
    # the time axis is the header stamp (not the 3 ms later log time); the float64 rows
    # come back bit for bit
    assert_allclose(log.time, t, atol=1e-12)
    assert_array_equal(log.position, position)
    assert_array_equal(log.velocity, velocity)
    assert_array_equal(log.effort, effort)
    # currents are linear in their own stamps (offset 7 ms): interpolated onto the JointState
    # stamps they are exact; before the first current sample they are NaN
    inside = np.isfinite(log.current[:, 0])
    assert inside.sum() == t.size - 1 and not inside[0]
    assert_allclose(log.current[inside, 0], 2.0 * t[inside], atol=1e-9)
    assert_allclose(log.current[inside, 1], -3.0 * t[inside], atol=1e-9)
    assert log.warnings == ()


def test_node_topic_found_and_velocity_may_be_missing(tmp_path):
    bag, (t, position, _, _) = write_bag(tmp_path, 'robot1', topic='/robot1/joint_states',
                                         velocity=False, n=50)
    log = read_drive_log(bag)
    assert log.topic == '/robot1/joint_states'
    assert not log.has_velocity and np.isnan(log.velocity).all()
    assert_array_equal(log.position, position)


def test_truncated_file_is_read_up_to_the_damage(tmp_path):
    # flush after every message: one small chunk each, so a cut keeps most of them
    bag, (t, position, _, _) = write_bag(tmp_path, 'cut', n=300, flush_period=1e-9)
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) * 2 // 5])     # into the data section
    log = read_drive_log(bag)
    assert any('truncated' in w for w in log.warnings)
    n = log.time.size
    assert 100 < n < 300
    assert_array_equal(log.position, position[:n])      # a prefix, undamaged


def test_bad_bags_give_clear_errors(tmp_path):
    empty = BagWriter(tmp_path, 'empty')
    empty.close()
    with pytest.raises(LogError, match='no messages'):
        read_drive_log(tmp_path / 'empty')
    bag, _ = write_bag(tmp_path, 'other', n=20, names=('a', 'b'))
    with pytest.raises(LogError, match='joint names found: a, b'):
        read_drive_log(bag)
    with pytest.raises(LogError, match='no topic'):
        read_drive_log(bag, topic='/nosuch')
    with pytest.raises(LogError, match='no such bag'):
        read_drive_log(tmp_path / 'missing')
    # the joints of another robot: --joints
    log = read_drive_log(bag, joints=('b', 'a'))
    assert log.time.size == 20


def test_iter_messages_decodes_every_topic(tmp_path):
    bag, _ = write_bag(tmp_path, 'all', n=10)
    topics = [m.topic for m in iter_messages(bag)]
    assert topics.count('/joint_states') == 10 and topics.count('/unrelated') == 10


@pytest.mark.parametrize('value, text', [(0.1212345678, '0.1212346'), (15.0, '15.0'),
                                         (1e-05, '0.00001'), (2.5e7, '25000000.0')])
def test_yaml_floats_read_back_as_floats(value, text):
    assert yaml_float(value) == text
    assert isinstance(yaml.safe_load(f'x: {text}')['x'], float)


def test_robot_file_values_replaced_in_place_comments_kept(tmp_path):
    source = (ROOT / 'config' / 'nico_bot.yaml').read_text()
    # a default the file does not spell out is inserted under its group
    source = source.replace('        scrub_torque_scale: 0.45  # measured contact patch gives '
                            '45 % of M1, M2, Sec. 4.3.1.1\n', '')
    text = replace_values(source, {'body.yaw_inertia': 15.25,
                                   'drive_wheels.scrub_torque_scale': 0.6,
                                   'motor.no_load_current_left': 3.0})
    changed = [(a, b) for a, b in zip(source.splitlines(), text.splitlines()) if a != b]
    assert changed[0] == ('        yaw_inertia: 13.1         # I_G [kg m^2], Table 4.7 (an '
                          'estimate, Sec. 4.3.1.2)',
                          '        yaw_inertia: 15.25        # I_G [kg m^2], Table 4.7 (an '
                          'estimate, Sec. 4.3.1.2)')
    assert len(text.splitlines()) == len(source.splitlines()) + 1
    assert sum(line.count('#') for line in text.splitlines()) == \
        sum(line.count('#') for line in source.splitlines()) + 1
    path = tmp_path / 'robot.yaml'
    path.write_text(text)
    robot = load_robot(path)
    nominal = load_robot('nico_bot')
    assert robot.body.yaw_inertia == 15.25 and robot.drive_wheels.scrub_torque_scale == 0.6
    assert robot.motor.no_load_current_left == 3.0
    assert robot.replace(**{'body.yaw_inertia': 13.1, 'drive_wheels.scrub_torque_scale': 0.45,
                            'motor.no_load_current_left': 2.55}) == nominal
    with pytest.raises(CalibrationError, match='cannot place'):
        replace_values('robot: {body: {mass: 1.0}}\n', {'body.mass': 2.0})


def test_calibration_never_imports_rclpy():
    code = ('import sys; import ddmr_twin.calibration.cli, ddmr_twin.calibration.fit, '
            'ddmr_twin.calibration.replay, ddmr_twin.calibration.bag, '
            'ddmr_twin.calibration.synthetic; '
            'print([m for m in ("rclpy", "can", "matplotlib") if m in sys.modules])')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert out.stdout.strip() == '[]', out.stderr
    assert math.isfinite(1.0)


def test_fast_joint_state_decoder_matches_the_generic_one(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from ddmr_twin.calibration.bag import decode_joint_state
    names = ('wheel_left_joint', 'x_joint_long_name', 'wheel_right_joint')
    bag, _ = write_bag(tmp_path, 'fast', n=30, names=names)
    writer = BagWriter(tmp_path, 'empty_arrays')
    writer.write('/joint_states', JOINT_STATE, joint_state(START + 5, ['a'], [], [], []),
                 START + 5)
    writer.close()
    count = 0
    for path in (next(bag.glob('*.mcap')), next((tmp_path / 'empty_arrays').glob('*.mcap'))):
        with open(path, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for schema, _, message, generic in reader.iter_decoded_messages(
                    topics=['/joint_states']):
                fast = decode_joint_state(message.data)
                assert fast is not None
                assert (fast.header.stamp.sec, fast.header.stamp.nanosec) == \
                    (generic.header.stamp.sec, generic.header.stamp.nanosec)
                assert fast.header.frame_id == generic.header.frame_id
                assert list(fast.name) == list(generic.name)
                for field in ('position', 'velocity', 'effort'):
                    assert_array_equal(np.asarray(getattr(fast, field)),
                                       np.asarray(getattr(generic, field), dtype=float))
                count += 1
    assert count == 31
    assert decode_joint_state(b'\x01\x00\x00\x00' + bytes(20)) is None     # big endian


# --- other storages, clock steps, topic choice -------------------------------------------

def _write_rosbags(path, log, storage, joints=('wheel_left_joint', 'wheel_right_joint'),
                   topic='/joint_states'):
    """Write ``log``'s JointState rows with rosbags: rosbag2 sqlite3 or ROS 1."""
    from rosbags.typesys import get_typestore, Stores
    if storage == 'sqlite3':
        from rosbags.rosbag2 import Writer
        store = get_typestore(Stores.ROS2_JAZZY)
        writer = Writer(path, version=9)
        msgtype = 'sensor_msgs/msg/JointState'
    else:
        from rosbags.rosbag1 import Writer
        store = get_typestore(Stores.ROS1_NOETIC)
        writer = Writer(path)
        msgtype = 'sensor_msgs/msg/JointState'
    JointState = store.types['sensor_msgs/msg/JointState']
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    with writer:
        connection = writer.add_connection(topic, msgtype, typestore=store)
        for i in range(log.time.size):
            stamp = log.start_ns + int(round(log.time[i] * 1e9))
            time_ = Time(sec=stamp // 10**9, nanosec=stamp % 10**9)
            header = Header(stamp=time_, frame_id='') if storage == 'sqlite3' else \
                Header(seq=i, stamp=time_, frame_id='')
            message = JointState(header=header, name=list(joints),
                                 position=np.array(log.position[i], dtype=float),
                                 velocity=np.array(log.velocity[i], dtype=float),
                                 effort=np.array(log.effort[i], dtype=float))
            data = store.serialize_cdr(message, msgtype) if storage == 'sqlite3' else \
                store.serialize_ros1(message, msgtype)
            writer.write(connection, stamp + 1_000_000, data)
    return path


def test_sqlite3_ros1_and_mcap_bags_of_one_drive_give_the_same_fit(tmp_path):
    import dataclasses
    from ddmr_twin.calibration import fit, synthetic as syn
    nominal = load_robot('nico_bot')
    truth = nominal.replace(**{'drive_wheels.rolling_resistance_left': 0.12,
                               'drive_wheels.rolling_resistance_right': 0.15})
    commands = syn.command_series(syn.mixed_profile(seed=6, duration=20.0))
    drive = syn.synthesize(truth, commands, velocity_noise=0.01, effort_noise=0.5, seed=9)
    log = dataclasses.replace(drive.log, interval_means=False)   # a foreign driver's bag
    bags = {'mcap': syn.write_joint_state_bag(tmp_path, 'mcap', log),
            'sqlite3': _write_rosbags(tmp_path / 'sqlite3', log, 'sqlite3'),
            'rosbag1': _write_rosbags(tmp_path / 'drive.bag', log, 'rosbag1')}
    assert next(bags['sqlite3'].glob('*.db3')).read_bytes()[:6] == b'SQLite'
    keys = ['drive_wheels.rolling_resistance_left', 'drive_wheels.rolling_resistance_right']
    fitted = {}
    for storage, bag in bags.items():
        read = read_drive_log(bag)
        assert read.storage == storage and read.time.size == log.time.size
        assert_array_equal(read.position, log.position)
        assert_array_equal(read.effort, log.effort)
        assert_allclose(read.time, log.time, atol=1e-9)
        result = fit.calibrate([fit.prepare(read, nominal)], nominal, keys)
        fitted[storage] = [p.fitted for p in result.parameters]
    assert fitted['sqlite3'] == pytest.approx(fitted['mcap'], rel=1e-9)
    assert fitted['rosbag1'] == pytest.approx(fitted['mcap'], rel=1e-9)
    assert fitted['mcap'] == pytest.approx([0.12, 0.15], rel=0.05)
    # anything else: one error naming what this reads
    other = tmp_path / 'notes.bag'
    other.write_text('not a bag at all')
    with pytest.raises(LogError, match='not a bag this package reads .MCAP, rosbag2 sqlite3 '
                                       'or ROS 1 bag'):
        read_drive_log(other)


def test_a_backward_clock_step_splits_the_log_into_monotonic_segments(tmp_path):
    """A -30 s clock step interleaved two parts of a drive when the rows were sorted."""
    t, position, velocity, effort = rows(300)
    writer = BagWriter(tmp_path, 'step')
    step = -30_013_000_000
    log_ns = START
    for i in range(300):
        stamp = START + int(round(t[i] * 1e9)) + (step if i >= 150 else 0)
        log_ns += 20_000_000                            # the recorder's clock runs on
        writer.write('/joint_states', JOINT_STATE, joint_state(
            stamp, ('wheel_left_joint', 'wheel_right_joint'), position[i], velocity[i],
            effort[i]), log_ns)
    writer.close()
    log = read_drive_log(tmp_path / 'step')
    # the step between two rows: -30.013 s of clock, +0.02 s of drive
    assert any('time goes backwards 1 time' in w and '-29.993 s' in w and '2 monotonic '
               'segments' in w for w in log.warnings), log.warnings
    # the rows stay in their order (positions as driven), time runs on across a gap
    assert_array_equal(log.position, position)
    assert log.segment_starts == (150,)
    assert np.all(np.diff(log.time) > 0)
    assert log.time[150] - log.time[149] == pytest.approx(1.0)
    assert log.duration == pytest.approx(t[-1] + 1.0 - 0.02, abs=1e-6)
    # the calibration masks the gap like any gap in the log
    from ddmr_twin.calibration import fit
    dataset = fit.prepare(log, load_robot('nico_bot'))
    gap = (dataset.time > log.time[149]) & (dataset.time < log.time[150])
    assert gap.any() and not dataset.valid[gap].any()


def test_topic_selects_the_joint_states_only_and_keeps_the_currents(tmp_path):
    t, position, velocity, effort = rows(100)
    writer = BagWriter(tmp_path, 'both')
    names = ('wheel_left_joint', 'wheel_right_joint')
    for i in range(100):
        stamp = START + int(round(t[i] * 1e9))
        for topic in ('/a/joint_states', '/other/joint_states'):
            writer.write(topic, JOINT_STATE, joint_state(stamp, names, position[i],
                                                         velocity[i], effort[i]), stamp)
        writer.write('/ddmr_twin/motor_current', 'geometry_msgs/msg/Vector3Stamped',
                     {'header': {'stamp': {'sec': stamp // 10**9, 'nanosec': stamp % 10**9},
                                 'frame_id': ''}, 'vector': {'x': 1.0, 'y': 2.0, 'z': 0.0}},
                     stamp)
    writer.close()
    with pytest.raises(LogError, match='several JointState topics'):
        read_drive_log(tmp_path / 'both')
    # before, --topic dropped the current topic too ("no motor currents in the bag")
    log = read_drive_log(tmp_path / 'both', topic='/other/joint_states')
    assert log.topic == '/other/joint_states' and log.current is not None
    assert_array_equal(log.current, np.tile([1.0, 2.0], (100, 1)))
