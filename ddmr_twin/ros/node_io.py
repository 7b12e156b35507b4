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
The twin node's ROS entities and its periodic callbacks (a mixin of ``TwinNode``).

:class:`NodeIO` creates the publishers of the topic table, the ``cmd_vel`` subscription
(on a thread of its own, :mod:`ddmr_twin.ros.subscription_thread`), the services and the
TF broadcaster, and runs the node's four paths, each a periodic thread or a callback:

* ``cmd_vel`` (:meth:`NodeIO._on_cmd_vel`): into the command gate; with
  ``apply_cmd_vel_on_arrival`` the limiter's next step goes to the drive at once;
* the command tick (control_rate): the gate's limited (v, w) as wheel set-points;
* the publish tick (publish_rate): a drive reading through the estimator, every topic
  filled from the one estimate (:class:`ddmr_twin.ros.messages.TwinMessages`), the
  diagnostics window;
* the diagnostics tick (steady clock), and ``~/motor_status`` (hardware).

A mixin, not a helper object: these run hundreds of times a second and read the node's
state directly (the node's CPU is benchmarked). Attributes are created in
:meth:`NodeIO.init_io`, called from ``TwinNode.__init__``.
"""

from __future__ import annotations

import time
from typing import Callable

from ddmr_twin.control.periodic import PeriodicThread
from ddmr_twin.errors import DdmrError
from ddmr_twin.recording.cdr import message_type_name, serializer
from ddmr_twin.ros import messages as msgs
from ddmr_twin.ros.cmd_vel import TwistTypeWatch
from ddmr_twin.ros.entry import report_tf_unavailable, tf_unavailable_message
from ddmr_twin.ros.hardware import create_drive_services, loop_rate
from ddmr_twin.ros.interface import TOPICS
from ddmr_twin.ros.markers import ForceMarkers
from ddmr_twin.ros.subscription_thread import SubscriptionThread
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from rclpy.event_handler import PublisherEventCallbacks
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

MESSAGE_TYPES = {**msgs.MESSAGE_TYPES, 'diagnostic_msgs/msg/DiagnosticArray': DiagnosticArray}
# published by this file (not through the channel table); /tf goes through tf2_ros
_UNKNOWN = object()         # a topic whose encoder was not looked up yet
_SPECIAL = ('cmd_vel', '/tf', '/clock', '~/cmd_vel_out', '~/force_markers',
            'robot_description')
MOTOR_STATUS_RATE = 10.0        # [Hz] ~/motor_status (hardware mode)
_stamp = msgs.stamp_from_ns


def no_event_handlers() -> PublisherEventCallbacks:
    """
    Return publisher event callbacks that register no QoS event handler.

    rclpy's default (``use_default_callbacks=True``, also what ``PublisherEventCallbacks()``
    means) gives every publisher two handlers (incompatible QoS, incompatible type) that log
    a warning; each is a waitable that the executor adds to its wait set and polls on every
    wake-up: with the node's twenty-odd publishers, twice the CPU per cmd_vel. A subscriber
    with incompatible QoS still warns on its own side (RViz, Foxglove, ``ros2 topic echo``).
    """
    return PublisherEventCallbacks(use_default_callbacks=False)


def _status_array(stamp, reports, prefix: str, hardware_id: str) -> DiagnosticArray:
    array = DiagnosticArray()
    array.header.stamp = stamp
    for report in reports:
        array.status.append(DiagnosticStatus(
            level=bytes([int(report.level)]), name=f'{prefix}: {report.name}',
            message=report.message, hardware_id=hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in report.values]))
    return array


class NodeIO:
    """Publishers, subscription, services and the periodic callbacks of ``TwinNode``."""

    def init_io(self) -> None:
        """Create the attributes (no ROS entities yet: :meth:`create_interfaces`)."""
        self._publish_taps: list = []
        self._topic_publishers: dict = {}
        self._cdr_encoders: dict = {}           # topic -> struct encoder (None: rclpy's)
        self._subscription = None
        self._twin_services: list = []
        self._clock_publisher = None
        self._cmd_vel_out = None
        self._twist_watch = None
        self.outputs: msgs.TwinMessages | None = None
        self.tf_broadcaster = None
        self.tf_warning = ''
        self.markers = None                     # ~/force_markers, robot_description
        self.frame_prefix = ''
        self.frames = None
        self.hardware_id = ''
        self.status_prefix = ''

    def create_interfaces(self, settings) -> None:
        """Create the publishers, the ``cmd_vel`` input, the services and TF (configure)."""
        self._cdr_encoders = {}
        names = settings.names
        self.frame_prefix = msgs.frame_prefix(self.get_namespace(),
                                              names.tf_frame_prefix_enable,
                                              names.tf_frame_prefix)
        frames = self.frames = msgs.FrameNames.from_settings(settings, self.frame_prefix)
        joint_names = msgs.JointNames(names.wheel_joints, names.caster_swivel_joints,
                                      names.caster_wheel_joints)
        self.hardware_id = settings.hardware_id or f'{self.frame_prefix}{self.robot.name}'
        self.status_prefix = self.get_fully_qualified_name().lstrip('/')
        options = {'event_callbacks': no_event_handlers()}
        for topic in TOPICS:
            if topic.direction != 'pub' or topic.name in _SPECIAL:
                continue
            if topic.sim_only and not self.drive.provides_ground_truth:
                continue
            if topic.hardware_only and not self.drive.has_motor_controllers:
                continue
            self._topic_publishers[topic.name] = self.create_publisher(
                MESSAGE_TYPES[topic.type], topic.name, 10, **options)
        if settings.odometry.publish_limited_velocity:
            self._topic_publishers['~/cmd_vel_out'] = self._cmd_vel_out = \
                self.create_publisher(TwistStamped, '~/cmd_vel_out', 10, **options)
        self.outputs = msgs.TwinMessages(self._topic_publishers, frames, joint_names,
                                         settings.pose_covariance_diagonal,
                                         settings.twist_covariance_diagonal)
        message_type = TwistStamped if settings.use_stamped_vel else Twist
        # served by a thread of its own, not the executor (see ros.subscription_thread)
        self._subscription = SubscriptionThread(self, message_type, 'cmd_vel',
                                                self._on_cmd_vel, 10,
                                                on_error=self._cmd_vel_failed)
        self._twist_watch = TwistTypeWatch(self._subscription.topic_name,
                                           settings.use_stamped_vel)
        if settings.publish_clock:
            self._clock_publisher = self.create_publisher(Clock, '/clock', 10, **options)
            self._topic_publishers['/clock'] = self._clock_publisher
        self._twin_services = [
            self.create_service(Trigger, '~/reset_odometry', self._on_reset_odometry),
            *create_drive_services(self)]
        if settings.enable_odom_tf:
            try:
                from tf2_ros import TransformBroadcaster
                self.tf_broadcaster = TransformBroadcaster(self)
            except ImportError as err:
                self.tf_warning = tf_unavailable_message(err, frames.odom, frames.base)
                report_tf_unavailable(self.get_logger(), err, self.tf_warning)
        self.markers = ForceMarkers(self, options)

    def destroy_interfaces(self) -> None:
        """Destroy what :meth:`create_interfaces` made (idempotent)."""
        self.markers = None
        for publisher in self._topic_publishers.values():
            self.destroy_publisher(publisher)
        self._topic_publishers = {}
        self._clock_publisher = None
        self._cmd_vel_out = None
        if self._subscription is not None:
            self._subscription.destroy()
            self._subscription = None
        for service in self._twin_services:
            self.destroy_service(service)
        self._twin_services = []
        self.tf_broadcaster = None

    def start_threads(self, settings) -> list:
        """Start the periodic threads (activate): command, publish, diagnostics, status."""
        speed = settings.real_time_factor if settings.publish_clock else 1.0
        threads = [
            PeriodicThread('ddmr_twin_command', settings.control_rate, self._on_control, speed,
                           self._thread_failed),
            PeriodicThread('ddmr_twin_publish', settings.publish_rate, self._on_publish, speed,
                           self._thread_failed),
            # diagnostics on the steady clock: they go on when ROS time stands still
            PeriodicThread('ddmr_twin_diagnostics', settings.diagnostics_rate,
                           self._on_diagnostics, on_error=self._thread_failed),
        ]
        if '~/motor_status' in self._topic_publishers:      # hardware mode
            threads.append(PeriodicThread('ddmr_twin_motor_status', MOTOR_STATUS_RATE,
                                          self._on_motor_status,
                                          on_error=self._thread_failed))
        return threads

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
        the stamped vectors, wrenches and twists, odometry, joint states, markers) is
        serialised here, once, and rclpy publishes the bytes as they are; DDS, the recorder
        and the Foxglove server share them.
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

    def _thread_failed(self, name: str, err: Exception) -> None:
        self.get_logger().error(f'{name}: {type(err).__name__}: {err} (the thread goes on)')

    def _stop_threads(self) -> None:
        threads, self._threads = self._threads, []
        for thread in threads:
            thread.stop()

    # the command path ------------------------------------------------------------------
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

    def _cmd_vel_failed(self, err: Exception) -> None:
        self.get_logger().error(f'cmd_vel: {type(err).__name__}: {err} (the input goes on)',
                                throttle_duration_sec=1.0)

    def _steady_ns(self) -> int | None:
        """Return the steady clock for drives that run in real time whatever ROS time does."""
        if self.drive.follows_node_clock:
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
        holding = drive.holding     # hardware: held at zero now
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

    # the publish path ------------------------------------------------------------------
    def _on_reset_odometry(self, request, response):
        with self._state_lock:
            self.estimator.reset()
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
        estimate = self.estimator.update(states, self._command)
        if estimate is None:        # the inverse model failed: the drive status says why
            return
        stamp = _stamp(states.stamp_ns)
        publish = self.publish
        for name, message in self.outputs.fill(states, estimate, stamp).items():
            publish(name, message)
        self.markers.publish(stamp, estimate.tracked.values, estimate.caster_angles,
                             states.effort)
        if self.tf_broadcaster is not None:
            pose = estimate.pose
            transform = msgs.odometry_transform(stamp, self.frames.odom, self.frames.base,
                                                pose.x, pose.y, pose.yaw)
            self.tf_broadcaster.sendTransform(transform)
            for tap in self._publish_taps:
                tap('/tf', transform, None)
        self.diagnostics.add(states, estimate)

    # diagnostics -----------------------------------------------------------------------
    def diagnostic_reports(self) -> list:
        """Evaluate and reset the window: the statuses of the next /diagnostics message."""
        settings = self.settings
        now, steady = self.now_ns(), time.monotonic_ns()
        source = 'sim' if self._clock_publisher is not None else (
            '/clock' if self.get_parameter('use_sim_time').value else 'system')
        clock = self.diagnostics.clock(
            source, now, steady, settings.real_time_factor if source == 'sim' else 1.0,
            self.drive.clock_skips)
        reports = self.diagnostics.reports(
            settings.thresholds, settings.cmd_vel_timeout, self.gate, self.drive.timing(),
            loop_rate(settings), clock, settings.mode, self.estimator.model_fault)
        reports.append(self.recorder.report())
        foxglove = self.foxglove.report()
        if foxglove is not None:
            reports.append(foxglove)
        reports.extend(self.drive.diagnostic_reports())     # hardware: the bus, each motor
        return reports

    def _on_motor_status(self) -> None:
        """Publish what the motor controllers report (hardware mode)."""
        self.publish('~/motor_status', _status_array(
            _stamp(self.now_ns()), self.drive.motor_status(), self.status_prefix,
            self.hardware_id))

    def _on_diagnostics(self) -> None:
        for level, notice in self.drive.take_notices():    # hardware: arming, a latch
            if level == 'info':
                self.get_logger().info(notice)
            else:
                self.get_logger().warning(notice)
        if self._subscription is not None:
            for warning in self._twist_watch.check(
                    self.get_publishers_info_by_topic(self._subscription.topic_name)):
                self.get_logger().warning(warning)
        self.publish('/diagnostics', _status_array(
            _stamp(self.now_ns()), self.diagnostic_reports(), self.status_prefix,
            self.hardware_id))


__all__ = ['MESSAGE_TYPES', 'MOTOR_STATUS_RATE', 'no_event_handlers', 'NodeIO']
