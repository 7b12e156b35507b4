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
the control rate watches the feedback ages, polls (RTR) what does not arrive by itself,
arms the controllers and keeps their watchdog fed; set-points go out at once from
:meth:`CanDrive.set_wheel_velocities` (cmd_vel to frame within the caller's thread), and
again from the service thread whenever none went out for a control period.

Wheel states (index 0 left W1, 1 right W2):

* ``position`` theta_3,4 [rad] = direction 2 pi (p - p0) / G from the controllers' motor
  positions p [rev], relative to the first reading p0 after :meth:`open` (hardware encoders
  do not start at zero); absolute, so odometry continues exactly across a feedback gap.
* ``velocity`` [rad/s] = direction 2 pi v / G.
* ``current`` [A] = direction Iq (the measured q-axis current in the wheel's forward sense).
* ``effort`` [N m] = the motor law ``G k_t (I - I0 sgn(omega)) eta^s`` of
  :mod:`ddmr_twin.model.motor` (Sec. 4.3.1.1) with the robot file's motor section.
* ``current_impulse``, ``effort_impulse``: the running integrals of the current and of
  that torque over the current frames' bus timestamps, each frame's value held over the
  interval since the previous one (a controller's Iq is a filtered current: the mean over
  the interval it reports). The node logs their means over its publish interval.
* ``stamp_ns``: the bus timestamp of the newest encoder frame.

Safe state: a motor's encoder feedback older than ``can.feedback_timeout``, a controller
that reports errors or left closed-loop control, a dead or stalled reader or sends failing
for ``SEND_FAILURE_LIMIT`` consecutive control periods set ``fault`` (ERROR on /diagnostics,
naming the motor) and command both motors to zero. Feedback that returns ends the fault by
itself (WARN for ``RECOVERY_WARN`` s); a controller fault is re-armed by :meth:`clear_fault`
(the node's ``~/clear_faults``) or, with ``can.auto_rearm``, after ``REARM_DELAY``.
:meth:`stop` sends zero velocity and then (ODrive) IDLE before :meth:`close` closes the bus.
"""

from __future__ import annotations

from collections import Counter
import math
import sys
import threading
import time

from ddmr_twin.config import RobotParameters
from ddmr_twin.control.diagnostics import DiagnosticLevel, StatusReport
from ddmr_twin.control.filters import Histogram
from ddmr_twin.control.periodic import PeriodicThread
from ddmr_twin.drive.base import DriveInterface, LoopTiming, WheelStates
from ddmr_twin.drive.can.codec import BUS, CURRENT, ENCODER, MalformedFrame, STATUS, \
    UnexpectedFrame
from ddmr_twin.drive.can.settings import CanSettings, create_codec
from ddmr_twin.drive.can.units import motor_revolutions, TWO_PI, wheel_torque_from_current
from ddmr_twin.errors import ConfigError, HardwareError

TIMING_RESOLUTION = 1e-5        # [s] histogram bins
TIMING_LIMIT = 0.05             # [s]
SEND_FAILURE_LIMIT = 5          # consecutive control periods with failed sends: ERROR
ACTIVATION_RETRY = 0.5          # [s] resend the arming frames after this
ACTIVATION_TIMEOUT = 3.0        # [s] not armed after this: fault
REARM_DELAY = 1.0               # [s] can.auto_rearm waits this after a controller fault
RECOVERY_WARN = 1.0             # [s] WARN after a fault ended
POLL_AFTER = 2.5               # control periods without a needed feedback: poll it (RTR)
BUS_POLL_PERIOD = 1.0           # [s] bus voltage (diagnostics only) is polled at most this often
SIDES = ('left', 'right')
CURRENT_HOLD_LIMIT = 0.1        # [s] longest interval one current frame stands for
GIL_SWITCH_INTERVAL = 5e-4      # [s] as the sim drive: bus frames wait at most this for the GIL


class _Motor:
    """What the bus last said about one motor (written by the reader, under the lock)."""

    def __init__(self) -> None:
        self.position = 0.0         # [rev]
        self.velocity = 0.0         # [rev/s]
        self.origin = None          # first position [rev]
        self.current = 0.0          # Iq measured [A]
        self.current_stamp = None   # bus timestamp of the last current frame [s]
        self.charge = 0.0           # integral of direction Iq [A s] (wheel's forward sense)
        self.impulse = 0.0          # integral of the motor law's wheel torque [N m s]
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
        self.voltage = math.nan
        self.bus_current = math.nan
        self.arming = 'idle'        # 'idle', 'activating', 'armed', 'faulted'
        self.arming_since = 0.0
        self.activation_sent = 0.0
        self.fault = ''


class CanDrive(DriveInterface):
    """Both drive motors on one CAN bus (ODrive CAN Simple or a DBC-described controller)."""

    def __init__(self, robot: RobotParameters, can: CanSettings | None = None,
                 control_rate: float = 100.0, lateness_limit: float = 0.002) -> None:
        if not (math.isfinite(control_rate) and 1.0 <= control_rate <= 1000.0):
            raise ConfigError(f'control_rate = {control_rate!r}: allowed range is [1, 1000]')
        self.robot = robot
        self.settings = can if can is not None else CanSettings()
        self.codec = create_codec(self.settings)
        self.period = 1.0 / control_rate
        self.lateness_limit = float(lateness_limit)
        self.gear_ratio = robot.motor.gear_ratio
        self.directions = tuple(self.settings.directions)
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
        self._last_send = 0.0
        self._send_failures = 0     # consecutive periods
        self._running = False
        self._thread = None
        self._started = 0.0
        self._fault = None
        self._recovered_at = -math.inf
        self._last_fault = ''
        self.counters = Counter()   # malformed, unexpected, ignored, feedback, faults
        self.last_malformed = ''
        self._lateness = Histogram(TIMING_RESOLUTION, TIMING_LIMIT)
        self._latency = Histogram(TIMING_RESOLUTION, TIMING_LIMIT)
        self._overruns = 0
        self._report_time = None
        self._report_counts = Counter()
        self._report_counters = Counter()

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
            for motor in self._motors:
                motor.arming = 'activating' if self.codec.needs_activation else 'armed'
                motor.arming_since = now
                motor.activation_sent = -math.inf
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
            for motor in self._motors:
                motor.arming = 'idle'
        if self.transport.bus is None:
            return
        with self._send_lock:
            for side in (0, 1):
                self.transport.send(self.codec.velocity_command(side, 0.0))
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
        if not (math.isfinite(left) and math.isfinite(right)):
            raise HardwareError(f'wheel set-points ({left}, {right}) must be finite')
        with self._lock:
            self._setpoint = (float(left), float(right))
            self._setpoint_stamp = int(source_stamp_ns)
        if self._running:
            self._send_setpoints()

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

    def clear_fault(self) -> None:
        """Clear the controllers' errors and re-arm them (asynchronously)."""
        now = time.monotonic()
        with self._send_lock:
            for side in (0, 1):
                for message in self.codec.clear_errors(side):
                    self.transport.send(message)
        with self._lock:
            self._send_failures = 0
            for motor in self._motors:
                if motor.arming == 'faulted' or (motor.arming == 'activating'):
                    motor.arming = 'activating' if self.codec.needs_activation else 'armed'
                    motor.arming_since = now
                    motor.activation_sent = -math.inf
                    motor.fault = ''

    def add_frame_tap(self, tap) -> None:
        """``tap(direction, message)`` for every frame ('rx'/'tx'), called from bus threads."""
        self.transport.add_tap(tap)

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
        with self._lock:
            if isinstance(feedback, tuple):
                for item in feedback:
                    self._apply(item, message.timestamp, now)
            else:
                self._apply(feedback, message.timestamp, now)

    def _apply(self, feedback, stamp: float, now: float) -> None:
        motor = self._motors[feedback.side]
        kind = feedback.kind
        motor.counts[kind] += 1
        motor.received[kind] = now
        if kind is ENCODER:
            motor.position = feedback.position
            motor.velocity = feedback.velocity
            if motor.origin is None:
                motor.origin = feedback.position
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
        elif kind is STATUS:
            motor.state = feedback.state
            motor.running = feedback.running
            motor.errors = feedback.errors
            motor.error_code = feedback.error_code
        elif kind is BUS:
            motor.voltage = feedback.voltage
            motor.bus_current = feedback.current

    # set-points ------------------------------------------------------------------------
    def _holding_zero(self) -> bool:
        """Return True while the motors are held at zero whatever the set-point (safe state)."""
        return self._fault is not None or not all(m.arming == 'armed' for m in self._motors)

    def _send_setpoints(self) -> bool:
        with self._send_lock:
            with self._lock:
                holding = self._holding_zero()
                targets = (0.0, 0.0) if holding else self._setpoint
                # the latency of applied commands: none while held at zero
                stamp = 0 if holding else self._setpoint_stamp
            ok = True
            for side in (0, 1):
                revolutions = motor_revolutions(targets[side], self.gear_ratio,
                                                self.directions[side])
                ok = self.transport.send(self.codec.velocity_command(side, revolutions)) and ok
            sent = time.monotonic()
            with self._lock:
                self._last_send = sent
                if ok:
                    self._send_failures = 0
                if ok and stamp > 0 and stamp != self._sent_stamp:
                    self._sent_stamp = stamp
                    self._latency.add((time.time_ns() - stamp) * 1e-9)
            return ok

    # the service loop ------------------------------------------------------------------
    def _on_lateness(self, late: float) -> None:
        with self._lock:
            self._lateness.add(late)
            if late > self.lateness_limit:
                self._overruns += 1

    def _on_service_tick(self) -> None:
        try:
            self._service(time.monotonic())
        except Exception as err:  # noqa: B902 - the safe-state loop must survive
            self.counters['service_errors'] += 1
            with self._lock:    # a fault (motors held at zero) until a tick passes again
                self._fault = f'CAN drive service error: {type(err).__name__}: {err}'

    def _service(self, now: float) -> None:
        codec = self.codec
        timeout = self.settings.feedback_timeout
        polls = []
        faults = []
        health = self.transport.health()
        if health:
            faults.append(health)
        with self._lock:
            for side, motor in enumerate(self._motors):
                name = f'{SIDES[side]} motor ({codec.describe(side)})'
                last = motor.received.get(ENCODER)
                age = now - (last if last is not None else self._started)
                if age > timeout:
                    faults.append(f'{name}: no encoder feedback for {age:.2f} s '
                                  f'(can.feedback_timeout {timeout:g} s)')
                for kind in (ENCODER, CURRENT, BUS):
                    if kind not in codec.kinds:
                        continue
                    period = BUS_POLL_PERIOD if kind == BUS else self.period
                    seen = motor.received.get(kind, -math.inf)
                    asked = motor.polled.get(kind, -math.inf)
                    # polling (asked within the last second): ask every period unless the
                    # kind turned out to be cyclic; else start when it has not arrived for
                    # POLL_AFTER periods. Cyclic means more frames than requests since the
                    # polling began (answers that come late, several at once on a loaded
                    # machine, are not; comparing with the last request only took them
                    # for cyclic frames and stopped the polling for a second). Half a
                    # period since the last request, not a whole one: after a late tick the
                    # next comes less than a period later, and a whole period skipped it
                    # (about 60 instead of 100 polls/s, 30 on a loaded machine).
                    polling = now - asked < 1.0 + period
                    if polling:
                        base_polls, base_counts = motor.poll_base.get(kind, (0, 0))
                        cyclic = motor.counts[kind] - base_counts > \
                            motor.polls[kind] - base_polls + 1
                        gap = period if kind == BUS else 0.5 * period
                        due = now - asked >= gap and not cyclic
                    else:
                        due = now - seen > POLL_AFTER * period
                    if due:
                        message = codec.poll(side, kind)
                        if message is not None:
                            if not polling:
                                motor.poll_base[kind] = (motor.polls[kind], motor.counts[kind])
                            motor.polled[kind] = now
                            motor.polls[kind] += 1
                            polls.append(message)
                faults.extend(self._arming(side, motor, name, now, polls))
            if self._send_failures >= SEND_FAILURE_LIMIT:
                faults.append(f'CAN send failing for {self._send_failures} control periods: '
                              f'{self.transport.last_send_error}')
            fault = '; '.join(faults) or None
            if fault is None and self._fault is not None:
                self._recovered_at = now
                self._last_fault = self._fault
            if fault is not None and self._fault is None:
                self.counters['faults'] += 1
            self._fault = fault
            due = now - self._last_send >= 0.9 * self.period
        with self._send_lock:
            for message in polls:
                self.transport.send(message)
        if due:
            ok = self._send_setpoints()
            if not ok:
                with self._lock:
                    self._send_failures += 1

    def _arming(self, side: int, motor: _Motor, name: str, now: float, out: list) -> list:
        """Advance one motor's arming state; return its faults (called under the lock)."""
        codec = self.codec
        status_known = STATUS in motor.received
        bad = status_known and (bool(motor.errors) or not motor.running)
        if motor.arming == 'activating':
            if status_known and motor.running and not motor.errors:
                motor.arming = 'armed'
                motor.fault = ''
                return []
            if now - motor.arming_since > ACTIVATION_TIMEOUT:
                motor.arming = 'faulted'
                motor.arming_since = now
                motor.fault = (f'{name} did not enter velocity control: state {motor.state}'
                               + (f', errors {", ".join(motor.errors)}' if motor.errors else ''))
                return [motor.fault]
            if now - motor.activation_sent >= ACTIVATION_RETRY:
                motor.activation_sent = now
                out.extend(codec.activation(side))
            return []
        if motor.arming == 'armed':
            if bad:
                motor.arming = 'faulted'
                motor.arming_since = now
                motor.fault = (f'{name}: {motor.state}' +
                               (f', errors {", ".join(motor.errors)}' if motor.errors else ''))
                self.counters['controller_faults'] += 1
                return [motor.fault]
            return []
        if motor.arming == 'faulted':
            if not codec.needs_activation and status_known and not bad:
                motor.arming = 'armed'         # e.g. a DBC controller's fault code went to 0
                motor.fault = ''
                return []
            if self.settings.auto_rearm and now - motor.arming_since >= REARM_DELAY:
                out.extend(codec.clear_errors(side))
                motor.arming = 'activating' if codec.needs_activation else 'armed'
                motor.arming_since = now
                motor.activation_sent = -math.inf
                self.counters['rearms'] += 1
                return []
            if motor.errors and not motor.fault.endswith(', '.join(motor.errors)):
                motor.fault = f'{name}: {motor.state}, errors {", ".join(motor.errors)}'
            return [motor.fault]
        return []

    # diagnostics -------------------------------------------------------------------------
    def diagnostic_reports(self) -> list:
        """Report the bus and each motor as StatusReport objects (the node appends them)."""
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
        values = (
            ('interface', self.interface), ('channel', str(self.channel)),
            ('protocol', self.codec.name), ('frames_per_s_by_id', rates or '-'),
            ('rx_frames', str(sum(counts.values()))), ('tx_frames', str(counters['tx_frames'])),
            ('rx_by_id', ' '.join(f'0x{aid:x}:{n}' for aid, n in sorted(counts.items()))),
            ('rx_remote', str(counters['rx_remote'])),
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
        )
        if health or transport.bus_state == 'bus-off' or \
                self._send_failures >= SEND_FAILURE_LIMIT:
            level = DiagnosticLevel.ERROR
            message = health or ('bus-off' if transport.bus_state == 'bus-off'
                                 else f'send failing: {transport.last_send_error}')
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
            fault = self._fault
            recovering = now - self._recovered_at < RECOVERY_WARN
            for side, motor in enumerate(self._motors):
                name = f'{SIDES[side]} motor'
                polling = [kind for kind in (ENCODER, CURRENT, BUS)
                           if now - motor.polled.get(kind, -math.inf) < 2.0]
                ages = {kind: now - t for kind, t in motor.received.items()}
                motor_values = (
                    ('address', self.codec.describe(side)), ('axis_state', motor.state),
                    ('arming', motor.arming),
                    ('errors', ', '.join(motor.errors) or 'none'),
                    ('error_code', f'0x{motor.error_code:x}'),
                    ('bus_voltage', f'{motor.voltage:.6g}'),
                    ('bus_current', f'{motor.bus_current:.6g}'),
                    ('iq_measured', f'{motor.current:.6g}'),
                    ('velocity_rev_per_s', f'{motor.velocity:.6g}'),
                    ('encoder_age', f'{ages.get(ENCODER, math.inf):.3f}'),
                    ('polling', ', '.join(polling) or 'none'),
                    ('polls', str(sum(motor.polls.values()))),
                )
                own = [part for part in (fault or '').split('; ')
                       if part.startswith(f'{SIDES[side]} motor')]
                if own:
                    level, text = DiagnosticLevel.ERROR, '; '.join(own)
                elif fault:
                    level, text = DiagnosticLevel.ERROR, f'commanded to zero: {fault}'
                elif motor.arming == 'activating':
                    level, text = DiagnosticLevel.WARN, 'arming (velocity control requested)'
                elif recovering:
                    level, text = DiagnosticLevel.WARN, f'recovering after: {self._last_fault}'
                elif polling and CURRENT in polling:
                    level, text = DiagnosticLevel.OK, (
                        f'{motor.state}; polling Iq by RTR (set its cyclic rate to avoid '
                        'polling)')
                else:
                    level, text = DiagnosticLevel.OK, motor.state
                reports.append(StatusReport(name, level, text, motor_values))
        return reports
