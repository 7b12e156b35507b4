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

Timing follows Jazzy's diff_drive_controller (ros-controls/ros2_controllers, branch jazzy,
``diff_drive_controller/src/diff_drive_controller.cpp``): the age of a command is counted
from its header stamp (``update_reference_from_subscribers``: ``time - header.stamp``), a
zero stamp (and an unstamped ``Twist``) counts from its receipt (the subscription callback
sets it to ``now()``), ``cmd_vel_timeout`` 0 disables the timeout, and the limiter steps
once per control period with that period's length (``update_and_write_commands``), however
often commands arrive: a new command is applied on the next step. All times are one clock,
the node's (ROS time: system time, or ``/clock`` with ``use_sim_time``). Two guards go
beyond diff_drive_controller: a stamp from the future counts from its receipt (a clock
offset between machines cannot keep a command alive), and a clock that jumps back drops the
last command (the limiter brakes), and one that jumps forward by more than ``MAX_STEP``
(the first ``/clock`` taking ROS time from 0 to the simulator's time, a bag's clock
skipping) is a step of dt = 0: the output holds instead of taking the whole gap's change.

One addition, for latency (``apply_cmd_vel_on_arrival``): :meth:`CommandGate.preview`
returns, for a command just accepted, the output the next step will have (one control
period of the limits from the last step, towards the new target) without taking that step,
and the node sends it to the drive at once. The limiter still steps once per control period
with that period's length, so the limits and the ramps do not depend on the input rate;
the drive only sees a new command's first step up to one period early instead of waiting
for the next tick. No preview is made before the first step, after a step of dt = 0 (a
clock that stands still must not move the command).

For drives that run on the wall clock whatever the ROS clock does (hardware), the node also
passes a steady clock (``steady_ns``): a command then times out after ``cmd_vel_timeout`` of
steady time too, so a stalled ``/clock`` cannot keep real motors running.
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
    ignored_inactive: int = 0   # commands received while the node was not active
    clock_jumps_back: int = 0

    @property
    def rejected(self) -> int:
        return self.rejected_non_finite + self.rejected_absurd


class CommandGate:
    """Validates, times out and limits velocity commands (diff_drive_controller semantics)."""

    MAX_STEP = 1.0      # [s] a longer step is a clock jump (100 control periods at 100 Hz)

    def __init__(self, linear: AxisLimits, angular: AxisLimits, timeout: float,
                 absurd_linear: float = 100.0, absurd_angular: float = 100.0) -> None:
        self.linear_limiter = SpeedLimiter(linear)
        self.angular_limiter = SpeedLimiter(angular)
        self.timeout = float(timeout)
        self.absurd_linear = float(absurd_linear)
        self.absurd_angular = float(absurd_angular)
        self.statistics = CommandStatistics()
        self._last_update_ns = None
        self._last_dt = 0.0          # [s] the last step's length (0: none, or the clock stood)
        self._forget()

    def _forget(self) -> None:
        self._target = (0.0, 0.0)
        self._stamp_ns = None        # the last good command's stamp (its age counts from it)
        self._steady_ns = None       # its receipt on the steady clock (None: not given)
        self._source_stamp_ns = 0
        self._timed_out = True

    def set_limits(self, linear: AxisLimits, angular: AxisLimits, timeout: float) -> None:
        self.linear_limiter.limits = linear
        self.angular_limiter.limits = angular
        self.timeout = float(timeout)

    @property
    def timed_out(self) -> bool:
        return self._timed_out

    def _too_old(self, age_ns: int) -> bool:
        return self.timeout > 0.0 and age_ns > self.timeout * 1e9

    def submit(self, linear: float, angular: float, now_ns: int, stamp_ns: int = 0,
               steady_ns: int | None = None) -> str:
        """
        Offer a command received at ``now_ns`` (stamped ``stamp_ns``, 0 if unstamped).

        ``steady_ns`` is the receipt time on a steady clock, for the steady timeout (see the
        module). Returns ``'accepted'``, ``'clamped'``, ``'non_finite'``, ``'absurd'`` or
        ``'stale'``.
        """
        stats = self.statistics
        if not (math.isfinite(linear) and math.isfinite(angular)):
            stats.rejected_non_finite += 1
            return 'non_finite'
        if abs(linear) > self.absurd_linear or abs(angular) > self.absurd_angular:
            stats.rejected_absurd += 1
            return 'absurd'
        stamp_ns = now_ns if stamp_ns <= 0 else min(stamp_ns, now_ns)
        if self._too_old(now_ns - stamp_ns):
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
        self._stamp_ns = stamp_ns
        self._steady_ns = steady_ns
        self._source_stamp_ns = stamp_ns
        return result

    def update(self, now_ns: int, steady_ns: int | None = None) -> VelocityCommand:
        """
        Return the limited command at ``now_ns`` (call once per control period).

        The limiter steps by the time since the last call; a clock that did not advance
        (dt = 0) holds the output.
        """
        if self._last_update_ns is not None and now_ns < self._last_update_ns:
            self.statistics.clock_jumps_back += 1     # e.g. a looping bag's /clock
            self._forget()
            self._last_update_ns = now_ns
        dt = 0.0 if self._last_update_ns is None else (now_ns - self._last_update_ns) * 1e-9
        if dt > self.MAX_STEP:
            dt = 0.0
        self._last_update_ns = now_ns
        self._last_dt = dt
        fresh = self._stamp_ns is not None and not self._too_old(now_ns - self._stamp_ns)
        if fresh and steady_ns is not None and self._steady_ns is not None:
            fresh = not self._too_old(steady_ns - self._steady_ns)
        if not fresh and not self._timed_out:
            self.statistics.timeouts += 1
        self._timed_out = not fresh
        target = self._target if fresh else (0.0, 0.0)
        linear = self.linear_limiter.step(target[0], dt)
        angular = self.angular_limiter.step(target[1], dt)
        return VelocityCommand(linear, angular, self._source_stamp_ns if fresh else 0,
                               not fresh)

    def preview(self, period: float) -> VelocityCommand | None:
        """
        Return the next step's output for the command just accepted, or None (see module).

        ``period`` [s] is the control period, the length of the step to come. Nothing is
        stepped: the next :meth:`update` computes the step itself (the same value when it
        comes on time).
        """
        if self._stamp_ns is None or not self._last_dt > 0.0:
            return None
        linear = self.linear_limiter.peek(self._target[0], period)
        angular = self.angular_limiter.peek(self._target[1], period)
        return VelocityCommand(linear, angular, self._source_stamp_ns, False)

    def hold(self, linear: float = 0.0, angular: float = 0.0) -> None:
        """
        Restart the ramps from here: the drive holds the motors at zero (arming, a fault).

        ``linear`` [m/s] and ``angular`` [rad/s] are the measured speeds: the limiters take
        them as their last output, so the first set-points after the hold ramp from the
        robot's motion within the limits, not from where the limiter had got to meanwhile.
        The command itself is kept (its timeout still applies).
        """
        self.linear_limiter.reset(linear)
        self.angular_limiter.reset(angular)

    def reset(self) -> None:
        """Forget the last command and the limiter memory (drive fault, (de)activation)."""
        self._forget()
        self._last_update_ns = None
        self._last_dt = 0.0
        self.linear_limiter.reset()
        self.angular_limiter.reset()

    def ignore(self) -> None:
        """Count a command that arrived while the node was not active (it is not used)."""
        self.statistics.ignored_inactive += 1
