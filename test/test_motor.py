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

"""The motor model: torque from current (Sec. 4.3.1.1), limits and the traction margin."""

import math

from ddmr_twin.config import load_robot
from ddmr_twin.model import MotorModel, traction_margin
from ddmr_twin.model.motor import STANDSTILL_SPEED
import numpy as np
from numpy.testing import assert_allclose
import pytest

NICO = load_robot('nico_bot')


def test_no_load_current_opposes_the_motion():
    """tau_w = G k_t (I - I0 sgn(omega)) eta^s: I0 follows the wheel speed, not the current."""
    motor = MotorModel(NICO.motor)
    m = NICO.motor
    gain = m.gear_ratio * m.torque_constant
    eta = m.drivetrain_efficiency
    # left motor: I0 = 2.55 A, right: 2.75 A (Sec. 4.3.1.1); turning forward, I0 is friction
    assert motor.wheel_torque_from_current(2.55, 0, 1.0) == 0.0
    assert motor.wheel_torque_from_current(12.55, 0, 1.0) == pytest.approx(10.0 * gain * eta)
    # turning backward, the friction current is -I0: reversing is motoring too
    assert motor.wheel_torque_from_current(-12.75, 1, -1.0) == pytest.approx(-10.0 * gain * eta)
    # less than I0 forward while rolling forward: the wheel drives the motor (braking)
    assert motor.wheel_torque_from_current(2.0, 1, 1.0) == pytest.approx(-0.75 * gain / eta)
    # at standstill (|omega| <= STANDSTILL_SPEED) there is no friction current
    assert motor.wheel_torque_from_current(2.0, 1, 0.0) == pytest.approx(2.0 * gain * eta)
    assert motor.wheel_torque_from_current(2.0, 1, 0.5 * STANDSTILL_SPEED) == \
        motor.wheel_torque_from_current(2.0, 1, 0.0)


def test_efficiency_applies_in_the_direction_of_the_power_flow():
    motor = MotorModel(NICO.motor)
    eta = NICO.motor.drivetrain_efficiency
    i0 = NICO.motor.no_load_current_left
    # the same current above the friction current, with the wheel turning either way
    motoring = motor.wheel_torque_from_current(i0 + 20.0, 0, wheel_speed=1.0)
    braking = motor.wheel_torque_from_current(-i0 + 20.0, 0, wheel_speed=-1.0)
    assert motoring > 0.0 and braking > 0.0
    assert braking == pytest.approx(motoring / eta ** 2)


@pytest.mark.parametrize('side', [0, 1])
@pytest.mark.parametrize('speed', [2.0, -2.0, 0.0])
def test_current_and_torque_are_inverse(side, speed):
    motor = MotorModel(NICO.motor)
    torques = np.linspace(-80.0, 80.0, 17)
    currents = motor.current_from_wheel_torque(torques, side, speed)
    assert_allclose(motor.wheel_torque_from_current(currents, side, speed), torques,
                    rtol=1e-12, atol=1e-12)


def test_one_law_everywhere_round_trips_the_torque_motoring_and_braking():
    """
    Torques of the sim drive -> its currents -> the hardware estimate and calibration: 1e-9.

    The sim drive (set-points per control period, down a 12 deg slope so that it brakes,
    and back up) draws the motor law's current for each tick's applied torque; the CAN
    drive's torque estimate (``drive.can.units``) and the calibration's torque from current
    (``calibration.fit``) are the same law: they return each tick's torque.
    """
    from ddmr_twin.calibration.fit import wheel_torque_from_current
    from ddmr_twin.drive.can.units import wheel_torque_from_current as hardware_torque
    from ddmr_twin.drive.sim import SimDrive

    robot = NICO.replace(**{'terrain.slope_primary': math.radians(12.0),
                            'motor.no_load_current_left': 3.1,
                            'motor.no_load_current_right': 2.2})
    drive = SimDrive(robot, threaded=False, initial_heading=-math.pi / 2)   # facing downhill
    drive.open()
    r1 = robot.drive_wheels.radius
    rows = []
    for period in range(300):           # 3 s: 0.5 m/s^2 to 0.5 m/s, then back and up
        speed = 0.5 * min(1.0, period / 100.0) if period < 150 else \
            0.5 - 0.5 * min(2.0, (period - 150) / 75.0)
        drive.set_wheel_velocities(speed / r1, speed / r1)
        for _ in range(10):
            before = drive.read()
            drive.advance(1)
            after = drive.read()
            rows.append((*before.velocity, *after.effort, *after.current))
    drive.close()
    data = np.array(rows)
    speed, torque, current = data[:, 0:2], data[:, 2:4], data[:, 4:6]
    power = torque * speed
    moving = np.abs(speed) > 10 * STANDSTILL_SPEED
    assert (moving & (power > 1.0)).sum() > 200 and (moving & (power < -1.0)).sum() > 200
    rebuilt = np.column_stack([[hardware_torque(robot.motor, side, c, w)
                                for c, w in zip(current[:, side], speed[:, side])]
                               for side in (0, 1)])
    np.testing.assert_allclose(rebuilt, torque, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(wheel_torque_from_current(robot.motor, current, speed), torque,
                               rtol=0.0, atol=1e-9)
    # and the currents are the law's (not the old dead band on |I|): braking with I0
    eta = robot.motor.drivetrain_efficiency
    gain = robot.motor.gear_ratio * robot.motor.torque_constant
    braking = moving[:, 0] & (power[:, 0] < -1.0)
    expected = torque[braking, 0] * eta / gain + 3.1 * np.sign(speed[braking, 0])
    np.testing.assert_allclose(current[braking, 0], expected, rtol=1e-12, atol=1e-12)


def test_limits_saturate_and_flag():
    motor = MotorModel(NICO.motor)
    peak, nominal = motor.wheel_peak_torque, motor.wheel_nominal_torque
    assert peak == pytest.approx(3.5 * 30.0 * 0.85) and nominal < peak
    high = motor.limit(2 * peak)
    assert high.torque == peak and high.saturated and high.above_nominal
    low = motor.limit(-0.5 * nominal)
    assert low.torque == -0.5 * nominal and not low.saturated and not low.above_nominal


def test_electrical_power_exceeds_mechanical_when_motoring():
    motor = MotorModel(NICO.motor)
    torque, speed = 40.0, 3.0
    electrical = motor.electrical_power(torque, speed, 0)
    assert electrical > torque * speed
    assert motor.electrical_power(-torque, speed, 0) < electrical


def test_traction_margin():
    margin = traction_margin(np.array([0.0, 350.0, 700.0, 100.0]),
                             np.array([1000.0, 1000.0, 1000.0, -5.0]), 0.7)
    assert_allclose(margin, [1.0, 0.5, 0.0, -1.0])
