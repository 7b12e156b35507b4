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
The node's estimator and diagnostics assembler without ROS, against closed forms.

A straight run at constant wheel speed omega, torque tau and current I for T seconds:
odometry x = r omega T (exact arcs of zero curvature), the mechanical energy is
2 tau omega T and the electrical one 2 (k_t I G omega + R I^2) T (a constant integrand:
the trapezoidal rule is exact; the first interval after start has no power yet), a caster
wheel trailing straight (theta_5 = 0) spins by v T / r_c (its speed starts from rest).
Open-loop odometry integrates the command instead, and a reset starts from zero.
"""

import subprocess
import sys

from ddmr_twin.config import load_robot
from ddmr_twin.control.command import CommandGate
from ddmr_twin.control.diagnostics import DiagnosticLevel, DiagnosticThresholds
from ddmr_twin.control.estimator import TwinEstimator
from ddmr_twin.control.limiter import AxisLimits
from ddmr_twin.control.node_diagnostics import NodeDiagnostics
from ddmr_twin.control.readings import GroundTruth, LoopTiming, WheelStates
import numpy as np
import pytest

ROBOT = load_robot('nico_bot')
CASTER_RADIUS = 0.05            # [m]
DT = 0.02                       # [s] one publish tick
SPEED = 0.4                     # [m/s]
TORQUE, CURRENT = 3.0, 2.0      # [N m] at the wheel, [A]


def straight_run(ticks: int, truth: bool = True):
    """Return the wheel readings of a straight run at SPEED (ticks + 1 of them)."""
    omega = SPEED / ROBOT.drive_wheels.radius
    readings = []
    for tick in range(ticks + 1):
        t = tick * DT
        ground_truth = GroundTruth(SPEED * t, 0.0, 0.0, SPEED, 0.0, (0.0, 0.0), 0.0, None) \
            if truth else None
        readings.append(WheelStates(round(t * 1e9), (omega * t,) * 2, (omega,) * 2,
                                    (TORQUE,) * 2, (CURRENT,) * 2, 0, None, ground_truth))
    return readings


def test_estimator_does_not_import_ros():
    code = ('import sys, ddmr_twin.control.estimator, ddmr_twin.control.node_diagnostics; '
            'bad = [m for m in sys.modules if m.split(".")[0] in ("rclpy", "can")]; '
            'print(bad); sys.exit(1 if bad else 0)')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def test_straight_run_odometry_energy_and_caster_spin():
    estimator = TwinEstimator(ROBOT, CASTER_RADIUS)
    readings = straight_run(50)
    estimator.start(readings[0])
    for states in readings[1:]:
        estimate = estimator.update(states)
        assert estimate is not None, estimator.model_fault
    duration = 50 * DT
    omega = SPEED / ROBOT.drive_wheels.radius
    motor = ROBOT.motor
    assert estimate.dt == pytest.approx(DT)
    assert estimate.pose.x == pytest.approx(SPEED * duration, rel=1e-12)
    assert estimate.pose.y == pytest.approx(0.0, abs=1e-12)
    assert estimate.pose.yaw == pytest.approx(0.0, abs=1e-12)
    assert estimate.pose.linear == pytest.approx(SPEED, rel=1e-12)
    assert estimate.torque == pytest.approx((TORQUE, TORQUE))
    assert estimate.current == pytest.approx((CURRENT, CURRENT))
    mechanical = 2 * TORQUE * omega
    electrical = 2 * (motor.torque_constant * CURRENT * motor.gear_ratio * omega
                      + motor.winding_resistance * CURRENT ** 2)
    assert estimate.mechanical_power == pytest.approx(mechanical, rel=1e-12)
    assert estimate.electrical_power == pytest.approx(electrical, rel=1e-12)
    # the first update closes the interval from start(): the energies cover all but it
    assert estimate.energy == pytest.approx([mechanical * (duration - DT),
                                             electrical * (duration - DT)], rel=1e-9)
    assert estimate.caster_angles == (0.0, 0.0)         # the simulation's truth
    # the spin speed starts at rest: the first interval is the trapezoid from 0 to v / r_c
    spin = SPEED * (duration - 0.5 * DT) / CASTER_RADIUS
    assert estimate.caster_spins == pytest.approx((spin, spin), rel=1e-9)
    assert estimate.caster_spin_speeds == pytest.approx([SPEED / CASTER_RADIUS] * 2)
    forces = estimate.tracked.measured_force
    assert forces == pytest.approx((TORQUE / ROBOT.drive_wheels.radius,) * 2, rel=1e-9)
    estimator.reset()
    assert estimator.energy == [0.0, 0.0]
    assert estimator.update(straight_run(51)[-1]).pose.x == pytest.approx(0.0, abs=1e-12)


def test_open_loop_odometry_integrates_the_command():
    estimator = TwinEstimator(ROBOT, CASTER_RADIUS, odometry='open_loop')
    readings = straight_run(10, truth=False)
    estimator.start(readings[0])
    for states in readings[1:]:
        estimate = estimator.update(states, (0.0, 0.5))     # turning on the spot
    assert estimate.pose.x == pytest.approx(0.0, abs=1e-12)
    assert estimate.pose.yaw == pytest.approx(0.5 * 10 * DT, rel=1e-12)
    with pytest.raises(ValueError, match='odometry'):
        TwinEstimator(ROBOT, CASTER_RADIUS, odometry='gps')


def test_node_diagnostics_reports_in_order_and_by_window():
    thresholds = DiagnosticThresholds()
    lock_free = NodeDiagnostics(thresholds, nominal_torque=TORQUE - 1.0,
                                peak_torque=10 * TORQUE)
    estimator = TwinEstimator(ROBOT, CASTER_RADIUS)
    readings = straight_run(5)
    estimator.start(readings[0])
    for states in readings[1:]:
        lock_free.add(states, estimator.update(states))
    window = lock_free.window
    assert window.samples == 5
    assert window.above_nominal == [5, 5]     # TORQUE above the nominal torque
    gate = CommandGate(AxisLimits(), AxisLimits(), 0.5, 100.0, 100.0)
    timing = LoopTiming(0.001, 1e-4, np.zeros(10, dtype=np.int64),
                        np.zeros(10, dtype=np.int64), 0, 100)
    clock = lock_free.clock('system', 1_000_000_000, 5, 1.0, 0)
    reports = lock_free.reports(thresholds, 0.5, gate, timing, (1000.0, 'physics_rate'),
                                clock, 'sim', None)
    assert [r.name for r in reports][-2:] == ['clock', 'drive']
    motors = next(r for r in reports if r.name == 'motors')
    assert motors.level == DiagnosticLevel.WARN, motors.message
    assert reports[-1].level == DiagnosticLevel.OK
    assert lock_free.window.samples == 0      # the next window starts empty
    failed = lock_free.reports(thresholds, 0.5, gate, timing, (1000.0, 'physics_rate'),
                               clock, 'sim', 'model: NaN')
    assert failed[-1].level == DiagnosticLevel.ERROR and failed[-1].message == 'model: NaN'
