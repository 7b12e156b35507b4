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
Sec. 4.1, 4.2, 5.4-5.6: the physics the other studies rely on.

The stability runs are the forward model from rest (Tables 5.8/5.9, 6 s and 14.14 s at
1 ms); the chassis, inertia and case-study runs are inverse; the rig runs one caster.
"""

import math

from ddmr_twin.config import load_robot
from ddmr_twin.studies import case_study, caster_rig, chassis, inertia, solidworks, stability
import numpy as np
import pytest


@pytest.fixture(scope='module')
def archie():
    return load_robot('archie_junior')


@pytest.fixture(scope='module')
def trail_runs(archie):
    return [stability.run_test(archie, t) for t in stability.TABLE_5_8]


def test_casters_leading_are_more_stable_than_trailing(trail_runs):
    # Sec. 5.4: tests 1, 2 drive forwards (casters ahead), 3, 4 backwards (casters behind);
    # compare the worst case over the trails of Table 5.8
    leading = trail_runs[0]
    trailing = trail_runs[2]
    assert max(leading.max_lateral_deviation) < 0.9 * max(trailing.max_lateral_deviation)
    assert max(leading.max_heading_deviation) < 0.9 * max(trailing.max_heading_deviation)
    assert np.mean(leading.max_lateral_deviation) < np.mean(trailing.max_lateral_deviation)


def test_mirrored_caster_angles_mirror_the_path(trail_runs):
    for a, b in ((0, 1), (2, 3)):
        np.testing.assert_allclose(trail_runs[a].max_lateral_deviation,
                                   trail_runs[b].max_lateral_deviation, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(trail_runs[a].x1, -trail_runs[b].x1, atol=1e-6)


def test_longer_trail_reduces_the_short_trail_deviation(trail_runs):
    # the caster forces scale with 1/d4 (3.46): from 0.1 m to 0.5 m the deviation falls
    dev = trail_runs[0].max_lateral_deviation
    values = trail_runs[0].test.values
    assert dev[values.index(0.5)] < 0.5 * dev[values.index(0.15)]


def test_reference_run_covers_about_10_m(archie):
    # Sec. 5.4: 447.3 N per wheel for 14.14 s gives a 10 m trajectory with L1 = 0
    assert stability.reference_distance(archie) == pytest.approx(10.0, rel=0.1)


def test_lateral_com_deviation_grows_and_com_trailing_is_worse(archie):
    leading = stability.run_test(archie, stability.TABLE_5_9[0], values=(0.1, 0.2, 0.4))
    trailing = stability.run_test(archie, stability.TABLE_5_9[3], values=(0.1, 0.2, 0.4))
    assert all(np.diff(leading.max_lateral_deviation) > 0)
    assert all(np.diff(leading.max_heading_deviation) > 0)
    assert trailing.max_lateral_deviation[-1] > leading.max_lateral_deviation[-1]
    # COM to the right, pushed from the axle: the vehicle turns right (clockwise)
    assert leading.x1[-1, -1] > 0.0


def test_chassis_loads_fall_with_trail_and_turned_in_mirrors_turned_out(archie):
    trails = (0.01, 0.03, 0.09, 0.3)
    turned_in = chassis.run_test(archie, 1, trails, duration=6.0)
    turned_out = chassis.run_test(archie, 2, trails, duration=6.0)
    assert all(np.diff(turned_in.max_splay_force) < 0)
    assert all(np.diff(np.abs(turned_in.min_splay_force)) < 0)
    np.testing.assert_allclose(turned_in.max_splay_force,
                               -np.array(turned_out.min_splay_force), rtol=1e-9)
    # a 1 cm trail loads the chassis at least ten times more than a 30 cm one (1/d4)
    assert turned_in.max_splay_force[0] > 10 * turned_in.max_splay_force[-1]


def test_straight_acceleration_motion():
    motion = chassis.straight_acceleration(0.1, 2.0, dt=1e-3)
    assert motion.duration == pytest.approx(2.0)
    assert motion.speed[-1] == pytest.approx(0.2)
    assert np.all(motion.yaw_rate == 0.0)


def test_inertia_tables(archie):
    assert [r[0] for r in inertia.TABLE_5_12] == [r[0] for r in inertia.TABLE_5_11]
    assert len({r[0] for r in inertia.TABLE_5_12}) == 10
    wide = inertia.run_table(archie, '5.11', duration=20.0)
    fixed = inertia.run_table(archie, '5.12', duration=20.0)
    assert all(np.diff(wide.peak_drive_force) < 0)
    assert all(np.diff(fixed.peak_drive_force) < 0)
    assert fixed.peak_drive_force[0] == pytest.approx(wide.peak_drive_force[0], rel=1e-12)
    # a heavier, stiffer-to-turn chassis needs more force at every wider track
    assert all(f < w for f, w in zip(fixed.peak_drive_force[1:], wide.peak_drive_force[1:]))


def test_case_study_set_up(archie):
    robot = case_study.case_robot(archie)
    assert robot.drive_wheels.friction_coefficient == 0.37
    assert robot.casters.friction_coefficient == 0.37
    assert robot.motor.drivetrain_efficiency == 0.8
    nominal, maximum = case_study.motor_forces(robot)
    assert maximum == pytest.approx(robot.motor.wheel_peak_torque / robot.drive_wheels.radius)
    assert nominal < maximum
    run = case_study.run_trajectory(robot, 6, record_every=100)
    assert run.time[-1] == pytest.approx(106.0)
    assert run.peak_drive_force >= np.abs(run.drive_force).max() - 1e-9
    # traction force is mu N of the drive wheels
    grip = case_study.run_trajectory(case_study.case_robot(archie, 0.74), 6, record_every=100)
    np.testing.assert_allclose(grip.traction_force, 2.0 * run.traction_force, rtol=1e-9)
    assert grip.min_traction_margin > run.min_traction_margin
    summary = run.summary()
    assert summary['passes'] == (not summary['slips'] and not summary['over_maximum_force'])


def test_caster_rig_peaks_rise_with_load_and_fall_with_trail():
    peaks, _ = caster_rig.run_all(speeds=(0.025,))
    by = {(p.load, p.trail): p for p in peaks}
    loads = sorted({p.load for p in peaks})
    trails = sorted({p.trail for p in peaks})
    for t in trails:
        for attr in ('peak_longitudinal_force', 'peak_lateral_force'):
            series = [getattr(by[(n, t)], attr) for n in loads]
            assert all(np.diff(series) > 0), (t, attr, series)
    for attr in ('peak_longitudinal_force', 'peak_lateral_force'):
        series = [getattr(by[(loads[-1], t)], attr) for t in trails]
        assert all(np.diff(series) < 0), (attr, series)


def test_caster_rig_duration_reaches_the_final_angle():
    from ddmr_twin.model.caster_rig import caster_angle_closed_form
    d = caster_rig.run_duration(0.1, 0.01)
    angle = caster_angle_closed_form(d / 1.2, math.radians(175.0), 0.01, 0.1)
    assert math.degrees(angle) == pytest.approx(caster_rig.FINAL_ANGLE_DEG, rel=1e-6)


def test_solidworks_tests():
    robot = load_robot('solidworks_test_vehicle')
    straight = solidworks.run_test(robot, 1, duration=3.0)
    # L1 = 0.395 m to the right: equal torques turn the vehicle clockwise
    assert straight.heading_change[-1] < 0.0
    assert straight.y1[-1] > 0.0
    level = solidworks.run_test(robot, 3, duration=3.0)
    slope = solidworks.run_test(robot, 7, duration=3.0)
    assert level.heading_change[-1] > 0.0             # tau_1 < tau_2 turns left
    assert slope.x1[-1] > level.x1[-1]                 # the 2 deg slope pulls downhill
