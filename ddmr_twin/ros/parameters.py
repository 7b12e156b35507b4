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
The node's parameters: one table of specs, and their validation into NodeSettings.

:data:`PARAMETERS` holds every parameter as a
:class:`ddmr_twin.parameter_spec.ParameterSpec` (the ``can.*`` ones are
:data:`ddmr_twin.drive.can.settings.CAN_PARAMETERS`); each spec's type, range and choices
are checked by :meth:`ParameterSpec.check`, and what relates parameters to each other
(joint names distinct, diff_drive_controller's limits, ``log.*``) here.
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
from ddmr_twin.drive.can.settings import CAN_PARAMETERS, can_settings_from_values, \
    can_warnings, CanSettings
from ddmr_twin.errors import ConfigError
from ddmr_twin.parameter_spec import ParameterSpec
from ddmr_twin.ros.diff_drive_controller import axis_limits, limit_parameters
# re-exported: the node's check of diff_drive_controller's geometry against the robot
from ddmr_twin.ros.diff_drive_controller import check_robot_geometry  # noqa: F401, I100

NAN = math.nan


PARAMETERS = [
    ParameterSpec('robot_preset', 'archie_junior', 'robot of config/ (name or YAML path) '
                  'used when the parameter file has no robot section', read_only=True),
    ParameterSpec('mode', 'sim', "drive backend: 'sim' (forward model) or 'hardware' "
                  '(motor controllers over CAN, can.*)', read_only=True,
                  choices=('sim', 'hardware')),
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
    ParameterSpec('apply_cmd_vel_on_arrival', True, "send the limiter's next step for a new "
                  'cmd_vel at once instead of at the next control tick (the limiter still '
                  'steps at control_rate); false: as diff_drive_controller, up to one control '
                  'period later'),
    ParameterSpec('cmd_vel_timeout', 0.5, 'after this without a fresh command the robot '
                  'brakes to zero; stamped commands older than this are dropped; 0 disables '
                  'the timeout (WARN), as in diff_drive_controller', 's', 0.0, 60.0),
    *limit_parameters('linear.x', 'm/s', 1.0, 0.5, -1.0),
    *limit_parameters('angular.z', 'rad/s', 1.0, 1.0, -2.0),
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
    ParameterSpec('diagnostics.traction_margin_warn', 0.2, 'traction WARN below this margin '
                  '(ERROR when a drive force exceeds mu N)', '', 0.0, 1.0),
    ParameterSpec('diagnostics.chassis_shear_limit', NAN, 'chassis WARN above |F17|', 'N',
                  nan_disables=True),
    ParameterSpec('diagnostics.chassis_splay_limit', NAN, 'chassis WARN above |F18|', 'N',
                  nan_disables=True),
    ParameterSpec('diagnostics.residual_warn', NAN, 'model residual WARN above |measured - '
                  'model drive force|', 'N', nan_disables=True),
    ParameterSpec('diagnostics.loop_lateness_limit', 0.002, 'a physics tick (hardware: '
                  'set-point tick) later than this counts as an overrun', 's', 1e-5, 1.0,
                  read_only=True),
    ParameterSpec('diagnostics.hardware_id', '', 'hardware_id of the statuses (empty: the '
                  'TF prefix and the robot name, e.g. robot1/archie_junior)', read_only=True),
    # time and lifecycle (use_sim_time is rclpy's own parameter, settable at run time)
    ParameterSpec('autostart', True, 'configure and activate at start-up (false: stay '
                  'Unconfigured for a lifecycle manager)', read_only=True),
    ParameterSpec('sim.publish_clock', False, 'the simulation is the clock: publish /clock '
                  '(at control_rate) and use it (sets use_sim_time: true)', read_only=True),
    ParameterSpec('sim.real_time_factor', 1.0, 'with sim.publish_clock: simulated time per '
                  'real time, as far as the CPU allows (achieved: /diagnostics clock)', '',
                  0.01, 100.0, read_only=True),
    # frames and joints, odometry and diagnostics hysteresis (diff_drive_controller's
    # names where it has the parameter)
    ParameterSpec('tf_frame_prefix_enable', True, 'prefix odom/base and force frames with '
                  'tf_frame_prefix or the node namespace (diff_drive_controller)',
                  read_only=True),
    ParameterSpec('tf_frame_prefix', '', 'TF prefix (empty: the node namespace)',
                  read_only=True),
    ParameterSpec('sim.world_frame_id', 'world', 'frame of ~/ground_truth: the plane of the '
                  'model, x across the primary slope, y up it (not prefixed)', read_only=True),
    ParameterSpec('frames.wheel_left_contact', 'wheel_left_contact', 'frame of '
                  '~/wheel_left/wrench: contact point of W1 (URDF link)', read_only=True),
    ParameterSpec('frames.wheel_right_contact', 'wheel_right_contact', 'frame of '
                  '~/wheel_right/wrench', read_only=True),
    ParameterSpec('frames.caster_left_king_pin', 'caster_left_king_pin', 'frame of '
                  '~/caster_left/wrench: king pin of C1 on the chassis', read_only=True),
    ParameterSpec('frames.caster_right_king_pin', 'caster_right_king_pin', 'frame of '
                  '~/caster_right/wrench', read_only=True),
    ParameterSpec('left_wheel_names', ['wheel_left_joint'], 'joint_states name of the left '
                  'drive wheel (one per side)', read_only=True),
    ParameterSpec('right_wheel_names', ['wheel_right_joint'], 'joint_states name of the '
                  'right drive wheel', read_only=True),
    ParameterSpec('caster_swivel_joint_names', ['caster_left_swivel_joint',
                                                'caster_right_swivel_joint'],
                  'joint_states names of the caster swivels (left, right)', read_only=True),
    ParameterSpec('caster_wheel_joint_names', ['caster_left_wheel_joint',
                                               'caster_right_wheel_joint'],
                  'joint_states names of the caster wheel spins (left, right)',
                  read_only=True),
    ParameterSpec('wheel_separation', 0.0, 'checked against robot.drive_wheels.track_width '
                  '(0: not checked); the robot file is the source', 'm', 0.0, 100.0,
                  read_only=True),
    ParameterSpec('wheel_radius', 0.0, 'checked against robot.drive_wheels.radius (0: not '
                  'checked)', 'm', 0.0, 10.0, read_only=True),
    ParameterSpec('wheel_separation_multiplier', 1.0, 'odometry and set-points use '
                  'track_width x this', '', 0.1, 10.0),
    ParameterSpec('left_wheel_radius_multiplier', 1.0, 'odometry and set-points use radius '
                  'x this for the left wheel', '', 0.1, 10.0),
    ParameterSpec('right_wheel_radius_multiplier', 1.0, 'likewise for the right wheel', '',
                  0.1, 10.0),
    ParameterSpec('open_loop', False, 'odometry integrates the limited command instead of '
                  'the encoders', read_only=True),
    ParameterSpec('position_feedback', True, 'odometry from the wheel angles (false: from '
                  'the wheel speeds x dt)', read_only=True),
    ParameterSpec('velocity_rolling_window_size', 1, 'odom twist is the mean of this many '
                  'readings (1: the latest; the drive measures speeds directly, so the '
                  "default is not diff_drive_controller's 10)", '', 1, 1000, read_only=True),
    ParameterSpec('publish_limited_velocity', False, 'publish the limited command on '
                  '~/cmd_vel_out (TwistStamped) at the control rate', read_only=True),
    ParameterSpec('diagnostics.loop_late_fraction', 0.01, 'loop timing WARN when more than '
                  "this fraction of the window's physics ticks (hardware: set-point ticks) "
                  'is late', '', 0.0, 1.0),
    ParameterSpec('diagnostics.loop_clear_windows', 3, 'loop timing returns to OK after '
                  'this many windows below half the fraction and with p99 within the limit',
                  '', 1, 100),
    # MCAP recording (ddmr_twin.ros.recorder); ~/log/start and ~/log/stop at run time
    ParameterSpec('log.enabled', False, 'record a bag from every activation to its '
                  'deactivation', read_only=True),
    ParameterSpec('log.directory', 'bags', 'folder of the bags (created if missing); each '
                  'recording is a bag directory <robot>_<date-time> inside it', read_only=True),
    ParameterSpec('log.topics', ['*'], 'topics recorded: names as in the topic table '
                  "('odom', '~/chassis', 'cmd_vel', '~/can/rx', '~/can/tx') or resolved "
                  "('/ddmr_twin/chassis'), shell patterns allowed; '*': everything the node "
                  'publishes, the cmd_vel it receives and (hardware) the raw CAN frames',
                  read_only=True),
    ParameterSpec('log.compression', 'zstd', 'chunk compression of the MCAP files',
                  read_only=True, choices=('zstd', 'lz4', 'none')),
    ParameterSpec('log.max_size_mb', 0.0, 'start the next file of the bag at this size (0: '
                  'off)', 'MiB', 0.0, 1.0e6, read_only=True),
    ParameterSpec('log.max_duration', 0.0, 'start the next file after this much recording '
                  '(0: off)', 's', 0.0, 1.0e7, read_only=True),
    ParameterSpec('log.flush_period', 1.0, 'the open chunk is written and the file flushed '
                  'this often: at most this much is lost on a crash', 's', 0.05, 60.0,
                  read_only=True),
    # live force monitoring: ~/force_markers and the built-in Foxglove WebSocket server
    ParameterSpec('markers.enabled', True, 'publish ~/force_markers (force arrows at the '
                  'contact points, RViz and Foxglove)'),
    ParameterSpec('markers.newtons_per_metre', 500.0, 'force arrow scale: this many N per m '
                  'of arrow (500: 2 kN about one wheel base of Archie Junior; a small robot '
                  'wants less, e.g. 100 for Nico Bot)', 'N/m', 1.0, 1.0e6),
    ParameterSpec('foxglove.enabled', False, 'serve every topic of the node, /tf and '
                  '/tf_static to the Foxglove app over a WebSocket (foxglove-sdk), from '
                  'activation to deactivation', read_only=True),
    ParameterSpec('foxglove.port', 8765, 'TCP port of the Foxglove server (0: a free port; '
                  'the port in use is logged and on /diagnostics)', '', 0, 65535,
                  read_only=True),
    ParameterSpec('foxglove.address', '127.0.0.1', 'address the Foxglove server binds to '
                  '(127.0.0.1: this machine only; 0.0.0.0 or another address lets anyone who '
                  'reaches it watch every topic)', read_only=True),
    # hardware mode over CAN (ddmr_twin.drive.can.settings holds their table and settings)
    *CAN_PARAMETERS,
]
_CAN_NAMES = tuple(spec.name for spec in CAN_PARAMETERS)

# Parameters of rclpy itself and of ROS 2 tools that a parameter file may carry: no WARN
FOREIGN_PREFIXES = ('qos_overrides.', 'robot.')
FOREIGN_NAMES = ('use_sim_time', 'start_type_description_service')

PARAMETER_INDEX = {spec.name: spec for spec in PARAMETERS}


@dataclass(frozen=True)
class LogSettings:
    """The validated ``log.*`` parameters (MCAP recording)."""

    enabled: bool
    directory: str
    topics: tuple
    compression: str
    max_size_mb: float
    max_duration: float
    flush_period: float


DEFAULT_LOG_SETTINGS = LogSettings(False, 'bags', ('*',), 'zstd', 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class VisualSettings:
    """The validated ``markers.*`` and ``foxglove.*`` parameters."""

    markers_enabled: bool = True
    newtons_per_metre: float = 500.0
    foxglove_enabled: bool = False
    foxglove_port: int = 8765
    foxglove_address: str = '127.0.0.1'


def _visual_settings(values: Mapping[str, Any]) -> VisualSettings:
    address = _value(values, 'foxglove.address').strip()
    if not address:
        raise ConfigError("foxglove.address = '': expected an address such as 127.0.0.1")
    return VisualSettings(_value(values, 'markers.enabled'),
                          _value(values, 'markers.newtons_per_metre'),
                          _value(values, 'foxglove.enabled'), _value(values, 'foxglove.port'),
                          address)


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
    thresholds: DiagnosticThresholds
    hardware_id: str
    odometry: 'OdometrySettings'
    names: 'NameSettings'
    warnings: tuple = ()        # WARN lines for the log (diff_drive_controller compatibility)
    autostart: bool = True
    publish_clock: bool = False
    real_time_factor: float = 1.0
    log: LogSettings = DEFAULT_LOG_SETTINGS
    can: CanSettings = CanSettings()
    apply_cmd_vel_on_arrival: bool = True
    visual: VisualSettings = VisualSettings()

    @property
    def command_timeout(self) -> float:
        """Return the gate's timeout [s]: cmd_vel_timeout, inf when 0 (disabled)."""
        return self.cmd_vel_timeout if self.cmd_vel_timeout > 0.0 else math.inf


@dataclass(frozen=True)
class OdometrySettings:
    """diff_drive_controller's odometry options."""

    wheel_separation: float             # checked against the robot (0: not given) [m]
    wheel_radius: float                 # [m]
    separation_multiplier: float
    left_radius_multiplier: float
    right_radius_multiplier: float
    open_loop: bool
    position_feedback: bool
    rolling_window: int
    publish_limited_velocity: bool

    @property
    def mode(self) -> str:
        """Return the odometry's source: 'open_loop', 'position' or 'velocity'."""
        if self.open_loop:
            return 'open_loop'
        return 'position' if self.position_feedback else 'velocity'


@dataclass(frozen=True)
class FrameSettings:
    """Frame names of the force topics (before the TF prefix)."""

    wheel_left_contact: str
    wheel_right_contact: str
    caster_left_king_pin: str
    caster_right_king_pin: str


@dataclass(frozen=True)
class NameSettings:
    """Frame prefix rules, frame and joint names."""

    tf_frame_prefix_enable: bool
    tf_frame_prefix: str
    world_frame_id: str
    frames: FrameSettings
    wheel_joints: tuple                 # (left, right)
    caster_swivel_joints: tuple
    caster_wheel_joints: tuple


def _value(values: Mapping[str, Any], name: str):
    """Return the value of ``name`` checked by its spec (type, range, choices)."""
    return PARAMETER_INDEX[name].check(values[name])


def _check(name: str, value):
    return PARAMETER_INDEX[name].check(value)


def _diagonal(values: Mapping[str, Any], name: str) -> tuple:
    value = values[name]
    try:
        diagonal = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f'{name} = {value!r}: expected 6 numbers') from None
    if len(diagonal) != 6 or not all(math.isfinite(v) and v >= 0.0 for v in diagonal):
        raise ConfigError(f'{name} = {value!r}: expected 6 finite numbers >= 0')
    return diagonal


def _names(values: Mapping[str, Any], name: str, count: int) -> tuple:
    value = values[name]
    if isinstance(value, str) or not all(isinstance(v, str) and v for v in value) or \
            len(value) != count:
        raise ConfigError(f'{name} = {value!r}: expected {count} non-empty joint name(s)'
                          + (' (this robot has one drive wheel per side)' if count == 1
                             else ' (left, right)'))
    return tuple(value)


def unknown_parameters(names) -> list:
    """Names of a parameter file that neither this node nor rclpy knows (sorted)."""
    return sorted(n for n in names if n not in PARAMETER_INDEX and n not in FOREIGN_NAMES
                  and not n.startswith(FOREIGN_PREFIXES))


def _log_settings(values: Mapping[str, Any]) -> LogSettings:
    compression = _value(values, 'log.compression')
    directory = _value(values, 'log.directory')
    if not directory.strip():
        raise ConfigError("log.directory = '': expected a folder name")
    topics = values['log.topics']
    if isinstance(topics, str) or not all(isinstance(t, str) and t.strip() for t in topics):
        raise ConfigError(f'log.topics = {topics!r}: expected a list of topic names')
    return LogSettings(
        enabled=_value(values, 'log.enabled'), directory=directory,
        topics=tuple(t.strip() for t in topics), compression=compression,
        max_size_mb=_value(values, 'log.max_size_mb'),
        max_duration=_value(values, 'log.max_duration'),
        flush_period=_value(values, 'log.flush_period'))


def settings_from_values(values: Mapping[str, Any]) -> NodeSettings:
    """Validate parameter values (name -> value); raise ConfigError naming the parameter."""
    missing = [spec.name for spec in PARAMETERS if spec.name not in values]
    if missing:
        raise ConfigError(f'{missing[0]}: missing parameter')
    mode = _value(values, 'mode')
    number = lambda name: _value(values, name)  # noqa: E731
    warnings: list = []
    linear = axis_limits(values, 'linear.x', warnings, _check)
    angular = axis_limits(values, 'angular.z', warnings, _check)
    if number('cmd_vel_timeout') == 0.0:
        warnings.append('cmd_vel_timeout = 0: the command timeout is disabled, the robot '
                        'keeps the last command until a new one arrives')
    swivels = _names(values, 'caster_swivel_joint_names', 2)
    caster_wheels = _names(values, 'caster_wheel_joint_names', 2)
    names = NameSettings(
        _value(values, 'tf_frame_prefix_enable'), _value(values, 'tf_frame_prefix'),
        _value(values, 'sim.world_frame_id'),
        FrameSettings(*(_value(values, f'frames.{n}') for n in (
            'wheel_left_contact', 'wheel_right_contact', 'caster_left_king_pin',
            'caster_right_king_pin'))),
        (_names(values, 'left_wheel_names', 1)[0], _names(values, 'right_wheel_names', 1)[0]),
        swivels, caster_wheels)
    joints = [*names.wheel_joints, *swivels, *caster_wheels]
    if len(set(joints)) != len(joints):
        raise ConfigError(f'joint names {joints}: must be distinct')
    window = _value(values, 'velocity_rolling_window_size')
    clear_windows = _value(values, 'diagnostics.loop_clear_windows')
    odometry = OdometrySettings(
        number('wheel_separation'), number('wheel_radius'),
        number('wheel_separation_multiplier'), number('left_wheel_radius_multiplier'),
        number('right_wheel_radius_multiplier'), _value(values, 'open_loop'),
        _value(values, 'position_feedback'), window,
        _value(values, 'publish_limited_velocity'))
    return NodeSettings(
        robot_preset=_value(values, 'robot_preset'), mode=mode,
        physics_rate=number('physics_rate'), control_rate=number('control_rate'),
        publish_rate=number('publish_rate'), diagnostics_rate=number('diagnostics_rate'),
        use_stamped_vel=_value(values, 'use_stamped_vel'),
        apply_cmd_vel_on_arrival=_value(values, 'apply_cmd_vel_on_arrival'),
        cmd_vel_timeout=number('cmd_vel_timeout'),
        linear=linear, angular=angular,
        reject_linear=number('cmd_vel_reject.linear'),
        reject_angular=number('cmd_vel_reject.angular'),
        controller_bandwidth=number('wheel_controller.bandwidth'),
        controller_damping=number('wheel_controller.damping'),
        initial_heading=number('sim.initial_heading'),
        slope_primary=number('sim.slope_primary'),
        slope_secondary=number('sim.slope_secondary'),
        odom_frame_id=_value(values, 'odom_frame_id'),
        base_frame_id=_value(values, 'base_frame_id'),
        enable_odom_tf=_value(values, 'enable_odom_tf'),
        pose_covariance_diagonal=_diagonal(values, 'pose_covariance_diagonal'),
        twist_covariance_diagonal=_diagonal(values, 'twist_covariance_diagonal'),
        thresholds=DiagnosticThresholds(
            number('diagnostics.traction_margin_warn'),
            number('diagnostics.chassis_shear_limit'),
            number('diagnostics.chassis_splay_limit'),
            number('diagnostics.residual_warn'),
            number('diagnostics.loop_lateness_limit'),
            number('diagnostics.loop_late_fraction'), clear_windows),
        hardware_id=_value(values, 'diagnostics.hardware_id'),
        odometry=odometry, names=names, warnings=tuple(warnings + can_warnings(
            {name: values[name] for name in _CAN_NAMES})),
        autostart=_value(values, 'autostart'),
        publish_clock=_value(values, 'sim.publish_clock'),
        real_time_factor=number('sim.real_time_factor'),
        log=_log_settings(values),
        visual=_visual_settings(values),
        can=can_settings_from_values({name: values[name] for name in _CAN_NAMES}))
