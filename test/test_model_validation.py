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

"""The validation set-ups of Chapter 4: the caster rig (4.1) and the Solidworks tests (4.2)."""

import math

from ddmr_twin.config import load_robot
from ddmr_twin.model import RIG_CONFIGURATIONS, RigTire, simulate, simulate_caster_rig
from ddmr_twin.model.caster_rig import caster_angle_closed_form
import numpy as np
from numpy.testing import assert_allclose
import pytest

SOLIDWORKS = load_robot('solidworks_test_vehicle')
# Table 4.4: test -> (tau1, tau2 [N m], theta_1i [rad], theta_2 [deg])
TABLE_4_4 = {
    1: (100, 100, 0, 0), 2: (-100, -100, 0, 0), 3: (25, 250, 0, 0), 4: (-100, 100, 0, 0),
    5: (100, 100, 0, 2), 6: (-100, -100, 0, 2), 7: (25, 250, 0, 2), 8: (-100, 100, 0, 2),
}


def rig_peaks(tire):
    runs = {c: simulate_caster_rig(load, trail, duration=120.0, dt=2e-3, tire=tire)
            for c, (load, trail) in RIG_CONFIGURATIONS.items()}
    return runs


def fitted_exponent(x, y):
    return np.polyfit(np.log(x), np.log(y), 1)[0]


@pytest.fixture(scope='module')
def rig_runs():
    return {'full': rig_peaks(RigTire()),
            'torque_only': rig_peaks(RigTire(rolling_resistance=0.0,
                                             speed_dependent_friction=False))}


@pytest.mark.parametrize('trail', [0.075, 0.1, 0.125])
def test_rig_peak_forces_scale_with_load_to_the_1_5(rig_runs, trail):
    configs = [c for c, (_, d4) in RIG_CONFIGURATIONS.items() if d4 == trail]
    loads = [RIG_CONFIGURATIONS[c][0] for c in configs]
    # Only the ground reaction torque (3.44): exactly N^1.5 (Sec. 4.1.2.5)
    exact = rig_runs['torque_only']
    for peak in ('peak_lateral_force', 'peak_longitudinal_force'):
        values = [getattr(exact[c], peak) for c in configs]
        assert fitted_exponent(loads, values) == pytest.approx(1.5, abs=1e-6)
    # The full tire adds the rolling resistance k2 N (linear in N, 2-16 % of the peak)
    # and the speed-dependent friction: the trend stays within 0.06 of 1.5.
    full = rig_runs['full']
    for peak in ('peak_lateral_force', 'peak_longitudinal_force'):
        values = [getattr(full[c], peak) for c in configs]
        assert fitted_exponent(loads, values) == pytest.approx(1.5, abs=0.06)


def test_rig_peak_forces_scale_with_one_over_trail(rig_runs):
    # (3.42): F14 = tau / d4; Sec. 4.1.2.7 reports exponents close to -1
    configs = [5, 10, 15]                       # 278.5 N at 0.075, 0.1, 0.125 m
    trails = [RIG_CONFIGURATIONS[c][1] for c in configs]
    for runs, tolerance in ((rig_runs['torque_only'], 1e-4), (rig_runs['full'], 0.08)):
        for peak in ('peak_lateral_force', 'peak_longitudinal_force'):
            values = [getattr(runs[c], peak) for c in configs]
            assert fitted_exponent(trails, values) == pytest.approx(-1.0, abs=tolerance)


def test_rig_peak_lateral_force_is_at_the_relaxation_angle(rig_runs):
    # Sec. 4.1.2.3: the peak lateral force lies where (4.2) takes over, |sin theta5| =
    # theta_F (14.5 deg): 165.3 deg or, as the model is symmetric, 14.7 deg.
    run = rig_runs['full'][5]
    peak_angle = math.degrees(run.caster_angle[np.argmax(np.abs(run.lateral_force))])
    edge = math.degrees(math.asin(math.radians(14.5)))
    assert min(abs(peak_angle - edge), abs(peak_angle - (180 - edge))) < 0.1
    # the peak is tau/d4 |cos theta| less the rolling part k2 N sin theta (3.39)
    tire = RigTire()
    load, trail = RIG_CONFIGURATIONS[5]
    mu = tire.friction_coefficient * (0.4511 * math.exp(-0.4603 * 3.6 * 0.0095 * math.cos(
        math.radians(14.5))) + 0.2376) / 0.6887
    tau = 2 * mu * load ** 1.5 / (3 * math.sqrt(math.pi * tire.tire_pressure))
    angle = math.radians(peak_angle)
    expected = tau / trail * abs(math.cos(angle)) \
        - tire.rolling_resistance * load * abs(math.sin(angle))
    assert run.peak_lateral_force == pytest.approx(expected, rel=2e-3)


@pytest.mark.parametrize('speed', [0.0095, 0.0122, 0.025])
def test_rig_caster_angle_matches_the_closed_form(speed):
    run = simulate_caster_rig(180.4, 0.1, speed=speed, duration=60.0, dt=1e-3)
    expected = caster_angle_closed_form(run.time, math.radians(175.0), speed, 0.1)
    assert_allclose(run.caster_angle, expected, atol=1e-9)
    assert run.caster_angle[-1] < run.caster_angle[0]


def run_table_4_4(test, duration=10.0):
    tau1, tau2, heading, slope = TABLE_4_4[test]
    robot = SOLIDWORKS.replace(**{'terrain.slope_primary': math.radians(slope)})
    return simulate(robot, (tau1, tau2), duration, initial_heading=heading, record_every=100)


@pytest.fixture(scope='module')
def table_4_4_runs():
    return {test: run_table_4_4(test) for test in TABLE_4_4}


def test_solidworks_equal_torques_curve_with_the_lateral_com(table_4_4_runs):
    # Tests 1/2: the COM is 0.395 m right of the axle midpoint, so equal drive forces turn
    # the vehicle towards the COM side when driving forward (yaw < 0, clockwise).
    forward_run = table_4_4_runs[1].states
    assert forward_run.x[-1] > 5.0
    assert forward_run.yaw[-1] < -0.1
    assert np.all(np.diff(forward_run.yaw) <= 1e-12)
    backward_run = table_4_4_runs[2].states
    assert backward_run.forward_speed[10] < 0.0
    assert backward_run.x[10] < 0.0


def test_solidworks_unequal_and_opposite_torques_turn(table_4_4_runs):
    # Test 3: tau1 < tau2 turns left; test 4: opposite torques spin counter-clockwise.
    assert table_4_4_runs[3].states.yaw[-1] > 0.5
    spin = table_4_4_runs[4].states
    assert spin.yaw[-1] > 2.0
    assert np.all(np.diff(spin.yaw) > 0)


@pytest.mark.parametrize('level, sloped', [(1, 5), (3, 7), (4, 8)])
def test_solidworks_slope_pulls_the_vehicle_downhill(table_4_4_runs, level, sloped):
    # Tests 5-8 start across a 2 deg slope with downhill on the right (-y of the plane
    # frame): against the level runs 1-4 the vehicle ends up further downhill.
    flat = table_4_4_runs[level].states
    slope = table_4_4_runs[sloped].states
    assert slope.y[-1] < flat.y[-1] - 1.0


@pytest.mark.parametrize('level, sloped', [(1, 5), (2, 6), (3, 7), (4, 8)])
def test_solidworks_slope_turns_the_nose_downhill(level, sloped):
    # The lateral slope force F7 acts at G, 0.793 m ahead of the axle, and the wheels do not
    # slip sideways: its moment -F7 d1 (3.35) turns the nose downhill (clockwise here) in
    # every test. Reversing (tests 2, 6) that makes the tail, which leads, climb instead.
    flat = run_table_4_4(level, duration=3.0).states
    slope = run_table_4_4(sloped, duration=3.0).states
    assert slope.yaw[-1] < flat.yaw[-1] - 0.2


def test_solidworks_straight_line_closed_form():
    # Symmetric variant (COM on the centre line): equal torques accelerate in a straight
    # line with a = 2 tau / r / (m + 2 I_W / r^2) (wheel inertia, (3.56)/(3.57)).
    robot = SOLIDWORKS.replace(**{'body.com_y': 0.0})
    run = simulate(robot, (100.0, 100.0), 5.0, record_every=5000).states
    r1, m, iw = 0.25, 1570.31, 0.9
    accel = 2 * 100.0 / r1 / (m + 2 * iw / r1 ** 2)
    assert run.forward_speed[-1] == pytest.approx(accel * 5.0, rel=1e-10)
    assert run.x[-1] == pytest.approx(0.5 * accel * 25.0, rel=1e-10)
    assert run.yaw[-1] == pytest.approx(0.0, abs=1e-12)
