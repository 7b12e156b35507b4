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
Drive motor and gearbox: torque from current, saturation, traction limit, power.

Torque at the wheel from motor current (Sec. 4.3.1.1, as measured on Nico Bot: the no-load
current is subtracted first)::

    I_eff = sgn(I) max(|I| - I0, 0)
    tau_w = eta G k_t I_eff      while motoring (tau_w and wheel speed of one sign)
    tau_w = G k_t I_eff / eta    while braking/regenerating

Limits are the motor's nominal and peak torque through the gearbox (``eta G tau``).
"""

from __future__ import annotations

from dataclasses import dataclass

from ddmr_twin.config import MotorParameters
import numpy as np


@dataclass(frozen=True)
class TorqueLimitResult:
    """A torque request after the motor limit."""

    torque: float               # applied wheel torque [N m]
    saturated: bool             # the request exceeded the peak torque
    above_nominal: bool         # the applied torque exceeds the continuous rating


class MotorModel:
    """The two drive motors of one robot (left = 0, right = 1)."""

    def __init__(self, motor: MotorParameters) -> None:
        self.motor = motor
        self._no_load = (motor.no_load_current_left, motor.no_load_current_right)
        self._gain = motor.gear_ratio * motor.torque_constant   # wheel torque per amp, ideal

    @property
    def wheel_nominal_torque(self) -> float:
        return self.motor.wheel_nominal_torque

    @property
    def wheel_peak_torque(self) -> float:
        return self.motor.wheel_peak_torque

    def _efficiency_factor(self, torque, wheel_speed):
        eta = self.motor.drivetrain_efficiency
        motoring = np.asarray(torque) * np.asarray(wheel_speed) >= 0.0
        return np.where(motoring, eta, 1.0 / eta)

    def wheel_torque_from_current(self, current, side: int, wheel_speed=1.0):
        """Wheel torque [N m] for motor current [A] on ``side`` (0 left, 1 right)."""
        current = np.asarray(current, dtype=float)
        effective = np.sign(current) * np.maximum(np.abs(current) - self._no_load[side], 0.0)
        ideal = self._gain * effective
        return ideal * self._efficiency_factor(ideal, wheel_speed)

    def current_from_wheel_torque(self, torque, side: int, wheel_speed=1.0):
        """Motor current [A] that gives wheel torque [N m] (inverse of the above)."""
        torque = np.asarray(torque, dtype=float)
        ideal = torque / self._efficiency_factor(torque, wheel_speed)
        effective = ideal / self._gain
        return effective + np.sign(effective) * self._no_load[side]

    def limit(self, torque: float) -> TorqueLimitResult:
        """Clamp a wheel torque request to the peak torque; flag nominal exceedance."""
        peak = self.wheel_peak_torque
        applied = float(np.clip(torque, -peak, peak))
        return TorqueLimitResult(applied, abs(torque) > peak,
                                 abs(applied) > self.wheel_nominal_torque)

    def electrical_power(self, torque, wheel_speed, side: int):
        """Electrical power [W] for a wheel torque: see :meth:`power_from_current`."""
        current = self.current_from_wheel_torque(torque, side, wheel_speed)
        return self.power_from_current(current, wheel_speed)

    def power_from_current(self, current, wheel_speed):
        """Electrical power [W]: back-EMF power k_t I omega_m plus copper loss I^2 R."""
        current = np.asarray(current, dtype=float)
        motor_speed = np.asarray(wheel_speed, dtype=float) * self.motor.gear_ratio
        return self.motor.torque_constant * current * motor_speed \
            + self.motor.winding_resistance * current * current


def traction_margin(drive_force, normal_load, friction_coefficient):
    """``1 - |F| / (mu N)``: 1 unused, 0 at the traction limit, < 0 slipping (N <= 0: -1)."""
    limit = friction_coefficient * np.asarray(normal_load, dtype=float)
    with np.errstate(divide='ignore', invalid='ignore'):
        margin = 1.0 - np.abs(drive_force) / limit
    return np.where(limit > 0.0, margin, -1.0)
