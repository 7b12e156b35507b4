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
The command input: validation, staleness, timeout and limits of (v, w) commands.

``CommandGate`` is what the node's ``cmd_vel`` callback and command thread call:

* ``submit`` rejects NaN/Inf and absurd commands (counted, never applied), drops stamped
  commands older than the timeout (counted), and keeps the last good one;
* ``update`` returns the limited command for now: the last good command while it is fresh,
  zero after ``cmd_vel_timeout`` (the limiter then brakes within the deceleration limits).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from ddmr_twin.control.limiter import AxisLimits, SpeedLimiter


@dataclass(frozen=True)
class VelocityCommand:
    """A limited command: forward speed v3 [m/s] and yaw rate theta_1 dot [rad/s]."""

    linear: float
    angular: float
    source_stamp_ns: int = 0    # stamp of the cmd_vel it came from (0: none / timeout)
    timed_out: bool = False


@dataclass
class CommandStatistics:
    """Counters of the command input since start-up."""

    accepted: int = 0
    rejected_non_finite: int = 0
    rejected_absurd: int = 0
    clamped: int = 0
    stale_dropped: int = 0
    timeouts: int = 0

    @property
    def rejected(self) -> int:
        return self.rejected_non_finite + self.rejected_absurd


class CommandGate:
    """Validates, times out and limits velocity commands (diff_drive_controller semantics)."""

    def __init__(self, linear: AxisLimits, angular: AxisLimits, timeout: float,
                 absurd_linear: float = 100.0, absurd_angular: float = 100.0) -> None:
        self.linear_limiter = SpeedLimiter(linear)
        self.angular_limiter = SpeedLimiter(angular)
        self.timeout = float(timeout)
        self.absurd_linear = float(absurd_linear)
        self.absurd_angular = float(absurd_angular)
        self.statistics = CommandStatistics()
        self._target = (0.0, 0.0)
        self._received_ns = None     # receive time of the last good command
        self._source_stamp_ns = 0
        self._last_update_ns = None
        self._timed_out = True

    def set_limits(self, linear: AxisLimits, angular: AxisLimits, timeout: float) -> None:
        self.linear_limiter.limits = linear
        self.angular_limiter.limits = angular
        self.timeout = float(timeout)

    @property
    def timed_out(self) -> bool:
        return self._timed_out

    def submit(self, linear: float, angular: float, now_ns: int, stamp_ns: int = 0) -> str:
        """
        Offer a command received at ``now_ns`` (stamped ``stamp_ns``, 0 if unstamped).

        Returns ``'accepted'``, ``'clamped'``, ``'non_finite'``, ``'absurd'`` or ``'stale'``.
        """
        stats = self.statistics
        if not (math.isfinite(linear) and math.isfinite(angular)):
            stats.rejected_non_finite += 1
            return 'non_finite'
        if abs(linear) > self.absurd_linear or abs(angular) > self.absurd_angular:
            stats.rejected_absurd += 1
            return 'absurd'
        if stamp_ns > 0 and now_ns - stamp_ns > self.timeout * 1e9:
            stats.stale_dropped += 1
            return 'stale'
        result = 'accepted'
        lin, ang = self.linear_limiter.limits, self.angular_limiter.limits
        clamped_linear = min(max(linear, lin.lower_velocity), lin.upper_velocity)
        clamped_angular = min(max(angular, ang.lower_velocity), ang.upper_velocity)
        if clamped_linear != linear or clamped_angular != angular:
            stats.clamped += 1
            result = 'clamped'
        stats.accepted += 1
        self._target = (float(linear), float(angular))
        self._received_ns = now_ns
        self._source_stamp_ns = stamp_ns if stamp_ns > 0 else now_ns
        return result

    def update(self, now_ns: int) -> VelocityCommand:
        """Return the limited command at ``now_ns`` (call at the control rate)."""
        dt = 0.0 if self._last_update_ns is None else max(0.0, (now_ns - self._last_update_ns)
                                                          * 1e-9)
        self._last_update_ns = now_ns
        fresh = self._received_ns is not None and \
            now_ns - self._received_ns <= self.timeout * 1e9
        if not fresh and not self._timed_out:
            self.statistics.timeouts += 1
        self._timed_out = not fresh
        target = self._target if fresh else (0.0, 0.0)
        linear = self.linear_limiter.step(target[0], dt)
        angular = self.angular_limiter.step(target[1], dt)
        return VelocityCommand(linear, angular, self._source_stamp_ns if fresh else 0,
                               not fresh)

    def reset(self) -> None:
        """Forget the last command and the limiter memory (e.g. after a drive fault)."""
        self._target = (0.0, 0.0)
        self._received_ns = None
        self.linear_limiter.reset()
        self.angular_limiter.reset()
