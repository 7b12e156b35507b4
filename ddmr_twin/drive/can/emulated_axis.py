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
One emulated motor controller's state, and how it interpolates its velocity input.

The emulator's controllers interpolate their input as a velocity-ramp input mode would: the
sim drive's PI loops ramp their reference to a new set-point, with the feed-forward torque
of that ramp, and the ramp lasts the time since the previous set-point frame (its bus
timestamp) plus what was left of the ramp before, at most ``SETPOINT_RAMP_PERIODS`` times
the node's control period (:func:`input_ramp`). On a regular stream that is one control
period. After a late frame the reference does not jump to catch up: a set-point that stands
for 30 ms of the node's ramp is reached in 30 ms, not in 10 ms followed by 20 ms without
feed-forward, which flipped the wheel torque's sign within one current report and made the
mean current ambiguous (the motor law has eta driving and 1/eta braking).
"""

from __future__ import annotations

import math

from ddmr_twin.drive.can import odrive

SETPOINT_RAMP_PERIODS = 3.0     # the longest input ramp, in set-point periods


def input_ramp(interval: float, remaining: float, setpoint_period: float) -> float:
    """
    Return how long [s] the controllers' reference ramps to a new set-point (the module).

    ``interval``: the time since the previous set-point frame [s] (bus timestamps; not
    finite or not positive: ``setpoint_period``, a bus without timestamps); ``remaining``:
    what is left of the ramp to the previous one [s]. At most ``SETPOINT_RAMP_PERIODS``
    set-point periods.
    """
    if not (math.isfinite(interval) and interval > 0.0):
        interval = setpoint_period
    return min(interval + remaining, SETPOINT_RAMP_PERIODS * setpoint_period)


class EmulatedAxis:
    """One emulated controller's state: axis state, input, errors, DBC enable and fault."""

    def __init__(self, offset: float) -> None:
        self.state = odrive.IDLE
        self.velocity_mode = False
        self.input_velocity = 0.0   # [rev/s]
        self.last_input = None      # monotonic time of the last set-point
        self.setpoint_stamp = None  # bus timestamp [s] of the last set-point frame
        self.applied_stamp = None   # that of the set-point last handed to the model
        self.error = 0
        self.offset = offset        # encoder position at wheel angle 0 [rev]
        self.muted_until = 0.0
        self.enabled = False        # DBC
        self.fault = 0              # DBC fault code
        self.limits = None          # Set_Limits: (velocity [rev/s], current [A])
        self.disarm_reason = 0      # the errors of the last disarm (0.6 Get_Error)
        self.calibrated_at = 0.0    # a full calibration ends at this monotonic time

    @property
    def running(self) -> bool:
        """Return True in closed-loop control (ODrive)."""
        return self.state == odrive.CLOSED_LOOP_CONTROL
