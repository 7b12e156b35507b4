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

Threads: the transport's reader decodes every frame as it arrives (codec of ``can.protocol``)
and keeps the latest encoder, current, status and bus values per motor; a service thread at
the control rate watches the feedback ages, polls (RTR) what does not arrive by itself and
arms the controllers. Set-points have one writer: :meth:`CanDrive.set_wheel_velocities`
sends them at once (the node calls it once per control period, and on the arrival of a
``cmd_vel`` with ``apply_cmd_vel_on_arrival``); the service thread sends none, so without
a caller the set-point stream stops and the controllers' watchdog acts.

Wheel states (index 0 left W1, 1 right W2):

* ``position`` theta_3,4 [rad] = direction 2 pi (p - p0) / G from the controllers' motor
  positions p [rev], relative to the origin p0: the first reading after :meth:`open`
  (hardware encoders do not start at zero), moved by every step of the position that the
  encoder velocity does not explain (a rebooted controller starts again from 0), so the
  angle continues across a reboot; across a mere feedback gap it is absolute.
* ``velocity`` [rad/s] = direction 2 pi v / G.
* ``current`` [A] = direction Iq (the measured q-axis current in the wheel's forward sense).
* ``effort`` [N m] = the motor law ``G k_t (I - I0 sgn(omega)) eta^s`` of
  :mod:`ddmr_twin.model.motor` (Sec. 4.3.1.1) with the robot file's motor section.
* ``current_impulse``, ``effort_impulse``: the running integrals of the current and of
  that torque over the current frames' bus timestamps, each frame's value held over the
  interval since the previous one (a controller's Iq is a filtered current: the mean over
  the interval it reports). The node logs their means over its publish interval.
* ``stamp_ns``: the bus timestamp of the newest encoder frame.

Arming (:class:`Arming`, one transition function :meth:`CanDrive._transition` per motor):
``WAITING`` until the controller is first heard (not a fault: controllers may come up after
the node), ``ACTIVATING`` (velocity control and CLOSED_LOOP_CONTROL requested, resent every
``ACTIVATION_RETRY``) until a heartbeat received after the request says closed loop,
``ARMED``, ``FAULTED``. Set-points are nonzero only while both motors are armed, no fault is
active or latched, each motor's encoder feedback is younger than ``can.feedback_timeout``
and its status (heartbeat) younger than ``can.heartbeat_timeout``, closed loop, without
errors, and received after the last feedback gap. Every release from held-at-zero ramps:
the first set-points start from the measured wheel speeds; and no frame's speed is more than
``wheel_acceleration`` times one control period above the last frame's (the node's
acceleration limits of ``linear.x`` and ``angular.z`` together, so only a late control tick
or the release meets this cap; slowing down is the node's limiter's alone).

Faults are records (:class:`FaultRecord`: side, kind, text, since): ``feedback`` (no encoder
frames, no heartbeat), ``controller`` (errors, left closed loop, a DBC fault code),
``reboot`` (a heartbeat without errors outside closed loop after a feedback gap, or a
position step the velocity does not explain: the origin is re-based), ``arming`` (not in
closed loop after ``ACTIVATION_TIMEOUT``), ``bus`` (reader dead or stalled, sends failing,
a service error). ``can.fault_recovery``: ``latch`` (default) holds every fault, motors at
zero, until :meth:`clear_fault` (the node's ``~/clear_faults``); ``auto`` ends a feedback or
bus fault when its cause ends and re-arms a controller after ``REARM_DELAY``, at most
``can.auto_recovery_limit`` times in ``can.auto_recovery_window``, then latches.
:meth:`stop` sends zero velocity and then (ODrive) IDLE before :meth:`close` closes the bus.
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass
import enum
import math
import sys
import threading
import time

from ddmr_twin.config import RobotParameters
from ddmr_twin.control.diagnostics import DiagnosticLevel, StatusReport
from ddmr_twin.control.filters import Histogram
from ddmr_twin.control.periodic import PeriodicThread
from ddmr_twin.drive.base import DriveInterface, LoopTiming, WheelStates
from ddmr_twin.drive.can.codec import BUS, CURRENT, ENCODER, ENDPOINT, ERROR as ERRORS, \
    MalformedFrame, STATUS, TEMPERATURE, UnexpectedFrame
from ddmr_twin.drive.can.settings import CanSettings, create_codec
from ddmr_twin.drive.can.units import current_from_wheel_torque, motor_revolutions, TWO_PI, \
    wheel_torque_from_current
from ddmr_twin.errors import ConfigError, HardwareError

TIMING_RESOLUTION = 1e-5        # [s] histogram bins
TIMING_LIMIT = 0.05             # [s]
SEND_FAILURE_LIMIT = 5          # consecutive failed set-point sends: ERROR
ACTIVATION_RETRY = 0.5          # [s] resend the arming frames after this
ACTIVATION_TIMEOUT = 3.0        # [s] not armed after this: fault
REARM_DELAY = 1.0               # [s] can.fault_recovery auto waits this after a controller fault
RECOVERY_WARN = 1.0             # [s] WARN after a fault ended
POLL_AFTER = 2.5                # control periods without a needed feedback: poll it (RTR)
BUS_POLL_PERIOD = 1.0           # [s] bus voltage (diagnostics only) is polled at most this often
# [rev] a position step beyond what the velocity explains, plus the distance at that speed
# (see CanDrive._check_step), is taken for a reboot
REBASE_TOLERANCE = 0.5
DEFAULT_LINEAR_ACCELERATION = 0.5   # [m/s^2] the node's linear.x.max_acceleration default
VELOCITY_LIMIT_MARGIN = 1.25    # Set_Limits: the node's top wheel speed times this
MOVING_SPEED = 0.05             # [rad/s] a wheel faster than this: ~/axis_state refuses
WATCHDOG_ANSWER_TIMEOUT = 1.0   # [s] Read_Endpoint of enable_watchdog unanswered: cannot check
SIDES = ('left', 'right')
CURRENT_HOLD_LIMIT = 0.1        # [s] longest interval one current frame stands for
LATCHED = ' (latched until ~/clear_faults)'
GIL_SWITCH_INTERVAL = 5e-4      # [s] as the sim drive: bus frames wait at most this for the GIL


class Arming(str, enum.Enum):
    """A motor's arming state (see the module)."""

    STOPPED = 'stopped'         # the drive is not started
    WAITING = 'waiting'         # started, nothing heard from the controller yet
    ACTIVATING = 'activating'   # closed loop requested, not confirmed yet
    ARMED = 'armed'
    FAULTED = 'faulted'
    MANUAL = 'manual'           # a state requested by ~/axis_state: not armed by the drive


@dataclass
class FaultRecord:
    """One fault: ``side`` 0/1 (None: the bus or the drive), ``kind``, text, start time."""

    side: int | None
    kind: str                   # feedback, controller, reboot, arming, bus, policy
    text: str
    since: float                # monotonic [s]

    @property
    def key(self) -> tuple:
        return (self.side, self.kind)


class _Motor:
    """What the bus last said about one motor (written by the reader, under the lock)."""

    def __init__(self) -> None:
        self.position = 0.0         # [rev]
        self.velocity = 0.0         # [rev/s]
        self.origin = None          # position at wheel angle 0 [rev] (see the module)
        self.last_encoder = None    # (position, velocity, stamp) of the previous frame
        self.current = 0.0          # Iq measured [A]
        self.current_stamp = None   # bus timestamp of the last current frame [s]
        self.charge = 0.0           # integral of direction Iq [A s] (wheel's forward sense)
        self.impulse = 0.0          # integral of the motor law's wheel torque [N m s]
        self.current_setpoint = math.nan    # Iq set-point [A]
        self.stamp = 0.0            # bus timestamp of the last encoder frame [s]
        self.received = {}          # kind -> monotonic time of the last frame
        self.polled = {}            # kind -> monotonic time of the last poll
        self.polls = Counter()      # kind -> RTR requests sent
        self.counts = Counter()     # kind -> frames received
        self.poll_base = {}         # kind -> (polls, frames) when its polling began
        self.state = 'UNKNOWN'
        self.running = False
        self.errors = ()
        self.error_code = 0
        self.status_trusted = False     # a status frame came after the last feedback gap
        self.gap_since = None       # monotonic time a feedback gap was detected (None: none)
        self.silent = False         # no encoder feedback for can.feedback_timeout
        self.gap_end = -math.inf    # monotonic time the last encoder silence ended
        self.voltage = math.nan
        self.bus_current = math.nan
        self.fet_temperature = math.nan     # [deg C]
        self.motor_temperature = math.nan
        self.active_errors = ()     # Get_Error (0.6): active errors
        self.disarm_reason = ()     # ... and why the axis last disarmed
        self.arming = Arming.STOPPED
        self.arming_since = 0.0
        self.activation_first = 0.0     # the first request of this arming
        self.activation_sent = -math.inf
        self.reboots = []           # FaultRecords queued by the reader (position steps)
        self.fault_record = None    # why the motor is FAULTED
        self.ask_errors = False     # poll Get_Error once
        self.watchdog_asked = None  # monotonic time of the Read_Endpoint of enable_watchdog
        self.watchdog_on = None     # its answer (None: none yet)
        self.rebases = 0
        self.faults = 0             # faults of (or holding) this motor since start
        self.last_fault = ''
        self.last_fault_time = None
        self.window_level = DiagnosticLevel.OK      # the worst since the last report
        self.window_text = ''


def _speed_up(previous: float, target: float, step: float) -> float:
    """Return ``target`` with its speed at most ``step`` above ``previous``'s (same sense)."""
    if target * previous < 0.0:     # reversing: from standstill
        previous = 0.0
    if abs(target) <= abs(previous):
        return target
    return math.copysign(min(abs(target), abs(previous) + step), target)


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
        # [rad/s^2] the release ramp's wheel acceleration (see the module): the node's
        # linear and angular acceleration limits together, (a + b/2 alpha) / r
        linear, angular = acceleration_limits or (math.nan, math.nan)
        if not (math.isfinite(linear) and linear > 0.0):
            linear = DEFAULT_LINEAR_ACCELERATION
        if not (math.isfinite(angular) and angular >= 0.0):
            angular = 0.0
        wheels = robot.drive_wheels
        self.wheel_acceleration = (linear + wheels.half_track * angular) / wheels.radius
        # Set_Limits at arming (ODrive): the node's velocity limits with a margin, at the
        # motor [rev/s], and the current of the robot file's peak torque [A]; none without
        # a velocity limit
        linear, angular = velocity_limits or (math.nan, math.nan)
        angular = angular if math.isfinite(angular) else 0.0
        self.limits = None
        if math.isfinite(linear) and linear > 0.0:
            wheel_speed = (linear + wheels.half_track * abs(angular)) / wheels.radius
            motor = robot.motor
            self.limits = tuple(
                (VELOCITY_LIMIT_MARGIN * motor_revolutions(wheel_speed, self.gear_ratio, 1),
                 current_from_wheel_torque(motor, side, motor.wheel_peak_torque, 1.0))
                for side in (0, 1))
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
        self._motors = (_Motor(), _Motor())
        self._setpoint = (0.0, 0.0)
        self._setpoint_stamp = 0
        self._sent_stamp = 0
        self._ramp = (0.0, 0.0)     # the last set-points sent while driving [rad/s]
        self._holding = True        # the last set-points sent were the hold's zero
        self._send_failures = 0     # consecutive failed set-point sends
        self._running = False
        self._thread = None
        self._started = 0.0
        self._active = {}           # key -> FaultRecord: the causes present now
        self._latched = {}          # key -> FaultRecord: held until clear_fault
        self._recoveries = deque()  # monotonic times of automatic recoveries
        self._fault = None          # the text of every active and latched fault
        self._recovered_at = -math.inf
        self._last_fault = ''
        self._notices = []          # messages for the node's log (each once)
        self._watchdog_noted = False
        self.counters = Counter()   # malformed, unexpected, ignored, faults, rearms, ...
        self.last_malformed = ''
        self._lateness = Histogram(TIMING_RESOLUTION, TIMING_LIMIT)
        self._latency = Histogram(TIMING_RESOLUTION, TIMING_LIMIT)
        self._overruns = 0
        self._report_time = None
        self._report_counts = Counter()
        self._report_counters = Counter()
        self._bus_window = DiagnosticLevel.OK
        self._bus_window_text = ''

    # DriveInterface ----------------------------------------------------------------------
    def open(self) -> None:  # noqa: A003 - DriveInterface life cycle
        """Start the emulator (``can.emulator``), open the bus, start reading."""
        if self.settings.emulator and self.emulator is None:
            from ddmr_twin.config import load_robot
            from ddmr_twin.drive.can.emulator import CanEmulator
            name = self.settings.emulator_robot
            truth = load_robot(name) if name else self.robot
            self.emulator = CanEmulator(truth, interface='virtual', channel=self.channel,
                                        settings=self.settings)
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
        motor_parameters = self.robot.motor
        with self._lock:
            positions, velocities, currents, efforts = [], [], [], []
            stamp = 0.0
            for side, motor in enumerate(self._motors):
                scale = self.directions[side] * TWO_PI / self.gear_ratio
                origin = motor.position if motor.origin is None else motor.origin
                positions.append(scale * (motor.position - origin))
                velocity = scale * motor.velocity
                velocities.append(velocity)
                current = self.directions[side] * motor.current
                currents.append(current)
                efforts.append(wheel_torque_from_current(motor_parameters, side, current,
                                                         velocity))
                stamp = max(stamp, motor.stamp)
            fault = self._fault
            # the integrals at the encoder stamp (the reading's time), not at the last current
            # frame's: the latest current held over the difference, either way
            impulse, charge = [], []
            for side, motor in enumerate(self._motors):
                lead = motor.stamp - motor.current_stamp \
                    if motor.current_stamp is not None and motor.stamp > 0.0 else 0.0
                lead = max(-CURRENT_HOLD_LIMIT, min(CURRENT_HOLD_LIMIT, lead))
                impulse.append(motor.impulse + efforts[side] * lead)
                charge.append(motor.charge + currents[side] * lead)
        stamp_ns = int(round(stamp * 1e9)) if stamp > 0.0 else time.time_ns()
        return WheelStates(stamp_ns, tuple(positions), tuple(velocities), tuple(efforts),
                           tuple(currents), 0, fault, effort_impulse=tuple(impulse),
                           current_impulse=tuple(charge))

    def timing(self) -> LoopTiming:
        with self._lock:
            return LoopTiming(self.period, TIMING_RESOLUTION, self._lateness.snapshot(),
                              self._latency.snapshot(), self._overruns, self._lateness.count)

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
            cleared = [record.text for record in self._latched.values()]
            self._latched.clear()
            self._recoveries.clear()
            self._send_failures = 0
            for motor in self._motors:
                if motor.arming is not Arming.STOPPED:
                    self._rearm(motor, now)
            # re-armed: the arming's records end; causes still present stay
            self._active = {key: record for key, record in self._active.items()
                            if record.kind not in ('controller', 'reboot', 'arming')}
            still = [record.text for record in self._active.values()]
            self._fault = '; '.join(still) or None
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
                self._rearm(motor, now)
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
            record = FaultRecord(None, 'estop', 'emergency stop (~/estop): both motors held at '
                                 'zero', now)
            if record.key not in self._latched:
                self.counters['faults'] += 1
                self._note_window(record)
            self._latched[record.key] = record
            self._update_fault(now)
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
        with self._lock:
            if isinstance(feedback, tuple):
                for item in feedback:
                    self._apply(item, stamp, now)
            else:
                self._apply(feedback, stamp, now)

    def _apply(self, feedback, stamp: float, now: float) -> None:
        motor = self._motors[feedback.side]
        kind = feedback.kind
        motor.counts[kind] += 1
        motor.received[kind] = now
        if kind is ENCODER:
            position, velocity = feedback.position, feedback.velocity
            if motor.origin is None:
                motor.origin = position
            elif motor.last_encoder is not None:
                self._check_step(feedback.side, motor, position, velocity, stamp, now)
            motor.position = position
            motor.velocity = velocity
            motor.last_encoder = (position, velocity, stamp)
            motor.stamp = stamp
        elif kind is CURRENT:
            motor.current = feedback.current
            if motor.current_stamp is not None and stamp > motor.current_stamp:
                # the frame's current over the interval since the previous one (capped: a
                # gap in the feedback is a fault, not a torque)
                held = min(stamp - motor.current_stamp, CURRENT_HOLD_LIMIT)
                side = feedback.side
                current = self.directions[side] * feedback.current
                speed = self.directions[side] * TWO_PI * motor.velocity / self.gear_ratio
                motor.charge += current * held
                motor.impulse += held * wheel_torque_from_current(self.robot.motor, side,
                                                                  current, speed)
            motor.current_stamp = stamp
            motor.current_setpoint = feedback.setpoint
        elif kind is STATUS:
            motor.state = feedback.state
            motor.running = feedback.running
            motor.errors = feedback.errors
            motor.error_code = feedback.error_code
            motor.status_trusted = True
        elif kind is BUS:
            motor.voltage = feedback.voltage
            motor.bus_current = feedback.current
        elif kind is TEMPERATURE:
            motor.fet_temperature = feedback.fet
            motor.motor_temperature = feedback.motor
        elif kind is ERRORS:
            motor.active_errors = feedback.active
            motor.disarm_reason = feedback.disarm_reason
        elif kind is ENDPOINT:
            if feedback.endpoint == getattr(self.codec, 'watchdog_endpoint', None):
                motor.watchdog_on = feedback.value[0] != 0

    def _check_step(self, side: int, motor: _Motor, position: float, velocity: float,
                    stamp: float, now: float) -> None:
        """Re-base the origin on a position step the encoder velocity does not explain."""
        before, speed, then = motor.last_encoder
        dt = max(stamp - then, 0.0)
        expected = before + 0.5 * (speed + velocity) * dt
        step = position - expected
        # across a feedback gap any speed between the two readings explains a distance
        # within half their difference of the trapezoid; between regular frames, anything
        # from "did not move" to "moved twice as far" (the emulator's physics lags the wall
        # clock on a loaded machine); a reboot to 0 after some travel is neither
        if dt > self.settings.feedback_timeout:
            spread = 0.5 * abs(velocity - speed)
        else:
            spread = max(abs(speed), abs(velocity))
        if abs(step) <= REBASE_TOLERANCE + spread * dt:
            return
        motor.origin += step            # the wheel angle continues from the expected one
        motor.rebases += 1
        name = f'{SIDES[side]} motor ({self.codec.describe(side)})'
        motor.reboots.append(FaultRecord(
            side, 'reboot', f'{name} rebooted: its encoder position jumped {step:+.3f} rev '
            f'in {dt:.3f} s, more than its velocity explains (odometry re-based)', now))

    # set-points ------------------------------------------------------------------------
    def _status_ok(self, motor: _Motor, now: float) -> bool:
        """Return True when the motor's status is fresh, closed loop and without errors."""
        if STATUS not in self.codec.kinds:
            return True
        seen = motor.received.get(STATUS)
        return seen is not None and motor.status_trusted and motor.running and \
            not motor.errors and now - seen <= self.settings.heartbeat_timeout

    def _holding_zero(self, now: float) -> bool:
        """Return True while the motors are held at zero whatever the set-point (safe state)."""
        if self._active or self._latched:
            return True
        timeout = self.settings.feedback_timeout
        for motor in self._motors:
            if motor.arming is not Arming.ARMED or not self._status_ok(motor, now):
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
        ramp = tuple(_speed_up(self._ramp[side], target[side], step) for side in (0, 1))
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
                record = FaultRecord(None, 'service', f'CAN drive service error: '
                                     f'{type(err).__name__}: {err}', now)
                if record.key not in self._active:
                    self._new_fault(record, now)
                self._active[record.key] = record
                self._update_fault(now)

    def _service(self, now: float) -> None:
        out = []
        conditions = []
        health = self.transport.health()
        if health:
            conditions.append(FaultRecord(None, 'bus', health, now))
        with self._lock:
            for side, motor in enumerate(self._motors):
                conditions.extend(self._feedback_conditions(side, motor, now, out))
                conditions.extend(self._transition(side, motor, now, out))
            if self._send_failures >= SEND_FAILURE_LIMIT:
                conditions.append(FaultRecord(
                    None, 'send', f'CAN send failing for {self._send_failures} set-point '
                    f'frames: {self.transport.last_send_error}', now))
            self._apply_policy(conditions, now)
        if out:
            with self._send_lock:
                for message in out:
                    self.transport.send(message)

    def _feedback_conditions(self, side: int, motor: _Motor, now: float, out: list) -> list:
        """Return the motor's feedback faults; add the polls due to ``out`` (under the lock)."""
        if motor.arming is Arming.STOPPED:
            return []
        codec = self.codec
        name = f'{SIDES[side]} motor ({codec.describe(side)})'
        faults = []
        timeout = self.settings.feedback_timeout
        last = motor.received.get(ENCODER)
        silent = last is not None and now - last > timeout
        if silent:
            faults.append(FaultRecord(side, 'feedback', f'{name}: no encoder feedback for '
                                      f'{now - last:.2f} s (can.feedback_timeout {timeout:g} s)',
                                      now))
        seen = motor.received.get(STATUS)
        beat = self.settings.heartbeat_timeout
        if motor.silent and not silent:
            motor.gap_end = now
        motor.silent = silent
        if STATUS in codec.kinds and seen is not None and now - seen > beat:
            if silent or now - motor.gap_end <= beat:
                motor.status_trusted = False    # the same silence (or its end): one fault
            else:
                faults.append(FaultRecord(
                    side, 'status', f'{name}: no heartbeat for {now - seen:.2f} s '
                    f'(can.heartbeat_timeout {beat:g} s)', now))
        if faults:
            if motor.gap_since is None:     # the status must be confirmed after the gap
                motor.gap_since = now
                motor.status_trusted = False
        if motor.ask_errors and not silent:
            motor.ask_errors = False
            out.append(codec.poll(side, ERRORS))
        for kind in (ENCODER, CURRENT, BUS, TEMPERATURE):
            if kind not in codec.kinds:
                continue
            if silent and kind is not ENCODER:
                # a silent controller answers no request either; polling again afterwards
                # starts afresh (else the requests of the gap hid a cyclic frame for seconds)
                motor.polled.pop(kind, None)
                continue
            slow = kind in (BUS, TEMPERATURE)
            period = BUS_POLL_PERIOD if slow else self.period
            seen_kind = motor.received.get(kind, -math.inf)
            asked = motor.polled.get(kind, -math.inf)
            # polling (asked within the last second): ask every period unless the kind
            # turned out to be cyclic; else start when it has not arrived for POLL_AFTER
            # periods. Cyclic means more frames than requests since the polling began
            # (answers that come late, several at once on a loaded machine, are not).
            # Half a period since the last request, not a whole one: after a late tick the
            # next comes less than a period later.
            polling = now - asked < 1.0 + period
            if polling:
                base_polls, base_counts = motor.poll_base.get(kind, (0, 0))
                cyclic = motor.counts[kind] - base_counts > motor.polls[kind] - base_polls + 1
                gap = period if slow else 0.5 * period
                due = now - asked >= gap and not cyclic
            else:
                due = now - seen_kind > POLL_AFTER * period
            if due:
                message = codec.poll(side, kind)
                if message is not None:
                    if not polling:
                        motor.poll_base[kind] = (motor.polls[kind], motor.counts[kind])
                    motor.polled[kind] = now
                    motor.polls[kind] += 1
                    out.append(message)
        return faults

    def _rearm(self, motor: _Motor, now: float) -> None:
        """Start arming again (under the lock)."""
        heard = bool(motor.received)
        motor.arming = Arming.ACTIVATING if heard else Arming.WAITING
        motor.arming_since = now
        motor.activation_sent = -math.inf

    def _fault_motor(self, side: int, motor: _Motor, kind: str, text: str, now: float) -> list:
        """Move the motor to FAULTED with its fault record (under the lock)."""
        motor.arming = Arming.FAULTED
        motor.arming_since = now
        motor.fault_record = FaultRecord(side, kind, text, now)
        if kind == 'controller':
            self.counters['controller_faults'] += 1
        if ERRORS in self.codec.kinds and kind in ('controller', 'reboot', 'arming'):
            motor.ask_errors = True     # why it disarmed: Get_Error (0.6), next tick
        return [motor.fault_record]

    def _transition(self, side: int, motor: _Motor, now: float, out: list) -> list:
        """
        Advance one motor's arming state; return its fault records (under the lock).

        The one place where :class:`Arming` changes, besides start, stop and clear_fault.
        A FAULTED motor returns its record every tick until it is re-armed.
        """
        codec = self.codec
        name = f'{SIDES[side]} motor ({codec.describe(side)})'
        state = motor.arming
        if state in (Arming.STOPPED, Arming.MANUAL):
            motor.reboots.clear()
            return []
        if motor.reboots:
            record = motor.reboots[-1]
            motor.reboots.clear()
            if state is not Arming.FAULTED or motor.fault_record.kind != 'reboot':
                return self._fault_motor(side, motor, 'reboot', record.text, now)
        seen = motor.received.get(STATUS)
        fresh = seen is not None and motor.status_trusted and \
            now - seen <= self.settings.heartbeat_timeout
        errors = f', errors {", ".join(motor.errors)}' if motor.errors else ''
        if state is Arming.WAITING:
            if not motor.received:
                return []
            self._notices.append(('info', f'{name}: controller heard ({motor.state}): arming it'))
            self.counters['appeared'] += 1
            motor.arming = state = Arming.ACTIVATING
            motor.arming_since = now
            motor.activation_sent = -math.inf
        if state is Arming.ACTIVATING:
            if not codec.needs_activation:
                if STATUS not in codec.kinds or (fresh and motor.running and not motor.errors):
                    motor.arming = Arming.ARMED
                    motor.gap_since = None
                    return []
                if fresh and motor.errors:
                    return self._fault_motor(side, motor, 'controller',
                                             f'{name}: {motor.state}{errors}', now)
            elif fresh and motor.activation_sent > -math.inf and \
                    seen > motor.activation_first and motor.running and not motor.errors:
                motor.arming = Arming.ARMED
                motor.gap_since = None
                query = codec.watchdog_query(side)
                if query and motor.watchdog_asked is None:
                    motor.watchdog_asked = now
                    out.extend(query)
                elif not query and not self._watchdog_noted:
                    self._watchdog_noted = True
                    self._notices.append((
                        'warn', 'cannot check the ODrive watchdog over CAN Simple (set '
                        'can.odrive.watchdog_endpoint on 0.6): make sure <axis>.config.'
                        'enable_watchdog = True and <axis>.config.watchdog_timeout is about '
                        '0.2 s on both axes, or the controllers keep the last set-point if '
                        'this node dies'))
                return []
            if now - motor.arming_since > ACTIVATION_TIMEOUT:
                heard = (f'last heartbeat {motor.state}{errors}, {now - seen:.2f} s ago'
                         if seen is not None else 'no heartbeat since the request')
                return self._fault_motor(
                    side, motor, 'arming', f'{name} did not enter closed-loop velocity '
                    f'control within {ACTIVATION_TIMEOUT:g} s ({heard})', now)
            if codec.needs_activation and now - motor.activation_sent >= ACTIVATION_RETRY:
                if motor.activation_sent == -math.inf:
                    motor.activation_first = now
                motor.activation_sent = now
                if self.limits is not None:
                    out.extend(codec.limits(side, *self.limits[side]))
                out.extend(codec.activation(side))
            return []
        if state is Arming.ARMED:
            self._check_watchdog(name, motor, now)
            if fresh and (motor.errors or not motor.running):
                if motor.gap_since is not None and not motor.errors:
                    return self._fault_motor(side, motor, 'reboot', f'{name} rebooted (or '
                                             f'was disarmed): {motor.state} after a feedback '
                                             'gap', now)
                return self._fault_motor(side, motor, 'controller',
                                         f'{name}: {motor.state}{errors}', now)
            if fresh and motor.gap_since is not None and now - motor.received.get(
                    ENCODER, -math.inf) <= self.settings.feedback_timeout:
                motor.gap_since = None      # feedback and a closed-loop status are back
            return []
        # FAULTED: the record stays (with the errors the controller reports now) until a
        # re-arm: ~/clear_faults, or by itself with can.fault_recovery auto
        record = motor.fault_record
        if fresh and motor.errors and record.kind == 'controller':
            record.text = f'{name}: {motor.state}{errors}'
        answered = motor.received.get(ERRORS, -math.inf) >= record.since
        if answered and 'disarm reason' not in record.text:     # Get_Error's answer
            record.text += f' (disarm reason: {", ".join(motor.disarm_reason) or "none"})'
        if self.settings.fault_recovery == 'auto' and now - motor.arming_since >= REARM_DELAY \
                and not self._latched and self._may_recover(now):
            out.extend(codec.clear_errors(side))
            self.counters['rearms'] += 1
            self._rearm(motor, now)
            return []
        return [record]

    def _check_watchdog(self, name: str, motor: _Motor, now: float) -> None:
        """Say once what the Read_Endpoint of ``enable_watchdog`` found (under the lock)."""
        if motor.watchdog_asked is None or motor.watchdog_asked is False:
            return
        if motor.watchdog_on is True:
            self._notices.append(('info', f'{name}: watchdog enabled'))
        elif motor.watchdog_on is False:
            self._notices.append(('warn', f'{name}: the watchdog is off (<axis>.config.'
                                  'enable_watchdog = False): the controller keeps the last '
                                  'set-point if this node dies; enable it (watchdog_timeout '
                                  'about 0.2 s)'))
        elif now - motor.watchdog_asked > WATCHDOG_ANSWER_TIMEOUT:
            self._notices.append(('warn', f'{name}: no answer to Read_Endpoint '
                                  f'{self.settings.odrive_watchdog_endpoint} (enable_watchdog)'
                                  ': cannot check the watchdog; is can.odrive.watchdog_endpoint '
                                  "the id of this firmware's flat_endpoints.json?"))
        else:
            return
        motor.watchdog_asked = False        # said once

    def _may_recover(self, now: float) -> bool:
        window = self.settings.auto_recovery_window
        while self._recoveries and now - self._recoveries[0] > window:
            self._recoveries.popleft()
        return len(self._recoveries) < self.settings.auto_recovery_limit

    def _apply_policy(self, conditions: list, now: float) -> None:
        """Turn this tick's fault conditions into active and latched faults (under the lock)."""
        active = {}
        for record in conditions:
            key = record.key
            if key in active:
                if record is not active[key]:
                    active[key].text += f'; {record.text}'
                continue
            before = self._active.get(key)
            if before is not None:
                record.since = before.since
            else:
                self._new_fault(record, now)
            active[key] = record
        self._active = active
        self._update_fault(now)

    def _update_fault(self, now: float) -> None:
        """Set the fault text from the active and latched faults (under the lock)."""
        fault = '; '.join(self._fault_texts()) or None
        if fault is None and self._fault is not None:
            self._recovered_at = now
            self._last_fault = self._fault
            if self.settings.fault_recovery == 'auto':
                self._recoveries.append(now)        # an automatic recovery
                self.counters['recoveries'] += 1
        self._fault = fault

    def _fault_texts(self, side=all) -> list:
        """Return the texts of the active and latched faults (of ``side``; under the lock)."""
        texts = [r.text + (LATCHED if k in self._latched else '')
                 for k, r in self._active.items() if side is all or r.side == side]
        texts += [r.text + LATCHED for k, r in self._latched.items()
                  if k not in self._active and (side is all or r.side == side)]
        return texts

    def _new_fault(self, record: FaultRecord, now: float) -> None:
        """Count a fault that just appeared; latch it unless auto recovery may end it."""
        self.counters['faults'] += 1
        self._note_window(record)
        auto = self.settings.fault_recovery == 'auto'
        if not auto:
            self._latched[record.key] = record
        elif self._latched or not self._may_recover(now):
            self._latch_limit(record, now)

    def _latch_limit(self, record: FaultRecord, now: float) -> None:
        limit = self.settings.auto_recovery_limit
        window = self.settings.auto_recovery_window
        self._latched[record.key] = record
        key = (None, 'policy')
        if key not in self._latched:
            policy = FaultRecord(None, 'policy', f'can.fault_recovery auto: {limit} '
                                 f'recoveries in {window:g} s reached, latched until '
                                 '~/clear_faults', now)
            self._latched[key] = policy
            self._note_window(policy, count=False)
            self._notices.append(('warn', policy.text))

    def _note_window(self, record: FaultRecord, count: bool = True) -> None:
        """Count the fault for its motor (both, for a drive-wide fault) and its window."""
        sides = (0, 1) if record.side is None else (record.side,)
        for side in sides:
            motor = self._motors[side]
            motor.faults += count
            motor.last_fault = record.text
            motor.last_fault_time = record.since
            motor.window_level = DiagnosticLevel.ERROR
            motor.window_text = record.text
        if record.side is None:
            self._bus_window = DiagnosticLevel.ERROR
            self._bus_window_text = record.text

    # diagnostics -------------------------------------------------------------------------
    def _motor_level(self, side: int, motor: _Motor, now: float) -> tuple:
        """Return the motor's level and text now (under the lock)."""
        fault = self._fault
        own = self._fault_texts(side)
        if own:
            return DiagnosticLevel.ERROR, '; '.join(own)
        if fault:
            return DiagnosticLevel.ERROR, f'commanded to zero: {fault}'
        if motor.arming is Arming.WAITING:
            return DiagnosticLevel.WARN, (f'waiting for the controller '
                                          f'({self.codec.describe(side)}): nothing heard yet; '
                                          'it is armed when it appears')
        if motor.arming is Arming.MANUAL:
            return DiagnosticLevel.WARN, (f'{motor.state} by ~/axis_state (not armed by the '
                                          'node: request closed_loop to drive)')
        if motor.arming is Arming.ACTIVATING:
            return DiagnosticLevel.WARN, (f'arming (closed-loop velocity control requested); '
                                          f'heartbeat {motor.state}')
        if motor.arming is Arming.ARMED and not self._status_ok(motor, now):
            return DiagnosticLevel.WARN, f'held at zero: status {motor.state} not confirmed'
        if now - self._recovered_at < RECOVERY_WARN:
            return DiagnosticLevel.WARN, f'recovering after: {self._last_fault}'
        return DiagnosticLevel.OK, motor.state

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
        now = time.monotonic()
        motor_parameters = self.robot.motor
        reports = []
        with self._lock:
            for side, motor in enumerate(self._motors):
                direction = self.directions[side]
                speed = direction * TWO_PI * motor.velocity / self.gear_ratio
                torque = wheel_torque_from_current(motor_parameters, side,
                                                   direction * motor.current, speed)
                level, text = self._motor_level(side, motor, now)
                seen = motor.received.get(ENCODER)
                values = (
                    ('axis_state', motor.state), ('arming', motor.arming.value),
                    ('iq_setpoint', f'{motor.current_setpoint:.6g}'),
                    ('iq_measured', f'{motor.current:.6g}'),
                    ('torque_estimate', f'{torque:.6g}'),
                    ('bus_voltage', f'{motor.voltage:.6g}'),
                    ('bus_current', f'{motor.bus_current:.6g}'),
                    ('fet_temperature', f'{motor.fet_temperature:.6g}'),
                    ('motor_temperature', f'{motor.motor_temperature:.6g}'),
                    ('errors', ', '.join(motor.errors) or 'none'),
                    ('active_errors', ', '.join(motor.active_errors) or 'none'),
                    ('disarm_reason', ', '.join(motor.disarm_reason) or 'none'),
                    ('encoder_age', f'{now - seen:.3f}' if seen is not None else 'inf'),
                )
                reports.append(StatusReport(f'{SIDES[side]} motor', level, text, values))
        return reports

    def diagnostic_reports(self) -> list:
        """
        Report the bus and each motor as StatusReport objects (the node appends them).

        A status's level is the worst since the last report (a fault shorter than the
        report period still shows as ERROR, with its text); ``faults``, ``last_fault`` and
        ``last_fault_age`` count from start.
        """
        now = time.monotonic()
        transport = self.transport
        counts, counters = Counter(), Counter()
        for _ in range(5):          # the reader may add an id while this copies
            try:
                counts = Counter(transport.rx_counts)
                counters = Counter(self.counters) + Counter(transport.counters)
                break
            except RuntimeError:
                continue
        elapsed = None if self._report_time is None else now - self._report_time
        window_counts = counts - self._report_counts
        window = counters - self._report_counters
        self._report_time, self._report_counts, self._report_counters = now, counts, counters
        rates = ' '.join(f'0x{aid:x}:{n / elapsed:.0f}' for aid, n in sorted(
            window_counts.items())) if elapsed else ''
        health = transport.health()
        with self._lock:
            bus_faults = [r.text for r in list(self._active.values()) +
                          list(self._latched.values()) if r.side is None]
            bus_window, bus_window_text = self._bus_window, self._bus_window_text
            self._bus_window, self._bus_window_text = DiagnosticLevel.OK, ''
        values = (
            ('interface', self.interface), ('channel', str(self.channel)),
            ('protocol', self.codec.name), ('fault_recovery', self.settings.fault_recovery),
            ('frames_per_s_by_id', rates or '-'),
            ('rx_frames', str(sum(counts.values()))), ('tx_frames', str(counters['tx_frames'])),
            ('rx_by_id', ' '.join(f'0x{aid:x}:{n}' for aid, n in sorted(counts.items()))),
            ('rx_remote', str(counters['rx_remote'])), ('rx_echo', str(counters['rx_echo'])),
            ('malformed', str(counters['malformed'])), ('unexpected', str(counters['unexpected'])),
            ('dropped', str(counters['malformed'] + counters['unexpected']
                            + counters['handler_errors'])),
            ('ignored_commands', str(counters['ignored'])),
            ('send_errors', str(counters['send_errors'])),
            ('receive_errors', str(counters['receive_errors'])),
            ('error_frames', str(counters['error_frames'])),
            ('error_passive', str(counters['error_passive'])),
            ('bus_off', str(counters['bus_off'])), ('bus_state', transport.bus_state),
            ('reader', health or 'running'), ('last_malformed', self.last_malformed or '-'),
            ('last_send_error', transport.last_send_error or '-'),
            ('faults', str(counters['faults'])), ('recoveries', str(counters['recoveries'])),
            ('rearms', str(counters['rearms'])),
        )
        if bus_faults or transport.bus_state == 'bus-off':
            level = DiagnosticLevel.ERROR
            message = '; '.join(bus_faults) or 'bus-off'
        elif bus_window is DiagnosticLevel.ERROR:
            level, message = bus_window, f'since the last report: {bus_window_text}'
        elif window['malformed'] or window['unexpected'] or window['send_errors'] or \
                window['error_frames']:
            level = DiagnosticLevel.WARN
            message = (f"{window['malformed']} malformed, {window['unexpected']} unexpected "
                       f"frame(s), {window['send_errors']} send error(s), "
                       f"{window['error_frames']} error frame(s) since the last report")
        else:
            level, message = DiagnosticLevel.OK, f'{self.interface} {self.channel}: running'
        reports = [StatusReport('CAN bus', level, message, values)]
        with self._lock:
            for side, motor in enumerate(self._motors):
                name = f'{SIDES[side]} motor'
                polling = [kind for kind in (ENCODER, CURRENT, BUS)
                           if now - motor.polled.get(kind, -math.inf) < 2.0]
                ages = {kind: now - t for kind, t in motor.received.items()}
                age = '-' if motor.last_fault_time is None else \
                    f'{now - motor.last_fault_time:.3f}'
                motor_values = (
                    ('address', self.codec.describe(side)), ('axis_state', motor.state),
                    ('arming', motor.arming.value),
                    ('errors', ', '.join(motor.errors) or 'none'),
                    ('error_code', f'0x{motor.error_code:x}'),
                    ('bus_voltage', f'{motor.voltage:.6g}'),
                    ('bus_current', f'{motor.bus_current:.6g}'),
                    ('iq_measured', f'{motor.current:.6g}'),
                    ('velocity_rev_per_s', f'{motor.velocity:.6g}'),
                    ('encoder_age', f'{ages.get(ENCODER, math.inf):.3f}'),
                    ('status_age', f'{ages.get(STATUS, math.inf):.3f}'),
                    ('polling', ', '.join(polling) or 'none'),
                    ('polls', str(sum(motor.polls.values()))),
                    ('faults', str(motor.faults)), ('last_fault', motor.last_fault or '-'),
                    ('last_fault_age', age), ('rebases', str(motor.rebases)),
                )
                level, text = self._motor_level(side, motor, now)
                if level is DiagnosticLevel.OK and polling and CURRENT in polling:
                    text = (f'{motor.state}; polling Iq by RTR (set its cyclic rate to avoid '
                            'polling)')
                if motor.window_level > level:
                    level, text = motor.window_level, \
                        f'since the last report: {motor.window_text}; now: {text}'
                motor.window_level, motor.window_text = DiagnosticLevel.OK, ''
                reports.append(StatusReport(name, level, text, motor_values))
        return reports
