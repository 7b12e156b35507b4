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
What the CAN drive reports: the bus and each motor on ``/diagnostics``, ``~/motor_status``.

A status's level is the worst since the last report (a fault shorter than the report
period still shows as ERROR, with its text); ``faults``, ``last_fault`` and
``last_fault_age`` count from start. A motor's own faults make it ERROR; a fault of the
other motor or of the bus makes it ERROR "commanded to zero"; waiting, arming, a manual
state, an unconfirmed status and the ``RECOVERY_WARN`` after a fault ended are WARN.
"""

from __future__ import annotations

from collections import Counter
import math

from ddmr_twin.control.diagnostics import DiagnosticLevel, StatusReport
from ddmr_twin.drive.can.arming import Arming, SIDES
from ddmr_twin.drive.can.codec import BUS, CURRENT, ENCODER, STATUS
from ddmr_twin.drive.can.units import TWO_PI, wheel_torque_from_current

RECOVERY_WARN = 1.0             # [s] WARN after a fault ended


class DriveDiagnostics:
    """
    The drive's reports from its parts: the feedback store, the fault book, the transport.

    ``lock``: the drive's lock, taken here around every read of the store and the book.
    """

    def __init__(self, drive, lock) -> None:
        self.drive = drive
        self.lock = lock
        self._report_time = None
        self._report_counts = Counter()
        self._report_counters = Counter()

    def motor_level(self, side: int, motor, now: float) -> tuple:
        """Return the motor's level and text now (under the lock)."""
        drive = self.drive
        faults = drive.faults
        own = faults.texts(side)
        if own:
            return DiagnosticLevel.ERROR, '; '.join(own)
        if faults.fault:
            return DiagnosticLevel.ERROR, f'commanded to zero: {faults.fault}'
        if motor.arming is Arming.WAITING:
            return DiagnosticLevel.WARN, (f'waiting for the controller '
                                          f'({drive.codec.describe(side)}): nothing heard yet; '
                                          'it is armed when it appears')
        if motor.arming is Arming.MANUAL:
            return DiagnosticLevel.WARN, (f'{motor.state} by ~/axis_state (not armed by the '
                                          'node: request closed_loop to drive)')
        if motor.arming is Arming.ACTIVATING:
            return DiagnosticLevel.WARN, (f'arming (closed-loop velocity control requested); '
                                          f'heartbeat {motor.state}')
        if motor.arming is Arming.ARMED and not drive.store.status_ok(motor, now):
            return DiagnosticLevel.WARN, f'held at zero: status {motor.state} not confirmed'
        if now - faults.recovered_at < RECOVERY_WARN:
            return DiagnosticLevel.WARN, f'recovering after: {faults.last_fault}'
        return DiagnosticLevel.OK, motor.state

    def motor_status(self, now: float) -> list:
        """Return one StatusReport per motor (see :meth:`CanDrive.motor_status`)."""
        drive = self.drive
        store = drive.store
        motor_parameters = drive.robot.motor
        reports = []
        with self.lock:
            for side, motor in enumerate(store.motors):
                direction = store.directions[side]
                speed = direction * TWO_PI * motor.velocity / store.gear_ratio
                torque = wheel_torque_from_current(motor_parameters, side,
                                                   direction * motor.current, speed)
                level, text = self.motor_level(side, motor, now)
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

    def reports(self, now: float) -> list:
        """Return the bus's and each motor's StatusReport (see the module)."""
        drive = self.drive
        transport = drive.transport
        counts, counters = Counter(), Counter()
        for _ in range(5):          # the reader may add an id while this copies
            try:
                counts = Counter(transport.rx_counts)
                counters = Counter(drive.counters) + Counter(transport.counters)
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
        with self.lock:
            bus_faults = drive.faults.drive_wide()
            bus_window, bus_window_text = drive.faults.take_window(None)
        values = (
            ('interface', drive.interface), ('channel', str(drive.channel)),
            ('protocol', drive.codec.name), ('fault_recovery', drive.settings.fault_recovery),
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
            ('reader', health or 'running'), ('last_malformed', drive.last_malformed or '-'),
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
            level, message = DiagnosticLevel.OK, f'{drive.interface} {drive.channel}: running'
        reports = [StatusReport('CAN bus', level, message, values)]
        with self.lock:
            for side, motor in enumerate(drive.store.motors):
                reports.append(self._motor_report(side, motor, now))
        return reports

    def _motor_report(self, side: int, motor, now: float) -> StatusReport:
        faults = self.drive.faults
        polling = [kind for kind in (ENCODER, CURRENT, BUS)
                   if now - motor.polled.get(kind, -math.inf) < 2.0]
        ages = {kind: now - t for kind, t in motor.received.items()}
        last_time = faults.last_times[side]
        age = '-' if last_time is None else f'{now - last_time:.3f}'
        motor_values = (
            ('address', self.drive.codec.describe(side)), ('axis_state', motor.state),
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
            ('faults', str(faults.counts[side])),
            ('last_fault', faults.last_texts[side] or '-'),
            ('last_fault_age', age), ('rebases', str(motor.rebases)),
        )
        level, text = self.motor_level(side, motor, now)
        if level is DiagnosticLevel.OK and polling and CURRENT in polling:
            text = (f'{motor.state}; polling Iq by RTR (set its cyclic rate to avoid '
                    'polling)')
        window_level, window_text = faults.take_window(side)
        if window_level > level:
            level, text = window_level, f'since the last report: {window_text}; now: {text}'
        return StatusReport(f'{SIDES[side]} motor', level, text, motor_values)
