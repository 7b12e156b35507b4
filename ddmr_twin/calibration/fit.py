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
Offline calibration of the robot parameters from drive logs (numpy/scipy, no ROS).

This automates what the thesis did by hand for Nico Bot (Sec. 4.3.1.1): raise the drive
rolling resistances until the model's drive forces match the measured ones, find the
left/right imbalance, the torque-current relation and the contact-patch scrub-torque
reduction. Two methods:

``inverse`` (default)
    The logged wheel speeds are resampled on a uniform grid, smoothed with a
    Savitzky-Golay filter, which also gives the accelerations (a plain difference of 50 ms
    samples gives the thesis's spiky inverse torques); the inverse model (3.36)/(3.37),
    integrating the caster angles along the motion, predicts the drive forces F1, F2 the
    motion needs; they are compared with the measured forces (wheel torque / r1, the
    torque logged as effort or rebuilt from motor current, smoothed by the same filter).
    Samples where either wheel is (nearly) at rest are masked: there sgn(v) of the
    rolling resistance (3.58) is meaningless. A bounded Levenberg-Marquardt iteration
    (:mod:`ddmr_twin.calibration.solver`) fits the parameters within their valid ranges
    with a robust loss.

``forward``
    The forward model is driven by the measured torques over short windows, each
    re-initialised from the measured state (speeds, heading, the caster angles of the
    inverse pass), and the simulated wheel speeds are matched to the measured ones
    (multiple shooting: the forward model has unstable modes while the casters' scrub
    forces saturate, docs/MODEL.md, so long open-loop runs drift).

The 95 % intervals come from the Jacobian at the solution: a cluster-robust (sandwich)
covariance over blocks of a few seconds with the robust loss's weights, and Student's t
for the number of blocks (smoothed residuals are not independent sample to sample). They
describe the noise, not model error. Parameters the data cannot move are reported (yaw
inertia from straight driving), as are poorly identified ones and strongly correlated
pairs.

Fitted keys are the robot file's dotted keys under ``robot`` (``body.yaw_inertia``), any
numeric one, bounded by its valid range, plus the synthetic per-wheel keys
``torque_scale_left`` / ``torque_scale_right``: a factor on the measured wheel torque of
that wheel (true torque = scale x logged torque), for logs whose torque is mis-scaled. They
are not robot-file parameters: the calibrated file records them in a comment.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable, Sequence

from ddmr_twin.calibration.dataset import (current_from_wheel_torque, Dataset, FitOptions,
                                           inverse_forces, motion, prepare, resolve_terrain,
                                           wheel_torque_from_current)
from ddmr_twin.calibration.excitation import (excitation_statistics, excitation_warnings,
                                              ExcitationStatistics)
from ddmr_twin.calibration.parameters import (apply, fit_parameters, FitParameter,
                                              TORQUE_SCALE_KEYS)
from ddmr_twin.calibration.problem import (block_labels, block_length, dataset_residuals,
                                           perturbed_vectors, Problem, relative_steps, rms,
                                           rms_per_column, sums_of_squares)
from ddmr_twin.calibration.residuals import (forward_residual, inverse_residual, measured_torque,
                                             shooting_windows)
from ddmr_twin.calibration.solver import (CORRELATION_REJECT, CORRELATION_WARN, no_effect_reason,
                                          not_identified, RELATIVE_CI_WARN, solve, weak_reason)
from ddmr_twin.config import RobotParameters
from ddmr_twin.errors import CalibrationError
import numpy as np

METHODS = ('inverse', 'forward')


# --- the fit --------------------------------------------------------------------------

@dataclass(frozen=True)
class ParameterResult:
    """One row of the calibration table."""

    key: str
    initial: float
    fitted: float
    interval: tuple             # 95 % (low, high)
    identifiable: bool
    note: str = ''


@dataclass(frozen=True)
class CalibrationResult:
    """What :func:`calibrate` found."""

    method: str
    unit: str                   # of the residuals: 'N' (inverse) or 'rad/s' (forward)
    parameters: tuple           # ParameterResult
    rms_before: float
    rms_after: float
    rms_before_per_wheel: tuple
    rms_after_per_wheel: tuple
    samples: int
    correlation: np.ndarray
    warnings: tuple
    evaluations: int
    robot: RobotParameters      # the calibrated robot
    torque_scales: tuple

    def fitted_values(self) -> dict:
        """Fitted robot-file keys (dotted, under ``robot``) -> value; synthetic keys apart."""
        return {p.key: p.fitted for p in self.parameters
                if p.identifiable and p.key not in TORQUE_SCALE_KEYS}

    def as_dict(self) -> dict:
        return {
            'method': self.method, 'residual_unit': self.unit,
            'rms_before': self.rms_before, 'rms_after': self.rms_after,
            'rms_before_per_wheel': list(self.rms_before_per_wheel),
            'rms_after_per_wheel': list(self.rms_after_per_wheel),
            'samples': self.samples, 'evaluations': self.evaluations,
            'parameters': [{'key': p.key, 'initial': p.initial, 'fitted': _finite(p.fitted),
                            'ci95': [_finite(v) for v in p.interval],
                            'identifiable': p.identifiable, 'note': p.note}
                           for p in self.parameters],
            'correlation': self.correlation.tolist(),
            'warnings': list(self.warnings),
        }


def calibrate(datasets, robot: RobotParameters, keys: Sequence[str],
              options: FitOptions = FitOptions(),
              progress: Callable[[int], None] | None = None,
              workers=1) -> CalibrationResult:
    """
    Fit ``keys`` of ``robot`` to the datasets (see the module docstring).

    ``datasets`` are :class:`Dataset` objects, or bags read and prepared on Dask workers
    (:func:`ddmr_twin.calibration.remote.load`, which the CLI uses: the data stay there and
    each round sends parameter vectors out and gets the workers' sums of the cost and the
    normal equations back, :mod:`ddmr_twin.calibration.problem`). With
    ``workers`` > 1 (or an :class:`ddmr_twin.parallel.Executor`) and several datasets (or
    the forward method, whose windows are independent), datasets prepared here are sent to
    the workers first. Raises CalibrationError when nothing can be fitted (no key has any
    effect on the data).
    """
    if options.method not in METHODS:
        raise CalibrationError(f'method {options.method!r}: expected one of {", ".join(METHODS)}')
    parameters = fit_parameters(robot, keys)
    own = remote = None
    try:
        if hasattr(datasets, 'problem'):
            remote = datasets
        else:
            datasets = list(datasets)
            from ddmr_twin.parallel import Executor
            executor = workers
            if not isinstance(executor, Executor):
                executor = Executor(workers=int(workers)) if int(workers) > 1 else None
                own = executor
            if executor is not None and executor.distributed and \
                    (len(datasets) > 1 or options.method == 'forward'):
                from ddmr_twin.calibration.remote import scatter
                remote = scatter(executor, datasets, options.method)
        if remote is not None:
            # the data stay on the workers: the excitation statistics are computed there,
            # and every evaluation (the refits without what is not identified too) goes
            # through the remote problem
            problem = remote.problem(robot, parameters, options, progress)
            return _calibrate(problem, remote.summaries, robot, parameters, options,
                              remote.excitation(robot))
        problem = Problem(datasets, robot, parameters, options, progress)
        return _calibrate(problem, datasets, robot, parameters, options)
    finally:
        if own is not None:
            own.close()


def _calibrate(problem, datasets, robot, parameters, options,
               excitation: list | None = None) -> CalibrationResult:
    """
    Fit with ``problem`` (here or on the workers); ``datasets``: their data or summaries.

    ``excitation``: the :func:`excitation_statistics` of each dataset where the datasets
    are elsewhere (None: computed from ``datasets``).
    """
    warnings: list = []
    for dataset in datasets:
        warnings.extend(f'{dataset.source}: {w}' for w in dataset.warnings)
    warnings.extend(excitation_warnings(datasets if excitation is None else excitation, robot,
                                        [p.key for p in parameters]))
    unit = 'rad/s' if options.method == 'forward' else 'N'
    u0 = np.array([p.initial for p in parameters]) / problem.scale
    low = np.array([p.low for p in parameters]) / problem.scale
    high = np.array([p.high for p in parameters]) / problem.scale
    sigma0, size = problem.robust_scale(u0)
    if size <= len(parameters):
        raise CalibrationError(f'only {size} residuals for {len(parameters)} parameters')
    # what moves the residuals at all: the norm of each Jacobian column (one round)
    vectors, dx = perturbed_vectors(u0, relative_steps(u0, high), np.arange(u0.size))
    column = np.sqrt(np.diag(problem.normal(u0, vectors, dx, 1.0, 'linear', 1.0).hessian))
    strongest = float(column.max()) if column.size else 0.0
    active = column > 1e-7 * max(strongest, 1e-300)
    if strongest == 0.0:
        active[:] = False
    notes = {}
    for j, parameter in enumerate(parameters):
        if not active[j]:
            notes[j] = no_effect_reason(parameter.key, datasets)
            warnings.append(f'{parameter.key}: {notes[j]}; left unchanged')
    if not active.any():
        raise CalibrationError('none of the parameters has any effect on the residuals of '
                               'these logs: ' + '; '.join(f'{parameters[j].key}: {notes[j]}'
                                                          for j in notes))
    # fit, then leave out what the logs cannot determine and fit the rest again (once per
    # round; a parameter once found not identified stays at its initial value)
    first = solved = None
    unidentified: dict = {}         # parameter index -> note
    while True:
        index = np.array([j for j in np.flatnonzero(active) if j not in unidentified],
                         dtype=int)
        if index.size == 0:
            solved = None
            break
        solved = solve(problem, u0, low, high, index, sigma0, options)
        if first is None:
            first = solved
        found = not_identified(parameters, solved, index, low, high, problem.scale)
        if not found:
            break
        unidentified.update(found)
    u_fit = u0.copy() if solved is None else solved.u
    rows = []
    values = problem.values(u_fit)
    for j, parameter in enumerate(parameters):
        if not active[j]:
            rows.append(ParameterResult(parameter.key, parameter.initial, parameter.initial,
                                        (math.nan, math.nan), False, notes[j]))
            continue
        if j in unidentified:
            note = unidentified[j]
            warnings.append(f'{parameter.key}: {note}; left unchanged')
            rows.append(ParameterResult(parameter.key, parameter.initial, math.nan,
                                        (math.nan, math.nan), False, note))
            continue
        a = int(np.flatnonzero(solved.index == j)[0])
        half = solved.quantile * solved.sd[a] * problem.scale[j]
        fitted = float(values[j])
        note = ''
        if fitted != 0.0 and half > RELATIVE_CI_WARN * abs(fitted):
            note = 'poorly identified (95 % interval wider than +-25 %)'
            warnings.append(f'{parameter.key}: {note}{weak_reason(parameter.key, ": ")}')
        at_bound = abs(u_fit[j] - low[j]) < 1e-9 * max(1.0, abs(low[j])) or \
            abs(u_fit[j] - high[j]) < 1e-9 * max(1.0, abs(high[j]))
        if at_bound:
            note = (note + '; ' if note else '') + 'at the bound of its valid range'
            warnings.append(f'{parameter.key}: fitted value {fitted:.6g} is at the bound of '
                            'its valid range')
        rows.append(ParameterResult(parameter.key, parameter.initial, fitted,
                                    (fitted - half, fitted + half), True, note))
    # the correlations of the first fit (all parameters), for the report and the warnings
    correlation = first.correlation
    first_keys = [parameters[j].key for j in first.index]
    for a in range(first.index.size):
        for b in range(a + 1, first.index.size):
            rho = correlation[a, b]
            if abs(rho) > CORRELATION_REJECT:
                continue        # reported as not identified, with what would separate them
            if abs(rho) > CORRELATION_WARN:
                warnings.append(f'{first_keys[a]} and {first_keys[b]} are strongly '
                                f'correlated (rho = {rho:+.3f}): these logs determine a '
                                'combination of them, not each')
    robot_fit, scales = apply(robot, parameters, values)
    before, per = problem.squares([u0, u_fit])     # one round
    rms_before, rms_after = rms(before), rms(per)
    if rms_after > 0.8 * rms_before:
        warnings.append(f'the RMS residual fell only from {rms_before:.4g} to {rms_after:.4g}: '
                        'the initial values were right already, or these parameters do not '
                        'explain the mismatch (do others differ, or the slope and heading?)')
    return CalibrationResult(
        options.method, unit, tuple(rows), rms_before, rms_after,
        rms_per_column(before), rms_per_column(per), int(sum(rows for _, rows in per)),
        correlation, tuple(warnings), problem.evaluations, robot_fit, scales)


def residual_rms(datasets, robot: RobotParameters, scales: tuple,
                 options: FitOptions = FitOptions()) -> float:
    """
    RMS residual of ``robot`` on the datasets, as the fit defines it.

    The CLI evaluates it for the robot file it is about to write: it must reproduce the RMS
    the fit reports. ``datasets``: :class:`Dataset` objects, or bags kept on Dask workers
    (:class:`~ddmr_twin.calibration.remote.RemoteData`: evaluated there, one round).
    """
    if hasattr(datasets, 'squares'):
        return rms(datasets.squares(robot, scales, options))
    windows = [shooting_windows(d, robot, options) for d in datasets] \
        if options.method == 'forward' else None
    return rms([sums_of_squares(r) for r in
                dataset_residuals(datasets, windows, robot, scales, options.method)])


def _finite(value):
    """Return a float for JSON, None where there is no value (NaN: not identified)."""
    value = float(value)
    return value if math.isfinite(value) else None


__all__ = ['block_labels', 'block_length', 'calibrate', 'CalibrationResult', 'Dataset',
           'excitation_statistics', 'excitation_warnings', 'ExcitationStatistics',
           'fit_parameters', 'FitOptions', 'FitParameter', 'forward_residual',
           'inverse_forces', 'inverse_residual', 'measured_torque', 'METHODS', 'motion',
           'ParameterResult', 'prepare', 'residual_rms', 'resolve_terrain', 'shooting_windows',
           'TORQUE_SCALE_KEYS', 'current_from_wheel_torque', 'wheel_torque_from_current']
