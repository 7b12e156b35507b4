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

from ddmr_twin.config import load_robot
from ddmr_twin.model import MotorModel, traction_margin
import numpy as np
from numpy.testing import assert_allclose
import pytest

NICO = load_robot('nico_bot')


def test_torque_from_current_subtracts_the_no_load_current():
    motor = MotorModel(NICO.motor)
    m = NICO.motor
    gain = m.gear_ratio * m.torque_constant * m.drivetrain_efficiency
    # left motor: I0 = 2.55 A, right: 2.75 A (Sec. 4.3.1.1)
    assert motor.wheel_torque_from_current(2.55, 0) == 0.0
    assert motor.wheel_torque_from_current(2.0, 1) == 0.0
    assert motor.wheel_torque_from_current(12.55, 0) == pytest.approx(10.0 * gain)
    # reversing: negative current and wheel speed, still motoring
    assert motor.wheel_torque_from_current(-12.75, 1, wheel_speed=-1.0) == \
        pytest.approx(-10.0 * gain)


def test_regenerating_loses_efficiency_the_other_way():
    motor = MotorModel(NICO.motor)
    eta = NICO.motor.drivetrain_efficiency
    motoring = motor.wheel_torque_from_current(20.0, 0, wheel_speed=1.0)
    braking = motor.wheel_torque_from_current(20.0, 0, wheel_speed=-1.0)
    assert braking == pytest.approx(motoring / eta ** 2)


@pytest.mark.parametrize('side', [0, 1])
@pytest.mark.parametrize('speed', [2.0, -2.0])
def test_current_and_torque_are_inverse(side, speed):
    motor = MotorModel(NICO.motor)
    torques = np.linspace(-80.0, 80.0, 17)
    torques = torques[torques != 0.0]
    currents = motor.current_from_wheel_torque(torques, side, speed)
    assert_allclose(motor.wheel_torque_from_current(currents, side, speed), torques, rtol=1e-12)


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
