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
Hardware mode: two motor controllers on a CAN bus (python-can), behind DriveInterface.

:class:`CanDrive` wires the parts of :mod:`ddmr_twin.drive.can`: the transport's reader
decodes every frame as it arrives (the codec of ``can.protocol``) into the feedback store
(:mod:`~ddmr_twin.drive.can.feedback`, which also says what the wheel states are); a
service thread at the control rate watches the feedback ages, runs the RTR poll scheduler
(:mod:`~ddmr_twin.drive.can.polling`) and the arming state machine
(:mod:`~ddmr_twin.drive.can.arming`), and hands the tick's fault conditions to the fault
book (:mod:`~ddmr_twin.drive.can.faults`: records and the ``can.fault_recovery`` policy);
:mod:`~ddmr_twin.drive.can.motor_diagnostics` reports it all.

Set-points have one writer: :meth:`CanDrive.set_wheel_velocities` sends them at once (the
node calls it once per control period, and on the arrival of a ``cmd_vel`` with
``apply_cmd_vel_on_arrival``); the service thread sends none, so without a caller the
set-point stream stops and the controllers' watchdog acts. Set-points are nonzero only while
both motors are armed, no fault is active or latched, each motor's encoder feedback is
younger than ``can.feedback_timeout`` and its status (heartbeat) younger than
``can.heartbeat_timeout``, closed loop, without errors, and received after the last feedback
gap. Every release from held-at-zero ramps: the first set-points start from the measured
wheel speeds; and no frame's speed is more than ``wheel_acceleration`` times one control
period above the last frame's (the node's acceleration limits of ``linear.x`` and
``angular.z`` together, so only a late control tick or the release meets this cap; slowing
down is the node's limiter's alone). :meth:`CanDrive.stop` sends zero velocity and then
(ODrive) IDLE before :meth:`CanDrive.close` closes the bus.
"""

from __future__ import annotations

from collections import Counter
import math
import sys
import threading
import time

from ddmr_twin.config import RobotParameters
from ddmr_twin.control.filters import Histogram
from ddmr_twin.control.periodic import PeriodicThread
from ddmr_twin.drive.base import DriveInterface, LoopTiming, WheelStates
from ddmr_twin.drive.can.arming import Arming, ArmingMachine, SIDES
from ddmr_twin.drive.can.codec import ENCODER, MalformedFrame, UnexpectedFrame
from ddmr_twin.drive.can.factory import create_codec
from ddmr_twin.drive.can.faults import FaultBook, FaultRecord
from ddmr_twin.drive.can.feedback import FeedbackStore
from ddmr_twin.drive.can.limits import release_acceleration, setpoint_limits, speed_up
from ddmr_twin.drive.can.motor_diagnostics import DriveDiagnostics
from ddmr_twin.drive.can.polling import PollScheduler
from ddmr_twin.drive.can.settings import CanSettings
from ddmr_twin.drive.can.units import motor_revolutions, TWO_PI
from ddmr_twin.errors import ConfigError, HardwareError

TIMING_RESOLUTION = 1e-5        # [s] histogram bins
TIMING_LIMIT = 0.05             # [s]
SEND_FAILURE_LIMIT = 5          # consecutive failed set-point sends: ERROR
MOVING_SPEED = 0.05             # [rad/s] a wheel faster than this: ~/axis_state refuses
GIL_SWITCH_INTERVAL = 5e-4      # [s] as the sim drive: bus frames wait at most this for the GIL


class CanDrive(DriveInterface):
    """Both drive motors on one CAN bus (ODrive CAN Simple or a DBC-described controller)."""

    has_motor_controllers = True

    def __init__(self, robot: RobotParameters, can: CanSettings | None = None,
                 control_rate: float = 100.0, lateness_limit: float = 0.002,
                 acceleration_limits: tuple | None = None,
                 velocity_limits: tuple | None = None) -> None:
        if not (math.isfinite(control_rate) and 1.0 <= control_rate <= 1000.0):
            raise ConfigError(f'control_rate = {control_rate!r}: allowed range is [1, 1000]')
        self.robot = robot
        self.settings = can if can is not None else CanSettings()
        self.codec = create_codec(self.settings)
        self.period = 1.0 / control_rate
        self.lateness_limit = float(lateness_limit)
        self.gear_ratio = robot.motor.gear_ratio
        self.directions = tuple(self.settings.directions)
        self.wheel_acceleration = release_acceleration(robot, acceleration_limits)
        self.limits = setpoint_limits(robot, velocity_limits)
        self.interface = 'virtual' if self.settings.emulator else self.settings.interface
        self.channel = f'ddmr_twin_emulator_{id(self):x}' if self.settings.emulator \
            else self.settings.channel
        from ddmr_twin.drive.can.transport import CanTransport
        options = {} if self.settings.emulator else self.settings.bus_options()
        # the reader's batches: at most 0.4 control periods apart (see drive.can.transport)
        self.transport = CanTransport(self.interface, self.channel, self._on_frame,
                                      self.codec.filters(), coalesce=0.4 * self.period,
                                      **options)
        self.emulator = None
        self._lock = threading.Lock()
        self._send_lock = threading.Lock()
        self.counters = Counter()   # malformed, unexpected, ignored, faults, rearms, ...
        self._notices = []          # messages for the node's log (each once)
        self.store = FeedbackStore(robot, self.settings, self.codec)
        self._motors = self.store.motors
        self.faults = FaultBook(self.settings.fault_recovery, self.settings.auto_recovery_limit,
                                self.settings.auto_recovery_window, self.counters,
                                self._notify)
        self.arming = ArmingMachine(self.codec, self.settings, self.limits, self.faults,
                                    self.counters, self._notify)
        self.polls = PollScheduler(self.codec, self.period)
        self.diagnostics = DriveDiagnostics(self, self._lock)
        self._setpoint = (0.0, 0.0)
        self._setpoint_stamp = 0
        self._sent_stamp = 0
        self._ramp = (0.0, 0.0)     # the last set-points sent while driving [rad/s]
        self._holding = True        # the last set-points sent were the hold's zero
        self._send_failures = 0     # consecutive failed set-point sends
        self._running = False
        self._thread = None
        self._started = 0.0
        self.last_malformed = ''
        self._lateness = Histogram(TIMING_RESOLUTION, TIMING_LIMIT)
        self._latency = Histogram(TIMING_RESOLUTION, TIMING_LIMIT)
        self._overruns = 0

    # DriveInterface ----------------------------------------------------------------------
    def open(self) -> None:  # noqa: A003 - DriveInterface life cycle
        """Start the emulator (``can.emulator``), open the bus, start reading."""
        if self.settings.emulator and self.emulator is None:
            from ddmr_twin.config import load_robot
            from ddmr_twin.drive.can.emulator import CanEmulator
            name = self.settings.emulator_robot
            truth = load_robot(name) if name else self.robot
            self.emulator = CanEmulator(truth, interface='virtual', channel=self.channel,
                                        settings=self.settings, setpoint_period=self.period)
            self.emulator.start()
        try:
            self.transport.open()
        except HardwareError:
            self._stop_emulator()
            raise

    def start(self) -> None:
        if self.transport.bus is None:
            raise HardwareError('CanDrive.start() before open()')
        if self._running:
            return
        now = time.monotonic()
        with self._lock:
            self._started = now
            self._setpoint = (0.0, 0.0)
            self._holding = True
            for motor in self._motors:
                motor.arming = Arming.WAITING
                motor.arming_since = now
        if sys.getswitchinterval() > GIL_SWITCH_INTERVAL:
            sys.setswitchinterval(GIL_SWITCH_INTERVAL)    # the reader gets the GIL promptly
        self._running = True
        self._thread = PeriodicThread('ddmr_twin_can', 1.0 / self.period, self._on_service_tick,
                                      on_lateness=self._on_lateness)

    def stop(self) -> None:
        """Zero velocity, then disarm (ODrive: IDLE); the bus stays open."""
        self._running = False
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.stop()
        with self._lock:
            self._setpoint = (0.0, 0.0)
            self._holding = True
            for motor in self._motors:
                motor.arming = Arming.STOPPED
        if self.transport.bus is None:
            return
        with self._send_lock:
            for side in (0, 1):
                self.transport.send(self.codec.velocity_command(side, 0.0, enable=False))
            for side in (0, 1):
                for message in self.codec.deactivation(side):
                    self.transport.send(message)

    def close(self) -> None:
        self.stop()
        self.transport.close()
        self._stop_emulator()

    def _stop_emulator(self) -> None:
        emulator, self.emulator = self.emulator, None
        if emulator is not None:
            emulator.stop()

    def set_wheel_velocities(self, left: float, right: float, source_stamp_ns: int = 0) -> None:
        """Take new set-points and send them now (the one writer of the set-point stream)."""
        if not (math.isfinite(left) and math.isfinite(right)):
            raise HardwareError(f'wheel set-points ({left}, {right}) must be finite')
        with self._lock:
            self._setpoint = (float(left), float(right))
            self._setpoint_stamp = int(source_stamp_ns)
        if self._running:
            self._send_setpoints()

    @property
    def holding(self) -> bool:
        """Return True while the motors are held at zero whatever the set-point."""
        with self._lock:
            return self._holding_zero(time.monotonic())

    def read(self) -> WheelStates:
        with self._lock:
            return self.store.wheel_states(self.faults.fault)

    def timing(self) -> LoopTiming:
        with self._lock:
            return LoopTiming(self.period, TIMING_RESOLUTION, self._lateness.snapshot(),
                              self._latency.snapshot(), self._overruns, self._lateness.count)

    def motor_states(self) -> tuple:
        """Return a read-only ``MotorView`` of each motor (left, right)."""
        with self._lock:
            return tuple(motor.view() for motor in self._motors)

    def armed(self) -> bool:
        """Return True when both motors are ARMED; a fault may still hold them at zero."""
        with self._lock:
            return all(motor.arming is Arming.ARMED for motor in self._motors)

    def clear_fault(self) -> tuple:
        """
        Clear the latched faults, the controllers' errors, and re-arm (asynchronously).

        Returns ``(success, message)``: what was cleared and sent, and what is still there
        (a cause still present, a DBC controller that still reports its fault code).
        """
        now = time.monotonic()
        sent = []
        with self._send_lock:
            for side in (0, 1):
                for message in self.codec.clear_errors(side):
                    if self.transport.send(message):
                        sent.append(self.codec.describe(side))
        with self._lock:
            self._send_failures = 0
            for motor in self._motors:
                if motor.arming is not Arming.STOPPED:
                    self.arming.rearm(motor, now)
            cleared = self.faults.clear()
            still = [record.message for record in self.faults.active.values()]
            reporting = [f'{SIDES[side]} motor {", ".join(motor.errors)}'
                         for side, motor in enumerate(self._motors)
                         if motor.errors and not self.codec.needs_activation]
        what = f'cleared: {"; ".join(cleared)}' if cleared else 'no fault latched'
        if self.codec.clear_errors(0):
            what += f'; Clear_Errors sent to {" and ".join(sent) or "none (send failed)"}'
        else:
            what += ' (cleared locally: the protocol has no clear-errors frame)'
        if reporting:
            return False, f'{what}; the controller reports {"; ".join(reporting)}'
        if still:
            return False, f'{what}; still present: {"; ".join(still)}'
        return True, f'{what}; re-arming'

    def request_axis_state(self, side: int, state: str) -> tuple:
        """
        Put one controller in ``state``: 'idle', 'closed_loop', 'full_calibration' (ODrive).

        Refused while the robot drives (the last set-points sent nonzero, or a wheel turning
        faster than ``MOVING_SPEED``). ``idle`` and ``full_calibration`` leave the motor to
        the user (held at zero, WARN); ``closed_loop`` arms it again. Returns ``(success,
        message)``.
        """
        codec = self.codec
        name = f'{SIDES[side]} motor ({codec.describe(side)})'
        states = getattr(codec, 'AXIS_REQUESTS', {})
        if state not in states:
            return False, (f'{name}: the {codec.name} protocol has no axis states' if not
                           states else f'{name}: unknown state {state!r}: expected '
                           f'{", ".join(states)}')
        now = time.monotonic()
        with self._lock:
            moving = [SIDES[i] for i, motor in enumerate(self._motors)
                      if abs(TWO_PI * motor.velocity / self.gear_ratio) > MOVING_SPEED]
            driving = not self._holding and any(v != 0.0 for v in self._ramp)
            if self._running and (driving or moving):
                what = ', '.join(moving) or 'set-points'
                return False, (f'refused: the robot is driving ({what} nonzero); stop it '
                               'first (zero cmd_vel, or ~/estop)')
            motor = self._motors[side]
            if state == 'closed_loop':
                if motor.arming is Arming.STOPPED:
                    return False, 'refused: the node is not active'
                self.arming.rearm(motor, now)
                return True, f'{name}: arming (closed loop requested)'
            motor.arming = Arming.MANUAL
            motor.arming_since = now
        with self._send_lock:
            ok = all(self.transport.send(m) for m in codec.axis_state(side, states[state]))
        if not ok:
            return False, f'{name}: sending failed: {self.transport.last_send_error}'
        return True, (f'{name}: {state} requested; the node holds it at zero until '
                      'closed_loop is requested')

    def estop(self) -> tuple:
        """
        Emergency stop: the controllers' Estop frame to both axes, and a latched fault.

        Returns ``(success, message)``; the motors stay at zero until :meth:`clear_fault`.
        """
        now = time.monotonic()
        sent = []
        frames = [(side, self.codec.estop(side)) for side in (0, 1)]
        with self._lock:
            self.faults.latch(FaultRecord(None, 'estop', 'emergency stop (~/estop): both '
                                          'motors held at zero', now), now)
        with self._send_lock:
            for side, messages in frames:
                for message in messages:
                    if self.transport.send(message):
                        sent.append(self.codec.describe(side))
            for side in (0, 1):         # zero at once, not at the next control tick
                self.transport.send(self.codec.velocity_command(side, 0.0, enable=False))
        if not frames[0][1]:
            return True, ('latched: zero set-points (with Enable 0); the protocol has no '
                          'emergency-stop frame; ~/clear_faults to resume')
        if len(sent) < 2:
            return False, (f'latched, but the Estop frame went to {" and ".join(sent) or "none"}'
                           f': {self.transport.last_send_error}')
        return True, f'Estop sent to {" and ".join(sent)}; latched until ~/clear_faults'

    def add_frame_tap(self, tap) -> None:
        """``tap(direction, message)`` for every frame ('rx'/'tx'), called from bus threads."""
        self.transport.add_tap(tap)

    def take_notices(self) -> list:
        """Return ``(level, text)`` for the log ('info', 'warn') since the last call (once)."""
        with self._lock:
            notices, self._notices = self._notices, []
        return notices

    def _notify(self, level: str, text: str) -> None:
        """Queue a line for the node's log (under the lock)."""
        self._notices.append((level, text))

    # the reader's handler ----------------------------------------------------------------
    def _on_frame(self, message) -> None:
        try:
            feedback = self.codec.decode(message)
        except UnexpectedFrame:
            self.counters['unexpected'] += 1
            return
        except MalformedFrame as err:
            self.counters['malformed'] += 1
            self.last_malformed = str(err)
            return
        if feedback is None:
            self.counters['ignored'] += 1
            return
        now = time.monotonic()
        stamp = message.timestamp or time.time()
        apply = self.store.apply
        with self._lock:
            if isinstance(feedback, tuple):
                for item in feedback:
                    apply(item, stamp, now)
            else:
                apply(feedback, stamp, now)

    # set-points ------------------------------------------------------------------------
    def _holding_zero(self, now: float) -> bool:
        """Return True while the motors are held at zero whatever the set-point (safe state)."""
        faults = self.faults
        if faults.active or faults.latched:
            return True
        timeout = self.settings.feedback_timeout
        status_ok = self.store.status_ok
        for motor in self._motors:
            if motor.arming is not Arming.ARMED or not status_ok(motor, now):
                return True
            seen = motor.received.get(ENCODER)
            if seen is None or now - seen > timeout:
                return True
        return False

    def _send_setpoints(self) -> bool:
        with self._send_lock:
            now = time.monotonic()
            with self._lock:
                holding = self._holding_zero(now)
                if holding:
                    targets = (0.0, 0.0)
                else:
                    targets = self._release_ramp(now)
                self._holding = holding
                # the latency of applied commands: none while held at zero
                stamp = 0 if holding else self._setpoint_stamp
            ok = True
            for side in (0, 1):
                revolutions = motor_revolutions(targets[side], self.gear_ratio,
                                                self.directions[side])
                ok = self.transport.send(self.codec.velocity_command(
                    side, revolutions, enable=not holding)) and ok
            with self._lock:
                if ok:
                    self._send_failures = 0
                else:
                    self._send_failures += 1
                if ok and stamp > 0 and stamp != self._sent_stamp:
                    self._sent_stamp = stamp
                    self._latency.add((time.time_ns() - stamp) * 1e-9)
            return ok

    def _release_ramp(self, now: float) -> tuple:
        """
        Return the set-points to send while driving (under the lock).

        A set-point's speed grows by at most ``wheel_acceleration`` times one control period
        per frame, from the last one sent, or after a hold from the measured wheel speed.
        Slowing down passes unchanged (the node's limiter shapes it); so do the node's
        speed-ups, on time (its on-arrival frame, one period ahead of its last output,
        included). A frame, not a time, is the unit: the node's limiter, reset to the
        measured speed while the drive holds, keeps the ramp's rate whatever the frame rate.
        """
        target = self._setpoint
        if self._holding:           # released: start from the measured wheel speeds
            self._ramp = tuple(self.directions[side] * TWO_PI * motor.velocity / self.gear_ratio
                               for side, motor in enumerate(self._motors))
        step = self.wheel_acceleration * self.period
        ramp = tuple(speed_up(self._ramp[side], target[side], step) for side in (0, 1))
        self._ramp = ramp
        return ramp

    # the service loop ------------------------------------------------------------------
    def _on_lateness(self, late: float) -> None:
        with self._lock:
            self._lateness.add(late)
            if late > self.lateness_limit:
                self._overruns += 1

    def _on_service_tick(self) -> None:
        now = time.monotonic()
        try:
            self._service(now)
        except Exception as err:  # noqa: B902 - the safe-state loop must survive
            self.counters['service_errors'] += 1
            with self._lock:    # a fault (motors held at zero) until a tick passes again
                self.faults.raise_active(FaultRecord(
                    None, 'service', f'CAN drive service error: {type(err).__name__}: {err}',
                    now), now)

    def _service(self, now: float) -> None:
        """One service tick at ``now``: feedback faults, polls, arming, the fault policy."""
        out = []
        conditions = []
        health = self.transport.health()
        if health:
            conditions.append(FaultRecord(None, 'bus', health, now))
        store = self.store
        with self._lock:
            for side, motor in enumerate(self._motors):
                if motor.arming is not Arming.STOPPED:
                    conditions.extend(store.conditions(side, now))
                    self.polls.due(side, motor, now, motor.silent, out)
                conditions.extend(self.arming.transition(side, motor, now, out))
            if self._send_failures >= SEND_FAILURE_LIMIT:
                conditions.append(FaultRecord(
                    None, 'send', f'CAN send failing for {self._send_failures} set-point '
                    f'frames: {self.transport.last_send_error}', now))
            self.faults.apply(conditions, now)
        if out:
            with self._send_lock:
                for message in out:
                    self.transport.send(message)

    # diagnostics -------------------------------------------------------------------------
    def motor_status(self) -> list:
        """
        Return what each controller reports, one StatusReport per motor (``~/motor_status``).

        Values (key: unit): ``axis_state``, ``arming``, ``iq_setpoint`` and ``iq_measured``
        [A] (the controller's sense), ``torque_estimate`` [N m] (the wheel torque from Iq in
        the wheel's forward sense, Sec. 4.3.1.1), ``bus_voltage`` [V], ``bus_current`` [A],
        ``fet_temperature`` and ``motor_temperature`` [deg C] (NaN: not reported),
        ``errors`` (of the status frame), ``active_errors`` and ``disarm_reason`` (ODrive 0.6
        Get_Error, read when the axis leaves closed loop), ``encoder_age`` [s].
        """
        return self.diagnostics.motor_status(time.monotonic())

    def diagnostic_reports(self) -> list:
        """Report the bus and each motor as StatusReport objects (the node appends them)."""
        return self.diagnostics.reports(time.monotonic())
