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
    loop_late_fraction: float = 0.01    # WARN above this fraction of late ticks [-]
    loop_clear_windows: int = 3         # OK again after this many good windows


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
    residual_samples: int = 0
    residual_square_sum: float = 0.0
    above_nominal: list = field(default_factory=lambda: [0, 0])
    max_shear: float = 0.0
    max_splay: float = 0.0

    def add(self, traction_margin: tuple, drive_force: tuple, wheel_torque: tuple,
            residual: tuple, above_nominal: tuple, shear: float, splay: float) -> None:
        """
        One publish-rate sample (model forces, measured torques, their residual).

        ``residual`` is None at standstill: static friction holds any torque up to
        breakaway, so measured minus model says nothing about the model there.
        """
        self.samples += 1
        if residual is not None:
            self.residual_samples += 1
            self.residual_square_sum += 0.5 * (residual[0] ** 2 + residual[1] ** 2)
        for side in (0, 1):
            self.min_margin[side] = min(self.min_margin[side], traction_margin[side])
            self.max_drive_force[side] = max(self.max_drive_force[side], abs(drive_force[side]))
            self.max_torque[side] = max(self.max_torque[side], abs(wheel_torque[side]))
            if residual is not None:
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
        rms = math.sqrt(self.residual_square_sum / self.residual_samples) \
            if self.residual_samples else 0.0
        values = (('peak_residual_left', _fmt(self.max_residual[0])),
                  ('peak_residual_right', _fmt(self.max_residual[1])),
                  ('rms_residual', _fmt(rms)),
                  ('samples_moving', str(self.residual_samples)),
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


class LoopTimingMonitor:
    """
    Loop timing status with hysteresis, one :meth:`report` per diagnostics window.

    WARN when more than ``late_fraction`` of the window's loop wake-ups (sim: physics,
    hardware: set-points) started later than ``lateness_limit``, or the window's lateness
    p99 exceeds the limit; OK again only after ``clear_windows`` consecutive windows with at
    most half that fraction and p99 within the limit. One late tick in a window of a
    thousand is scheduling noise on a desktop kernel, not a problem of the twin.
    """

    def __init__(self, late_fraction: float, lateness_limit: float,
                 clear_windows: int = 3) -> None:
        self.late_fraction = float(late_fraction)
        self.lateness_limit = float(lateness_limit)
        self.clear_windows = int(clear_windows)
        self.warning = False
        self._good_windows = 0

    def evaluate(self, late_ticks: int, ticks: int, lateness_p99: float) -> bool:
        """Advance by one window; return True while the status is WARN."""
        fraction = late_ticks / ticks if ticks > 0 else 0.0
        if fraction > self.late_fraction or lateness_p99 > self.lateness_limit:
            self.warning = True
            self._good_windows = 0
        elif self.warning:
            if fraction <= 0.5 * self.late_fraction and lateness_p99 <= self.lateness_limit:
                self._good_windows += 1
                if self._good_windows >= self.clear_windows:
                    self.warning = False
                    self._good_windows = 0
            else:
                self._good_windows = 0
        return self.warning

    def report(self, late_ticks: int, ticks: int, overruns_total: int, lateness_p50: float,
               lateness_p99: float, latency_p50: float, latency_p99: float,
               rate: float, rate_name: str = 'physics_rate') -> StatusReport:
        """
        Status of one window; ``rate`` [Hz] is the timed loop's, reported as ``rate_name``.

        ``physics_rate`` in sim mode, ``control_rate`` in hardware mode.
        """
        warning = self.evaluate(late_ticks, ticks, lateness_p99)
        fraction = late_ticks / ticks if ticks > 0 else 0.0
        values = ((rate_name, _fmt(rate)),
                  ('overruns', str(late_ticks)),
                  ('window_ticks', str(ticks)),
                  ('late_fraction', _fmt(fraction)),
                  ('late_fraction_warn', _fmt(self.late_fraction)),
                  ('overruns_total', str(overruns_total)),
                  ('lateness_p50', _fmt(lateness_p50)),
                  ('lateness_p99', _fmt(lateness_p99)),
                  ('lateness_limit', _fmt(self.lateness_limit)),
                  ('cmd_to_setpoint_p50', _fmt(latency_p50)),
                  ('cmd_to_setpoint_p99', _fmt(latency_p99)))
        if warning:
            return StatusReport('loop timing', DiagnosticLevel.WARN,
                                f'{late_ticks} of {ticks} wake-ups late ({100 * fraction:.1f} '
                                f'%), p99 {1e3 * lateness_p99:.2f} ms', values)
        return StatusReport('loop timing', DiagnosticLevel.OK,
                            f'on time ({late_ticks} of {ticks} late)', values)
