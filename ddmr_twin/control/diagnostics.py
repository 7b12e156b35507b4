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
Diagnostics evaluation as plain data: what ``/diagnostics`` reports, without ROS.

The node feeds a :class:`DiagnosticsWindow` at its publish rate and, at 1 Hz, turns it into
:class:`StatusReport` objects (level, message, key/values) that the ROS layer copies into
``diagnostic_msgs/DiagnosticStatus``. Levels are those of ``DiagnosticStatus``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import enum
import math

from ddmr_twin.control.command import CommandStatistics


class DiagnosticLevel(enum.IntEnum):
    """``diagnostic_msgs/DiagnosticStatus`` levels."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass(frozen=True)
class StatusReport:
    """One diagnostic status: ``name`` is the part after ``<node name>: ``."""

    name: str
    level: DiagnosticLevel
    message: str
    values: tuple = ()          # ((key, text), ...)

    def value(self, key: str) -> str:
        return dict(self.values)[key]


@dataclass(frozen=True)
class DiagnosticThresholds:
    """Thresholds of the diagnostics (NaN disables a limit)."""

    traction_margin_warn: float = 0.2   # WARN below this margin [-]
    chassis_shear_limit: float = math.nan   # |F17| limit [N]
    chassis_splay_limit: float = math.nan   # |F18| limit [N]
    residual_warn: float = math.nan     # |measured - model drive force| WARN [N]
    loop_lateness_limit: float = 0.002  # a physics tick later than this is an overrun [s]


def _fmt(value: float) -> str:
    return f'{value:.6g}'


@dataclass
class DiagnosticsWindow:
    """Extremes and counts since the last report."""

    samples: int = 0
    min_margin: list = field(default_factory=lambda: [math.inf, math.inf])
    max_drive_force: list = field(default_factory=lambda: [0.0, 0.0])
    max_torque: list = field(default_factory=lambda: [0.0, 0.0])
    max_residual: list = field(default_factory=lambda: [0.0, 0.0])
    above_nominal: list = field(default_factory=lambda: [0, 0])
    max_shear: float = 0.0
    max_splay: float = 0.0

    def add(self, traction_margin: tuple, drive_force: tuple, wheel_torque: tuple,
            residual: tuple, above_nominal: tuple, shear: float, splay: float) -> None:
        """One publish-rate sample (model forces, measured torques, their residual)."""
        self.samples += 1
        for side in (0, 1):
            self.min_margin[side] = min(self.min_margin[side], traction_margin[side])
            self.max_drive_force[side] = max(self.max_drive_force[side], abs(drive_force[side]))
            self.max_torque[side] = max(self.max_torque[side], abs(wheel_torque[side]))
            self.max_residual[side] = max(self.max_residual[side], abs(residual[side]))
            self.above_nominal[side] += int(bool(above_nominal[side]))
        self.max_shear = max(self.max_shear, abs(shear))
        self.max_splay = max(self.max_splay, abs(splay))

    def traction(self, thresholds: DiagnosticThresholds) -> StatusReport:
        margin = min(self.min_margin)
        values = (('min_margin_left', _fmt(self.min_margin[0])),
                  ('min_margin_right', _fmt(self.min_margin[1])),
                  ('peak_drive_force_left', _fmt(self.max_drive_force[0])),
                  ('peak_drive_force_right', _fmt(self.max_drive_force[1])),
                  ('warn_below', _fmt(thresholds.traction_margin_warn)))
        if self.samples == 0:
            return StatusReport('traction', DiagnosticLevel.STALE, 'no samples', values)
        if margin < 0.0:
            return StatusReport('traction', DiagnosticLevel.ERROR,
                                'drive force exceeds mu N: the wheel slips', values)
        if margin < thresholds.traction_margin_warn:
            return StatusReport('traction', DiagnosticLevel.WARN,
                                f'traction margin {margin:.3f} below '
                                f'{thresholds.traction_margin_warn:g}', values)
        return StatusReport('traction', DiagnosticLevel.OK, f'margin {margin:.3f}', values)

    def motors(self, nominal_torque: float, peak_torque: float, saturations: int,
               fault: str | None) -> StatusReport:
        values = (('peak_torque_left', _fmt(self.max_torque[0])),
                  ('peak_torque_right', _fmt(self.max_torque[1])),
                  ('nominal_torque', _fmt(nominal_torque)),
                  ('peak_torque_limit', _fmt(peak_torque)),
                  ('samples_above_nominal', str(sum(self.above_nominal))),
                  ('saturated_steps', str(saturations)),
                  ('fault', fault or ''))
        if fault:
            return StatusReport('motors', DiagnosticLevel.ERROR, f'drive fault: {fault}', values)
        if saturations > 0:
            return StatusReport('motors', DiagnosticLevel.ERROR,
                                'torque saturated at the peak torque', values)
        if sum(self.above_nominal) > 0:
            return StatusReport('motors', DiagnosticLevel.WARN, 'above nominal torque', values)
        return StatusReport('motors', DiagnosticLevel.OK, 'within nominal torque', values)

    def chassis(self, thresholds: DiagnosticThresholds) -> StatusReport:
        values = (('peak_shear_force', _fmt(self.max_shear)),
                  ('peak_splay_force', _fmt(self.max_splay)),
                  ('shear_limit', _fmt(thresholds.chassis_shear_limit)),
                  ('splay_limit', _fmt(thresholds.chassis_splay_limit)))
        over = []
        if self.max_shear > thresholds.chassis_shear_limit:
            over.append('shear')
        if self.max_splay > thresholds.chassis_splay_limit:
            over.append('splay')
        if over:
            return StatusReport('chassis', DiagnosticLevel.WARN,
                                ' and '.join(over) + ' force above its limit', values)
        return StatusReport('chassis', DiagnosticLevel.OK, 'within limits', values)

    def model(self, thresholds: DiagnosticThresholds) -> StatusReport:
        values = (('peak_residual_left', _fmt(self.max_residual[0])),
                  ('peak_residual_right', _fmt(self.max_residual[1])),
                  ('warn_above', _fmt(thresholds.residual_warn)))
        peak = max(self.max_residual)
        if peak > thresholds.residual_warn:
            return StatusReport('model residual', DiagnosticLevel.WARN,
                                f'measured minus model drive force {peak:.1f} N', values)
        return StatusReport('model residual', DiagnosticLevel.OK,
                            f'measured minus model drive force {peak:.1f} N', values)


def command_report(stats: CommandStatistics, rejected_before: int, timed_out: bool,
                   timeout: float) -> StatusReport:
    """Command input: WARN when commands were rejected since the last report."""
    new_rejections = stats.rejected - rejected_before
    values = (('accepted', str(stats.accepted)),
              ('rejected_non_finite', str(stats.rejected_non_finite)),
              ('rejected_absurd', str(stats.rejected_absurd)),
              ('clamped', str(stats.clamped)),
              ('stale_dropped', str(stats.stale_dropped)),
              ('timeouts', str(stats.timeouts)),
              ('timed_out', str(timed_out).lower()),
              ('cmd_vel_timeout', _fmt(timeout)))
    if new_rejections > 0:
        return StatusReport('command input', DiagnosticLevel.WARN,
                            f'{new_rejections} invalid command(s) rejected', values)
    if timed_out:
        return StatusReport('command input', DiagnosticLevel.OK,
                            'no fresh cmd_vel: braking / stopped', values)
    return StatusReport('command input', DiagnosticLevel.OK, 'receiving cmd_vel', values)


def loop_report(overruns_window: int, overruns_total: int, lateness_p50: float,
                lateness_p99: float, latency_p50: float, latency_p99: float,
                physics_rate: float) -> StatusReport:
    """Loop timing: WARN when a physics tick was later than the limit since the last report."""
    values = (('physics_rate', _fmt(physics_rate)),
              ('overruns', str(overruns_window)),
              ('overruns_total', str(overruns_total)),
              ('lateness_p50', _fmt(lateness_p50)),
              ('lateness_p99', _fmt(lateness_p99)),
              ('cmd_to_setpoint_p50', _fmt(latency_p50)),
              ('cmd_to_setpoint_p99', _fmt(latency_p99)))
    if overruns_window > 0:
        return StatusReport('loop timing', DiagnosticLevel.WARN,
                            f'{overruns_window} late physics tick(s)', values)
    return StatusReport('loop timing', DiagnosticLevel.OK, 'on time', values)
