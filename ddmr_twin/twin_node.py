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
The ddmr_twin ROS 2 node: the digital twin of a DDMR with live force monitoring.

``ros2 run ddmr_twin twin_node --ros-args --params-file config/archie_junior.yaml`` or
``python -m ddmr_twin node --ros-args ...``. A lifecycle node that configures and activates
itself at start-up (``autostart: true``; with ``false`` it stays Unconfigured for a lifecycle
manager). ``on_configure`` builds the robot, the drive and the publishers and compiles the
model; ``on_activate`` starts the drive and the periodic threads; ``on_deactivate`` puts the
drive in its safe state; ``on_cleanup`` releases it; ``shutdown`` ends the process. Only an
active node takes ``cmd_vel``; the command gate is reset on deactivation and activation.
Invalid transitions are refused (:mod:`ddmr_twin.ros.lifecycle`).

Time: one clock, the node's ROS clock (system time, or ``/clock`` with ``use_sim_time``,
settable at run time). The command gate, the stamps and the sim drive's physics all follow
it (:mod:`ddmr_twin.control.clock`); with ``sim.publish_clock`` the simulation is the clock
and the node publishes it on ``/clock``.

Data flow (everything after the drive is the same in sim and hardware mode)::

    cmd_vel -> CommandGate (validate, timeout, limits) -> wheel set-points -> drive
    drive -> wheel states -> WheelOdometry -> odom, TF
                          -> DriveForceTracker (inverse model over each read interval) -> forces
                          -> mean measured - model drive force -> /diagnostics residual

Message assembly (frames, Odometry, JointState, wrenches) is in :mod:`ddmr_twin.ros.messages`.

Every message goes out through :meth:`TwinNode.publish`, which a recorder (MCAP, a later
issue) can tap with :meth:`TwinNode.add_publish_tap`.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from typing import Callable

from ddmr_twin.config import load_robot, robot_from_mapping
from ddmr_twin.control import CommandGate, DiagnosticsWindow, WheelOdometry
from ddmr_twin.control.clock import clock_report, RateMeter
from ddmr_twin.control.diagnostics import command_report, DiagnosticLevel, \
    LoopTimingMonitor, StatusReport
from ddmr_twin.control.filters import percentile
from ddmr_twin.control.periodic import PeriodicThread
from ddmr_twin.control.tracking import DriveForceTracker
from ddmr_twin.drive import create_drive
from ddmr_twin.drive.base import WheelStates
from ddmr_twin.errors import ConfigError, DdmrError, ModelError
from ddmr_twin.model import MotorModel
from ddmr_twin.model.channels import channel_index
from ddmr_twin.precompile import NodeKernels
from ddmr_twin.recording.cdr import message_type_name, serializer
from ddmr_twin.ros import messages as msgs
from ddmr_twin.ros.cmd_vel import TwistTypeWatch
from ddmr_twin.ros.entry import coerce_overrides, declaration_message, integers_as_floats, \
    report_tf_unavailable, run_node, tf_unavailable_message
from ddmr_twin.ros.foxglove_server import FoxgloveBridge
from ddmr_twin.ros.hardware import AXIS_REQUESTS, AXIS_SIDES, axis_state, clear_faults, \
    drive_options, drive_summary, estop, loop_rate
from ddmr_twin.ros.interface import TOPICS
from ddmr_twin.ros.lifecycle import end_context_after_response, refuse_invalid_transitions
from ddmr_twin.ros.markers import ForceMarkers
from ddmr_twin.ros.parameters import check_robot_geometry, NodeSettings, PARAMETER_INDEX, \
    PARAMETERS, settings_from_values, unknown_parameters
from ddmr_twin.ros.recorder import NodeRecorder
from ddmr_twin.ros.robot_description import caster_wheel_radius
from ddmr_twin.ros.subscription_thread import SubscriptionThread
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, \
    SetParametersResult
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.lifecycle import Node as LifecycleNode
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

NODE_NAME = 'ddmr_twin'
MESSAGE_TYPES = {**msgs.MESSAGE_TYPES, 'diagnostic_msgs/msg/DiagnosticArray': DiagnosticArray}
# published by this file (not through the channel table); /tf goes through tf2_ros
_UNKNOWN = object()         # a topic whose encoder was not looked up yet
_SPECIAL = ('cmd_vel', '/tf', '/clock', '~/cmd_vel_out', '~/force_markers',
            'robot_description')
MOTOR_STATUS_RATE = 10.0        # [Hz] ~/motor_status (hardware mode)
_stamp = msgs.stamp_from_ns


def _descriptor(spec) -> ParameterDescriptor:
    text = spec.description + (f' [{spec.unit}]' if spec.unit else '')
    descriptor = ParameterDescriptor(description=text, read_only=spec.read_only,
                                     dynamic_typing=spec.any_type)
    if isinstance(spec.default, int) and not isinstance(spec.default, bool) and \
            spec.low is not None:
        descriptor.integer_range = [IntegerRange(from_value=int(spec.low),
                                                 to_value=int(spec.high), step=1)]
    elif spec.low is not None and not spec.nan_disables and spec.default is not None:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
    return descriptor


def _no_event_handlers() -> PublisherEventCallbacks:
    """
    Return publisher event callbacks that register no QoS event handler.

    rclpy's default (``use_default_callbacks=True``, also what ``PublisherEventCallbacks()``
    means) gives every publisher two handlers (incompatible QoS, incompatible type) that log
    a warning; each is a waitable that the executor adds to its wait set and polls on every
    wake-up. With the node's twenty-odd publishers that doubled the cost of each cmd_vel
    (2.4 instead of 1.0 ms of CPU per message on the benchmark machine). A subscriber with
    incompatible QoS still warns on its own side (RViz, Foxglove, ``ros2 topic echo``).
    """
    return PublisherEventCallbacks(use_default_callbacks=False)


def _warm_up_force_model(robot) -> None:
    """
    Load the compiled force model now, at configure, not on the first publish tick.

    A first ``DriveForceTracker.update`` loads (or compiles) the inverse model's numba
    functions: 0.6 s holding the GIL on the benchmark machine, right after activation. In
    hardware mode that stalled the cmd_vel input and the controllers' set-points (their
    watchdog) for as long. A throwaway tracker over a few moving readings takes that here.
    """
    tracker = DriveForceTracker(robot)
    radius = robot.drive_wheels.radius
    for step, speed in enumerate((0.0, 0.05, 0.1, 0.15)):
        t = 0.02 * step
        angle = speed * t / radius
        tracker.update(WheelStates(int(t * 1e9), (angle, angle), (speed / radius,) * 2,
                                   (1.0, 1.0), (0.5, 0.5), 0, None))


class TwinNode(LifecycleNode):
    """The twin: drive (sim or hardware), odometry, forces, diagnostics."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.declaration_error: ConfigError | None = None
        self.configure_error: DdmrError | None = None
        self.settings: NodeSettings | None = None
        self.robot = None
        self.drive = None
        self.tf_broadcaster = None
        self.tf_warning = ''
        self.log_failures = True          # main() prints the error line itself
        self._publish_taps: list = []
        self._cdr_encoders: dict = {}             # topic -> struct encoder (None: rclpy's)
        self._topic_publishers: dict = {}
        self._twin_timers: list = []
        self._subscription = None
        self._service = None
        self._command_lock = threading.Lock()     # gate and set-points: cmd_vel vs thread
        self._state_lock = threading.Lock()       # published state vs diagnostics
        self._threads: list = []
        self._active = False
        self.autostarted = False
        self._clock_publisher = None
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        self._declare_parameters()
        self.add_pre_set_parameters_callback(integers_as_floats)   # 1 for 1.0 at run time
        self.add_on_set_parameters_callback(self._on_set_parameters)
        refuse_invalid_transitions(self)
        self.recorder = NodeRecorder(self)      # MCAP (log.*): taps publish and cmd_vel
        self.foxglove = FoxgloveBridge(self)    # foxglove.*: taps publish
        self.markers = None                     # ~/force_markers, robot_description

    # parameters ------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        coerce_overrides(getattr(self, '_parameter_overrides', {}), PARAMETERS)
        for spec in PARAMETERS:
            default = math.nan if spec.default is None else spec.default
            self._declare(spec.name, default, _descriptor(spec))
        overrides = getattr(self, '_parameter_overrides', {})
        for name in sorted(overrides):
            if name.startswith('robot.'):
                self._declare(name, overrides[name].value, ParameterDescriptor(
                    description='robot parameter (see config/*.yaml)', read_only=True,
                    dynamic_typing=True))
        # a diff_drive_controller file may carry what this node does not do: say so, once
        self.unknown_parameters = unknown_parameters(
            n for n in overrides if n not in self._parameters)
        for name in self.unknown_parameters:
            self.get_logger().warning(f'parameter {name} is not used by this node (ignored)')

    def _declare(self, name: str, default, descriptor: ParameterDescriptor) -> None:
        try:
            self.declare_parameter(name, default, descriptor)
        except Exception as err:  # noqa: B902 - rclpy raises several exception types here
            overrides = getattr(self, '_parameter_overrides', {})
            value = overrides[name].value if name in overrides else default
            if self.declaration_error is None:
                self.declaration_error = ConfigError(declaration_message(
                    name, value, default, err, PARAMETER_INDEX.get(name)))
            self.declare_parameter(name, default, descriptor, ignore_override=True)

    def _parameter_values(self, changes: dict | None = None) -> dict:
        values = {spec.name: self.get_parameter(spec.name).value for spec in PARAMETERS}
        values.update(changes or {})
        return values

    def _robot_mapping(self) -> dict | None:
        mapping: dict = {}
        for name, parameter in self._parameters.items():
            if not name.startswith('robot.'):
                continue
            keys = name.split('.')[1:]
            node = mapping
            for key in keys[:-1]:
                node = node.setdefault(key, {})
            node[keys[-1]] = parameter.value
        return mapping or None

    def _on_set_parameters(self, parameters: list) -> SetParametersResult:
        changes = {p.name: p.value for p in parameters}
        if changes.get('use_sim_time') is False and self.get_parameter(
                'sim.publish_clock').value:
            return SetParametersResult(successful=False, reason='use_sim_time: the node '
                                       'publishes /clock (sim.publish_clock) and follows it')
        if isinstance(changes.get('use_sim_time'), bool):   # rclpy's TimeSource takes it
            self._sim_time = changes['use_sim_time']
        changes.pop('use_sim_time', None)
        for name in changes:
            if name not in PARAMETER_INDEX and not name.startswith('robot.'):
                return SetParametersResult(successful=False, reason=f'{name}: unknown parameter')
        try:
            settings = settings_from_values(self._parameter_values(changes))
        except ConfigError as err:
            return SetParametersResult(successful=False, reason=str(err))
        if self.settings is not None:
            with self._state_lock:
                self._apply_runtime(settings)
        return SetParametersResult(successful=True)

    def _resolve_terrain(self, settings: NodeSettings) -> tuple:
        primary = settings.slope_primary if not math.isnan(settings.slope_primary) \
            else self.robot_base.terrain.slope_primary
        secondary = settings.slope_secondary if not math.isnan(settings.slope_secondary) \
            else self.robot_base.terrain.slope_secondary
        return primary, secondary

    def _apply_runtime(self, settings: NodeSettings) -> None:
        """Take the run-time changeable parameters into use."""
        self.settings = settings
        with self._command_lock:
            self.gate.set_limits(settings.linear, settings.angular, settings.command_timeout)
            self.gate.absurd_linear = settings.reject_linear
            self.gate.absurd_angular = settings.reject_angular
        self._apply_odometry_geometry(settings)
        if hasattr(self.drive, 'set_controller'):
            self.drive.set_controller(settings.controller_bandwidth, settings.controller_damping)
        terrain = self._resolve_terrain(settings)
        if terrain != (self.robot.terrain.slope_primary, self.robot.terrain.slope_secondary):
            self.robot = self.robot.replace(**{'terrain.slope_primary': terrain[0],
                                               'terrain.slope_secondary': terrain[1]})
            self.force_tracker.set_robot(self.robot)
            if hasattr(self.drive, 'set_terrain'):
                self.drive.set_terrain(*terrain)

    def _apply_odometry_geometry(self, settings: NodeSettings) -> None:
        """diff_drive_controller's multipliers, for odometry and the wheel set-points."""
        wheels = self.robot.drive_wheels
        odometry = settings.odometry
        self.wheel_separation = wheels.track_width * odometry.separation_multiplier
        self.wheel_radii = (wheels.radius * odometry.left_radius_multiplier,
                            wheels.radius * odometry.right_radius_multiplier)
        self.odometry.set_geometry(self.wheel_separation, *self.wheel_radii)

    # life cycle ------------------------------------------------------------------------
    def startup(self) -> bool:
        """
        Configure and activate (what a lifecycle manager would do); False on failure.

        With ``autostart: false`` only the parameters are checked (a bad file still stops
        the node at start-up) and the node stays Unconfigured.
        """
        if not self.get_parameter('autostart').value:
            try:
                if self.declaration_error is not None:
                    raise self.declaration_error
                settings_from_values(self._parameter_values())
            except ConfigError as err:
                self.configure_error = err
                return False
            self.get_logger().info('autostart: false: Unconfigured, waiting for a lifecycle '
                                   'manager (~/change_state)')
            return True
        self.trigger_configure()
        if self.configure_error is not None or self.settings is None:
            return False
        self.trigger_activate()
        self.autostarted = self._active
        return self.drive is not None and self._active

    def now_ns(self) -> int:
        """Return the node's clock [ns]: ROS time, or the simulation's when it is the source."""
        drive = self.drive
        if drive is not None and getattr(drive, 'is_clock_source', False):
            return drive.now_ns()
        return self._ros_now_ns()

    def _ros_now_ns(self) -> int:
        if self._sim_time:
            return self.get_clock().now().nanoseconds
        # without use_sim_time ROS time is the system time (rcl_system_time_now), read here
        # without rclpy's Clock.now(), which costs 30 times more (the physics thread reads it
        # 500 times a second)
        return time.time_ns()

    def on_configure(self, state) -> TransitionCallbackReturn:
        try:
            self._configure()
        except DdmrError as err:
            self.configure_error = err
            if self.log_failures:
                self.get_logger().error(f'configuration failed: {err}')
            self._release()
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def _configure(self) -> None:
        if self.declaration_error is not None:
            raise self.declaration_error
        settings = settings_from_values(self._parameter_values())
        self.configure_error = None
        if settings.publish_clock and settings.mode != 'sim':
            raise ConfigError('sim.publish_clock = True: only in sim mode (mode: '
                              f'{settings.mode})')
        if settings.publish_clock and not self.get_parameter('use_sim_time').value:
            self.set_parameters([Parameter('use_sim_time', value=True)])
            self.get_logger().info('sim.publish_clock: the node follows its own /clock '
                                   '(use_sim_time set to true)')
        mapping = self._robot_mapping()
        if mapping is not None:
            robot = robot_from_mapping(mapping, source='parameter robot')
        else:
            robot = load_robot(settings.robot_preset)
        check_robot_geometry(settings, robot.drive_wheels.track_width,
                             robot.drive_wheels.radius)
        self.robot_base = robot
        primary, secondary = self._resolve_terrain(settings)
        self.robot = robot.replace(**{'terrain.slope_primary': primary,
                                      'terrain.slope_secondary': secondary})
        clock_options = {}
        if settings.mode == 'sim':      # the model follows the node's clock, or is the clock
            clock_options = {'clock': self._ros_now_ns,
                             'real_time_factor': settings.real_time_factor
                             if settings.publish_clock else 0.0}
        self.drive = create_drive(settings.mode, self.robot, **drive_options(settings),
                                  **clock_options)
        # a cold compile cache: Python kernels now, compiled ones when a process has built them
        self.kernels = NodeKernels.ensure(self.get_logger().info)
        self.drive.open()
        wheels = self.robot.drive_wheels
        self.wheel_radius = wheels.radius
        self.half_track = wheels.half_track
        self.motor = MotorModel(self.robot.motor)
        self.gate = CommandGate(settings.linear, settings.angular, settings.command_timeout,
                                settings.reject_linear, settings.reject_angular)
        self.odometry = WheelOdometry(wheels.radius, wheels.track_width,
                                      rolling_window=settings.odometry.rolling_window)
        self._apply_odometry_geometry(settings)
        self.force_tracker = DriveForceTracker(self.robot, settings.initial_heading)
        _warm_up_force_model(self.robot)
        self.caster_wheels = msgs.CasterWheelIntegrator(
            self.robot.casters.wheel_base, self.robot.casters.half_track,
            caster_wheel_radius(self.robot))
        self._command = (0.0, 0.0)          # the limited command (open-loop odometry)
        self.window = DiagnosticsWindow()
        thresholds = settings.thresholds
        self.loop_monitor = LoopTimingMonitor(thresholds.loop_late_fraction,
                                              thresholds.loop_lateness_limit,
                                              thresholds.loop_clear_windows)
        self._ticks_before = 0
        self._rejected_reported = 0
        self._saturations_reported = 0
        self._overruns_reported = 0
        self._lateness_before = None
        self._last_read_ns = None
        self._energy = [0.0, 0.0]          # mechanical, electrical [J]
        self._last_power = None
        self._model_fault = None
        self._clock_meter = RateMeter()
        self._clock_before = None
        names = settings.names
        self.frame_prefix = msgs.frame_prefix(self.get_namespace(),
                                              names.tf_frame_prefix_enable,
                                              names.tf_frame_prefix)
        self.frames = msgs.FrameNames.from_settings(settings, self.frame_prefix)
        self.joint_names = msgs.JointNames(names.wheel_joints, names.caster_swivel_joints,
                                           names.caster_wheel_joints)
        self.hardware_id = settings.hardware_id or f'{self.frame_prefix}{self.robot.name}'
        self.status_prefix = self.get_fully_qualified_name().lstrip('/')
        for warning in settings.warnings:
            self.get_logger().warning(warning)
        self.settings = settings
        self._create_interfaces()
        self.recorder.configure(settings, TOPICS)
        self.foxglove.configure(settings, TOPICS)

    def _create_interfaces(self) -> None:
        settings = self.settings
        self._cdr_encoders = {}
        for topic in TOPICS:
            if topic.direction != 'pub' or topic.name in _SPECIAL:
                continue
            if topic.sim_only and not self.drive.provides_ground_truth:
                continue
            if topic.hardware_only and not hasattr(self.drive, 'motor_status'):
                continue
            self._topic_publishers[topic.name] = self.create_publisher(
                MESSAGE_TYPES[topic.type], topic.name, 10, event_callbacks=_no_event_handlers())
        frames = self.frames
        self._cmd_vel_out = None
        if settings.odometry.publish_limited_velocity:
            self._topic_publishers['~/cmd_vel_out'] = self._cmd_vel_out = \
                self.create_publisher(TwistStamped, '~/cmd_vel_out', 10,
                                      event_callbacks=_no_event_handlers())
        self._forces = msgs.ForceMessages(
            [n for n in self._topic_publishers if n not in ('odom', '~/ground_truth',
                                                            'joint_states', '/diagnostics',
                                                            '~/cmd_vel_out',
                                                            '~/motor_status')], frames)
        self._messages = {'odom': msgs.odometry_template(
            frames.odom, frames.base, settings.pose_covariance_diagonal,
            settings.twist_covariance_diagonal)}
        if '~/ground_truth' in self._topic_publishers:
            # the truth: in the shared world frame, exact (zero covariance)
            self._messages['~/ground_truth'] = msgs.odometry_template(frames.world, frames.base)
        self._messages['joint_states'] = msgs.joint_state_template(self.joint_names)
        self._messages.update(self._forces.messages)
        message_type = TwistStamped if settings.use_stamped_vel else Twist
        # served by a thread of its own, not the executor (see ros.subscription_thread)
        self._subscription = SubscriptionThread(self, message_type, 'cmd_vel',
                                                self._on_cmd_vel, 10,
                                                on_error=self._cmd_vel_failed)
        self._service = self.create_service(Trigger, '~/reset_odometry', self._on_reset_odometry)
        self._twist_watch = TwistTypeWatch(self._subscription.topic_name,
                                           settings.use_stamped_vel)
        self._clock_publisher = None
        if settings.publish_clock:
            self._clock_publisher = self.create_publisher(
                Clock, '/clock', 10, event_callbacks=_no_event_handlers())
            self._topic_publishers['/clock'] = self._clock_publisher
        self._clear_service = self.create_service(
            Trigger, '~/clear_faults', lambda request, response: clear_faults(self.drive,
                                                                              response))
        self._estop_service = None
        self._axis_services = []
        if hasattr(self.drive, 'estop'):    # hardware mode
            self._estop_service = self.create_service(
                Trigger, '~/estop', lambda request, response: estop(self.drive, response))
            for side, side_name in enumerate(AXIS_SIDES):
                for state in AXIS_REQUESTS:
                    self._axis_services.append(self.create_service(
                        Trigger, f'~/axis_state/{side_name}/{state}',
                        lambda request, response, side=side, state=state: axis_state(
                            self.drive, side, state, response)))
        self.tf_broadcaster = None
        if settings.enable_odom_tf:
            try:
                from tf2_ros import TransformBroadcaster
                self.tf_broadcaster = TransformBroadcaster(self)
            except ImportError as err:
                self.tf_warning = tf_unavailable_message(err, frames.odom, frames.base)
                report_tf_unavailable(self.get_logger(), err, self.tf_warning)
        self.markers = ForceMarkers(self, {'event_callbacks': _no_event_handlers()})

    def on_activate(self, state) -> TransitionCallbackReturn:
        settings = self.settings
        try:
            self.recorder.activate()    # before the drive's first (arming) frame
            self.drive.start()
        except DdmrError as err:
            self.recorder.deactivate()
            self.configure_error = err
            if self.log_failures:
                self.get_logger().error(f'activation failed: {err}')
            return TransitionCallbackReturn.FAILURE
        except Exception as err:  # noqa: B902 - as below
            return self._activation_failed(err)
        try:
            self._start_activity(settings)
        except Exception as err:  # noqa: B902 - a half-active node must not pass for active
            return self._activation_failed(err)
        self.get_logger().info(
            f'{settings.mode} mode, robot {self.robot.name}: {drive_summary(settings)}, '
            f'publishing {settings.publish_rate:g} Hz')
        return TransitionCallbackReturn.SUCCESS

    def _activation_failed(self, err: Exception) -> TransitionCallbackReturn:
        # rclpy's lifecycle would take the exception for an error transition, and the node
        # would look active with nothing running: stop what started, say why
        self._active = False
        self._stop_threads()
        self.drive.stop()
        self.recorder.deactivate()
        self.configure_error = DdmrError(f'activation failed: {type(err).__name__}: {err}')
        if self.log_failures:
            self.get_logger().error(str(self.configure_error))
        return TransitionCallbackReturn.FAILURE

    def _start_activity(self, settings: NodeSettings) -> None:
        """Take the drive's state as the start, open the input, start the threads."""
        # the encoder readings now are odometry's reference (the robot may move before the
        # first publish tick, and hardware encoders do not start at zero)
        start = self.drive.read()
        with self._state_lock:
            self.odometry.update(*start.position, *start.velocity)
            self._last_read_ns = start.stamp_ns
        with self._command_lock:
            self.gate.reset()       # nothing heard before activation is applied
        self._active = True
        speed = settings.real_time_factor if settings.publish_clock else 1.0
        self.markers.reset()
        self.foxglove.start(self.markers.urdf)
        self._threads = [
            PeriodicThread('ddmr_twin_command', settings.control_rate, self._on_control, speed,
                           self._thread_failed),
            PeriodicThread('ddmr_twin_publish', settings.publish_rate, self._on_publish, speed,
                           self._thread_failed),
            # diagnostics on the steady clock: they go on when ROS time stands still
            PeriodicThread('ddmr_twin_diagnostics', settings.diagnostics_rate,
                           self._on_diagnostics, on_error=self._thread_failed),
        ]
        if '~/motor_status' in self._topic_publishers:      # hardware mode
            self._threads.append(PeriodicThread('ddmr_twin_motor_status', MOTOR_STATUS_RATE,
                                                self._on_motor_status,
                                                on_error=self._thread_failed))

    def _cmd_vel_failed(self, err: Exception) -> None:
        self.get_logger().error(f'cmd_vel: {type(err).__name__}: {err} (the input goes on)',
                                throttle_duration_sec=1.0)

    def _thread_failed(self, name: str, err: Exception) -> None:
        self.get_logger().error(f'{name}: {type(err).__name__}: {err} (the thread goes on)')

    def _stop_threads(self) -> None:
        threads, self._threads = self._threads, []
        for thread in threads:
            thread.stop()

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self._active = False        # deaf from now on
        self._stop_threads()
        self.foxglove.stop()
        if self.markers is not None:
            self.markers.clear(_stamp(self.now_ns()))
        for timer in self._twin_timers:
            self.destroy_timer(timer)
        self._twin_timers = []
        if self.drive is not None:
            self.drive.stop()       # its zero and IDLE frames are still recorded
            with self._command_lock:
                self.gate.reset()
        self.recorder.deactivate()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self.on_deactivate(state)
        self._release()
        end_context_after_response(self)    # Finalized: the process ends
        return TransitionCallbackReturn.SUCCESS

    def _release(self) -> None:
        self._active = False
        self._stop_threads()
        if self.drive is not None:
            self.drive.stop()       # safe state first, and its frames still in the bag
        self.recorder.release()
        self.foxglove.stop()
        self.markers = None
        for timer in self._twin_timers:
            self.destroy_timer(timer)
        self._twin_timers = []
        for publisher in self._topic_publishers.values():
            self.destroy_publisher(publisher)
        self._topic_publishers = {}
        self._clock_publisher = None
        if self._subscription is not None:
            self._subscription.destroy()
            self._subscription = None
        if self._service is not None:
            self.destroy_service(self._service)
            self._service = None
        for name in ('_clear_service', '_estop_service'):
            if getattr(self, name, None) is not None:
                self.destroy_service(getattr(self, name))
                setattr(self, name, None)
        for service in getattr(self, '_axis_services', []):
            self.destroy_service(service)
        self._axis_services = []
        if self.drive is not None:
            self.drive.close()
            self.drive = None
        self.settings = None

    def destroy_node(self) -> None:
        """Safe state first: stop and close the drive, then the ROS entities."""
        try:
            self._release()
        finally:
            super().destroy_node()

    # publishing ------------------------------------------------------------------------
    def add_publish_tap(self, tap: Callable[[str, object, object], None]) -> None:
        """
        Call ``tap(topic, message, data)`` for every published message (a recorder's hook).

        ``data``: the CDR bytes that went to DDS, or None where rclpy serialised the message
        (a type without a struct encoder: the tap encodes it if it needs bytes).
        """
        self._publish_taps.append(tap)

    def publish(self, topic: str, message) -> None:
        """
        Publish ``message`` on ``topic``: the one place messages leave the node.

        A message of a type with a struct encoder (:func:`ddmr_twin.recording.cdr.serializer`:
        the stamped vectors, wrenches, odometry, joint states, markers) is serialised here,
        once, and rclpy publishes the bytes as they are; DDS, the recorder and the Foxglove
        server share them.
        """
        publisher = self._topic_publishers[topic]
        encode = self._cdr_encoders.get(topic, _UNKNOWN)
        if encode is _UNKNOWN:
            encode = self._cdr_encoders[topic] = serializer(message_type_name(
                publisher.msg_type))
        data = message if isinstance(message, bytes) else \
            (encode(message) if encode is not None else None)
        publisher.publish(message if data is None else data)
        for tap in self._publish_taps:
            tap(topic, message, data)

    # callbacks -------------------------------------------------------------------------
    def _on_cmd_vel(self, message) -> None:
        if not self._active:        # inactive means deaf (diff_drive_controller too)
            self.gate.ignore()
            self.get_logger().warning('cmd_vel ignored: the node is not active',
                                      throttle_duration_sec=5.0)
            return
        now_ns = self.now_ns()
        self.recorder.on_received('cmd_vel', message)
        if isinstance(message, TwistStamped):
            stamp_ns = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
            twist = message.twist
        else:
            stamp_ns, twist = 0, message
        with self._command_lock:    # stepped on the command thread's next tick
            result = self.gate.submit(twist.linear.x, twist.angular.z, now_ns, stamp_ns,
                                      self._steady_ns())
            if result in ('accepted', 'clamped') and self.settings.apply_cmd_vel_on_arrival:
                # the next tick's output, sent now (the limiter is not stepped: see
                # CommandGate.preview)
                preview = self.gate.preview(1.0 / self.settings.control_rate)
                if preview is not None and self.drive is not None:
                    self._send_command(self.drive, preview)
        if result in ('non_finite', 'absurd'):
            self.get_logger().warning(
                f'cmd_vel rejected ({result}): linear.x {twist.linear.x}, angular.z '
                f'{twist.angular.z}', throttle_duration_sec=1.0)
        elif result == 'stale':
            self.get_logger().warning('stale cmd_vel dropped (older than cmd_vel_timeout)',
                                      throttle_duration_sec=1.0)

    def _steady_ns(self) -> int | None:
        """Return the steady clock for drives that run in real time whatever ROS time does."""
        if getattr(self.drive, 'follows_node_clock', False):
            return None
        return time.monotonic_ns()

    def _on_control(self) -> None:
        """Step the command gate and hand the wheel set-points to the drive."""
        drive = self.drive
        if drive is None:
            return
        now_ns = self.now_ns()
        if self._clock_publisher is not None:
            self.publish('/clock', Clock(clock=_stamp(now_ns)))
        holding = getattr(drive, 'holding', False)     # hardware: held at zero now
        with self._command_lock:    # one writer at a time: set-points stay in order
            if holding:             # the ramps restart from the measured motion
                self.gate.hold(*self._measured_motion(drive))
            command = self.gate.update(now_ns, self._steady_ns())
            self._send_command(drive, command)
            if self._cmd_vel_out is not None:
                self.publish('~/cmd_vel_out', msgs.twist_stamped(
                    _stamp(now_ns), self.frames.base, command.linear, command.angular))

    def _measured_motion(self, drive) -> tuple:
        """Return (v [m/s], omega [rad/s]) from the drive's measured wheel speeds."""
        left, right = drive.read().velocity
        radii = self.wheel_radii
        return (0.5 * (radii[0] * left + radii[1] * right),
                (radii[1] * right - radii[0] * left) / self.wheel_separation)

    def _send_command(self, drive, command) -> None:
        """Hand the limited (v, w) to the drive as wheel set-points (under the command lock)."""
        half = 0.5 * self.wheel_separation
        left = (command.linear - half * command.angular) / self.wheel_radii[0]
        right = (command.linear + half * command.angular) / self.wheel_radii[1]
        self._command = (command.linear, command.angular)
        try:
            drive.set_wheel_velocities(left, right, command.source_stamp_ns)
        except DdmrError as err:
            self.get_logger().error(f'drive set-point failed: {err}', throttle_duration_sec=1.0)

    def _on_reset_odometry(self, request, response):
        with self._state_lock:
            self.odometry.reset()
            self._energy = [0.0, 0.0]
            self.markers.reset()
        response.success = True
        response.message = 'odometry and energies reset'
        return response

    def _on_publish(self) -> None:
        """Read the drive, update odometry and the inverse model, publish every topic."""
        with self._state_lock:
            self._publish_once()

    def _publish_once(self) -> None:
        try:
            states = self.drive.read()
        except DdmrError as err:
            self.get_logger().error(f'drive read failed: {err}', throttle_duration_sec=1.0)
            return
        if states.fault is not None:
            with self._command_lock:
                self.gate.reset()
        dt = 0.0 if self._last_read_ns is None else (states.stamp_ns - self._last_read_ns) * 1e-9
        self._last_read_ns = states.stamp_ns
        pose = self._update_odometry(states, dt)
        try:
            tracked = self.force_tracker.update(states)
            self._model_fault = None
        except ModelError as err:
            self._model_fault = str(err)
            return
        values = tracked.values
        stamp = _stamp(states.stamp_ns)
        self._forces.fill_from_channels(values, stamp)
        messages = self._messages
        msgs.fill_odometry(messages['odom'], stamp, pose.x, pose.y, pose.yaw, pose.linear,
                           pose.angular)
        truth = states.ground_truth
        if truth is not None and '~/ground_truth' in messages:
            # the model's plane frame is the world frame: odometry resets do not touch it
            msgs.fill_odometry(messages['~/ground_truth'], stamp, truth.x, truth.y, truth.yaw,
                               truth.forward_speed, truth.yaw_rate)
        casters = truth.caster_angles if truth is not None else \
            self.force_tracker.caster_angles
        spins = self.caster_wheels.update(dt, tracked.speed, tracked.yaw_rate, casters)
        # the effort and currents logged are the interval's means (the drive integrates
        # them), not one instant of the PI loops' ripple
        torque, current = tracked.mean_torque, tracked.mean_current
        msgs.fill_joint_state(messages['joint_states'], stamp, states.position,
                              states.velocity, torque, casters, spins,
                              self.caster_wheels.speeds)
        margin = messages['~/traction_margin']
        margin.vector.z = min(margin.vector.x, margin.vector.y)
        measured = tracked.measured_force
        force = messages['~/drive_force_measured']
        force.vector.x, force.vector.y = measured
        motor_current = messages['~/motor_current']
        motor_current.vector.x, motor_current.vector.y = current
        motor_torque = messages['~/motor_torque']
        motor_torque.vector.x, motor_torque.vector.y = torque
        residual = messages.get('~/drive_force_residual')
        if residual is not None:
            residual.vector.x, residual.vector.y = tracked.residual or (math.nan, math.nan)
        mechanical = torque[0] * states.velocity[0] + torque[1] * states.velocity[1]
        # from the drive's motor currents: modelled in sim, measured on hardware
        electrical = sum(float(self.motor.power_from_current(current[side],
                                                             states.velocity[side]))
                         for side in (0, 1))
        power = messages['~/power']
        power.vector.y, power.vector.z = electrical, mechanical
        if self._last_power is not None and dt > 0.0:
            self._energy[0] += 0.5 * dt * (mechanical + self._last_power[0])
            self._energy[1] += 0.5 * dt * (electrical + self._last_power[1])
        self._last_power = (mechanical, electrical)
        energy = messages['~/energy']
        energy.vector.x, energy.vector.y = self._energy
        for name, message in messages.items():
            self.publish(name, message)
        self.markers.publish(stamp, values, casters, states.effort)
        if self.tf_broadcaster is not None:
            self._publish_tf(stamp, pose)
        model_force = (float(values[channel_index('F1')]), float(values[channel_index('F2')]))
        above = tuple(abs(t) > self.motor.wheel_nominal_torque for t in torque)
        self.window.add((margin.vector.x, margin.vector.y), model_force, torque,
                        tracked.residual, above, float(values[channel_index('F17')]),
                        float(values[channel_index('F18')]))
        self._last_states = states

    def _update_odometry(self, states, dt: float):
        """diff_drive_controller's odometry modes: open loop, positions or speeds."""
        options = self.settings.odometry
        if options.open_loop:
            return self.odometry.update_open_loop(*self._command, dt)
        if options.position_feedback:
            return self.odometry.update(*states.position, *states.velocity)
        return self.odometry.update_from_velocity(*states.velocity, dt)

    def _publish_tf(self, stamp, pose) -> None:
        transform = msgs.odometry_transform(stamp, self.frames.odom, self.frames.base, pose.x,
                                            pose.y, pose.yaw)
        self.tf_broadcaster.sendTransform(transform)
        for tap in self._publish_taps:
            tap('/tf', transform, None)

    # diagnostics -----------------------------------------------------------------------
    def diagnostic_reports(self) -> list:
        """Evaluate and reset the window: the statuses of the next /diagnostics message."""
        settings = self.settings
        thresholds = settings.thresholds
        states = getattr(self, '_last_states', None)
        saturated = states.saturated_steps if states is not None else 0
        fault = states.fault if states is not None else None
        with self._state_lock:
            window, self.window = self.window, DiagnosticsWindow()
        reports = [
            window.traction(thresholds),
            window.motors(self.motor.wheel_nominal_torque, self.motor.wheel_peak_torque,
                          saturated - self._saturations_reported, fault),
            window.chassis(thresholds),
            window.model(thresholds),
            command_report(self.gate.statistics, self._rejected_reported, self.gate.timed_out,
                           settings.cmd_vel_timeout),
        ]
        self._saturations_reported = saturated
        self._rejected_reported = self.gate.statistics.rejected
        timing = self.drive.timing()
        counts = timing.lateness_counts
        window_counts = counts if self._lateness_before is None else counts - self._lateness_before
        self._lateness_before = counts

        def quantile(values, fraction):
            return percentile(values, timing.resolution, fraction)

        loop = self.loop_monitor.report(
            timing.overruns - self._overruns_reported, timing.ticks - self._ticks_before,
            timing.overruns, quantile(window_counts, 0.5), quantile(window_counts, 0.99),
            quantile(timing.latency_counts, 0.5), quantile(timing.latency_counts, 0.99),
            *loop_rate(settings))
        self._ticks_before = timing.ticks
        loop = StatusReport(loop.name, loop.level, loop.message, loop.values + (
            ('lateness_p50_total', f'{quantile(counts, 0.5):.6g}'),
            ('lateness_p99_total', f'{quantile(counts, 0.99):.6g}'),
            ('ticks', str(timing.ticks))))
        self._overruns_reported = timing.overruns
        reports.append(loop)
        reports.append(self._clock_report())
        drive_fault = fault or self._model_fault
        reports.append(StatusReport(
            'drive', DiagnosticLevel.ERROR if drive_fault else DiagnosticLevel.OK,
            drive_fault or f'{settings.mode} drive running', (('mode', settings.mode),)))
        reports.append(self.recorder.report())
        foxglove = self.foxglove.report()
        if foxglove is not None:
            reports.append(foxglove)
        reports.extend(self.drive.diagnostic_reports())     # hardware: the bus, each motor
        return reports

    def _clock_report(self) -> StatusReport:
        now, steady = self.now_ns(), time.monotonic_ns()
        before, self._clock_before = self._clock_before, now
        source = 'sim' if self._clock_publisher is not None else (
            '/clock' if self.get_parameter('use_sim_time').value else 'system')
        return clock_report(source, now, self._clock_meter.sample(now, steady),
                            self.settings.real_time_factor if source == 'sim' else 1.0,
                            before is not None and now <= before,
                            getattr(self.drive, 'clock_skips', 0))

    def _on_motor_status(self) -> None:
        """Publish what the motor controllers report (hardware mode)."""
        array = DiagnosticArray()
        array.header.stamp = _stamp(self.now_ns())
        for report in self.drive.motor_status():
            array.status.append(DiagnosticStatus(
                level=bytes([int(report.level)]), name=f'{self.status_prefix}: {report.name}',
                message=report.message, hardware_id=self.hardware_id,
                values=[KeyValue(key=k, value=v) for k, v in report.values]))
        self.publish('~/motor_status', array)

    def _on_diagnostics(self) -> None:
        take_notices = getattr(self.drive, 'take_notices', None)
        if take_notices is not None:
            for level, notice in take_notices():    # hardware: arming, the watchdog, a latch
                if level == 'info':
                    self.get_logger().info(notice)
                else:
                    self.get_logger().warning(notice)
        if self._subscription is not None:
            for warning in self._twist_watch.check(
                    self.get_publishers_info_by_topic(self._subscription.topic_name)):
                self.get_logger().warning(warning)
        array = DiagnosticArray()
        array.header.stamp = _stamp(self.now_ns())
        for report in self.diagnostic_reports():
            array.status.append(DiagnosticStatus(
                level=bytes([int(report.level)]), name=f'{self.status_prefix}: {report.name}',
                message=report.message, hardware_id=self.hardware_id,
                values=[KeyValue(key=k, value=v) for k, v in report.values]))
        self.publish('/diagnostics', array)


def main(argv: list | None = None) -> int:
    """Run the node; ``argv`` are the arguments after the program name (default sys.argv)."""
    args = list(sys.argv) if argv is None else ['twin_node', *argv]
    prog = 'python -m ddmr_twin node' if argv is not None else 'ros2 run ddmr_twin twin_node'
    return run_node(TwinNode, args, prog)


__all__ = ['main', 'Parameter', 'TwinNode']


if __name__ == '__main__':
    sys.exit(main())
