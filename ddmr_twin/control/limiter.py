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
Velocity, acceleration and jerk limits with the semantics of ros2_control's diff_drive_controller.

Jazzy's diff_drive_controller (ros-controls/ros2_controllers, branch jazzy,
``diff_drive_controller/include/diff_drive_controller/speed_limiter.hpp``) delegates to
``control_toolbox::RateLimiter`` (ros-controls/control_toolbox, branch jazzy,
``control_toolbox/include/control_toolbox/rate_limiter.hpp``); this module follows that
file. A limit set to NaN is disabled; the jerk limit acts first, then the acceleration
limit, then the velocity limit, on the last two outputs v0, v1::

    if (dv - dv0) (v - v0) > 0:     (only while the acceleration grows, control_toolbox #240)
        v = v0 + dv0 + clamp(dv - dv0, -max_jerk dt^2, max_jerk dt^2)
    v = v0 + clamp(v - v0, -max_deceleration dt, max_acceleration dt)   (moving forward)
    v = clamp(v, min_velocity, max_velocity)

with dv = v - v0 and dv0 = v0 - v1. One departure for steps of unequal length: dv0 is the
last step's acceleration times this step's dt, (v0 - v1) dt / dt_last, which is v0 - v1 for
equal steps. control_toolbox's raw v0 - v1 carries the increment of one long step (a stalled
thread, a coarse ``/clock``) into every later step: after one 100 ms step in a 10 ms ramp
the jerk-limited speed would run 70 % ahead of j t^2 / 2. Acceleration means speeding up (|v|
grows),
deceleration slowing down (|v| shrinks), so the same limits hold in reverse.
``min_velocity`` NaN means ``-max_velocity``.

A step of length dt = 0 holds the output, as ``RateLimiter::limit`` does (its acceleration
clamp is then [0, 0]): a clock that does not advance (``use_sim_time`` with a paused or
absent ``/clock``) cannot make the command jump. Unlike diff_drive_controller, which also
shifts its two-sample history on such a step, a zero-length step leaves the memory as it
is, so the jerk limit's acceleration estimate survives it.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from ddmr_twin.errors import ConfigError


def _enabled(limit: float) -> bool:
    return not math.isnan(limit)


@dataclass(frozen=True)
class AxisLimits:
    """Limits of one axis (``linear.x`` [m/s, m/s^2, m/s^3] or ``angular.z`` [rad/s ...])."""

    max_velocity: float = math.nan
    min_velocity: float = math.nan
    max_acceleration: float = math.nan
    max_deceleration: float = math.nan
    max_jerk: float = math.nan

    def validated(self, prefix: str) -> 'AxisLimits':
        """Return self, or raise ConfigError naming ``prefix.<limit>``."""
        for name in ('max_velocity', 'max_acceleration', 'max_deceleration', 'max_jerk'):
            value = getattr(self, name)
            if not isinstance(value, float) or not (math.isnan(value) or 0.0 <= value < math.inf):
                raise ConfigError(f'{prefix}.{name} = {value!r}: allowed range is [0, inf) '
                                  'or NaN (no limit)')
        low = self.min_velocity
        if not isinstance(low, float) or not (math.isnan(low) or -math.inf < low <= 0.0):
            raise ConfigError(f'{prefix}.min_velocity = {low!r}: allowed range is (-inf, 0] '
                              'or NaN (-max_velocity)')
        return self

    @property
    def lower_velocity(self) -> float:
        if _enabled(self.min_velocity):
            return self.min_velocity
        return -self.max_velocity if _enabled(self.max_velocity) else -math.inf

    @property
    def upper_velocity(self) -> float:
        return self.max_velocity if _enabled(self.max_velocity) else math.inf


class SpeedLimiter:
    """Limits one axis of a velocity command, remembering the last two outputs."""

    def __init__(self, limits: AxisLimits) -> None:
        self.limits = limits
        self.previous = 0.0         # v0, the last output
        self.before_previous = 0.0  # v1, the output before it
        self.previous_dt = 0.0      # length of the step from v1 to v0 [s] (0: none yet)

    def reset(self, value: float = 0.0) -> None:
        self.previous = self.before_previous = float(value)
        self.previous_dt = 0.0

    def limit_velocity(self, value: float) -> float:
        return min(max(value, self.limits.lower_velocity), self.limits.upper_velocity)

    def limit_acceleration(self, value: float, dt: float) -> float:
        lim = self.limits
        v0 = self.previous
        dv = value - v0
        speeding_up = (dv > 0.0 and v0 >= 0.0) or (dv < 0.0 and v0 <= 0.0)
        bound = lim.max_acceleration if speeding_up else lim.max_deceleration
        if not _enabled(bound):
            return value
        step = bound * dt
        return v0 + max(-step, min(step, dv))

    def limit_jerk(self, value: float, dt: float) -> float:
        if not _enabled(self.limits.max_jerk):
            return value
        v0, v1 = self.previous, self.before_previous
        dv = value - v0
        dv0 = v0 - v1
        if self.previous_dt > 0.0:
            dv0 *= dt / self.previous_dt    # the last step's acceleration over this dt
        change = dv - dv0
        if change * dv <= 0.0:
            return value        # the acceleration shrinks: no jerk limit (control_toolbox #240)
        bound = self.limits.max_jerk * dt * dt
        return v0 + dv0 + max(-bound, min(bound, change))

    def step(self, target: float, dt: float) -> float:
        """
        Return the limited command for ``target`` after ``dt`` [s] since the last step.

        ``dt <= 0`` (the clock did not advance) holds the last output (within the velocity
        limits, which may have changed) and leaves the memory of the last two outputs alone.
        """
        if not dt > 0.0:
            return self.limit_velocity(self.previous)
        value = self.peek(target, dt)
        self.before_previous, self.previous = self.previous, value
        self.previous_dt = dt
        return value

    def peek(self, target: float, dt: float) -> float:
        """Return what :meth:`step` would return, without stepping (the memory stays)."""
        if not dt > 0.0:
            return self.limit_velocity(self.previous)
        value = self.limit_jerk(float(target), dt)
        value = self.limit_acceleration(value, dt)
        return self.limit_velocity(value)
