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
The limits the CAN drive puts on its set-points: the release ramp and Set_Limits.

The release ramp's acceleration is the node's linear and angular acceleration limits
together, at the wheels; Set_Limits (ODrive, sent with each arming request) are the node's
velocity limits with ``VELOCITY_LIMIT_MARGIN``, at the motor, and the current of the robot
file's peak torque.
"""

from __future__ import annotations

import math

from ddmr_twin.config import RobotParameters
from ddmr_twin.drive.can.units import current_from_wheel_torque, motor_revolutions

DEFAULT_LINEAR_ACCELERATION = 0.5   # [m/s^2] the node's linear.x.max_acceleration default
VELOCITY_LIMIT_MARGIN = 1.25    # Set_Limits: the node's top wheel speed times this


def speed_up(previous: float, target: float, step: float) -> float:
    """Return ``target`` with its speed at most ``step`` above ``previous``'s (same sense)."""
    if target * previous < 0.0:     # reversing: from standstill
        previous = 0.0
    if abs(target) <= abs(previous):
        return target
    return math.copysign(min(abs(target), abs(previous) + step), target)


def release_acceleration(robot: RobotParameters, acceleration_limits: tuple | None) -> float:
    """
    Return the release ramp's wheel acceleration [rad/s^2] (see the module).

    The node's linear and angular acceleration limits together, (a + b/2 alpha) / r.
    """
    linear, angular = acceleration_limits or (math.nan, math.nan)
    if not (math.isfinite(linear) and linear > 0.0):
        linear = DEFAULT_LINEAR_ACCELERATION
    if not (math.isfinite(angular) and angular >= 0.0):
        angular = 0.0
    wheels = robot.drive_wheels
    return (linear + wheels.half_track * angular) / wheels.radius


def setpoint_limits(robot: RobotParameters, velocity_limits: tuple | None) -> tuple | None:
    """
    Return Set_Limits per side at arming (ODrive): (velocity [rev/s], current [A]).

    The node's velocity limits with a margin, at the motor, and the current of the robot
    file's peak torque; None without a velocity limit.
    """
    linear, angular = velocity_limits or (math.nan, math.nan)
    angular = angular if math.isfinite(angular) else 0.0
    if not (math.isfinite(linear) and linear > 0.0):
        return None
    wheels = robot.drive_wheels
    wheel_speed = (linear + wheels.half_track * abs(angular)) / wheels.radius
    motor = robot.motor
    return tuple((VELOCITY_LIMIT_MARGIN * motor_revolutions(wheel_speed, motor.gear_ratio, 1),
                  current_from_wheel_torque(motor, side, motor.wheel_peak_torque, 1.0))
                 for side in (0, 1))
