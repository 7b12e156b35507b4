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

from collections import deque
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
    """
    Integrates the pose from the wheel angles theta_3, theta_4 [rad].

    As diff_drive_controller: each wheel has its own radius (``wheel_radius`` times the
    side's multiplier), the pose may come from the wheel angles (:meth:`update`), from the
    wheel speeds times dt (:meth:`update_from_velocity`, ``position_feedback: false``) or
    from the command (:meth:`update_open_loop`); the published twist is the mean of the
    last ``rolling_window`` readings.
    """

    def __init__(self, wheel_radius: float, wheel_separation: float,
                 left_radius: float | None = None, right_radius: float | None = None,
                 rolling_window: int = 1) -> None:
        self.wheel_radius = float(wheel_radius)         # r1 [m]
        self.set_geometry(wheel_separation, left_radius, right_radius)
        self.rolling_window = max(1, int(rolling_window))
        self._twists: deque = deque(maxlen=self.rolling_window)
        self._last_angles = None
        self.pose = OdometryPose()

    def set_geometry(self, wheel_separation: float, left_radius: float | None = None,
                     right_radius: float | None = None) -> None:
        """Separation 2 L2 and the wheel radii [m] (None: ``wheel_radius``), from now on."""
        self.wheel_separation = float(wheel_separation)  # 2 L2 [m]
        self.left_radius = self.wheel_radius if left_radius is None else float(left_radius)
        self.right_radius = self.wheel_radius if right_radius is None else float(right_radius)

    def reset(self) -> None:
        """Pose back to zero; the next reading is the new reference."""
        self._last_angles = None
        self._twists.clear()
        self.pose = OdometryPose()

    def update(self, angle_left: float, angle_right: float, speed_left: float,
               speed_right: float) -> OdometryPose:
        """Advance to the wheel angles [rad]; the twist comes from the wheel speeds [rad/s]."""
        rl, rr = self.left_radius, self.right_radius
        linear = (rl * speed_left + rr * speed_right) / 2.0
        angular = (rr * speed_right - rl * speed_left) / self.wheel_separation
        ds = d_yaw = 0.0
        if self._last_angles is not None:
            d_left = rl * (angle_left - self._last_angles[0])
            d_right = rr * (angle_right - self._last_angles[1])
            ds = (d_left + d_right) / 2.0
            d_yaw = (d_right - d_left) / self.wheel_separation
        self._last_angles = (angle_left, angle_right)
        return self._advance(ds, d_yaw, linear, angular)

    def update_from_velocity(self, speed_left: float, speed_right: float,
                             dt: float) -> OdometryPose:
        """Advance by the wheel speeds [rad/s] held over ``dt`` [s] (no angle feedback)."""
        rl, rr = self.left_radius, self.right_radius
        linear = (rl * speed_left + rr * speed_right) / 2.0
        angular = (rr * speed_right - rl * speed_left) / self.wheel_separation
        return self._advance(linear * dt, angular * dt, linear, angular)

    def update_open_loop(self, linear: float, angular: float, dt: float) -> OdometryPose:
        """Advance by the commanded (v3 [m/s], w [rad/s]) held over ``dt`` [s]."""
        return self._advance(linear * dt, angular * dt, linear, angular)

    def _advance(self, ds: float, d_yaw: float, linear: float,
                 angular: float) -> OdometryPose:
        p = self.pose
        x, y, yaw = p.x, p.y, p.yaw
        if abs(d_yaw) < 1e-9:
            x += ds * math.cos(yaw + 0.5 * d_yaw)
            y += ds * math.sin(yaw + 0.5 * d_yaw)
        else:
            radius = ds / d_yaw
            x += radius * (math.sin(yaw + d_yaw) - math.sin(yaw))
            y -= radius * (math.cos(yaw + d_yaw) - math.cos(yaw))
        yaw = math.atan2(math.sin(yaw + d_yaw), math.cos(yaw + d_yaw))
        self._twists.append((linear, angular))
        if self.rolling_window > 1:
            count = len(self._twists)
            linear = sum(t[0] for t in self._twists) / count
            angular = sum(t[1] for t in self._twists) / count
        self.pose = OdometryPose(x, y, yaw, linear, angular)
        return self.pose
