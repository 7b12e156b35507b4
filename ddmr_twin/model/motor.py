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
Drive motor and gearbox: the one motor law (torque and current), limits, traction, power.

The thesis measured the torque-current relation of Nico Bot's motors by driving them
against a torque on the drive shafts (Sec. 4.3.1.1): motoring only, with the no-load
currents (2.55 A left, 2.75 A right) subtracted. This package reads that as a friction
current that opposes the motion, and a drivetrain efficiency that applies in the direction
of the power flow::

    tau_w = G k_t (I - I0 sgn(omega_w)) eta^s,   s = +1 motoring, -1 back-driven
    I     = tau_w / (G k_t eta^s) + I0 sgn(omega_w)

with G the gear ratio, k_t the torque constant [N m/A], I the motor current in the wheel's
forward sense [A], I0 the no-load current of that motor [A], eta the drivetrain efficiency
and omega_w the wheel speed [rad/s]. Motoring (s = +1) means that the wheel torque and the
wheel speed have one sign (power flows from the motor to the wheel); braking or
regenerating (s = -1), the wheel drives the motor and the gearbox losses are on the wheel's
side (``tau_w = G k_t (...) / eta``).

Standstill: ``sgn(omega_w) = 0`` for ``|omega_w| <= STANDSTILL_SPEED`` (1e-3 rad/s at the
wheel): a wheel at rest has no friction current in either direction (static friction takes
whatever it is given, the same reading as the model's ``sgn(0) = 0``), and encoder noise at
rest does not toggle +-I0; within that band the torque counts as motoring (eta).

This is the only copy of the law: the sim drive (the currents it publishes), the CAN
emulator (the Iq it reports), the hardware drive (torque from measured Iq), replay
(electrical power) and calibration (torque from logged currents) all call
:func:`motor_current` / :func:`wheel_torque` (arrays or scalars); the sim drive compiles
the same function (``motor_current_law``) into its physics tick. This module imports no numba and
no integrator, so the CAN backend can use it.

Limits are the motor's nominal and peak torque through the gearbox (``eta G tau``).
"""

from __future__ import annotations

from dataclasses import dataclass

from ddmr_twin.config import MotorParameters
import numpy as np

STANDSTILL_SPEED = 1e-3         # [rad/s] |omega_w| at or below this: sgn(omega_w) = 0


# sgn(omega_w) with the standstill band is written out in both functions: arithmetic on
# booleans works alike for numpy arrays, Python floats and numba scalars (one source for
# the compiled tick and the array code), and numba cannot call a plain Python helper

def motor_current_law(torque, speed, gain, efficiency, no_load, standstill):
    """I = tau / (gain eta^s) + I0 sgn(omega): plain arithmetic, also compiled by numba."""
    direction = (speed > standstill) * 1.0 - (speed < -standstill) * 1.0
    motoring = (torque * direction >= 0.0) * 1.0
    factor = motoring * efficiency + (1.0 - motoring) / efficiency
    return torque / (gain * factor) + no_load * direction


def wheel_torque_law(current, speed, gain, efficiency, no_load, standstill):
    """Torque = gain (I - I0 sgn(omega)) eta^s, the inverse of :func:`motor_current_law`."""
    direction = (speed > standstill) * 1.0 - (speed < -standstill) * 1.0
    ideal = gain * (current - no_load * direction)
    motoring = (ideal * direction >= 0.0) * 1.0
    factor = motoring * efficiency + (1.0 - motoring) / efficiency
    return ideal * factor


def _side_value(motor: MotorParameters, side):
    left, right = motor.no_load_current_left, motor.no_load_current_right
    if np.ndim(side) == 0:
        return right if int(side) == 1 else left
    return np.where(np.asarray(side) == 1, right, left)


def motor_current(motor: MotorParameters, side, torque, wheel_speed):
    """
    Motor current I [A] that gives wheel torque ``torque`` [N m] at ``wheel_speed``.

    ``side`` 0 (left, I0L) or 1 (right, I0R); arrays broadcast (a (n, 2) torque with
    ``side = (0, 1)`` gives both motors). Scalars in, a float out.
    """
    out = motor_current_law(np.asarray(torque, dtype=float),
                            np.asarray(wheel_speed, dtype=float),
                            motor.gear_ratio * motor.torque_constant,
                            motor.drivetrain_efficiency, _side_value(motor, side),
                            STANDSTILL_SPEED)
    return float(out) if np.ndim(out) == 0 else out


def wheel_torque(motor: MotorParameters, side, current, wheel_speed):
    """Wheel torque tau_w [N m] from motor current [A] at ``wheel_speed`` (the inverse)."""
    out = wheel_torque_law(np.asarray(current, dtype=float),
                           np.asarray(wheel_speed, dtype=float),
                           motor.gear_ratio * motor.torque_constant,
                           motor.drivetrain_efficiency, _side_value(motor, side),
                           STANDSTILL_SPEED)
    return float(out) if np.ndim(out) == 0 else out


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

    @property
    def wheel_nominal_torque(self) -> float:
        return self.motor.wheel_nominal_torque

    @property
    def wheel_peak_torque(self) -> float:
        return self.motor.wheel_peak_torque

    def wheel_torque_from_current(self, current, side: int, wheel_speed=1.0):
        """Wheel torque [N m] for motor current [A] on ``side`` (:func:`wheel_torque`)."""
        return wheel_torque(self.motor, side, current, wheel_speed)

    def current_from_wheel_torque(self, torque, side: int, wheel_speed=1.0):
        """Motor current [A] that gives wheel torque [N m] (:func:`motor_current`)."""
        return motor_current(self.motor, side, torque, wheel_speed)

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
