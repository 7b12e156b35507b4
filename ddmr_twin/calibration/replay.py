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
Replay: the node's hardware-mode estimates recomputed from a logged drive.

The same blocks the node runs on every wheel reading (``twin_node._publish_once``) run
here on the logged JointState rows, in order: exact-arc wheel odometry, then
:class:`ddmr_twin.control.tracking.DriveForceTracker` on a
:class:`ddmr_twin.drive.base.WheelStates` built from the row (the node's own code, not a
copy): the inverse model evaluated at the middle of each interval between rows with the
mean accelerations (v3 - v3_last) / dt, the casters following the encoder path
increments, the measured drive force of the interval (a ddmr_twin bag logs each
interval's mean torque, taken as it is; a foreign bag's torque samples give the trapezoid
of the two samples; / r1) and their residual, not evaluated near standstill. With other
robot parameters (a calibrated file) the same log gives other forces: that is how a
calibration is checked.

:func:`ddmr_twin.ros.replay_output.replay_messages` turns the result into the node's
messages (the node's topic table is the ``ros`` layer's); nothing here imports rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from ddmr_twin.calibration.bag import DriveLog
from ddmr_twin.config import RobotParameters
from ddmr_twin.control import WheelOdometry
from ddmr_twin.control.tracking import DriveForceTracker
from ddmr_twin.drive.base import WheelStates
from ddmr_twin.errors import ModelError
from ddmr_twin.model import kernels as k
from ddmr_twin.model import MotorModel
import numpy as np


@dataclass(frozen=True)
class ReplayResult:
    """Per logged row: what the node would have published (index 0 left, 1 right)."""

    log: DriveLog
    robot: RobotParameters
    time: np.ndarray                # (n,) [s]
    pose: np.ndarray                # (n, 5) odometry x, y, yaw, v3, theta_1 dot
    caster_angles: np.ndarray       # (n, 2) theta_5, theta_6 of the inverse model [rad]
    channels: np.ndarray            # (n, N_CHANNELS) the inverse model's sample
    measured_force: np.ndarray      # (n, 2) mean torque / r1 of the interval [N]
    residual: np.ndarray            # (n, 2) measured - model [N]; NaN near standstill
    electrical_power: np.ndarray    # (n,) [W] (from currents, or modelled from torque)
    mechanical_power: np.ndarray    # (n,) [W]
    energy: np.ndarray              # (n, 2) mechanical, electrical [J]

    @property
    def model_force(self) -> np.ndarray:
        return self.channels[:, [k.C_F1, k.C_F2]]

    def summary(self) -> dict:
        """
        RMS and mean residual per wheel, peak forces, smallest traction margin.

        The residual statistics use the intervals where the node evaluates the residual
        (:class:`DriveForceTracker`: both drive wheel rims and both caster king pins faster
        than twice ``robot.model.standstill_speed`` at both ends; at rest static friction
        holds any torque up to breakaway).
        """
        residual = self.residual
        r = residual[np.isfinite(residual).all(axis=1)]
        margins = self.channels[:, [k.C_MARGIN_LEFT, k.C_MARGIN_RIGHT]]
        return {
            'robot': self.robot.name, 'source': self.log.source, 'samples': int(self.time.size),
            'residual_samples': int(r.shape[0]),
            'duration': float(self.time[-1] - self.time[0]) if self.time.size else 0.0,
            'residual_rms': [float(np.sqrt(np.mean(r[:, s] ** 2))) if r.size else math.nan
                             for s in (0, 1)],
            'residual_mean': [float(np.mean(r[:, s])) if r.size else math.nan for s in (0, 1)],
            'peak_model_force': [float(np.nanmax(np.abs(self.model_force[:, s])))
                                 for s in (0, 1)],
            'peak_measured_force': [float(np.nanmax(np.abs(self.measured_force[:, s])))
                                    if np.isfinite(self.measured_force[:, s]).any()
                                    else math.nan for s in (0, 1)],
            'min_traction_margin': float(np.nanmin(margins)),
            'final_pose': [float(v) for v in self.pose[-1, :3]],
        }


def replay(log: DriveLog, robot: RobotParameters, initial_heading: float = 0.0) -> ReplayResult:
    """
    Run the node's estimation chain over every row of ``log``.

    The inverse model's casters start at the logged swivel angles of the first row when
    the bag has them (a ddmr_twin node in hardware mode logs its tracker's angles, so a
    recording started later resumes the node's state), else at 0 like the node's. A row
    the model refuses (non-finite values: the node skips such a reading) gets NaN.
    """
    wheels = robot.drive_wheels
    odometry = WheelOdometry(wheels.radius, wheels.track_width)
    casters = (0.0, 0.0)
    if log.caster_angles is not None and np.isfinite(log.caster_angles[0]).all():
        casters = tuple(float(c) for c in log.caster_angles[0])
    tracker = DriveForceTracker(robot, initial_heading, casters)
    motor = MotorModel(robot.motor)
    n = log.time.size
    velocity = log.velocity.copy()
    if not log.has_velocity:        # a driver without speeds: differences of the angles
        velocity = np.gradient(log.position, log.time, axis=0)
    effort = log.effort
    pose = np.empty((n, 5))
    caster_angles = np.empty((n, 2))
    channels = np.full((n, k.N_CHANNELS), math.nan)
    measured = np.full((n, 2), math.nan)
    residual = np.full((n, 2), math.nan)
    impulse = None
    last_ns = None
    segment_starts = set(log.segment_starts)
    for i in range(n):
        position = (float(log.position[i, 0]), float(log.position[i, 1]))
        speeds = (float(velocity[i, 0]), float(velocity[i, 1]))
        p = odometry.update(*position, *speeds)
        pose[i] = (p.x, p.y, p.yaw, p.linear, p.angular)
        stamp_ns = log.start_ns + int(round(log.time[i] * 1e9))
        torque = (float(effort[i, 0]), float(effort[i, 1]))
        if log.interval_means:
            # the row's effort is the mean over the interval since the previous row: its
            # impulse, so the tracker takes it as the node did
            span = 0.0 if last_ns is None else (stamp_ns - last_ns) * 1e-9
            if not (math.isfinite(torque[0]) and math.isfinite(torque[1])):
                impulse = None      # unknown: this interval has no force, the next restarts
            elif impulse is None:
                impulse = (0.0, 0.0)
            else:
                impulse = tuple(impulse[s] + torque[s] * span for s in (0, 1))
        last_ns = stamp_ns
        states = WheelStates(stamp_ns, position, speeds, torque, (0.0, 0.0),
                             effort_impulse=impulse)
        try:
            tracked = tracker.update(states)
        except ModelError:
            caster_angles[i] = tracker.caster_angles
            continue
        channels[i] = tracked.values
        if i in segment_starts:
            continue        # the interval across a clock step's gap is not a measurement
        measured[i] = tracked.measured_force
        if tracked.residual is not None:
            residual[i] = tracked.residual
        caster_angles[i] = tracker.caster_angles
    mechanical = effort[:, 0] * velocity[:, 0] + effort[:, 1] * velocity[:, 1]
    if log.current is not None:
        current = log.current
    else:
        current = np.column_stack([motor.current_from_wheel_torque(
            np.nan_to_num(effort[:, s]), s, velocity[:, s]) for s in (0, 1)])
    electrical = sum(motor.power_from_current(current[:, s], velocity[:, s]) for s in (0, 1))
    energy = np.zeros((n, 2))
    if n > 1:
        dts = np.diff(log.time)
        for j, power in enumerate((np.nan_to_num(mechanical), np.nan_to_num(electrical))):
            energy[1:, j] = np.cumsum(0.5 * dts * (power[1:] + power[:-1]))
    return ReplayResult(log, robot, log.time.copy(), pose, caster_angles, channels, measured,
                        residual, np.asarray(electrical, dtype=float), mechanical, energy)


def resolve_topic(name: str, namespace: str = '', node: str = 'ddmr_twin') -> str:
    """Return the absolute name of a node topic (``~/x``: ``/<ns>/<node>/x``)."""
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    if name.startswith('/'):
        return name
    if name.startswith('~/'):
        return f'{ns}/{node}/{name[2:]}'
    return f'{ns}/{name}'


__all__ = ['replay', 'ReplayResult', 'resolve_topic']
