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
Synthetic drive logs: the sim drive's physics as a "true" robot, sampled like a real log.

For tests and benchmarks of the calibration: a robot whose parameters differ from the
nominal file drives a command profile through the same PI wheel loops, motor limit and
forward model as the node's sim drive (:class:`ddmr_twin.drive.sim.SimDrive`, stepped
without its thread); the wheel states are sampled at ``sample_rate`` with Gaussian sensor
noise and written as a ``sensor_msgs/msg/JointState`` bag. A per-wheel ``torque_scale``
makes the logged effort differ from the applied torque (``effort = applied / scale``), as
a wrongly scaled torque-current relation would.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ddmr_twin.calibration.bag import DEFAULT_JOINTS, DriveLog
from ddmr_twin.config import RobotParameters
import numpy as np

CONTROL_RATE = 100.0            # [Hz] set-point updates, as the node's command gate


@dataclass(frozen=True)
class Segment:
    """Hold a commanded forward speed [m/s] and yaw rate [rad/s] for ``duration`` [s]."""

    duration: float
    speed: float
    yaw_rate: float


def mixed_profile(seed: int = 0, duration: float = 60.0, top_speed: float = 0.6,
                  top_yaw_rate: float = 0.8, turning: bool = True) -> list:
    """
    Return a calibration drive: standstill, straight runs forward and back, arcs, spins.

    Random segment lengths and levels (``seed``) so that accelerations, braking, reverse
    driving and curvature changes all appear; ``turning = False`` drives straight only.
    """
    rng = np.random.default_rng(seed)
    segments = [Segment(1.5, 0.0, 0.0)]
    total = 1.5
    while total < duration:
        kind = rng.integers(0, 5 if turning else 2)
        length = float(rng.uniform(2.0, 4.5))
        speed = float(rng.uniform(0.3, 1.0) * top_speed)
        if kind == 0:
            segment = Segment(length, speed, 0.0)
        elif kind == 1:
            segment = Segment(length, -0.7 * speed, 0.0) if rng.random() < 0.4 \
                else Segment(length, speed * 1.3, 0.0)
        elif kind == 2:
            segment = Segment(length, speed, float(rng.choice([-1, 1]) * rng.uniform(0.3, 1.0)
                                                   * top_yaw_rate))
        elif kind == 3:
            segment = Segment(length, 0.0, float(rng.choice([-1, 1]) * rng.uniform(0.5, 1.0)
                                                 * top_yaw_rate))
        else:
            segment = Segment(length, 0.5 * speed, float(rng.uniform(-1, 1) * top_yaw_rate))
        segments.append(segment)
        total += segment.duration
        if rng.random() < 0.25:
            segments.append(Segment(1.0, 0.0, 0.0))      # standstill periods
            total += 1.0
    segments.append(Segment(2.0, 0.0, 0.0))
    return segments


def command_series(segments: list, accel: float = 0.5, yaw_accel: float = 1.5,
                   rate: float = CONTROL_RATE) -> np.ndarray:
    """(n, 2) commanded (speed, yaw rate) at ``rate``, ramped with the acceleration limits."""
    targets = np.concatenate([np.tile([[s.speed, s.yaw_rate]], (int(round(s.duration * rate)), 1))
                              for s in segments])
    out = np.empty_like(targets)
    current = np.zeros(2)
    limits = np.array([accel, yaw_accel]) / rate
    for i, target in enumerate(targets):
        current = current + np.clip(target - current, -limits, limits)
        out[i] = current
    return out


@dataclass(frozen=True)
class SyntheticDrive:
    """A synthetic log and what the truth was."""

    log: DriveLog
    true_effort: np.ndarray         # (n, 2) applied wheel torques at the samples [N m]
    true_velocity: np.ndarray       # (n, 2) wheel speeds without noise [rad/s]
    true_caster_angles: np.ndarray  # (n, 2) theta_5, theta_6 [rad]
    true_current: np.ndarray        # (n, 2) the motor law's currents, interval means [A]


def synthesize(robot: RobotParameters, commands: np.ndarray, sample_rate: float = 50.0,
               velocity_noise: float = 0.0, effort_noise: float = 0.0,
               torque_scale: tuple = (1.0, 1.0), seed: int = 0, physics_rate: float = 1000.0,
               controller_bandwidth: float = 10.0, start_ns: int = 1_700_000_000_000_000_000,
               initial_heading: float = 0.0) -> SyntheticDrive:
    """
    Drive ``robot`` (the truth) with ``commands`` (at CONTROL_RATE) and sample its wheels.

    The logged effort (and ``true_current``) of a sample is the mean over the interval
    since the previous sample (the first: the instant), as the node logs it.
    ``velocity_noise`` [rad/s] and ``effort_noise`` [N m] are the standard deviations of
    the white noise added to the logged wheel speeds and torques.
    """
    from ddmr_twin.drive.sim import SimDrive

    rng = np.random.default_rng(seed)
    drive = SimDrive(robot, physics_rate=physics_rate, controller_bandwidth=controller_bandwidth,
                     initial_heading=initial_heading, threaded=False,
                     setpoint_period=1.0 / CONTROL_RATE)
    drive.open()
    ticks_per_sample = int(round(physics_rate / sample_rate))
    ticks_per_command = int(round(physics_rate / CONTROL_RATE))
    r1 = robot.drive_wheels.radius
    l2 = robot.drive_wheels.half_track
    # set-points step once per control period, as the node's command gate sends them (the
    # sim drive's loops ramp each step over the period); the logged effort and current are
    # the means over each sample interval, as the node logs them
    v, w = commands[:, 0], commands[:, 1]
    left, right = (v - l2 * w) / r1, (v + l2 * w) / r1
    total_ticks = len(commands) * ticks_per_command
    rows = []
    last = None
    for tick in range(total_ticks + 1):
        if tick % ticks_per_command == 0:
            i = min(tick // ticks_per_command, len(commands) - 1)
            drive.set_wheel_velocities(float(left[i]), float(right[i]))
        if tick % ticks_per_sample == 0:
            state = drive.read()
            if last is None:
                torque, current = state.effort, state.current
            else:
                span = (tick - last[0]) / physics_rate
                torque = [(state.effort_impulse[s] - last[1][s]) / span for s in (0, 1)]
                current = [(state.current_impulse[s] - last[2][s]) / span for s in (0, 1)]
            last = (tick, state.effort_impulse, state.current_impulse)
            rows.append((tick / physics_rate, *state.position, *state.velocity,
                         *torque, *state.ground_truth.caster_angles, *current))
        drive.advance(1)
    drive.close()
    data = np.array(rows)
    n = data.shape[0]
    time = data[:, 0]
    velocity = data[:, 3:5] + velocity_noise * rng.standard_normal((n, 2))
    effort = data[:, 5:7] / np.asarray(torque_scale, dtype=float) \
        + effort_noise * rng.standard_normal((n, 2))
    log = DriveLog('synthetic', '/joint_states', int(start_ns), time, data[:, 1:3].copy(),
                   velocity, effort, None, None, (), {}, True)
    return SyntheticDrive(log, data[:, 5:7].copy(), data[:, 3:5].copy(), data[:, 7:9].copy(),
                          data[:, 9:11].copy())


def joint_state_messages(log: DriveLog, joints: tuple = DEFAULT_JOINTS):
    """Yield (stamp_ns, JointState as a dict) for each row of ``log``."""
    for i in range(log.time.size):
        stamp = log.start_ns + int(round(log.time[i] * 1e9))
        yield stamp, {
            'header': {'stamp': {'sec': stamp // 1_000_000_000,
                                 'nanosec': stamp % 1_000_000_000},
                       'frame_id': ''},
            'name': list(joints),
            'position': [float(v) for v in log.position[i]],
            'velocity': [float(v) for v in log.velocity[i]],
            'effort': [float(v) for v in log.effort[i]],
        }


def write_joint_state_bag(directory: str | Path, name: str, log: DriveLog,
                          topic: str = '/joint_states', joints: tuple = DEFAULT_JOINTS) -> Path:
    """
    Write ``log`` as a rosbag2 MCAP bag ``directory/name`` (JointState only); its path.

    A log of interval means says so in the bag's ``ddmr_twin`` metadata, as the node does.
    """
    from ddmr_twin.calibration.bag import INTERVAL_MEAN
    from ddmr_twin.recording import BagWriter

    metadata = {'effort': INTERVAL_MEAN} if log.interval_means else None
    writer = BagWriter(directory, name, metadata=metadata)
    try:
        for stamp, message in joint_state_messages(log, joints):
            writer.write(topic, 'sensor_msgs/msg/JointState', message, stamp)
    finally:
        writer.close()
    return Path(directory) / name


def drive_speeds(log: DriveLog, robot: RobotParameters) -> tuple:
    """(v3, theta_1 dot) [m/s, rad/s] of the logged wheel speeds, (3.18)-(3.21)."""
    r1 = robot.drive_wheels.radius
    l2 = robot.drive_wheels.half_track
    left, right = log.velocity[:, 0], log.velocity[:, 1]
    return r1 * (left + right) / 2.0, r1 * (right - left) / (2.0 * l2)


__all__ = ['command_series', 'drive_speeds', 'joint_state_messages', 'mixed_profile',
           'Segment', 'synthesize', 'SyntheticDrive', 'write_joint_state_bag']
