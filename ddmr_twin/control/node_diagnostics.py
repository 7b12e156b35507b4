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
The node's own /diagnostics statuses, assembled without ROS.

Each publish tick adds its :class:`ddmr_twin.control.estimator.Estimate` to a window
(:meth:`NodeDiagnostics.add`); each diagnostics tick evaluates the window and starts the
next (:meth:`NodeDiagnostics.reports`): traction, motors, chassis, model residual, command
input, loop timing, clock and drive, in that order. What is counted in totals (rejected
commands, saturated steps, overruns, ticks, the lateness histogram) is reported per window
as the difference to the previous report.
"""

from __future__ import annotations

import threading

from ddmr_twin.control.clock import clock_report, RateMeter
from ddmr_twin.control.command import CommandGate
from ddmr_twin.control.diagnostics import command_report, DiagnosticLevel, \
    DiagnosticsWindow, DiagnosticThresholds, LoopTimingMonitor, StatusReport
from ddmr_twin.control.filters import percentile
from ddmr_twin.control.readings import LoopTiming, WheelStates
from ddmr_twin.model.channels import channel_index

_F1, _F2, _F17, _F18 = (channel_index(name) for name in ('F1', 'F2', 'F17', 'F18'))
_MARGINS = (channel_index('traction_margin_left'), channel_index('traction_margin_right'))


class NodeDiagnostics:
    """The window of publish ticks and the counters between two /diagnostics reports."""

    def __init__(self, thresholds: DiagnosticThresholds, nominal_torque: float,
                 peak_torque: float, lock: threading.Lock | None = None) -> None:
        self.nominal_torque = nominal_torque        # wheel torques [N m]
        self.peak_torque = peak_torque
        self.window = DiagnosticsWindow()
        self.loop_monitor = LoopTimingMonitor(thresholds.loop_late_fraction,
                                              thresholds.loop_lateness_limit,
                                              thresholds.loop_clear_windows)
        self.last_states: WheelStates | None = None     # of the last estimate added
        self._lock = lock if lock is not None else threading.Lock()     # the window
        self._ticks_before = 0
        self._rejected_reported = 0
        self._saturations_reported = 0
        self._overruns_reported = 0
        self._lateness_before = None
        self._clock_meter = RateMeter()
        self._clock_before: int | None = None

    def add(self, states: WheelStates, estimate) -> None:
        """Add one publish tick (under the lock given, which the caller holds)."""
        values = estimate.tracked.values
        torque = estimate.torque
        nominal = self.nominal_torque
        self.window.add((float(values[_MARGINS[0]]), float(values[_MARGINS[1]])),
                        (float(values[_F1]), float(values[_F2])), torque,
                        estimate.tracked.residual,
                        (abs(torque[0]) > nominal, abs(torque[1]) > nominal),
                        float(values[_F17]), float(values[_F18]))
        self.last_states = states

    def clock(self, source: str, now_ns: int, steady_ns: int, target: float,
              skips: int) -> StatusReport:
        """Return the ``clock`` status (``source``: 'system', '/clock' or 'sim')."""
        before, self._clock_before = self._clock_before, now_ns
        return clock_report(source, now_ns, self._clock_meter.sample(now_ns, steady_ns),
                            target, before is not None and now_ns <= before, skips)

    def reports(self, thresholds: DiagnosticThresholds, cmd_vel_timeout: float,
                gate: CommandGate, timing: LoopTiming, loop_rate: tuple, clock: StatusReport,
                mode: str, model_fault: str | None) -> list:
        """Evaluate and reset the window: traction ... drive (``loop_rate``: (Hz, name))."""
        states = self.last_states
        saturated = states.saturated_steps if states is not None else 0
        fault = states.fault if states is not None else None
        with self._lock:
            window, self.window = self.window, DiagnosticsWindow()
        reports = [
            window.traction(thresholds),
            window.motors(self.nominal_torque, self.peak_torque,
                          saturated - self._saturations_reported, fault),
            window.chassis(thresholds),
            window.model(thresholds),
            command_report(gate.statistics, self._rejected_reported, gate.timed_out,
                           cmd_vel_timeout),
            self._loop(timing, loop_rate),
            clock,
        ]
        self._saturations_reported = saturated
        self._rejected_reported = gate.statistics.rejected
        drive_fault = fault or model_fault
        reports.append(StatusReport(
            'drive', DiagnosticLevel.ERROR if drive_fault else DiagnosticLevel.OK,
            drive_fault or f'{mode} drive running', (('mode', mode),)))
        return reports

    def _loop(self, timing: LoopTiming, loop_rate: tuple) -> StatusReport:
        counts = timing.lateness_counts
        before = self._lateness_before
        window_counts = counts if before is None else counts - before
        self._lateness_before = counts

        def quantile(values, fraction):
            return percentile(values, timing.resolution, fraction)

        loop = self.loop_monitor.report(
            timing.overruns - self._overruns_reported, timing.ticks - self._ticks_before,
            timing.overruns, quantile(window_counts, 0.5), quantile(window_counts, 0.99),
            quantile(timing.latency_counts, 0.5), quantile(timing.latency_counts, 0.99),
            *loop_rate)
        self._ticks_before = timing.ticks
        self._overruns_reported = timing.overruns
        return StatusReport(loop.name, loop.level, loop.message, loop.values + (
            ('lateness_p50_total', f'{quantile(counts, 0.5):.6g}'),
            ('lateness_p99_total', f'{quantile(counts, 0.99):.6g}'),
            ('ticks', str(timing.ticks))))


__all__ = ['NodeDiagnostics']
