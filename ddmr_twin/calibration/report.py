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

"""The calibration report: measured vs model drive forces before and after, residuals."""

from __future__ import annotations

from pathlib import Path

from ddmr_twin.calibration.fit import CalibrationResult, inverse_forces, measured_torque
from ddmr_twin.config import RobotParameters
import numpy as np


def draw_report(path: str | Path, datasets: list, initial: RobotParameters,
                result: CalibrationResult) -> None:
    """
    Draw the report to ``path`` (PNG, PDF or SVG; matplotlib's Agg backend).

    Top: drive forces F1 (left) and F2 (right) of the first log, measured and model with the
    initial and the calibrated parameters (inverse model on the smoothed motion, masked
    samples grey). Bottom: histograms of the residuals (model - measured) of all logs.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(3, 1, figsize=(11, 10), constrained_layout=True)
    first = datasets[0]
    r1_initial = initial.drive_wheels.radius
    r1_fitted = result.robot.drive_wheels.radius
    before, _, _ = inverse_forces(first, initial)
    after, _, _ = inverse_forces(first, result.robot)
    measured_after = measured_torque(first, result.robot, result.torque_scales) / r1_fitted
    masked = np.where(first.mask, np.nan, 1.0)
    for side, axis, label in ((0, axes[0], 'left W1, F1'), (1, axes[1], 'right W2, F2')):
        axis.plot(first.time, measured_after[:, side], color='black', lw=1.0,
                  label='measured (torque / r1)')
        axis.plot(first.time, before[:, side], color='tab:red', lw=0.8, alpha=0.8,
                  label='model, initial parameters')
        axis.plot(first.time, after[:, side], color='tab:blue', lw=0.8,
                  label='model, calibrated')
        axis.plot(first.time, masked * measured_after[:, side], color='0.75', lw=2.0,
                  label='not fitted (standstill, gaps, caster swivel)')
        axis.set_ylabel(f'drive force {label} [N]')
        axis.grid(alpha=0.3)
        axis.legend(loc='upper right', fontsize=8)
    axes[1].set_xlabel(f'time [s] ({Path(first.source).name})')
    residual_before = []
    residual_after = []
    for dataset in datasets:
        b, _, _ = inverse_forces(dataset, initial)
        a, _, _ = inverse_forces(dataset, result.robot)
        mb = measured_torque(dataset, initial, (1.0, 1.0)) / r1_initial
        ma = measured_torque(dataset, result.robot, result.torque_scales) / r1_fitted
        residual_before.append((b - mb)[dataset.mask].ravel())
        residual_after.append((a - ma)[dataset.mask].ravel())
    rb = np.concatenate(residual_before)
    ra = np.concatenate(residual_after)
    span = np.nanpercentile(np.abs(np.concatenate([rb, ra])), 99.5) or 1.0
    bins = np.linspace(-span, span, 81)
    axes[2].hist(rb, bins=bins, color='tab:red', alpha=0.5,
                 label=f'initial: RMS {np.sqrt(np.mean(rb ** 2)):.3g} N')
    axes[2].hist(ra, bins=bins, color='tab:blue', alpha=0.5,
                 label=f'calibrated: RMS {np.sqrt(np.mean(ra ** 2)):.3g} N')
    axes[2].set_xlabel('drive force residual, model - measured [N] (both wheels, all logs)')
    axes[2].set_ylabel('samples')
    axes[2].legend(fontsize=8)
    axes[2].grid(alpha=0.3)
    keys = ', '.join(p.key for p in result.parameters)
    figure.suptitle(f'{initial.name}: calibration ({result.method}) of {keys}', fontsize=10)
    figure.savefig(path, dpi=110)
    plt.close(figure)


__all__ = ['draw_report']
