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
The node's parameters: one table (name, default, range, description) and their validation.

``settings_from_values`` is the single validation path, used at start-up (a bad parameter
file makes the node exit non-zero with the parameter's name) and for run-time updates
(refused with the same message as ``SetParametersResult.reason``).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Mapping

from ddmr_twin.control.diagnostics import DiagnosticThresholds
from ddmr_twin.control.limiter import AxisLimits
from ddmr_twin.errors import ConfigError

NAN = math.nan


@dataclass(frozen=True)
class ParameterSpec:
    """One node parameter."""

    name: str
    default: Any                # None: taken from the robot (see description)
    description: str
    unit: str = ''
    low: float | None = None    # closed range [low, high] (declared as FloatingPointRange)
    high: float | None = None
    read_only: bool = False
    nan_disables: bool = False  # NaN allowed (disables a limit): no FloatingPointRange


def _limits(axis: str, unit: str, velocity: float, accel: float, decel: float) -> list:
    per_s = f'{unit}/s'
    return [
        ParameterSpec(f'{axis}.max_velocity', velocity, f'{axis} upper velocity limit',
                      unit, nan_disables=True),
        ParameterSpec(f'{axis}.min_velocity', NAN, f'{axis} lower velocity limit (<= 0; NaN: '
                      '-max_velocity)', unit, nan_disables=True),
        ParameterSpec(f'{axis}.max_acceleration', accel, f'{axis} limit while speeding up',
                      per_s, nan_disables=True),
        ParameterSpec(f'{axis}.max_deceleration', decel, f'{axis} limit while slowing down '
                      '(also the cmd_vel timeout braking)', per_s, nan_disables=True),
        ParameterSpec(f'{axis}.max_jerk', NAN, f'{axis} jerk limit', f'{per_s}/s',
                      nan_disables=True),
    ]


PARAMETERS = [
    ParameterSpec('robot_preset', 'archie_junior', 'robot of config/ (name or YAML path) '
                  'used when the parameter file has no robot section', read_only=True),
    ParameterSpec('mode', 'sim', "drive backend: 'sim' (forward model) or 'hardware' "
                  '(CAN, not available yet)', read_only=True),
    ParameterSpec('physics_rate', 1000.0, 'forward model and wheel controller rate (sim)',
                  'Hz', 10.0, 10000.0, read_only=True),
    ParameterSpec('control_rate', 100.0, 'command limiter rate (set-points to the drive)',
                  'Hz', 1.0, 1000.0, read_only=True),
    ParameterSpec('publish_rate', 50.0, 'rate of odom, joint_states, TF and force topics',
                  'Hz', 1.0, 1000.0, read_only=True),
    ParameterSpec('diagnostics_rate', 1.0, 'rate of /diagnostics', 'Hz', 0.1, 10.0,
                  read_only=True),
    ParameterSpec('use_stamped_vel', True, 'cmd_vel is geometry_msgs/TwistStamped (false: '
                  'Twist)', read_only=True),
    ParameterSpec('cmd_vel_timeout', 0.5, 'after this without a fresh command the robot '
                  'brakes to zero; stamped commands older than this are dropped', 's',
                  0.01, 60.0),
    *_limits('linear.x', 'm/s', 1.0, 0.5, 1.0),
    *_limits('angular.z', 'rad/s', 1.0, 1.0, 2.0),
    ParameterSpec('cmd_vel_reject.linear', 100.0, '|linear.x| above this is rejected as '
                  'absurd (not clamped)', 'm/s', 0.0, 1.0e6),
    ParameterSpec('cmd_vel_reject.angular', 100.0, '|angular.z| above this is rejected',
                  'rad/s', 0.0, 1.0e6),
    ParameterSpec('wheel_controller.bandwidth', 10.0, 'PI wheel velocity loop: closed-loop '
                  'pole frequency (sim)', 'rad/s', 0.1, 1000.0),
    ParameterSpec('wheel_controller.damping', 1.0, 'PI wheel velocity loop damping ratio',
                  '', 0.1, 10.0),
    ParameterSpec('sim.initial_heading', 0.0, 'heading theta_1i on the plane at start (0: '
                  'across the primary slope, pi/2: uphill)', 'rad', -2 * math.pi,
                  2 * math.pi, read_only=True),
    ParameterSpec('sim.slope_primary', None, 'primary slope theta_2p of the plane '
                  '(default: robot.terrain.slope_primary)', 'rad', -math.pi / 4, math.pi / 4),
    ParameterSpec('sim.slope_secondary', None, 'secondary slope theta_2s (default: '
                  'robot.terrain.slope_secondary)', 'rad', -math.pi / 4, math.pi / 4),
    ParameterSpec('odom_frame_id', 'odom', 'frame of odom (REP-105)', read_only=True),
    ParameterSpec('base_frame_id', 'base_link', 'child frame of odom', read_only=True),
    ParameterSpec('enable_odom_tf', True, 'publish TF odom -> base_link (needs tf2_ros)',
                  read_only=True),
    ParameterSpec('pose_covariance_diagonal', [0.001, 0.001, 0.001, 0.001, 0.001, 0.01],
                  'diagonal of odom pose covariance (x, y, z, roll, pitch, yaw)',
                  read_only=True),
    ParameterSpec('twist_covariance_diagonal', [0.001, 0.001, 0.001, 0.001, 0.001, 0.01],
                  'diagonal of odom twist covariance', read_only=True),
    ParameterSpec('inverse_model.accel_filter_cutoff', 5.0, 'low-pass of the encoder '
                  'accelerations fed to the inverse model', 'Hz', 0.1, 100.0),
    ParameterSpec('diagnostics.traction_margin_warn', 0.2, 'traction WARN below this margin '
                  '(ERROR when a drive force exceeds mu N)', '', 0.0, 1.0),
    ParameterSpec('diagnostics.chassis_shear_limit', NAN, 'chassis WARN above |F17|', 'N',
                  nan_disables=True),
    ParameterSpec('diagnostics.chassis_splay_limit', NAN, 'chassis WARN above |F18|', 'N',
                  nan_disables=True),
    ParameterSpec('diagnostics.residual_warn', NAN, 'model residual WARN above |measured - '
                  'model drive force|', 'N', nan_disables=True),
    ParameterSpec('diagnostics.loop_lateness_limit', 0.002, 'a physics tick later than this '
                  'counts as an overrun', 's', 1e-5, 1.0, read_only=True),
    ParameterSpec('diagnostics.hardware_id', '', 'hardware_id of the statuses (empty: the '
                  'robot name)', read_only=True),
    # time and lifecycle (use_sim_time is rclpy's own parameter, settable at run time)
    ParameterSpec('autostart', True, 'configure and activate at start-up (false: stay '
                  'Unconfigured for a lifecycle manager)', read_only=True),
    ParameterSpec('sim.publish_clock', False, 'the simulation is the clock: publish /clock '
                  '(at control_rate) and use it (sets use_sim_time: true)', read_only=True),
    ParameterSpec('sim.real_time_factor', 1.0, 'with sim.publish_clock: simulated time per '
                  'real time, as far as the CPU allows (achieved: /diagnostics clock)', '',
                  0.01, 100.0, read_only=True),
]

PARAMETER_INDEX = {spec.name: spec for spec in PARAMETERS}


@dataclass(frozen=True)
class NodeSettings:
    """The validated node parameters (everything but the robot)."""

    robot_preset: str
    mode: str
    physics_rate: float
    control_rate: float
    publish_rate: float
    diagnostics_rate: float
    use_stamped_vel: bool
    cmd_vel_timeout: float
    linear: AxisLimits
    angular: AxisLimits
    reject_linear: float
    reject_angular: float
    controller_bandwidth: float
    controller_damping: float
    initial_heading: float
    slope_primary: float
    slope_secondary: float
    odom_frame_id: str
    base_frame_id: str
    enable_odom_tf: bool
    pose_covariance_diagonal: tuple
    twist_covariance_diagonal: tuple
    accel_filter_cutoff: float
    thresholds: DiagnosticThresholds
    hardware_id: str
    autostart: bool = True
    publish_clock: bool = False
    real_time_factor: float = 1.0


def _number(values: Mapping[str, Any], name: str) -> float:
    spec = PARAMETER_INDEX[name]
    value = values[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{name} = {value!r}: expected a number')
    value = float(value)
    if spec.default is None and math.isnan(value):
        return value            # NaN: taken from the robot
    if spec.nan_disables:
        if not (math.isnan(value) or 0.0 <= value < math.inf) and not name.endswith(
                'min_velocity'):
            raise ConfigError(f'{name} = {value!r}: allowed range is [0, inf) or NaN (off)')
        return value
    if not math.isfinite(value) or (spec.low is not None and value < spec.low) or \
            (spec.high is not None and value > spec.high):
        raise ConfigError(f'{name} = {value!r}: allowed range is [{spec.low:g}, {spec.high:g}]'
                          f' {spec.unit}'.rstrip())
    return value


def _text(values: Mapping[str, Any], name: str) -> str:
    value = values[name]
    if not isinstance(value, str):
        raise ConfigError(f'{name} = {value!r}: expected a string')
    return value


def _flag(values: Mapping[str, Any], name: str) -> bool:
    value = values[name]
    if not isinstance(value, bool):
        raise ConfigError(f'{name} = {value!r}: expected true or false')
    return value


def _diagonal(values: Mapping[str, Any], name: str) -> tuple:
    value = values[name]
    try:
        diagonal = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f'{name} = {value!r}: expected 6 numbers') from None
    if len(diagonal) != 6 or not all(math.isfinite(v) and v >= 0.0 for v in diagonal):
        raise ConfigError(f'{name} = {value!r}: expected 6 finite numbers >= 0')
    return diagonal


def _axis(values: Mapping[str, Any], axis: str) -> AxisLimits:
    return AxisLimits(*(_number(values, f'{axis}.{limit}') for limit in (
        'max_velocity', 'min_velocity', 'max_acceleration', 'max_deceleration', 'max_jerk'))
    ).validated(axis)


def settings_from_values(values: Mapping[str, Any]) -> NodeSettings:
    """Validate parameter values (name -> value); raise ConfigError naming the parameter."""
    missing = [spec.name for spec in PARAMETERS if spec.name not in values]
    if missing:
        raise ConfigError(f'{missing[0]}: missing parameter')
    mode = _text(values, 'mode')
    if mode not in ('sim', 'hardware'):
        raise ConfigError(f"mode = {mode!r}: expected 'sim' or 'hardware'")
    number = lambda name: _number(values, name)  # noqa: E731
    return NodeSettings(
        robot_preset=_text(values, 'robot_preset'), mode=mode,
        physics_rate=number('physics_rate'), control_rate=number('control_rate'),
        publish_rate=number('publish_rate'), diagnostics_rate=number('diagnostics_rate'),
        use_stamped_vel=_flag(values, 'use_stamped_vel'),
        cmd_vel_timeout=number('cmd_vel_timeout'),
        linear=_axis(values, 'linear.x'), angular=_axis(values, 'angular.z'),
        reject_linear=number('cmd_vel_reject.linear'),
        reject_angular=number('cmd_vel_reject.angular'),
        controller_bandwidth=number('wheel_controller.bandwidth'),
        controller_damping=number('wheel_controller.damping'),
        initial_heading=number('sim.initial_heading'),
        slope_primary=number('sim.slope_primary'),
        slope_secondary=number('sim.slope_secondary'),
        odom_frame_id=_text(values, 'odom_frame_id'),
        base_frame_id=_text(values, 'base_frame_id'),
        enable_odom_tf=_flag(values, 'enable_odom_tf'),
        pose_covariance_diagonal=_diagonal(values, 'pose_covariance_diagonal'),
        twist_covariance_diagonal=_diagonal(values, 'twist_covariance_diagonal'),
        accel_filter_cutoff=number('inverse_model.accel_filter_cutoff'),
        thresholds=DiagnosticThresholds(
            number('diagnostics.traction_margin_warn'),
            number('diagnostics.chassis_shear_limit'),
            number('diagnostics.chassis_splay_limit'),
            number('diagnostics.residual_warn'),
            number('diagnostics.loop_lateness_limit')),
        hardware_id=_text(values, 'diagnostics.hardware_id'),
        autostart=_flag(values, 'autostart'),
        publish_clock=_flag(values, 'sim.publish_clock'),
        real_time_factor=number('sim.real_time_factor'))
