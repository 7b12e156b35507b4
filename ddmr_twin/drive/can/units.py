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
Motor-controller units to wheel units, and wheel torque from the measured motor current.

Wheel torque from the measured q-axis current, as the thesis calibrated it (Sec. 4.3.1.1:
the measured current minus the no-load current, times the torque-current slope)::

    tau_w = G * eta * k_t * (I - I0 * sgn(omega_w))

with G the gear ratio (motor turns per wheel turn), eta the drivetrain efficiency, k_t the
torque constant [N m/A], I the measured current in the wheel's forward sense [A], I0 the
no-load current of that motor [A] and omega_w the wheel speed [rad/s]; ``sgn`` is 0 below
``STANDSTILL_SPEED`` so that encoder noise at standstill does not toggle +-I0. All of them
come from the robot file's ``motor`` section. The controller's own torque estimate (ODrive:
its configured torque constant times Iq) is not used.

Positions are motor revolutions on the bus and wheel angles theta_3, theta_4 [rad] in the
drive: ``theta = direction * 2 pi * revolutions / G``, ``direction`` (+1 or -1) being the
sign from forward wheel rotation to the controller's positive direction.
"""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi
STANDSTILL_SPEED = 1e-3         # [rad/s] |omega_w| below this: sgn(omega_w) = 0


def _sign(speed: float) -> float:
    if speed > STANDSTILL_SPEED:
        return 1.0
    if speed < -STANDSTILL_SPEED:
        return -1.0
    return 0.0


def wheel_torque_from_current(motor, side: int, current: float, wheel_speed: float) -> float:
    """tau_w = G eta k_t (I - I0 sgn(omega_w)) [N m]; ``motor`` is a MotorParameters."""
    no_load = motor.no_load_current_left if side == 0 else motor.no_load_current_right
    return motor.gear_ratio * motor.drivetrain_efficiency * motor.torque_constant * (
        current - no_load * _sign(wheel_speed))


def current_from_wheel_torque(motor, side: int, torque: float, wheel_speed: float) -> float:
    """Invert it: I = tau_w / (G eta k_t) + I0 sgn(omega_w) [A] (the emulator's Iq)."""
    no_load = motor.no_load_current_left if side == 0 else motor.no_load_current_right
    return torque / (motor.gear_ratio * motor.drivetrain_efficiency * motor.torque_constant) \
        + no_load * _sign(wheel_speed)


def wheel_angle(revolutions: float, gear_ratio: float, direction: int) -> float:
    """Wheel angle [rad] from motor revolutions."""
    return direction * TWO_PI * revolutions / gear_ratio


def motor_revolutions(wheel_angle_: float, gear_ratio: float, direction: int) -> float:
    """Motor revolutions (or rev/s) from a wheel angle [rad] (or speed [rad/s])."""
    return direction * wheel_angle_ * gear_ratio / TWO_PI
