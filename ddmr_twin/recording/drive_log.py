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
Reading drive logs from bags (MCAP, rosbag2 sqlite3, ROS 1) into arrays, without rclpy.

A bag is a rosbag2 directory (``metadata.yaml`` plus ``*.mcap`` or ``*.db3`` files), one
``.mcap`` or ``.db3`` file, or a ROS 1 ``.bag`` file. MCAP messages are decoded with
``mcap_ros2`` from the schemas stored in the file, so any robot's
``sensor_msgs/msg/JointState`` works, whatever driver recorded it. MCAP files are read as a
stream: a truncated file (a recorder killed mid-write, no summary section) is
read up to the damage and the loss is reported as a warning.

What the calibration needs per drive wheel (index 0 left W1, 1 right W2):

* ``position`` theta_3, theta_4 [rad], ``velocity`` [rad/s] (NaN where the driver left it
  empty: it is then derived from the positions), ``effort`` = wheel torque [N m];
* ``current`` [A] when the bag also carries motor currents (the node's hardware mode), so
  the measured torque can be rebuilt from current with the motor parameters.

Time is the JointState ``header.stamp`` (sensor time), or the log time where the stamp is
zero. Other topics (currents) are interpolated onto those instants by their own stamps, so
topics logged with different latencies line up. A stamp more than ``CLOCK_STEP_LIMIT``
behind the one before it (in arrival order) is a clock step: the log is split into
monotonic segments there, which follow each other in the returned log with a
``SEGMENT_GAP`` between them (the calibration masks a gap), and a warning says so.

Formats: any bag :mod:`ddmr_twin.recording.bag_messages` reads (MCAP as a stream, rosbag2
sqlite3 and ROS 1 through ``rosbags``); motor currents come from a current topic or, in a
hardware-mode bag, from its raw CAN frames (:mod:`ddmr_twin.recording.can_currents`). This
is the one bag-reading path: ``log``, ``replay`` and ``calibrate`` use it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
from pathlib import Path

from ddmr_twin.errors import LogError
from ddmr_twin.recording.bag_messages import BagContents, iter_messages, message_stamp_ns
from ddmr_twin.recording.can_currents import can_currents
from ddmr_twin.recording.cdr import decode_joint_state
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
CLOCK_STEP_LIMIT = 0.5          # [s] a stamp further behind the one before: a clock step
SEGMENT_GAP = 1.0               # [s] between monotonic segments in the joined log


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
    # rows where a monotonic segment after a clock step begins (time is continued after a
    # SEGMENT_GAP there, so the smoothing and the model see a gap, not the step)
    segment_starts: tuple = ()
    storage: str = ''               # 'mcap', 'sqlite3' or 'rosbag1'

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
    arrival: list = []
    frames: list = []
    for name in messages:
        if contents.topics[name] == CURRENT_TYPE:
            for item in messages[name]:
                message = item.message
                currents.append((message_stamp_ns(message, item.log_time_ns),
                                 float(message.vector.x), float(message.vector.y),
                                 item.log_time_ns))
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
        stamp = message_stamp_ns(message, item.log_time_ns)
        arrival.append(item.log_time_ns)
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
    arrival_ns = np.array(arrival, dtype=np.int64)
    # in arrival (log time) order, a stamp far behind the one before is a clock step: the
    # parts before and after are separate monotonic segments (sorting them would interleave
    # two parts of the drive); a small step back is a reordering, sorted within its segment
    by_arrival = np.argsort(arrival_ns, kind='stable')
    stamps, data, caster_data, arrival_ns = (stamps[by_arrival], data[by_arrival],
                                             caster_data[by_arrival], arrival_ns[by_arrival])
    steps = np.diff(stamps)
    cuts = np.flatnonzero(steps < -int(CLOCK_STEP_LIMIT * 1e9)) + 1
    bounds = [0, *cuts.tolist(), stamps.size]
    if cuts.size:
        worst = float(steps.min()) * 1e-9
        warnings.append(f'time goes backwards {cuts.size} time(s) in {chosen} (the largest '
                        f'step {worst:.3f} s): the log is split into {cuts.size + 1} '
                        f'monotonic segments, joined with a {SEGMENT_GAP:g} s gap (masked, '
                        'not interleaved)')
    parts = []
    repeated = non_finite = 0
    for begin, end in zip(bounds[:-1], bounds[1:]):
        seg = slice(begin, end)
        order = np.argsort(stamps[seg], kind='stable')
        s_stamps, s_data, s_casters = stamps[seg][order], data[seg][order], caster_data[seg][order]
        keep = np.concatenate([[True], np.diff(s_stamps) > 0])  # duplicate stamps: first wins
        finite = np.isfinite(s_data[:, 1:3]).all(axis=1)
        non_finite += int((~finite).sum())
        repeated += int((~keep & finite).sum())
        keep &= finite
        if keep.sum() < 2:
            continue
        parts.append((s_stamps[keep], s_data[keep], s_casters[keep],
                      int(arrival_ns[begin]), int(arrival_ns[end - 1])))
    if non_finite:
        warnings.append(f'{non_finite} rows with non-finite wheel positions skipped')
    if repeated:
        warnings.append(f'{repeated} rows with repeated stamps skipped')
    if not parts:
        raise LogError(f'{source}: fewer than 2 usable JointState rows for the joints')
    start = int(parts[0][0][0])
    times, datas, caster_parts, current_parts, segment_starts = [], [], [], [], []
    offset = 0.0
    warnings.extend(can_warnings)
    if per_side is not None and len(parts) > 1:
        warnings.append('motor currents from raw CAN frames are not used across a clock '
                        'step')
        per_side = None
    rows_so_far = 0
    for k, (p_stamps, p_data, p_casters, first_arrival, last_arrival) in enumerate(parts):
        base = int(p_stamps[0])
        local = (p_stamps - base) * 1e-9
        if k:
            offset = times[-1][-1] + SEGMENT_GAP
            segment_starts.append(rows_so_far)
        times.append(local + offset)
        datas.append(p_data)
        caster_parts.append(p_casters)
        rows_so_far += p_stamps.size
        current_parts.append(_segment_currents(
            currents, per_side, base, local, first_arrival,
            parts[k + 1][3] if k + 1 < len(parts) else None, len(parts) > 1))
    time = np.concatenate(times)
    data = np.concatenate(datas)
    caster_data = np.concatenate(caster_parts)
    current = None if all(c is None for c in current_parts) else np.concatenate([
        c if c is not None else np.full((t.size, 2), np.nan)
        for c, t in zip(current_parts, times)])
    has_casters = np.isfinite(caster_data).all()
    means = contents.metadata.get('ddmr_twin', {}).get('effort') == INTERVAL_MEAN
    heading = None
    if truth:
        q = truth[0].message.pose.pose.orientation
        heading = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    return DriveLog(source, chosen, start, time, data[:, 1:3].copy(), data[:, 3:5].copy(),
                    data[:, 5:7].copy(), current, caster_data if has_casters else None,
                    tuple(warnings), dict(contents.metadata), means, heading,
                    tuple(segment_starts), contents.storage)


def _segment_currents(currents, per_side, base: int, local, first_arrival: int,
                      next_arrival, segmented: bool):
    """Motor currents (n, 2) on one segment's rows (``local`` [s] from ``base`` ns), or None."""
    if currents:
        chosen = [c for c in currents if not segmented or (
            c[3] >= first_arrival and (next_arrival is None or c[3] < next_arrival))]
        if len(chosen) < 2:
            return None
        chosen.sort()
        ct = (np.array([c[0] for c in chosen], dtype=np.int64) - base) * 1e-9
        values = np.array([c[1:3] for c in chosen], dtype=float)
        return np.column_stack([np.interp(local, ct, values[:, j], left=np.nan, right=np.nan)
                                for j in (0, 1)])
    if per_side is not None and all(len(side) > 1 for side in per_side):
        columns = []
        for side in per_side:
            side.sort()
            ct = (np.array([c[0] for c in side], dtype=np.int64) - base) * 1e-9
            columns.append(np.interp(local, ct, np.array([c[1] for c in side]), left=np.nan,
                                     right=np.nan))
        return np.column_stack(columns)
    return None


__all__ = ['DEFAULT_JOINTS', 'DEFAULT_TOPIC', 'DriveLog', 'INTERVAL_MEAN', 'read_drive_log',
           'recorded_terrain', 'RecordedTerrain', 'recording_robot']
