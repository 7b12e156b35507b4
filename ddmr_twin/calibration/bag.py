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
Reading drive logs from ROS 2 bags (MCAP) into arrays, without rclpy.

A bag is a rosbag2 directory (``metadata.yaml`` plus ``*.mcap`` files) or one ``.mcap``
file. Messages are decoded with ``mcap_ros2`` from the schemas stored in the file, so any
robot's ``sensor_msgs/msg/JointState`` works, whatever driver recorded it. The files are
read as a stream: a truncated file (a recorder killed mid-write, no summary section) is
read up to the damage and the loss is reported as a warning.

What the calibration needs per drive wheel (index 0 left W1, 1 right W2):

* ``position`` theta_3, theta_4 [rad], ``velocity`` [rad/s] (NaN where the driver left it
  empty: it is then derived from the positions), ``effort`` = wheel torque [N m];
* ``current`` [A] when the bag also carries motor currents (the node's hardware mode), so
  the measured torque can be rebuilt from current with the motor parameters.

Time is the JointState ``header.stamp`` (sensor time), or the log time where the stamp is
zero. Other topics (currents) are interpolated onto those instants by their own stamps, so
topics logged with different latencies line up.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import struct
from typing import Callable, Iterable, Iterator

from ddmr_twin.errors import LogError
import numpy as np

DEFAULT_JOINTS = ('wheel_left_joint', 'wheel_right_joint')
DEFAULT_TOPIC = '/joint_states'
CASTER_JOINTS = ('caster_left_swivel_joint', 'caster_right_swivel_joint')
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
#: message types that carry motor currents [A] per wheel (vector.x left, vector.y right)
CURRENT_TYPE = 'geometry_msgs/msg/Vector3Stamped'
CURRENT_TOPIC_SUFFIX = 'motor_current'
#: raw CAN frames the node records in hardware mode (received: ~/can/rx)
CAN_FRAME_TYPE = 'can_msgs/msg/Frame'
CAN_RX_SUFFIX = 'can/rx'
ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'
GROUND_TRUTH_SUFFIX = 'ground_truth'
#: the ``effort`` entry of a bag's ``ddmr_twin`` metadata when efforts and currents are
#: means over the interval since the previous message (the node's recordings)
INTERVAL_MEAN = 'interval_mean'


@dataclass
class BagMessage:
    """One decoded message."""

    topic: str
    type_name: str
    log_time_ns: int
    message: object


@dataclass
class BagContents:
    """The files of one bag and what reading them found."""

    path: Path
    files: list
    warnings: list = field(default_factory=list)
    topics: dict = field(default_factory=dict)     # topic -> type name
    metadata: dict = field(default_factory=dict)   # MCAP metadata records: name -> dict
    message_count: int = 0                         # messages of every topic


def bag_files(path: str | os.PathLike) -> list:
    """Return the MCAP files of a bag directory (rosbag2 order) or the file ``path``."""
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise LogError(f'{path}: no such bag (expected a rosbag2 directory or a .mcap file)')
    metadata = path / 'metadata.yaml'
    files: list = []
    if metadata.is_file():
        import yaml
        try:
            info = yaml.safe_load(metadata.read_text(encoding='utf-8')) or {}
            names = info.get('rosbag2_bagfile_information', {}).get('relative_file_paths', [])
            files = [path / name for name in names if (path / name).is_file()]
        except (yaml.YAMLError, AttributeError, OSError):
            files = []
    if not files:
        files = sorted(path.glob('*.mcap'))
    if not files:
        raise LogError(f'{path}: no .mcap files in this bag directory')
    return files


class _Stamp:
    __slots__ = ('sec', 'nanosec')


class _Header:
    __slots__ = ('stamp', 'frame_id')


class _JointState:
    """A decoded sensor_msgs/msg/JointState (the fields the calibration reads)."""

    __slots__ = ('header', 'name', 'position', 'velocity', 'effort')


_STAMP = struct.Struct('<iI')
_UINT32 = struct.Struct('<I')


def decode_joint_state(data: bytes):
    """
    Decode a CDR (little-endian XCDR1) sensor_msgs/msg/JointState directly; None otherwise.

    The generic mcap_ros2 decoder walks the schema field by field in Python; this reads the
    fixed layout (header, name[], position[], velocity[], effort[]) with struct and numpy,
    about ten times faster. The tests compare both.
    """
    if len(data) < 12 or data[0] != 0 or data[1] != 1:
        return None
    buf = memoryview(data)[4:]
    sec, nanosec = _STAMP.unpack_from(buf, 0)
    length = _UINT32.unpack_from(buf, 8)[0]
    frame_id = bytes(buf[12:12 + max(length - 1, 0)]).decode('utf-8', 'replace')
    pos = 12 + length
    pos = (pos + 3) & ~3
    count = _UINT32.unpack_from(buf, pos)[0]
    pos += 4
    names = []
    for _ in range(count):
        pos = (pos + 3) & ~3
        length = _UINT32.unpack_from(buf, pos)[0]
        text = bytes(buf[pos + 4:pos + 4 + max(length - 1, 0)])
        names.append(text.decode('utf-8', 'replace'))
        pos += 4 + length
    arrays = []
    for _ in range(3):
        pos = (pos + 3) & ~3
        count = _UINT32.unpack_from(buf, pos)[0]
        pos += 4
        if count:
            pos = (pos + 7) & ~7
            arrays.append(np.frombuffer(buf, '<f8', count, pos))
            pos += 8 * count
        else:
            arrays.append(np.empty(0))
    if pos > len(buf):
        return None
    message = _JointState()
    message.header = _Header()
    message.header.stamp = _Stamp()
    message.header.stamp.sec, message.header.stamp.nanosec = sec, nanosec
    message.header.frame_id = frame_id
    message.name = names
    message.position, message.velocity, message.effort = arrays
    return message


def iter_messages(path: str | os.PathLike,
                  topics: Iterable[str] | Callable[[str, str], bool] | None = None,
                  contents: BagContents | None = None,
                  fast_decoders: dict | None = None) -> Iterator[BagMessage]:
    """
    Decode the messages of ``topics`` (all when None) in file order.

    ``topics`` is a collection of topic names or a predicate ``(topic, type_name) -> bool``.
    ``fast_decoders`` maps a type name to a function ``bytes -> message or None`` tried
    before the generic decoder (None from it: the generic decoder decodes).

    Damaged or truncated files are read up to the damage; ``contents.warnings`` says so.
    """
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory

    if topics is None or callable(topics):
        selected = topics
    else:
        names = set(topics)

        def selected(topic, type_name):
            return topic in names
    contents = contents if contents is not None else BagContents(Path(path), [])
    contents.files = bag_files(path)
    factory = DecoderFactory()
    for file in contents.files:
        schemas: dict = {}
        channels: dict = {}
        decoders: dict = {}
        count = 0
        try:
            with open(file, 'rb') as stream:
                for record in StreamReader(stream, record_size_limit=1 << 30).records:
                    if isinstance(record, Message):
                        contents.message_count += 1
                        channel = channels.get(record.channel_id)
                        if channel is None:
                            continue
                        schema = schemas.get(channel.schema_id)
                        type_name = schema.name if schema is not None else ''
                        if selected is not None and not selected(channel.topic, type_name):
                            continue
                        decoder = decoders.get(channel.id)
                        if decoder is None:
                            decoder = factory.decoder_for(channel.message_encoding, schema)
                            if decoder is None:
                                continue
                            fast = (fast_decoders or {}).get(type_name)
                            if fast is not None and channel.message_encoding == 'cdr':
                                decoder = _with_fallback(fast, decoder)
                            decoders[channel.id] = decoder
                        yield BagMessage(channel.topic, type_name, record.log_time,
                                         decoder(record.data))
                        count += 1
                    elif isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                        schema = schemas.get(record.schema_id)
                        contents.topics.setdefault(record.topic,
                                                   schema.name if schema is not None else '')
                    elif isinstance(record, Metadata):
                        contents.metadata.setdefault(record.name, dict(record.metadata))
        except OSError as err:
            raise LogError(f'{file}: cannot read: {err.strerror or err}') from err
        except Exception as err:  # noqa: B902 - mcap raises many types on damaged data
            contents.warnings.append(
                f'{file.name}: damaged or truncated ({type(err).__name__}: {err}); read '
                f'{count} messages of the selected topics up to the damage')


def _with_fallback(fast, generic):
    def decode(data):
        try:
            message = fast(data)
        except (struct.error, ValueError, IndexError):
            message = None
        return message if message is not None else generic(data)
    return decode


def _stamp_ns(message, log_time_ns: int) -> int:
    header = getattr(message, 'header', None)
    stamp = getattr(header, 'stamp', None)
    if stamp is None:
        return log_time_ns
    ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return ns if ns > 0 else log_time_ns


@dataclass(frozen=True)
class DriveLog:
    """The drive-wheel measurements of one bag as arrays (one row per JointState)."""

    source: str
    topic: str
    start_ns: int               # stamp of the first row [ns]
    time: np.ndarray            # (n,) [s] since start_ns, strictly increasing
    position: np.ndarray        # (n, 2) theta_3, theta_4 [rad]
    velocity: np.ndarray        # (n, 2) [rad/s]; NaN where the bag has none
    effort: np.ndarray          # (n, 2) wheel torque [N m]; NaN where the bag has none
    current: np.ndarray | None  # (n, 2) motor current [A], interpolated, or None
    caster_angles: np.ndarray | None    # (n, 2) theta_5, theta_6 [rad] if logged
    warnings: tuple = ()
    metadata: dict = field(default_factory=dict)    # MCAP metadata records of the bag
    # effort and current of a row are means over the interval since the previous row (a
    # ddmr_twin recording says so in its metadata), not samples at the row's stamp
    interval_means: bool = False
    # true heading theta_1 [rad] at the first row (a sim-mode recording's ~/ground_truth)
    first_heading: float | None = None

    @property
    def duration(self) -> float:
        return float(self.time[-1] - self.time[0]) if self.time.size else 0.0

    @property
    def has_effort(self) -> bool:
        return bool(np.isfinite(self.effort).any())

    @property
    def has_velocity(self) -> bool:
        return bool(np.isfinite(self.velocity).all())

    def sample_period(self) -> float:
        """Median interval between rows [s]."""
        return float(np.median(np.diff(self.time))) if self.time.size > 1 else math.nan


class _Frame:
    """A recorded can_msgs/msg/Frame in the shape a python-can codec decodes."""

    __slots__ = ('arbitration_id', 'is_extended_id', 'is_remote_frame', 'is_error_frame',
                 'dlc', 'data', 'timestamp')

    def __init__(self, message, stamp_ns: int) -> None:
        self.arbitration_id = int(message.id)
        self.is_extended_id = bool(message.is_extended)
        self.is_remote_frame = bool(message.is_rtr)
        self.is_error_frame = bool(message.is_error)
        self.dlc = int(message.dlc)
        self.data = bytearray(bytes(message.data)[:self.dlc])
        self.timestamp = stamp_ns * 1e-9


def can_currents(frames: list, explain: dict, warnings: list):
    """
    Motor currents [A] per side, ``[[(stamp_ns, I), ...], [...]]``, from raw CAN frames.

    The frames are decoded with the node's own codec (``ddmr_twin.drive.can``), configured
    by the ``can.*`` parameters the recording stored in its ``ddmr_twin`` metadata record;
    each current is turned into the wheel's forward sense by ``can.left/right.direction``,
    as the hardware drive does. None (and a warning) when the bag does not say how.
    """
    text = explain.get('parameters')
    if not text:
        warnings.append('raw CAN frames in the bag, but no recorded can.* parameters to '
                        'decode them with: motor currents not rebuilt')
        return None
    try:
        import yaml
        from ddmr_twin.drive.can.codec import CurrentFeedback
        from ddmr_twin.drive.can.settings import can_settings_from_values, create_codec
        parameters = yaml.safe_load(text) or {}
        settings = can_settings_from_values({k: v for k, v in parameters.items()
                                             if k.startswith('can.')})
        codec = create_codec(settings)
    except Exception as err:  # noqa: B902 - any failure here only loses the currents
        warnings.append(f'cannot decode the raw CAN frames ({type(err).__name__}: {err}): '
                        'motor currents not rebuilt')
        return None
    out: list = [[], []]
    bad = 0
    for item in frames:
        stamp = _stamp_ns(item.message, item.log_time_ns)
        try:
            feedback = codec.decode(_Frame(item.message, stamp))
        except Exception:  # noqa: B902 - a malformed frame is skipped, as the drive does
            bad += 1
            continue
        if isinstance(feedback, CurrentFeedback):
            side = feedback.side
            out[side].append((stamp, settings.directions[side] * float(feedback.current)))
    if bad:
        warnings.append(f'{bad} CAN frames did not decode (skipped)')
    if not all(out):
        warnings.append('the raw CAN frames hold no motor current feedback of both motors')
        return None
    return out


def recording_robot(log: 'DriveLog'):
    """Return the robot a ddmr_twin node recorded the bag with (its metadata), or None."""
    text = log.metadata.get('ddmr_twin', {}).get('robot')
    if not text:
        return None
    import yaml
    from ddmr_twin.config import robot_from_mapping
    from ddmr_twin.errors import ConfigError
    try:
        return robot_from_mapping((yaml.safe_load(text) or {}).get('robot'),
                                  f'{log.source} (recorded robot)')
    except (ConfigError, yaml.YAMLError, AttributeError):
        return None


@dataclass(frozen=True)
class RecordedTerrain:
    """The slope and initial heading a ddmr_twin recording says it drove with."""

    slope_primary: float | None     # theta_2p [rad]
    slope_secondary: float | None   # theta_2s [rad]
    initial_heading: float | None   # theta_1 at the first row [rad]
    heading_source: str = ''        # 'ground truth' or 'sim.initial_heading'


def recorded_terrain(log: 'DriveLog') -> RecordedTerrain | None:
    """
    Return the terrain and heading of a ddmr_twin recording, or None for a foreign bag.

    The slopes are the recording robot's terrain (the node's, with ``sim.slope_primary`` /
    ``sim.slope_secondary`` applied); the heading is the true heading of the first row in
    a sim-mode bag (its ``~/ground_truth``), else the node's ``sim.initial_heading`` (the
    heading its inverse model starts from; right when the recording began with the node).
    """
    robot = recording_robot(log)
    if robot is None:
        return None
    heading, source = log.first_heading, 'ground truth'
    if heading is None:
        import yaml
        try:
            parameters = yaml.safe_load(log.metadata.get('ddmr_twin', {}).get(
                'parameters') or '') or {}
            heading = float(parameters.get('sim.initial_heading', 0.0) or 0.0)
        except (yaml.YAMLError, AttributeError, TypeError, ValueError):
            heading = 0.0
        source = 'sim.initial_heading'
    return RecordedTerrain(robot.terrain.slope_primary, robot.terrain.slope_secondary,
                           heading, source)


def _pick_topic(topics: dict, requested: str | None, source: str) -> str:
    if requested is not None:
        if requested not in topics:
            raise LogError(f'{source}: no topic {requested!r} in the bag (topics: '
                           f'{", ".join(sorted(topics)) or "none"})')
        if topics[requested] != JOINT_STATE_TYPE:
            raise LogError(f'{source}: topic {requested!r} is {topics[requested]}, expected '
                           f'{JOINT_STATE_TYPE}')
        return requested
    if topics.get(DEFAULT_TOPIC) == JOINT_STATE_TYPE:
        return DEFAULT_TOPIC
    candidates = sorted(t for t, type_name in topics.items()
                        if type_name == JOINT_STATE_TYPE and t.endswith('joint_states'))
    if not candidates:
        candidates = sorted(t for t, type_name in topics.items() if type_name == JOINT_STATE_TYPE)
    if len(candidates) == 1:
        return candidates[0]
    if not candidates:
        raise LogError(f'{source}: no {JOINT_STATE_TYPE} topic in the bag (topics: '
                       f'{", ".join(sorted(topics)) or "none"})')
    raise LogError(f'{source}: several JointState topics ({", ".join(candidates)}); '
                   'choose one with --topic')


def list_topics(path: str | os.PathLike) -> BagContents:
    """Topics and types of a bag (reads the whole stream, decodes nothing)."""
    contents = BagContents(Path(path), [])
    for _ in iter_messages(path, topics=(), contents=contents):
        pass
    return contents


def _joint_values(values, indices) -> tuple:
    if len(values) <= max(indices):
        return (math.nan, math.nan)
    return (float(values[indices[0]]), float(values[indices[1]]))


def read_drive_log(path: str | os.PathLike, joints: tuple = DEFAULT_JOINTS,
                   topic: str | None = None) -> DriveLog:
    """
    Read the two drive wheels' JointState (and motor currents, where logged) from a bag.

    Raises LogError for an empty bag, a bag without the joints or without usable rows.
    """
    source = str(path)
    contents = BagContents(Path(path), [])
    messages: dict = {}

    truth: list = []

    def selected(name: str, type_name: str) -> bool:
        if type_name == ODOMETRY_TYPE and name.endswith(GROUND_TRUTH_SUFFIX):
            return not truth                # the first one gives the initial heading
        if type_name == JOINT_STATE_TYPE:
            return topic is None or name == topic
        return (
            type_name == CURRENT_TYPE and name.endswith(CURRENT_TOPIC_SUFFIX)) or (
            type_name == CAN_FRAME_TYPE and name.endswith(CAN_RX_SUFFIX))

    for item in iter_messages(path, selected, contents,
                              fast_decoders={JOINT_STATE_TYPE: decode_joint_state}):
        if item.type_name == ODOMETRY_TYPE:
            truth.append(item)
            continue
        messages.setdefault(item.topic, []).append(item)
    if not contents.message_count:
        raise LogError(f'{source}: the bag holds no messages'
                       + (f' ({contents.warnings[0]})' if contents.warnings else ''))
    chosen = _pick_topic(contents.topics, topic, source)
    rows: list = []
    casters: list = []
    currents: list = []
    seen_names: set = set()
    missing_rows = 0
    frames: list = []
    for name in messages:
        if contents.topics[name] == CURRENT_TYPE:
            for item in messages[name]:
                message = item.message
                currents.append((_stamp_ns(message, item.log_time_ns),
                                 float(message.vector.x), float(message.vector.y)))
        elif contents.topics[name] == CAN_FRAME_TYPE:
            frames.extend(messages[name])
    per_side = None
    can_warnings: list = []
    if not currents and frames:
        per_side = can_currents(frames, contents.metadata.get('ddmr_twin', {}), can_warnings)
    for item in messages.get(chosen, []):
        message = item.message
        names = list(message.name)
        seen_names.update(names)
        try:
            indices = (names.index(joints[0]), names.index(joints[1]))
        except ValueError:
            missing_rows += 1
            continue
        stamp = _stamp_ns(message, item.log_time_ns)
        rows.append((stamp, *_joint_values(message.position, indices),
                     *_joint_values(message.velocity, indices),
                     *_joint_values(message.effort, indices)))
        if all(n in names for n in CASTER_JOINTS):
            ci = (names.index(CASTER_JOINTS[0]), names.index(CASTER_JOINTS[1]))
            casters.append(_joint_values(message.position, ci))
        else:
            casters.append((math.nan, math.nan))
    warnings = list(contents.warnings)
    if not rows:
        found = ', '.join(sorted(seen_names)) or 'none'
        raise LogError(f'{source}: topic {chosen!r} has no JointState with the joints '
                       f'{joints[0]}, {joints[1]} (joint names found: {found}); '
                       'choose them with --joints LEFT,RIGHT')
    if missing_rows:
        warnings.append(f'{missing_rows} JointState messages on {chosen} lack the joints '
                        f'{joints[0]}, {joints[1]}: skipped')
    data = np.array(rows, dtype=float)
    stamps = np.array([r[0] for r in rows], dtype=np.int64)
    caster_data = np.array(casters, dtype=float)
    order = np.argsort(stamps, kind='stable')
    stamps, data, caster_data = stamps[order], data[order], caster_data[order]
    keep = np.concatenate([[True], np.diff(stamps) > 0])      # duplicate stamps: first wins
    finite = np.isfinite(data[:, 1:3]).all(axis=1)
    if (~finite).any():
        warnings.append(f'{int((~finite).sum())} rows with non-finite wheel positions skipped')
    keep &= finite
    if (~keep & finite).any():
        warnings.append(f'{int((~keep & finite).sum())} rows with repeated stamps skipped')
    stamps, data, caster_data = stamps[keep], data[keep], caster_data[keep]
    if stamps.size < 2:
        raise LogError(f'{source}: fewer than 2 usable JointState rows for the joints')
    start = int(stamps[0])
    time = (stamps - start) * 1e-9
    current = None
    warnings.extend(can_warnings)
    if per_side is not None and all(len(side) > 1 for side in per_side):
        columns = []
        for side in per_side:
            side.sort()
            ct = (np.array([c[0] for c in side], dtype=np.int64) - start) * 1e-9
            columns.append(np.interp(time, ct, np.array([c[1] for c in side]), left=np.nan,
                                     right=np.nan))
        current = np.column_stack(columns)
    if currents:
        currents.sort()
        ct = (np.array([c[0] for c in currents], dtype=np.int64) - start) * 1e-9
        c = np.array([c[1:] for c in currents], dtype=float)
        c = np.column_stack([ct, c])
        current = np.column_stack([np.interp(time, ct, c[:, 1], left=np.nan, right=np.nan),
                                   np.interp(time, ct, c[:, 2], left=np.nan, right=np.nan)])
    has_casters = np.isfinite(caster_data).all()
    means = contents.metadata.get('ddmr_twin', {}).get('effort') == INTERVAL_MEAN
    heading = None
    if truth:
        q = truth[0].message.pose.pose.orientation
        heading = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    return DriveLog(source, chosen, start, time, data[:, 1:3].copy(), data[:, 3:5].copy(),
                    data[:, 5:7].copy(), current, caster_data if has_casters else None,
                    tuple(warnings), dict(contents.metadata), means, heading)


__all__ = ['BagContents', 'BagMessage', 'bag_files', 'can_currents', 'decode_joint_state',
           'DEFAULT_JOINTS', 'DEFAULT_TOPIC', 'DriveLog', 'INTERVAL_MEAN', 'iter_messages',
           'list_topics', 'read_drive_log', 'recorded_terrain', 'RecordedTerrain',
           'recording_robot']
