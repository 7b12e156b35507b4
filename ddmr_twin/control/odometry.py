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
Wheel odometry with exact arc integration (REP-105 ``odom`` -> ``base_link``).

Between two encoder readings each wheel is assumed to turn at constant speed, so point A
moves on a circular arc of length ``ds = r1 (d_theta3 + d_theta4) / 2`` and turns by
``d_yaw = r1 (d_theta4 - d_theta3) / (2 L2)``; the pose update is the exact arc::

    x += ds / d_yaw (sin(yaw + d_yaw) - sin(yaw))
    y -= ds / d_yaw (cos(yaw + d_yaw) - cos(yaw))

(second-order Runge-Kutta in the limit ``d_yaw -> 0``).
"""

from __future__ import annotations

from dataclasses import dataclass
import math


@dataclass(frozen=True)
class OdometryPose:
    """Pose and twist of ``base_link`` in ``odom``."""

    x: float = 0.0              # [m]
    y: float = 0.0              # [m]
    yaw: float = 0.0            # [rad]
    linear: float = 0.0         # v3 [m/s]
    angular: float = 0.0        # theta_1 dot [rad/s]


class WheelOdometry:
    """Integrates the pose from the wheel angles theta_3, theta_4 [rad]."""

    def __init__(self, wheel_radius: float, wheel_separation: float) -> None:
        self.wheel_radius = float(wheel_radius)         # r1 [m]
        self.wheel_separation = float(wheel_separation)  # 2 L2 [m]
        self._last_angles = None
        self.pose = OdometryPose()

    def reset(self) -> None:
        """Pose back to zero; the next reading is the new reference."""
        self._last_angles = None
        self.pose = OdometryPose()

    def update(self, angle_left: float, angle_right: float, speed_left: float,
               speed_right: float) -> OdometryPose:
        """Advance to the wheel angles [rad]; the twist comes from the wheel speeds [rad/s]."""
        r, b = self.wheel_radius, self.wheel_separation
        linear = r * (speed_left + speed_right) / 2.0
        angular = r * (speed_right - speed_left) / b
        p = self.pose
        x, y, yaw = p.x, p.y, p.yaw
        if self._last_angles is not None:
            d_left = angle_left - self._last_angles[0]
            d_right = angle_right - self._last_angles[1]
            ds = r * (d_left + d_right) / 2.0
            d_yaw = r * (d_right - d_left) / b
            if abs(d_yaw) < 1e-9:
                x += ds * math.cos(yaw + 0.5 * d_yaw)
                y += ds * math.sin(yaw + 0.5 * d_yaw)
            else:
                radius = ds / d_yaw
                x += radius * (math.sin(yaw + d_yaw) - math.sin(yaw))
                y -= radius * (math.cos(yaw + d_yaw) - math.cos(yaw))
            yaw = math.atan2(math.sin(yaw + d_yaw), math.cos(yaw + d_yaw))
        self._last_angles = (angle_left, angle_right)
        self.pose = OdometryPose(x, y, yaw, linear, angular)
        return self.pose
