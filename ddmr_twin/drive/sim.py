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
Sim mode: the forward model as the robot, behind the drive interface.

Each physics tick (``physics_rate``, default 1 kHz, the thesis's 1 ms step) the PI wheel
velocity controllers turn the set-points into torque requests, the motor model clamps them
to the peak torque, and the forward model advances one ``dt`` (RK4). The encoders read the
model's wheel angles theta_3, theta_4 exactly.

The loop runs in its own thread with deadline scheduling (a
:class:`~ddmr_twin.control.periodic.PeriodicThread`), not in an rclpy timer; one compiled
call per tick does the PI loops, the motor limit and the RK4 step. The thread wakes every
``TICKS_PER_WAKEUP`` (2) physics periods of the steady clock and runs the ticks that are
due (:class:`~ddmr_twin.control.clock.ModelPacer`): the model follows the node's clock
(``clock``: system time, or ``/clock`` with ``use_sim_time``), or, with
``real_time_factor`` > 0, it is the clock (the node publishes it on ``/clock``). Every
tick advances exactly ``dt`` of model time, so the physics does not depend on the scheduling
jitter; each wake-up's lateness (actual minus scheduled start) is recorded. The wheel states
are stamped with the model's clock (``epoch + model time``): a late tick delays the data,
never its consistency with the stamp.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from typing import Callable

from ddmr_twin.config import RobotParameters
from ddmr_twin.control.clock import ModelPacer
from ddmr_twin.control.filters import Histogram
from ddmr_twin.control.periodic import PeriodicThread
from ddmr_twin.control.wheel_controller import pi_step, PIController, STATE_SIZE, \
    wheel_controller_gains
from ddmr_twin.drive.base import DriveInterface, GroundTruth, LoopTiming, WheelStates
from ddmr_twin.errors import ConfigError, HardwareError
from ddmr_twin.model import ForwardModel, kernels, MotorModel
from ddmr_twin.model._jit import njit
from ddmr_twin.model.motor import motor_current_law, STANDSTILL_SPEED
import numpy as np

TIMING_RESOLUTION = 1e-5        # [s] histogram bin width (10 us)
TIMING_LIMIT = 0.05             # [s] last histogram bin (everything above lands in it)
TICKS_PER_WAKEUP = 2            # physics ticks run back to back per wake-up of the thread
GIL_SWITCH_INTERVAL = 5e-4      # [s] so the physics thread gets the GIL within 0.5 ms

#: the motor law's current (:mod:`ddmr_twin.model.motor`, its one source), compiled
motor_current_kernel = njit(motor_current_law)


@njit
def physics_tick(x, p, dt, method, work, out, setpoint_left, setpoint_right, state_left,
                 state_right, gains, peak, applied, setpoint_period, motor):
    """
    One physics tick, compiled: PI loops, motor limit, motor currents, one model step.

    ``gains`` is (kp, ki, J); ``state_*`` the PI states of :func:`pi_step`; ``motor`` the
    motor law's constants (G k_t, eta, I0 left, I0 right, standstill speed) of
    the motor law (:func:`ddmr_twin.model.motor.motor_current`). The applied wheel torques go to
    ``applied[0:2]``, the motor currents they draw (at the wheel speeds of the tick's
    start) to ``applied[2:4]``. Returns 1 when a request reached the peak torque, -1 when
    the model diverged (``x`` is then restored and no torque applied), else 0.
    """
    l2 = p[kernels.P_L2]
    r1 = p[kernels.P_R1]
    v = x[kernels.X_V]
    w = x[kernels.X_W]
    speed_left = (v - l2 * w) / r1
    speed_right = (v + l2 * w) / r1
    request_left = pi_step(state_left, gains[0], gains[1], gains[2], peak, setpoint_left,
                           speed_left, dt, setpoint_period)
    request_right = pi_step(state_right, gains[0], gains[1], gains[2], peak, setpoint_right,
                            speed_right, dt, setpoint_period)
    saturated = 1 if abs(request_left) >= peak or abs(request_right) >= peak else 0
    torque_left = max(-peak, min(peak, request_left))
    torque_right = max(-peak, min(peak, request_right))
    n = x.shape[0]
    before = np.empty(n)
    for i in range(n):             # loops, not x.copy() / x[:] = ...: 3 s less to compile
        before[i] = x[i]
    kernels.forward_step(x, torque_left, torque_right, torque_left, torque_right, torque_left,
                         torque_right, dt, method, p, work, out)
    for i in range(n):
        if not math.isfinite(x[i]):
            for j in range(n):
                x[j] = before[j]
            for j in range(4):
                applied[j] = 0.0
            return -1
    applied[0] = torque_left
    applied[1] = torque_right
    applied[2] = motor_current_kernel(torque_left, speed_left, motor[0], motor[1], motor[2],
                                      motor[4])
    applied[3] = motor_current_kernel(torque_right, speed_right, motor[0], motor[1], motor[3],
                                      motor[4])
    return saturated


class SimDrive(DriveInterface):
    """Forward-model robot with PI wheel controllers, running at ``physics_rate`` [Hz]."""

    provides_ground_truth = True
    follows_node_clock = True       # the model's time is the node's clock (see ModelPacer)

    def __init__(self, robot: RobotParameters, physics_rate: float = 1000.0,
                 controller_bandwidth: float = 10.0, controller_damping: float = 1.0,
                 initial_heading: float = 0.0, lateness_limit: float = 0.002,
                 threaded: bool = True, clock: Callable[[], int] | None = None,
                 real_time_factor: float = 0.0, setpoint_period: float = 0.01) -> None:
        if not (math.isfinite(physics_rate) and 10.0 <= physics_rate <= 10000.0):
            raise ConfigError(f'physics_rate = {physics_rate!r}: allowed range is [10, 10000]')
        if not (math.isfinite(real_time_factor) and 0.0 <= real_time_factor <= 100.0):
            raise ConfigError(f'sim.real_time_factor = {real_time_factor!r}: allowed range is '
                              '(0, 100]')
        if not (math.isfinite(setpoint_period) and 0.0 <= setpoint_period <= 1.0):
            raise ConfigError(f'setpoint_period = {setpoint_period!r}: allowed range is '
                              '[0, 1] s')
        self.robot = robot
        self.physics_rate = float(physics_rate)
        self.dt = 1.0 / self.physics_rate
        self.setpoint_period = float(setpoint_period)
        self.initial_heading = float(initial_heading)
        self.lateness_limit = float(lateness_limit)
        self.threaded = threaded
        self.motor = MotorModel(robot.motor)
        self._peak = self.motor.wheel_peak_torque
        m = robot.motor
        self._motor_law = np.array([m.gear_ratio * m.torque_constant, m.drivetrain_efficiency,
                                    m.no_load_current_left, m.no_load_current_right,
                                    STANDSTILL_SPEED])
        self._controllers = None
        self.set_controller(controller_bandwidth, controller_damping)
        self._model = None
        self._lock = threading.Lock()
        self._thread = None
        self._running = False
        self._setpoint = (0.0, 0.0, 0)
        self._applied_stamp = 0
        self._torque = (0.0, 0.0)
        self._current = (0.0, 0.0)
        self._applied = np.zeros(4)     # wheel torques [N m], motor currents [A] of a tick
        self._impulse = [0.0, 0.0]     # integral of the applied wheel torques [N m s]
        self._charge = [0.0, 0.0]      # integral of the motor currents [A s]
        # the clock: the node's (follow it) or the model's own (real_time_factor > 0)
        self._pacer = ModelPacer(int(round(1e9 / self.physics_rate)), clock or time.time_ns,
                                 real_time_factor, max_burst=max(50, int(
                                     TICKS_PER_WAKEUP * max(real_time_factor, 1.0) * 5)))
        self._running_clock = False
        self._saturated_steps = 0
        self._fault = None
        self._lateness = Histogram(TIMING_RESOLUTION, TIMING_LIMIT)
        self._latency = Histogram(TIMING_RESOLUTION, TIMING_LIMIT)
        self._overruns = 0

    # configuration at run time ---------------------------------------------------------
    def set_controller(self, bandwidth: float, damping: float) -> None:
        """Retune the PI loops: poles at ``bandwidth`` [rad/s] with ``damping``."""
        gains = wheel_controller_gains(self.robot, bandwidth, damping)
        self._gains = np.array([gains.proportional, gains.integral, gains.inertia])
        if self._controllers is None:
            self._controllers = tuple(PIController(gains, self._peak, self.setpoint_period)
                                      for _ in (0, 1))
        else:
            for controller in self._controllers:
                controller.gains = gains

    def setpoint_ramp_remaining(self) -> float:
        """Return the time [s] the wheel controllers' reference ramps still run (the longer)."""
        with self._lock:
            return max(controller.ramp_remaining for controller in self._controllers) * self.dt

    def set_terrain(self, slope_primary: float, slope_secondary: float) -> None:
        """Use the two-angle slope theta_2p, theta_2s [rad] from the next tick on."""
        with self._lock:
            if self._model is not None:
                self._model.set_terrain(slope_primary, slope_secondary)
            self.robot = self.robot.replace(**{'terrain.slope_primary': slope_primary,
                                               'terrain.slope_secondary': slope_secondary})

    # DriveInterface --------------------------------------------------------------------
    def open(self) -> None:  # noqa: A003 - DriveInterface life cycle
        """Build the forward model and compile its kernels (numba, cached) now."""
        model = ForwardModel(self.robot, dt=self.dt, initial_heading=self.initial_heading)
        warm = ForwardModel(self.robot, dt=self.dt, initial_heading=self.initial_heading)
        warm.step(0.0, 0.0)
        warm.sample()
        x, p, work, out, method = warm.kernel_buffers()
        physics_tick(x, p, self.dt, method, work, out, 0.0, 0.0, np.zeros(STATE_SIZE),
                     np.zeros(STATE_SIZE), self._gains, self._peak, np.zeros(4),
                     self.setpoint_period, self._motor_law)
        with self._lock:
            self._model = model

    def start(self) -> None:
        if self._model is None:
            raise HardwareError('SimDrive.start() before open()')
        if self._running or not self.threaded:
            return
        if sys.getswitchinterval() > GIL_SWITCH_INTERVAL:
            sys.setswitchinterval(GIL_SWITCH_INTERVAL)
        self._running = True
        with self._lock:
            # the encoders' acquisition stamps follow the model's clock, so a late tick does
            # not shift the data against its stamp
            clock = self._pacer.clock
            self._pacer.start(time.monotonic_ns(), clock() if clock is not None else 0)
            self._running_clock = True
        # wake every TICKS_PER_WAKEUP physics periods and run the ticks that are due on the
        # drive's clock (usually TICKS_PER_WAKEUP; more at a real-time factor above 1 or
        # after a short stall, none while the followed clock stands still): each tick is
        # still one dt of model time with the latest set-points, and the thread sleeps half
        # as often as it ticks (each sleep and wake-up costs more CPU than a compiled
        # tick). A late wake-up runs at once; the pacer catches up, no burst of wake-ups.
        self._thread = PeriodicThread('ddmr_twin_physics', self.physics_rate / TICKS_PER_WAKEUP,
                                      self._wakeup, on_lateness=self._on_lateness,
                                      catch_up=0.0)

    def stop(self) -> None:
        with self._lock:
            self._setpoint = (0.0, 0.0, 0)
        self._running = False
        if self._thread is not None:
            self._thread.stop()
            self._thread = None
        with self._lock:
            for controller in self._controllers:
                controller.reset()
            self._torque = (0.0, 0.0)
            self._current = (0.0, 0.0)
            self._running_clock = False     # stopped: stamps are the node's clock again

    def close(self) -> None:
        self.stop()
        with self._lock:
            self._model = None

    def set_wheel_velocities(self, left: float, right: float, source_stamp_ns: int = 0) -> None:
        if not (math.isfinite(left) and math.isfinite(right)):
            raise HardwareError(f'wheel set-points ({left}, {right}) must be finite')
        with self._lock:
            self._setpoint = (float(left), float(right), int(source_stamp_ns))

    def read(self) -> WheelStates:
        with self._lock:
            model = self._model
            if model is None:
                raise HardwareError('SimDrive.read() before open()')
            state = model.state
            samples = model.sample()
            speeds = model.wheel_speeds()
            torque = self._torque
            current = self._current
            saturated = self._saturated_steps
            fault = self._fault
            impulse = tuple(self._impulse)
            charge = tuple(self._charge)
            stamp_ns = self._stamp_locked()
        truth = GroundTruth(state.x, state.y, state.yaw, state.forward_speed, state.yaw_rate,
                            (state.caster_angle_left, state.caster_angle_right),
                            state.drive_energy, samples)
        return WheelStates(stamp_ns, (state.wheel_angle_left, state.wheel_angle_right),
                           speeds, torque, current, saturated, fault, truth, impulse, charge)

    def _stamp_locked(self) -> int:
        pacer = self._pacer
        if self._running_clock or pacer.is_source:
            return pacer.stamp_ns()
        return pacer.now_ns()

    def now_ns(self) -> int:
        """Return the drive's clock [ns]: the node's clock it follows, or the model's own."""
        with self._lock:
            return self._pacer.now_ns()

    @property
    def is_clock_source(self) -> bool:
        """Tell whether the model is the clock (``real_time_factor`` > 0)."""
        return self._pacer.is_source

    @property
    def clock_skips(self) -> int:
        """Count the re-anchorings to the clock (a clock jump, or the CPU fell behind)."""
        return self._pacer.skips

    def timing(self) -> LoopTiming:
        with self._lock:
            return LoopTiming(self.dt, TIMING_RESOLUTION, self._lateness.snapshot(),
                              self._latency.snapshot(), self._overruns, self._lateness.count)

    def clear_fault(self) -> None:
        """Leave the fault state: the robot restarts at rest where it stopped."""
        with self._lock:
            if self._fault is not None and self._model is not None:
                self._model = ForwardModel(self.robot, dt=self.dt,
                                           initial_heading=self.initial_heading)
            self._fault = None      # the drive's clock runs on: the stamps stay continuous

    # the physics loop ------------------------------------------------------------------
    def advance(self, steps: int = 1) -> None:
        """Run ``steps`` physics ticks now (tests and un-threaded use)."""
        for _ in range(steps):
            self._tick()

    def _tick(self) -> None:
        with self._lock:
            model = self._model
            if model is None:
                return
            left, right, stamp = self._setpoint
            if self._fault is not None:
                left = right = 0.0
            elif stamp != self._applied_stamp:
                self._applied_stamp = stamp
                if stamp > 0:
                    self._latency.add((self._pacer.now_ns() - stamp) * 1e-9)
            controllers = self._controllers
            x, p, work, out, method = model.kernel_buffers()
            applied = self._applied
            result = physics_tick(x, p, self.dt, method, work, out, left, right,
                                  controllers[0].state, controllers[1].state, self._gains,
                                  self._peak, applied, self.setpoint_period, self._motor_law)
            if result > 0:
                self._saturated_steps += 1
            elif result < 0:
                self._fault = 'simulation: the forward model diverged (non-finite state)'
                for controller in controllers:
                    controller.reset()
            self._torque = (float(applied[0]), float(applied[1]))
            self._current = (float(applied[2]), float(applied[3]))
            for side in (0, 1):
                self._impulse[side] += self._torque[side] * self.dt
                self._charge[side] += self._current[side] * self.dt
            model.record_step(*self._torque)
            self._pacer.advanced()

    def _on_lateness(self, late: float) -> None:
        self._lateness.add(late)
        if late > self.lateness_limit:
            self._overruns += 1

    def _wakeup(self) -> None:
        with self._lock:
            due = self._pacer.due(time.monotonic_ns())
        for _ in range(due):
            self._tick()
