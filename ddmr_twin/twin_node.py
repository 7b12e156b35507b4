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
manager): ``on_configure`` builds the robot, the drive and the publishers; ``on_activate``
starts the drive and the periodic threads; ``on_deactivate`` puts the drive in its safe
state; ``on_cleanup`` releases it. Only an active node takes ``cmd_vel``.

This class is lifecycle and wiring. The work is elsewhere::

    cmd_vel -> CommandGate (control.command) -> wheel set-points -> drive (ddmr_twin.drive)
    drive -> WheelStates -> TwinEstimator (control.estimator) -> Estimate
          -> TwinMessages (ros.messages) -> every topic, through TwinNode.publish
          -> NodeDiagnostics (control.node_diagnostics) -> /diagnostics

Parameters: :mod:`ddmr_twin.ros.parameter_binding`. Time: one clock, the node's ROS clock
(:mod:`ddmr_twin.control.clock`); with ``sim.publish_clock`` the simulation is the clock.
"""

from __future__ import annotations

import math
import sys
import threading
import time

from ddmr_twin.control import CommandGate
from ddmr_twin.control.estimator import TwinEstimator, warm_up_force_model
from ddmr_twin.control.node_diagnostics import NodeDiagnostics
from ddmr_twin.drive import create_drive
from ddmr_twin.errors import ConfigError, DdmrError
from ddmr_twin.precompile import NodeKernels
from ddmr_twin.ros import messages as msgs
from ddmr_twin.ros.entry import run_node
from ddmr_twin.ros.foxglove_server import FoxgloveBridge
from ddmr_twin.ros.hardware import drive_options, drive_summary
from ddmr_twin.ros.interface import TOPICS
from ddmr_twin.ros.lifecycle import end_context_after_response, refuse_invalid_transitions, \
    start_up
from ddmr_twin.ros.node_io import NodeIO
from ddmr_twin.ros.parameter_binding import ParameterBinding
from ddmr_twin.ros.parameters import NodeSettings
from ddmr_twin.ros.recorder import NodeRecorder
from ddmr_twin.ros.robot_description import caster_wheel_radius
from rclpy.lifecycle import Node as LifecycleNode
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter

NODE_NAME = 'ddmr_twin'
_stamp = msgs.stamp_from_ns


class TwinNode(NodeIO, LifecycleNode):
    """The twin: drive (sim or hardware), odometry, forces, diagnostics."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.configure_error: DdmrError | None = None
        self.settings: NodeSettings | None = None
        self.robot_base = None          # the robot file's robot; ``robot`` with the slopes
        self.robot = None
        self.drive = None
        self.gate: CommandGate | None = None
        self.estimator: TwinEstimator | None = None
        self.diagnostics: NodeDiagnostics | None = None
        self.kernels = None
        self.wheel_separation = 0.0     # with diff_drive_controller's multipliers [m]
        self.wheel_radii = (0.0, 0.0)   # [m]
        self.log_failures = True        # main() prints the error line itself
        self.autostarted = False
        self._command = (0.0, 0.0)      # the limited command (open-loop odometry)
        self._command_lock = threading.Lock()     # gate and set-points: cmd_vel vs thread
        self._state_lock = threading.Lock()       # published state vs diagnostics
        self._threads: list = []
        self._active = False
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        self.init_io()
        self.parameters = ParameterBinding(self, self._on_parameters_changed)
        refuse_invalid_transitions(self)
        self.recorder = NodeRecorder(self)      # MCAP (log.*): taps publish and cmd_vel
        self.foxglove = FoxgloveBridge(self)    # foxglove.*: taps publish

    @property
    def declaration_error(self) -> ConfigError | None:
        """Return the first parameter value rclpy refused (the node stops with it)."""
        return self.parameters.declaration_error

    @property
    def unknown_parameters(self) -> list:
        """Return the names of the parameter file that this node does not use."""
        return self.parameters.unknown

    # parameters ------------------------------------------------------------------------
    def _on_parameters_changed(self, settings: NodeSettings, sim_time: bool | None) -> None:
        """Take validated run-time changes (``sim_time``: a new use_sim_time, or None)."""
        if sim_time is not None:        # rclpy's TimeSource takes it too
            self._sim_time = sim_time
        if self.settings is not None:
            with self._state_lock:
                self._apply_runtime(settings)

    def _terrain(self, settings: NodeSettings) -> tuple:
        """Return the slopes (theta_2p, theta_2s): the parameters, NaN: the robot's."""
        terrain = self.robot_base.terrain
        return (terrain.slope_primary if math.isnan(settings.slope_primary)
                else settings.slope_primary,
                terrain.slope_secondary if math.isnan(settings.slope_secondary)
                else settings.slope_secondary)

    def _apply_runtime(self, settings: NodeSettings) -> None:
        """Take the run-time changeable parameters into use."""
        self.settings = settings
        with self._command_lock:
            self.gate.set_limits(settings.linear, settings.angular, settings.command_timeout)
            self.gate.absurd_linear = settings.reject_linear
            self.gate.absurd_angular = settings.reject_angular
        self._apply_geometry(settings)
        self.drive.set_controller(settings.controller_bandwidth, settings.controller_damping)
        terrain = self._terrain(settings)
        if terrain != (self.robot.terrain.slope_primary, self.robot.terrain.slope_secondary):
            self.robot = self.robot.replace(**{'terrain.slope_primary': terrain[0],
                                               'terrain.slope_secondary': terrain[1]})
            self.estimator.set_robot(self.robot)
            self.drive.set_terrain(*terrain)

    def _apply_geometry(self, settings: NodeSettings) -> None:
        """diff_drive_controller's multipliers, for odometry and the wheel set-points."""
        wheels, odometry = self.robot.drive_wheels, settings.odometry
        self.wheel_separation = wheels.track_width * odometry.separation_multiplier
        self.wheel_radii = (wheels.radius * odometry.left_radius_multiplier,
                            wheels.radius * odometry.right_radius_multiplier)
        self.estimator.set_geometry(self.wheel_separation, *self.wheel_radii)

    # life cycle ------------------------------------------------------------------------
    def startup(self) -> bool:
        """Configure and activate, or with ``autostart: false`` check the parameters."""
        return start_up(self)

    def now_ns(self) -> int:
        """Return the node's clock [ns]: ROS time, or the simulation's when it is the source."""
        drive = self.drive
        if drive is not None and drive.is_clock_source:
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
        settings = self.parameters.settings()
        self.configure_error = None
        if settings.publish_clock and settings.mode != 'sim':
            raise ConfigError('sim.publish_clock = True: only in sim mode (mode: '
                              f'{settings.mode})')
        if settings.publish_clock and not self.get_parameter('use_sim_time').value:
            self.set_parameters([Parameter('use_sim_time', value=True)])
            self.get_logger().info('sim.publish_clock: the node follows its own /clock '
                                   '(use_sim_time set to true)')
        self.robot_base = robot = self.parameters.robot(settings)
        primary, secondary = self._terrain(settings)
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
        self.gate = CommandGate(settings.linear, settings.angular, settings.command_timeout,
                                settings.reject_linear, settings.reject_angular)
        self.estimator = TwinEstimator(self.robot, caster_wheel_radius(self.robot),
                                       settings.initial_heading, settings.odometry.mode,
                                       settings.odometry.rolling_window)
        self._apply_geometry(settings)
        warm_up_force_model(self.robot)
        self._command = (0.0, 0.0)
        motor = self.estimator.motor
        self.diagnostics = NodeDiagnostics(settings.thresholds, motor.wheel_nominal_torque,
                                           motor.wheel_peak_torque, self._state_lock)
        for warning in settings.warnings:
            self.get_logger().warning(warning)
        self.settings = settings
        self.create_interfaces(settings)
        self.recorder.configure(settings, TOPICS)
        self.foxglove.configure(settings, TOPICS)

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
            self.estimator.start(start)
        with self._command_lock:
            self.gate.reset()       # nothing heard before activation is applied
        self._active = True
        self.markers.reset()
        self.foxglove.start(self.markers.urdf)
        self._threads = self.start_threads(settings)

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self._active = False        # deaf from now on
        self._stop_threads()
        self.foxglove.stop()
        if self.markers is not None:
            self.markers.clear(_stamp(self.now_ns()))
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
        self.destroy_interfaces()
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


def main(argv: list | None = None) -> int:
    """Run the node; ``argv`` are the arguments after the program name (default sys.argv)."""
    args = list(sys.argv) if argv is None else ['twin_node', *argv]
    prog = 'python -m ddmr_twin node' if argv is not None else 'ros2 run ddmr_twin twin_node'
    return run_node(TwinNode, args, prog)


__all__ = ['main', 'Parameter', 'TwinNode']


if __name__ == '__main__':
    sys.exit(main())
