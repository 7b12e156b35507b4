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
The measured drive forces against the inverse model, one interval between readings at a time.

Each drive reading closes an interval of length dt. Over it the drive force impulse is
known exactly (the drive integrates its wheel torques; a drive that only samples them gets
the trapezoid of two samples), and so is the momentum change: the mean acceleration is
(v3 - v3_last) / dt, the encoder increments give the exact path. The interval's mean wheel
torques and motor currents are what the node publishes as the wheels' effort and motor
currents. The inverse model
(3.36)/(3.37) is evaluated at the interval's middle with those means
(:meth:`ddmr_twin.model.InverseDynamicsTracker.update_interval`), so measured and model
describe the same interval: no differentiation lag and no aliasing of the PI loops' torque
ripple. At standstill (a drive wheel's rim or a caster's king pin slower than twice
``robot.model.standstill_speed`` at either end) static friction holds any torque up to
breakaway, and the residual is not evaluated.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import math

from ddmr_twin.config import RobotParameters
from ddmr_twin.control.readings import WheelStates
from ddmr_twin.model import InverseDynamicsTracker
from ddmr_twin.model.channels import channel_index

_F1, _F2 = channel_index('F1'), channel_index('F2')


@dataclass(frozen=True)
class TrackedInterval:
    """The model and the measurement over one interval."""

    dt: float                   # [s] (0 for the first reading)
    values: object              # channel values of the model sample (numpy array)
    measured_force: tuple       # mean drive forces F1, F2 from the wheel torques [N]
    residual: tuple | None      # measured - model [N]; None at standstill
    speed: float                # v3 at the end of the interval [m/s]
    yaw_rate: float             # theta_1 dot at the end [rad/s]
    mean_torque: tuple = (0.0, 0.0)     # the interval's mean wheel torques [N m]
    mean_current: tuple = (0.0, 0.0)    # the interval's mean motor currents [A]


class DriveForceTracker:
    """Feeds wheel readings to the inverse model and compares the drive forces."""

    def __init__(self, robot: RobotParameters, initial_heading: float = 0.0,
                 caster_angles: tuple = (0.0, 0.0)) -> None:
        self.tracker = InverseDynamicsTracker(robot, initial_heading, caster_angles)
        self.set_robot(robot)
        self._last: WheelStates | None = None
        self._last_interval: TrackedInterval | None = None

    def set_robot(self, robot: RobotParameters) -> None:
        self.tracker.set_robot(robot)
        wheels = robot.drive_wheels
        self.radius = wheels.radius             # r1 [m]
        self.half_track = wheels.half_track     # L2 [m]
        self.standstill_speed = robot.model.standstill_speed
        self.caster_wheel_base = robot.casters.wheel_base      # d3 [m]
        self.caster_half_track = robot.casters.half_track      # L3 [m]

    @property
    def caster_angles(self) -> tuple:
        return self.tracker.caster_angles

    def _twist(self, speeds) -> tuple:
        r = self.radius
        return (r * (speeds[0] + speeds[1]) / 2.0,
                r * (speeds[1] - speeds[0]) / (2.0 * self.half_track))

    def _moving(self, speeds) -> bool:
        """
        Tell whether both wheel rims and both caster king pins move clearly (2 eps).

        Below the standstill speed eps the model's stiction regularisation (the sign made
        linear within +-eps) changes steeply within one interval, so the interval mean is
        not the model at the mean; twice eps keeps the residual out of that band.
        """
        limit = 2.0 * self.standstill_speed
        if min(abs(speeds[0]), abs(speeds[1])) * self.radius < limit:
            return False
        speed, yaw_rate = self._twist(speeds)
        for lateral in (self.caster_half_track, -self.caster_half_track):
            if math.hypot(speed - lateral * yaw_rate, self.caster_wheel_base * yaw_rate) < limit:
                return False
        return True

    def update(self, states: WheelStates) -> TrackedInterval:
        """
        Close the interval since the last reading; raise ModelError on bad input.

        A reading with the stamp of the previous one (the drive has nothing new yet) closes
        no interval: it returns the previous interval's model and forces again, with
        ``dt = 0`` and no residual (it was counted once), rather than an instant sample
        with zero accelerations that would differ from what was just published under the
        same stamp.
        """
        if self._last is not None and self._last_interval is not None \
                and states.stamp_ns == self._last.stamp_ns:
            return dataclasses.replace(self._last_interval, dt=0.0, residual=None)
        interval = self._close_interval(states)
        self._last_interval = interval
        return interval

    def _close_interval(self, states: WheelStates) -> TrackedInterval:
        last, self._last = self._last, states
        speed, yaw_rate = self._twist(states.velocity)
        r = self.radius
        dt = 0.0 if last is None else (states.stamp_ns - last.stamp_ns) * 1e-9
        if dt <= 0.0:
            # the first reading, or the clock went back: an instant sample, no interval
            samples = self.tracker.update(0.0, speed, yaw_rate, 0.0, 0.0)
            force = (states.effort[0] / r, states.effort[1] / r)
            return TrackedInterval(0.0, samples.values, force, None, speed, yaw_rate,
                                   tuple(states.effort), tuple(states.current))
        d_left = r * (states.position[0] - last.position[0])
        d_right = r * (states.position[1] - last.position[1])
        samples = self.tracker.update_interval(
            dt, speed, yaw_rate, 0.5 * (d_left + d_right),
            (d_right - d_left) / (2.0 * self.half_track))
        torque = _interval_mean(states.effort_impulse, last.effort_impulse, dt)
        if torque is None:
            torque = tuple(0.5 * (states.effort[i] + last.effort[i]) for i in (0, 1))
        current = _interval_mean(states.current_impulse, last.current_impulse, dt)
        if current is None:
            current = tuple(states.current)
        force = (torque[0] / r, torque[1] / r)
        values = samples.values
        residual = None
        if self._moving(states.velocity) and self._moving(last.velocity):
            residual = (force[0] - float(values[_F1]), force[1] - float(values[_F2]))
        return TrackedInterval(dt, values, force, residual, speed, yaw_rate, torque, current)


def _interval_mean(integral, last_integral, dt: float):
    """Mean of a quantity over ``dt`` from its running integrals, or None without them."""
    if integral is None or last_integral is None:
        return None
    return tuple((integral[i] - last_integral[i]) / dt for i in (0, 1))
