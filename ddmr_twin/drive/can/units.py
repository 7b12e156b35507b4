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
Motor-controller units to wheel units; the motor law itself is :mod:`ddmr_twin.model.motor`.

Wheel torque from the measured q-axis current and the Iq the emulator reports are the
package's one motor law (Sec. 4.3.1.1 as :mod:`ddmr_twin.model.motor` reads it: the no-load
current opposes the wheel's motion, the efficiency applies in the direction of the power
flow)::

    tau_w = G k_t (I - I0 sgn(omega_w)) eta^s      (s = +1 motoring, -1 back-driven)

``wheel_torque_from_current`` and ``current_from_wheel_torque`` here are that law under the
names the CAN code uses (``(motor, side, value, wheel_speed)``), not a copy. The
controller's own torque estimate (ODrive: its configured torque constant times Iq) is not
used.

Positions are motor revolutions on the bus and wheel angles theta_3, theta_4 [rad] in the
drive: ``theta = direction * 2 pi * revolutions / G``, ``direction`` (+1 or -1) being the
sign from forward wheel rotation to the controller's positive direction.
"""

from __future__ import annotations

import math

from ddmr_twin.model.motor import motor_current as current_from_wheel_torque
from ddmr_twin.model.motor import STANDSTILL_SPEED
from ddmr_twin.model.motor import wheel_torque as wheel_torque_from_current

TWO_PI = 2.0 * math.pi


def wheel_angle(revolutions: float, gear_ratio: float, direction: int) -> float:
    """Wheel angle [rad] from motor revolutions."""
    return direction * TWO_PI * revolutions / gear_ratio


def motor_revolutions(wheel_angle_: float, gear_ratio: float, direction: int) -> float:
    """Motor revolutions (or rev/s) from a wheel angle [rad] (or speed [rad/s])."""
    return direction * wheel_angle_ * gear_ratio / TWO_PI


__all__ = ['current_from_wheel_torque', 'motor_revolutions', 'STANDSTILL_SPEED', 'TWO_PI',
           'wheel_angle', 'wheel_torque_from_current']
