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
The feedback store: what the bus last said about each motor, and what it means.

:class:`MotorFeedback` holds one motor's latest encoder, current, status, bus and
temperature values (written by the transport's reader through :meth:`FeedbackStore.apply`,
under the drive's lock), its poll book-keeping and its arming fields.
:class:`FeedbackStore` turns them into wheel states (index 0 left W1, 1 right W2):

* ``position`` theta_3,4 [rad] = direction 2 pi (p - p0) / G from the controllers' motor
  positions p [rev], relative to the origin p0: the first reading (hardware encoders do not
  start at zero), moved by every step of the position that the encoder velocity does not
  explain (a rebooted controller starts again from 0), so the angle continues across a
  reboot; across a mere feedback gap it is absolute.
* ``velocity`` [rad/s] = direction 2 pi v / G.
* ``current`` [A] = direction Iq (the measured q-axis current in the wheel's forward sense).
* ``effort`` [N m] = the motor law ``G k_t (I - I0 sgn(omega)) eta^s`` of
  :mod:`ddmr_twin.model.motor` (Sec. 4.3.1.1) with the robot file's motor section.
* ``current_impulse``, ``effort_impulse``: the running integrals of the current and of
  that torque over the current frames' bus timestamps, each frame's value held over the
  interval since the previous one (a controller's Iq is a filtered current: the mean over
  the interval it reports), at most ``CURRENT_HOLD_LIMIT`` per frame.
* ``stamp_ns``: the bus timestamp of the newest encoder frame.

:meth:`FeedbackStore.conditions` finds the feedback faults of a motor (no encoder frames
for ``can.feedback_timeout``, no heartbeat for ``can.heartbeat_timeout``) and marks a
feedback gap, after which the status must be confirmed again.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
import math
import time

from ddmr_twin.drive.base import WheelStates
from ddmr_twin.drive.can.arming import Arming, motor_name
from ddmr_twin.drive.can.codec import BUS, CURRENT, ENCODER, ENDPOINT, ERROR as ERRORS, \
    STATUS, TEMPERATURE
from ddmr_twin.drive.can.faults import FaultRecord
from ddmr_twin.drive.can.units import TWO_PI, wheel_torque_from_current

CURRENT_HOLD_LIMIT = 0.1        # [s] longest interval one current frame stands for
# [rev] a position step beyond what the velocity explains, plus the distance at that speed
# (see FeedbackStore.check_step), is taken for a reboot
REBASE_TOLERANCE = 0.5


@dataclass(frozen=True)
class MotorView:
    """A read-only snapshot of one motor for tests and tools (``CanDrive.motor_states``)."""

    arming: Arming
    axis_state: str             # the controller's last reported state
    polls: Counter              # feedback kind -> RTR requests sent
    received: dict              # feedback kind -> monotonic time of its last frame
    rebases: int                # encoder origin moves (reboots seen by a position step)
    reboots: tuple              # reboot texts queued by the reader, not yet handled


class MotorFeedback:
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

    def view(self) -> MotorView:
        """Return a read-only snapshot (the caller holds the drive's lock)."""
        return MotorView(self.arming, self.state, Counter(self.polls), dict(self.received),
                         self.rebases, tuple(record.text for record in self.reboots))


class FeedbackStore:
    """Both motors' feedback, and the wheel states it gives (the caller holds the lock)."""

    def __init__(self, robot, settings, codec) -> None:
        self.motor_parameters = robot.motor
        self.gear_ratio = robot.motor.gear_ratio
        self.directions = tuple(settings.directions)
        self.settings = settings
        self.codec = codec
        self.motors = (MotorFeedback(), MotorFeedback())

    def wheel_speed(self, side: int) -> float:
        """Return the measured wheel speed [rad/s] in the wheel's forward sense."""
        return self.directions[side] * TWO_PI * self.motors[side].velocity / self.gear_ratio

    def apply(self, feedback, stamp: float, now: float) -> None:
        """Take one decoded frame (bus timestamp ``stamp``, received at monotonic ``now``)."""
        motor = self.motors[feedback.side]
        kind = feedback.kind
        motor.counts[kind] += 1
        motor.received[kind] = now
        if kind is ENCODER:
            position, velocity = feedback.position, feedback.velocity
            if motor.origin is None:
                motor.origin = position
            elif motor.last_encoder is not None:
                self.check_step(feedback.side, motor, position, velocity, stamp, now)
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
                motor.impulse += held * wheel_torque_from_current(self.motor_parameters, side,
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

    def check_step(self, side: int, motor: MotorFeedback, position: float, velocity: float,
                   stamp: float, now: float) -> None:
        """Re-base the origin on a position step the encoder velocity does not explain."""
        before, speed, then = motor.last_encoder
        dt = max(stamp - then, 0.0)
        expected = before + 0.5 * (speed + velocity) * dt
        step = position - expected
        # across a feedback gap any speed between the two readings explains a distance
        # within half their difference of the trapezoid; between regular frames, anything
        # from "did not move" to "moved twice as far". Either way a stamp may be off the
        # time of its reading by up to can.feedback_timeout, the lateness the node accepts
        # of a frame: an adapter that stamps on receipt, or a sender that catches up after a
        # stall (the emulator in another process on a loaded machine), bunches the stamps
        # of readings further apart. A reboot to 0 after some travel is none of these.
        timeout = self.settings.feedback_timeout
        fastest = max(abs(speed), abs(velocity))
        spread = 0.5 * abs(velocity - speed) if dt > timeout else fastest
        if abs(step) <= REBASE_TOLERANCE + spread * dt + fastest * timeout:
            return
        motor.origin += step            # the wheel angle continues from the expected one
        motor.rebases += 1
        motor.reboots.append(FaultRecord(
            side, 'reboot', f'{motor_name(self.codec, side)} rebooted: its encoder position '
            f'jumped {step:+.3f} rev in {dt:.3f} s, more than its velocity explains '
            '(odometry re-based)', now))

    def wheel_states(self, fault: str | None) -> WheelStates:
        """Return the wheel states of the latest feedback (see the module)."""
        motor_parameters = self.motor_parameters
        positions, velocities, currents, efforts = [], [], [], []
        stamp = 0.0
        for side, motor in enumerate(self.motors):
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
        # the integrals at the encoder stamp (the reading's time), not at the last current
        # frame's: the latest current held over the difference, either way
        impulse, charge = [], []
        for side, motor in enumerate(self.motors):
            lead = motor.stamp - motor.current_stamp \
                if motor.current_stamp is not None and motor.stamp > 0.0 else 0.0
            lead = max(-CURRENT_HOLD_LIMIT, min(CURRENT_HOLD_LIMIT, lead))
            impulse.append(motor.impulse + efforts[side] * lead)
            charge.append(motor.charge + currents[side] * lead)
        stamp_ns = int(round(stamp * 1e9)) if stamp > 0.0 else time.time_ns()
        return WheelStates(stamp_ns, tuple(positions), tuple(velocities), tuple(efforts),
                           tuple(currents), 0, fault, effort_impulse=tuple(impulse),
                           current_impulse=tuple(charge))

    def conditions(self, side: int, now: float) -> list:
        """Return the motor's feedback faults at ``now``; mark the start of a feedback gap."""
        motor = self.motors[side]
        name = motor_name(self.codec, side)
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
        if STATUS in self.codec.kinds and seen is not None and now - seen > beat:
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
        return faults

    def status_ok(self, motor: MotorFeedback, now: float) -> bool:
        """Return True when the motor's status is fresh, closed loop and without errors."""
        if STATUS not in self.codec.kinds:
            return True
        seen = motor.received.get(STATUS)
        return seen is not None and motor.status_trusted and motor.running and \
            not motor.errors and now - seen <= self.settings.heartbeat_timeout
