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
diff_drive_controller (ros2_controllers, Jazzy) in this node's terms: the translation.

The node takes a diff_drive_controller parameter file. This module holds what that takes:
the limit parameters of each axis under diff_drive_controller's names, with its
asymmetric and deprecated variants (:func:`limit_parameters`), their translation into this
node's symmetric limiter (:func:`axis_limits`, with a WARN for each difference), the check
of ``wheel_separation`` and ``wheel_radius`` against the robot file
(:func:`check_robot_geometry`), and the table of every diff_drive_controller parameter and
what this node does with it (:data:`DIFF_DRIVE_CONTROLLER`, the node reference's table).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping

from ddmr_twin.control.limiter import AxisLimits
from ddmr_twin.errors import ConfigError
from ddmr_twin.parameter_spec import ParameterSpec

NAN = math.nan


def limit_parameters(axis: str, unit: str, velocity: float, accel: float,
                     decel: float) -> list:
    """Return the specs of one axis's limits, under diff_drive_controller's names."""
    per_s = f'{unit}/s'
    return [
        ParameterSpec(f'{axis}.max_velocity', velocity, f'{axis} upper velocity limit',
                      unit, nan_disables=True),
        ParameterSpec(f'{axis}.min_velocity', NAN, f'{axis} lower velocity limit (<= 0; NaN: '
                      '-max_velocity)', unit, nan_disables=True, sign=-1),
        ParameterSpec(f'{axis}.max_acceleration', accel, f'{axis} limit while speeding up',
                      per_s, nan_disables=True),
        ParameterSpec(f'{axis}.max_deceleration', decel, f'{axis} limit while slowing down '
                      '(also the cmd_vel timeout braking); <= 0 as in diff_drive_controller, '
                      'a positive value is taken as its magnitude with a WARN', per_s,
                      nan_disables=True, sign=0),
        ParameterSpec(f'{axis}.max_jerk', NAN, f'{axis} jerk limit', f'{per_s}/s',
                      nan_disables=True),
        # diff_drive_controller's asymmetric and deprecated limits (Jazzy): accepted
        ParameterSpec(f'{axis}.max_acceleration_reverse', NAN, f'{axis} speeding up in '
                      'reverse (<= 0; NaN: -max_acceleration); this limiter is symmetric: a '
                      'different magnitude gives a WARN', per_s, nan_disables=True, sign=-1),
        ParameterSpec(f'{axis}.max_deceleration_reverse', NAN, f'{axis} slowing down in '
                      'reverse (>= 0; NaN: -max_deceleration); symmetric, as above', per_s,
                      nan_disables=True),
        ParameterSpec(f'{axis}.min_jerk', NAN, f'{axis} lower jerk limit (<= 0; NaN: '
                      '-max_jerk); symmetric, as above', f'{per_s}/s', nan_disables=True,
                      sign=-1),
        ParameterSpec(f'{axis}.min_acceleration', NAN, 'deprecated in diff_drive_controller: '
                      'max_deceleration when that is NaN (WARN)', per_s, nan_disables=True,
                      sign=0),
        *(ParameterSpec(f'{axis}.has_{kind}_limits', True, 'deprecated in '
                        f'diff_drive_controller: false disables the {kind} limits (WARN)',
                        read_only=True)
          for kind in ('velocity', 'acceleration', 'jerk')),
    ]


def axis_limits(values: Mapping[str, Any], axis: str, warnings: list,
                check: Callable[[str, Any], Any]) -> AxisLimits:
    """
    Return one axis's limits in this limiter's terms, from diff_drive_controller's names.

    ``check(name, value)`` validates a value by its spec; WARN lines go to ``warnings``.
    """
    get = {limit: check(f'{axis}.{limit}', values[f'{axis}.{limit}']) for limit in (
        'max_velocity', 'min_velocity', 'max_acceleration', 'max_deceleration', 'max_jerk',
        'max_acceleration_reverse', 'max_deceleration_reverse', 'min_jerk',
        'min_acceleration')}
    deceleration = get['max_deceleration']
    if math.isnan(deceleration) and not math.isnan(get['min_acceleration']):
        warnings.append(f'{axis}.min_acceleration is deprecated (diff_drive_controller): '
                        'used as max_deceleration')
        deceleration = get['min_acceleration']
    if deceleration > 0.0:
        warnings.append(f'{axis}.max_deceleration = {deceleration:g}: diff_drive_controller '
                        f'(Jazzy) expects <= 0; using {-deceleration:g}')
    deceleration = abs(deceleration)
    for reverse, forward, value in (('max_acceleration_reverse', 'max_acceleration',
                                     get['max_acceleration']),
                                    ('max_deceleration_reverse', 'max_deceleration',
                                     deceleration),
                                    ('min_jerk', 'max_jerk', get['max_jerk'])):
        given = get[reverse]
        if not math.isnan(given) and not abs(abs(given) - value) <= 1e-12 * max(1.0, value):
            warnings.append(f'{axis}.{reverse} = {given:g}: this limiter is symmetric; '
                            f'using |{axis}.{forward}| = {value:g} in reverse too')
    velocity = (get['max_velocity'], get['min_velocity'])
    acceleration = (get['max_acceleration'], deceleration)
    jerk = get['max_jerk']
    for kind in ('velocity', 'acceleration', 'jerk'):
        if not check(f'{axis}.has_{kind}_limits', values[f'{axis}.has_{kind}_limits']):
            warnings.append(f'{axis}.has_{kind}_limits is deprecated (diff_drive_controller):'
                            f' set the {kind} limits to .nan instead; disabling them')
            if kind == 'velocity':
                velocity = (NAN, NAN)
            elif kind == 'acceleration':
                acceleration = (NAN, NAN)
            else:
                jerk = NAN
    return AxisLimits(velocity[0], velocity[1], acceleration[0], acceleration[1],
                      jerk).validated(axis)


def check_robot_geometry(settings, track_width: float,
                         radius: float) -> None:
    """
    Raise ConfigError when diff_drive_controller's wheel_separation / wheel_radius disagree.

    ``settings`` are the node's (:class:`ddmr_twin.ros.parameters.NodeSettings`).

    The robot file is the source of both: a parameter file that differs by more than 1 %
    describes another robot (calibration belongs in the multipliers).
    """
    for name, given, actual, source in (
            ('wheel_separation', settings.odometry.wheel_separation, track_width,
             'robot.drive_wheels.track_width'),
            ('wheel_radius', settings.odometry.wheel_radius, radius,
             'robot.drive_wheels.radius')):
        multiplier = 'wheel_separation_multiplier' if name == 'wheel_separation' \
            else 'left/right_wheel_radius_multiplier'
        if given > 0.0 and abs(given - actual) > 0.01 * actual:
            raise ConfigError(f'{name} = {given:g} m disagrees with {source} = {actual:g} m of '
                              'the robot file (more than 1 %): fix one of them, or use '
                              f'{multiplier} for calibration')


_SAME = 'same name, sign and meaning'
_LIMIT = 'same; NaN disables'
_SYMMETRIC = ('accepted; this limiter is symmetric: NaN or the magnitude of the forward limit '
              'is used, a different value gives a WARN')
_DEPRECATED_FLAG = ('accepted; false disables those limits with the same deprecation WARN as '
                    'diff_drive_controller')

# Every parameter of diff_drive_controller (ros2_controllers, jazzy branch,
# diff_drive_controller/src/diff_drive_controller_parameter.yaml): Jazzy default, what the
# node does with it. test_ros_frames.py checks that each is a declared node parameter.
DIFF_DRIVE_CONTROLLER = (
    ('left_wheel_names', '[]', 'joint_states name of the left drive wheel (one name: one '
     'wheel per side); default wheel_left_joint'),
    ('right_wheel_names', '[]', 'likewise, right; default wheel_right_joint'),
    ('wheel_separation', '0.0', 'checked against robot.drive_wheels.track_width: start-up '
     'error (exit 2) when they differ by more than 1 %; 0: not checked'),
    ('wheel_radius', '0.0', 'checked against robot.drive_wheels.radius likewise'),
    ('wheel_separation_multiplier', '1.0', 'applied to odometry and the wheel set-points, '
     'at run time too'),
    ('left_wheel_radius_multiplier', '1.0', 'likewise, left wheel radius'),
    ('right_wheel_radius_multiplier', '1.0', 'likewise, right wheel radius'),
    ('tf_frame_prefix_enable', 'true', 'same: prefixes odom, base and the force frames'),
    ('tf_frame_prefix', '""', 'same: empty means the node namespace (/robot1 -> robot1/)'),
    ('odom_frame_id', 'odom', _SAME),
    ('base_frame_id', 'base_link', _SAME),
    ('pose_covariance_diagonal', '[0.0 x 6]', 'same; default [0.001 x 5, 0.01]'),
    ('twist_covariance_diagonal', '[0.0 x 6]', 'same; default [0.001 x 5, 0.01]'),
    ('open_loop', 'false', 'same: odometry integrates the limited command'),
    ('position_feedback', 'true', 'same: false integrates the wheel speeds x dt'),
    ('enable_odom_tf', 'true', 'same (needs tf2_ros; without it, one INFO line at start)'),
    ('cmd_vel_timeout', '0.5', 'same; 0 disables the timeout, with a WARN'),
    ('publish_limited_velocity', 'false', 'same: ~/cmd_vel_out (TwistStamped)'),
    ('velocity_rolling_window_size', '10', 'same meaning (mean of the odom twist); default 1: '
     'the drive measures the wheel speeds, it does not difference positions'),
    ('publish_rate', '50.0', 'same: odom, TF, joint_states and force topics'),
    *((f'{axis}.{name}', '.nan', text) for axis in ('linear.x', 'angular.z')
      for name, text in (
          ('has_velocity_limits', _DEPRECATED_FLAG),
          ('has_acceleration_limits', _DEPRECATED_FLAG),
          ('has_jerk_limits', _DEPRECATED_FLAG),
          ('max_velocity', _LIMIT), ('min_velocity', _LIMIT + '; NaN: -max_velocity'),
          ('max_acceleration', _LIMIT),
          ('max_deceleration', _LIMIT + '; <= 0; a positive value is taken as its magnitude, '
           'with a WARN'),
          ('min_acceleration', 'deprecated: used as max_deceleration when that is NaN, with '
           'a WARN'),
          ('max_acceleration_reverse', _SYMMETRIC),
          ('max_deceleration_reverse', _SYMMETRIC),
          ('max_jerk', _LIMIT),
          ('min_jerk', _SYMMETRIC))),
)


def diff_drive_controller_table_markdown() -> str:
    """Return the table of diff_drive_controller's parameters."""
    lines = ['| diff_drive_controller parameter | Jazzy default | this node |', '|---|---|---|']
    for name, default, text in DIFF_DRIVE_CONTROLLER:
        if name.endswith(('has_velocity_limits', 'has_acceleration_limits',
                          'has_jerk_limits')):
            default = 'true'
        lines.append(f'| `{name}` | `{default}` | {text} |')
    return '\n'.join(lines)


__all__ = ['axis_limits', 'check_robot_geometry', 'DIFF_DRIVE_CONTROLLER',
           'diff_drive_controller_table_markdown', 'limit_parameters']
