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
The emulated controllers' input ramp against late set-points (the emulator's module).

A node whose control thread is starved sends some set-points late (p99 gaps of 25-43 ms
instead of 10 ms were measured under load). With a fixed 10 ms input ramp the reference
then reached a late set-point in 10 ms and stood still for the rest of the gap: the wheel
torque flipped sign within one 10 ms current report, and the mean current of such a report
cannot be turned back into torque (the motor law has eta driving and 1/eta braking), which
biased the yaw inertia from hardware-mode bags low. The ramp now lasts the frames' interval
plus what was left of the previous ramp (:func:`~ddmr_twin.drive.can.emulated_axis.input_ramp`).

The property test drives the emulator's physics (the sim drive, un-threaded, as the
emulator runs it) through the calibration test's profile on a 12 deg slope, with the node's
time-based acceleration limits, set-points seen at the emulator's 2 ms wake-ups, and 10 ms
current reports. It compares the inertia coefficient (torque per wheel acceleration) of the
torques rebuilt from the mean currents with that of the true mean torques.
"""

import math
import random
import statistics

from ddmr_twin.config import load_robot
from ddmr_twin.control.limiter import SpeedLimiter
from ddmr_twin.drive.can.emulated_axis import input_ramp, SETPOINT_RAMP_PERIODS
from ddmr_twin.drive.sim import SimDrive
from ddmr_twin.model.motor import wheel_torque
import numpy as np
import pytest

from calibration_drive import ANGULAR_LIMITS, LINEAR_LIMITS, PROFILE, SLOPE, TRUTH  # noqa: I100

PERIOD = 0.01                         # the node's control period [s]


def test_input_ramp_lasts_the_interval_plus_the_rest_of_the_last_ramp():
    assert input_ramp(0.01, 0.0, PERIOD) == pytest.approx(0.01)     # a regular stream
    assert input_ramp(0.025, 0.0, PERIOD) == pytest.approx(0.025)   # a late frame
    assert input_ramp(0.01, 0.015, PERIOD) == pytest.approx(0.025)  # the next, on time
    assert input_ramp(0.05, 0.0, PERIOD) == pytest.approx(SETPOINT_RAMP_PERIODS * PERIOD)
    assert input_ramp(0.004, 0.0, PERIOD) == pytest.approx(0.004)   # an extra frame
    for no_stamp in (0.0, -0.01, math.nan):
        assert input_ramp(no_stamp, 0.0, PERIOD) == pytest.approx(PERIOD)


def _inertia_bias(late_share: float, seed: int, adaptive: bool) -> list:
    """Per wheel: inertia coefficient of the rebuilt torques / that of the true ones - 1."""
    robot = load_robot('nico_bot').replace(**TRUTH, **{'terrain.slope_primary': SLOPE})
    sim = SimDrive(robot, threaded=False, setpoint_period=PERIOD)
    sim.open()
    rng = random.Random(seed)
    r1, l2 = robot.drive_wheels.radius, robot.drive_wheels.track_width / 2.0
    total = sum(p[0] for p in PROFILE)
    linear_limiter, angular_limiter = SpeedLimiter(LINEAR_LIMITS), SpeedLimiter(ANGULAR_LIMITS)
    sends, t, last = [], 0.0, 0.0

    def target(time):
        start = 0.0
        for seconds, linear, angular in PROFILE:
            if time < start + seconds:
                return linear, angular
            start += seconds
        return 0.0, 0.0
    while t < total:
        linear, angular = target(t)
        dt = t - last if t > 0.0 else PERIOD
        linear, angular = linear_limiter.step(linear, dt), angular_limiter.step(angular, dt)
        last = t
        sends.append((int(round(t * 1000)), (linear - l2 * angular) / r1,
                      (linear + l2 * angular) / r1))
        t += PERIOD + (rng.uniform(0.005, 0.03) if rng.random() < late_share else 0.0)
    rows, before, sent, applied = [], None, 0, None
    for tick in range(int(total * 1000)):
        if tick % 2 == 0:           # the emulator's wake-up: the newest frame applies
            newest = None
            while sent < len(sends) and sends[sent][0] <= tick:
                newest, sent = sends[sent], sent + 1
            if newest is not None:
                if adaptive and applied is not None:
                    sim.setpoint_period = input_ramp((newest[0] - applied) * 1e-3,
                                                     sim.setpoint_ramp_remaining(), PERIOD)
                applied = newest[0]
                sim.set_wheel_velocities(newest[1], newest[2])
        sim.advance(1)
        if (tick + 1) % 10 == 0:    # a 10 ms current report
            states = sim.read()
            now = (states.effort_impulse, states.current_impulse, states.velocity)
            if before is not None:
                rows.append([value for side in (0, 1) for value in (
                    (now[0][side] - before[0][side]) / 0.01,
                    wheel_torque(robot.motor, side, (now[1][side] - before[1][side]) / 0.01,
                                 now[2][side]),
                    (now[2][side] - before[2][side]) / 0.01, np.sign(now[2][side]))])
            before = now
    table = np.array(rows)
    biases = []
    for side in (0, 1):
        true, rebuilt, acceleration, sign = table[:, 4 * side:4 * side + 4].T
        regressors = np.column_stack([acceleration, sign, np.ones_like(sign)])
        a_true = np.linalg.lstsq(regressors, true, rcond=None)[0][0]
        a_rebuilt = np.linalg.lstsq(regressors, rebuilt, rcond=None)[0][0]
        biases.append(a_rebuilt / a_true - 1.0)
    return biases


def test_late_set_points_no_longer_bias_the_torque_rebuilt_from_the_mean_current():
    # the measure's own floor: a regular stream (-0.03 to -0.18 %, the finite-difference
    # accelerations of 10 ms reports); 30 % of the frames 5-30 ms late: with the fixed ramp
    # -0.32 to -1.18 % (mean -0.63 %), with the adaptive one -0.06 to -0.21 % (-0.13 %)
    seeds = range(1, 6)

    def mean_bias(late_share, adaptive):
        return statistics.mean(b for seed in seeds
                               for b in _inertia_bias(late_share, seed, adaptive))
    regular = mean_bias(0.0, True)
    assert regular == pytest.approx(mean_bias(0.0, False), abs=1e-12)  # on time: as before
    adaptive, fixed = mean_bias(0.3, True), mean_bias(0.3, False)
    assert abs(adaptive - regular) < 0.001, (regular, adaptive, fixed)
    assert abs(fixed - regular) > 0.003, (regular, adaptive, fixed)
