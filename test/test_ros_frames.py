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
The node's ROS-facing parts without ROS: frame prefixes, URDF, parameters, odometry, diagnostics.

The model residual figure: the sim drive and the node's force tracker along a shortened
S-path (the demo's path with quicker ramps and turns), no ROS in between.
"""

import dataclasses
import math
from pathlib import Path
import xml.etree.ElementTree as ElementTree

from ddmr_twin.config import load_robot
from ddmr_twin.control.diagnostics import LoopTimingMonitor
from ddmr_twin.control.odometry import WheelOdometry
from ddmr_twin.control.tracking import DriveForceTracker
from ddmr_twin.drive.sim import SimDrive
from ddmr_twin.errors import ConfigError
from ddmr_twin.model import s_path
from ddmr_twin.ros.interface import DIFF_DRIVE_CONTROLLER
from ddmr_twin.ros.parameters import check_robot_geometry, PARAMETER_INDEX, PARAMETERS, \
    settings_from_values, unknown_parameters
from ddmr_twin.ros.robot_description import urdf_from_robot
import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
PRESETS = ('archie_junior', 'nico_bot', 'solidworks_test_vehicle')
DDC_FILE = REPO / 'test' / 'config' / 'diff_drive_controller_jazzy.yaml'


def _values(**changes):
    values = {spec.name: (math.nan if spec.default is None else spec.default)
              for spec in PARAMETERS}
    values.update({k.replace('__', '.'): v for k, v in changes.items()})
    return values


# ---- frames --------------------------------------------------------------------------
@pytest.mark.parametrize('namespace, enable, prefix, expected', [
    ('/', True, '', ''),                    # root namespace: no prefix
    ('', True, '', ''),
    ('/robot1', True, '', 'robot1/'),       # diff_drive_controller: namespace, no leading /
    ('/fleet/robot2', True, '', 'fleet/robot2/'),
    ('/robot1', True, 'tb3/', 'tb3/'),      # tf_frame_prefix wins
    ('/robot1', True, '/tb3', 'tb3/'),      # a trailing / is added, a leading one removed
    ('/robot1', False, 'tb3', ''),          # tf_frame_prefix_enable: false
])
def test_frame_prefix_follows_diff_drive_controller(namespace, enable, prefix, expected):
    from ddmr_twin.ros.messages import frame_prefix
    assert frame_prefix(namespace, enable, prefix) == expected


# ---- URDF ----------------------------------------------------------------------------
@pytest.mark.parametrize('name', PRESETS)
def test_shipped_urdf_is_current_and_a_consistent_tree(name):
    robot = load_robot(name)
    text = (REPO / 'config' / f'{name}.urdf').read_text(encoding='utf-8')
    assert text == urdf_from_robot(robot), \
        f'config/{name}.urdf is out of date: python -m ddmr_twin urdf --robot {name} -o ...'
    root = ElementTree.fromstring(text)
    links = [link.get('name') for link in root.findall('link')]
    joints = root.findall('joint')
    assert len(set(links)) == len(links)
    children = [j.find('child').get('link') for j in joints]
    parents = [j.find('parent').get('link') for j in joints]
    # a tree: every link but the root is the child of exactly one joint, parents exist
    assert sorted(children) == sorted(set(links) - {'base_link'})
    assert set(parents) <= set(links)
    by_name = {j.get('name'): j for j in joints}
    movable = {n for n, j in by_name.items() if j.get('type') != 'fixed'}
    from ddmr_twin.ros.messages import JointNames
    assert movable == set(JointNames().all)   # joint_states names = the URDF's joints
    # every frame a force topic is stamped with is a link
    for frame in ('wheel_left_contact', 'wheel_right_contact', 'caster_left_king_pin',
                  'caster_right_king_pin'):
        assert frame in links

    def position(joint_name):
        return [float(v) for v in by_name[joint_name].find('origin').get('xyz').split()]

    wheels, casters = robot.drive_wheels, robot.casters
    assert position('wheel_left_joint') == pytest.approx([0.0, wheels.half_track,
                                                          wheels.radius], abs=1e-6)
    assert position('caster_right_king_pin_joint')[:2] == pytest.approx(
        [casters.wheel_base, -casters.half_track], abs=1e-6)
    # caster contact: the trail d4 behind the king pin, on the ground (z of king pin + z)
    king_pin_z = position('caster_left_king_pin_joint')[2]
    contact = position('caster_left_contact_joint')
    assert contact[0] == pytest.approx(-casters.trail, abs=1e-6)
    assert king_pin_z + contact[2] == pytest.approx(0.0, abs=1e-9)
    # the masses add up to M_G and their centre of mass is G (tolerance: 6 digits printed)
    masses, moments = 0.0, np.zeros(3)
    for link in root.findall('link'):
        inertial = link.find('inertial')
        if inertial is None:
            continue
        mass = float(inertial.find('mass').get('value'))
        local = np.array([float(v) for v in inertial.find('origin').get('xyz').split()])
        masses += mass
        moments += mass * (local + _link_origin(root, link.get('name')))
    body = robot.body
    assert masses == pytest.approx(body.mass, rel=1e-5)
    np.testing.assert_allclose(moments / masses, [body.com_x, body.com_y, body.com_height],
                               atol=1e-4)


def _link_origin(root, link):
    """Origin of ``link`` in base_link (the tree has no rotations)."""
    for joint in root.findall('joint'):
        if joint.find('child').get('link') == link:
            xyz = np.array([float(v) for v in joint.find('origin').get('xyz').split()])
            return xyz + _link_origin(root, joint.find('parent').get('link'))
    return np.zeros(3)


# ---- parameters ----------------------------------------------------------------------
def test_every_diff_drive_controller_parameter_is_declared_and_documented():
    names = [name for name, _, _ in DIFF_DRIVE_CONTROLLER]
    assert len(names) == len(set(names)) == 20 + 2 * 12   # Jazzy's parameter file
    for name in names:
        assert name in PARAMETER_INDEX, name
    shipped = yaml.safe_load(DDC_FILE.read_text())['test_diff_drive_controller'][
        'ros__parameters']
    assert unknown_parameters(shipped) == []
    assert unknown_parameters(['linear.x.max_velocity', 'has_velocity_limits', 'qos_overrides'
                               './odom.publisher.depth', 'use_sim_time', 'robot.body.mass']) \
        == ['has_velocity_limits']


def test_diff_drive_controller_signs_and_meanings():
    settings = settings_from_values(_values(linear__x__max_deceleration=-0.4,
                                            cmd_vel_timeout=0.0))
    assert settings.linear.max_deceleration == 0.4      # Jazzy: <= 0, the limiter: magnitude
    assert settings.command_timeout == math.inf
    assert any('cmd_vel_timeout = 0' in w for w in settings.warnings)
    legacy = settings_from_values(_values(linear__x__max_deceleration=0.4))
    assert legacy.linear.max_deceleration == 0.4
    assert any('expects <= 0' in w for w in legacy.warnings)
    deprecated = settings_from_values(_values(angular__z__has_acceleration_limits=False,
                                              linear__x__max_acceleration_reverse=-3.0))
    assert math.isnan(deprecated.angular.max_acceleration)
    assert math.isnan(deprecated.angular.max_deceleration)
    assert any('has_acceleration_limits is deprecated' in w for w in deprecated.warnings)
    assert any('max_acceleration_reverse = -3' in w for w in deprecated.warnings)
    with pytest.raises(ConfigError, match='linear.x.min_jerk'):
        settings_from_values(_values(linear__x__min_jerk=1.0))
    with pytest.raises(ConfigError, match='left_wheel_names'):
        settings_from_values(_values(left_wheel_names=['a', 'b']))
    robot = load_robot('nico_bot')
    fine = settings_from_values(_values(wheel_separation=0.836, wheel_radius=0.1665))
    check_robot_geometry(fine, robot.drive_wheels.track_width, robot.drive_wheels.radius)
    wrong = settings_from_values(_values(wheel_separation=0.40))
    with pytest.raises(ConfigError, match=r'wheel_separation = 0.4 m disagrees with '
                       r'robot.drive_wheels.track_width = 0.836'):
        check_robot_geometry(wrong, robot.drive_wheels.track_width, robot.drive_wheels.radius)


def test_odometry_multipliers_and_feedback_modes():
    # left wheel 10 % larger: equal wheel angles drive a circle of the closed-form radius
    odometry = WheelOdometry(0.2, 0.5, left_radius=0.22, right_radius=0.2)
    odometry.update(0.0, 0.0, 0.0, 0.0)
    pose = odometry.update(10.0, 10.0, 1.0, 1.0)
    ds, d_yaw = (2.2 + 2.0) / 2, (2.0 - 2.2) / 0.5
    radius = ds / d_yaw
    assert pose.yaw == pytest.approx(d_yaw)
    assert pose.x == pytest.approx(radius * math.sin(d_yaw))
    assert pose.angular == pytest.approx((0.2 - 0.22) / 0.5)
    # position_feedback false: the speeds held over dt; open loop: the command held over dt
    by_speed = WheelOdometry(0.2, 0.5).update_from_velocity(5.0, 5.0, 0.1)
    assert (by_speed.x, by_speed.linear) == pytest.approx((0.1, 1.0))
    open_loop = WheelOdometry(0.2, 0.5).update_open_loop(0.5, 0.0, 0.2)
    assert open_loop.x == pytest.approx(0.1)
    # the rolling window averages the published twist over the last readings
    rolling = WheelOdometry(0.2, 0.5, rolling_window=2)
    rolling.update_from_velocity(0.0, 0.0, 0.1)
    assert rolling.update_from_velocity(10.0, 10.0, 0.1).linear == pytest.approx(1.0)
    assert rolling.update_from_velocity(10.0, 10.0, 0.1).linear == pytest.approx(2.0)


# ---- diagnostics ---------------------------------------------------------------------
def test_loop_timing_warns_on_a_late_fraction_and_clears_with_hysteresis():
    monitor = LoopTimingMonitor(late_fraction=0.01, lateness_limit=0.002, clear_windows=3)
    assert not monitor.evaluate(1, 500, 0.0005)          # one late tick of 500: noise
    assert not monitor.evaluate(5, 500, 0.0005)          # exactly 1 %: not above
    assert monitor.evaluate(6, 500, 0.0005)              # above the fraction
    assert monitor.evaluate(3, 500, 0.0005)              # 0.6 %: above half, stays WARN
    assert monitor.evaluate(0, 500, 0.0005)              # good 1 of 3
    assert monitor.evaluate(0, 500, 0.0005)              # good 2 of 3
    assert not monitor.evaluate(0, 500, 0.0005)          # good 3 of 3: OK again
    assert monitor.evaluate(0, 500, 0.003)               # p99 above the limit
    assert monitor.evaluate(0, 500, 0.0005)
    assert monitor.evaluate(2, 500, 0.0021)              # a bad window restarts the count
    report = monitor.report(0, 0, 0, 0.0, 0.0, 0.0, 0.0, 1000.0)
    assert report.level == 1 and report.value('late_fraction') == '0'


def test_model_residual_along_a_shortened_s_path_is_within_5_percent():
    """
    Sim drive + the node's tracker, the S-path of Sec. 5.2 with quicker ramps and turns.

    The set-points change at the node's control rate (100 Hz, so the PI loops' torque
    ripples as in the node) and the tracker reads at its publish rate (50 Hz). In sim the
    measured force and the model are the same physics: the residual is the tracker's own
    error, which must stay within 5 % of the peak drive force.
    """
    robot = load_robot('archie_junior')
    path = s_path(dt=0.01, speed=0.3, accel=0.3, yaw_rate=0.2, yaw_accel=0.2, duration=40.0)
    drive = SimDrive(robot, physics_rate=1000.0, threaded=False)
    drive.open()
    tracker = DriveForceTracker(robot)
    wheels = robot.drive_wheels
    residuals, peak = [], 0.0
    for step in range(path.n_steps):
        v, w = path.speed[2 * step], path.yaw_rate[2 * step]
        drive.set_wheel_velocities((v - wheels.half_track * w) / wheels.radius,
                                   (v + wheels.half_track * w) / wheels.radius)
        drive.advance(10)
        if step % 2:
            # an un-threaded drive stamps with the wall clock: use the model time instead
            states = dataclasses.replace(drive.read(), stamp_ns=(step + 1) * 10_000_000)
            tracked = tracker.update(states)
            peak = max(peak, *map(abs, tracked.measured_force))
            if tracked.residual is not None:
                residuals.append(tracked.residual)
    residuals = np.abs(np.array(residuals))
    assert len(residuals) > 0.9 * path.n_steps / 2       # moving nearly all the time
    worst, rms = residuals.max(), math.sqrt((residuals ** 2).mean())
    print(f'archie_junior S-path (40 s): peak drive force {peak:.0f} N, residual max '
          f'{worst:.1f} N ({100 * worst / peak:.2f} %), RMS {rms:.2f} N')
    assert peak > 500.0                                   # the ramps load the drive
    assert worst <= 0.05 * peak


def test_a_repeated_reading_repeats_the_interval_instead_of_a_zero_acceleration_sample():
    # A drive whose reading has not advanced between two publish ticks returns the same
    # stamp again. The tracker must then say what it said for that stamp (the node
    # republishes it), not evaluate the model with zero accelerations: while the robot
    # accelerates that would differ from the interval's forces by M a.
    robot = load_robot('nico_bot')
    drive = SimDrive(robot, physics_rate=1000.0, threaded=False)
    drive.open()
    tracker = DriveForceTracker(robot)
    setpoint = 0.4 / robot.drive_wheels.radius          # accelerating towards 0.4 m/s
    tracked = None
    for step in range(1, 16):
        drive.set_wheel_velocities(setpoint, setpoint)
        drive.advance(20)
        states = dataclasses.replace(drive.read(), stamp_ns=step * 20_000_000)
        tracked = tracker.update(states)
    assert tracked.dt == pytest.approx(0.02)
    assert tracked.residual is not None
    repeated = tracker.update(states)
    assert repeated.dt == 0.0 and repeated.residual is None     # counted once
    np.testing.assert_array_equal(repeated.values, tracked.values)
    assert repeated.measured_force == tracked.measured_force
    # the next reading closes the interval from the last real one again
    drive.advance(20)
    after = tracker.update(dataclasses.replace(drive.read(), stamp_ns=16 * 20_000_000))
    assert after.dt == pytest.approx(0.02)
