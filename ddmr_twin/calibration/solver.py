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
The solve: bounded robust least squares, the sandwich covariance, what is identified.

:func:`solve` runs ``scipy.optimize.least_squares`` in scaled parameters and returns the
cluster-robust (sandwich) covariance over blocks with Student's t for the number of blocks.
:func:`not_identified` names the parameters the data cannot tell apart: a pair with
``|rho| > CORRELATION_REJECT``, or an interval wider than the parameter's range or than
``RELATIVE_CI_REJECT`` of its value; they are left unchanged and reported with the reason
and with what data would separate them.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from ddmr_twin.calibration.problem import jacobian
import numpy as np

CORRELATION_WARN = 0.95         # |rho| above: the pair is reported as strongly correlated
CORRELATION_REJECT = 0.99       # |rho| above: neither is identified, both left unchanged
RELATIVE_CI_WARN = 0.25         # 95 % half-width above this fraction: poorly identified
RELATIVE_CI_REJECT = 0.5        # above this (or wider than the range): not identified


@dataclass
class Solution:
    """One least-squares fit of the parameters ``index`` (the others at their initials)."""

    index: np.ndarray
    u: np.ndarray               # all normalised parameters at the solution
    sd: np.ndarray              # standard deviations of the fitted ones (normalised)
    correlation: np.ndarray
    quantile: float             # Student's t for the 95 % interval


def solve(problem, u0, low, high, index, sigma0, options) -> Solution:
    from scipy.optimize import least_squares

    def full(ua):
        u = u0.copy()
        u[index] = ua
        return u

    last: list = [None, None]       # the last vector least_squares evaluated, its residuals

    def scaled(ua):
        r = problem(full(ua)) / sigma
        last[:] = [np.array(ua), r]
        return r

    def scaled_jacobian(ua):
        # least_squares asks for the Jacobian where it evaluated last: reuse those residuals
        r0 = last[1] if last[0] is not None and np.array_equal(last[0], ua) else None
        _, jac_a = jacobian(problem, full(ua), low, high, r0, columns=index, divide=sigma,
                            relative_step=None)
        return jac_a

    ua = u0[index]
    for _ in range(2):      # the second pass re-scales the robust loss to the fitted noise
        sigma = sigma0
        last[:] = [None, None]
        solution = least_squares(scaled, ua, jac=scaled_jacobian,
                                 bounds=(low[index], high[index]),
                                 loss=options.loss, f_scale=options.loss_scale,
                                 x_scale=1.0, max_nfev=options.max_evaluations,
                                 method='trf', ftol=options.tolerance,
                                 xtol=options.tolerance, gtol=options.tolerance)
        ua = solution.x
        r = problem(full(ua))
        sigma0 = max(1.4826 * float(np.median(np.abs(r - np.median(r)))), 1e-12)
        if abs(sigma0 / sigma - 1.0) < 0.25:
            break           # the loss was scaled right already: no second pass needed
    u_fit = full(ua)
    r1_, jac = jacobian(problem, u_fit, low, high, r)
    ja = jac[:, index]
    z = r1_ / sigma0
    c = options.loss_scale
    weights = 1.0 / np.sqrt(1.0 + (z / c) ** 2) if options.loss == 'soft_l1' else np.ones_like(z)
    # cluster-robust (sandwich) covariance over blocks of a few seconds: residuals
    # of smoothed signals are correlated sample to sample, and a systematic misfit is
    # correlated with the regressors; both widen the interval, as they should
    groups = problem.groups()
    hessian = ja.T @ (weights[:, None] * ja)
    score = ja * (weights * r1_)[:, None]
    labels, inverse_index = np.unique(groups, return_inverse=True)
    block_scores = np.zeros((labels.size, index.size))
    np.add.at(block_scores, inverse_index, score)
    meat = block_scores.T @ block_scores * (labels.size / max(labels.size - 1, 1))
    bread = np.linalg.pinv(hessian)
    covariance = bread @ meat @ bread
    # few blocks: Student's t with (blocks - 1) degrees of freedom instead of 1.96
    from scipy.special import stdtrit
    quantile = float(stdtrit(max(labels.size - 1, 1), 0.975))
    sd = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    with np.errstate(invalid='ignore', divide='ignore'):
        correlation = covariance / np.outer(sd, sd)
    correlation = np.nan_to_num(correlation)
    # the information matrix itself: a pair the data cannot tell apart has a (nearly)
    # singular Hessian, whatever the sandwich's meat says
    with np.errstate(invalid='ignore', divide='ignore'):
        h_sd = np.sqrt(np.clip(np.diag(bread), 0.0, None))
        h_corr = np.nan_to_num(bread / np.outer(h_sd, h_sd))
    correlation = np.where(np.abs(h_corr) > np.abs(correlation), h_corr, correlation)
    np.fill_diagonal(correlation, 1.0)
    return Solution(index, u_fit, sd, correlation, quantile)


def not_identified(parameters, solved: Solution, index, low, high, scale) -> dict:
    """Return the parameters of one fit that the logs do not determine -> their note."""
    found = {}
    keys = [parameters[j].key for j in index]
    for a in range(index.size):
        for b in range(a + 1, index.size):
            rho = solved.correlation[a, b]
            if abs(rho) > CORRELATION_REJECT:
                why = (f'not identified: cannot be told apart from {{other}} in these logs '
                       f'(rho = {rho:+.3f}); {_separating_data(keys[a], keys[b])}')
                found.setdefault(int(index[a]), why.format(other=keys[b]))
                found.setdefault(int(index[b]), why.format(other=keys[a]))
    for a, j in enumerate(index):
        j = int(j)
        if j in found:
            continue
        half = solved.quantile * solved.sd[a] * scale[j]
        fitted = float(solved.u[j] * scale[j])
        span = (high[j] - low[j]) * scale[j]
        if math.isfinite(span) and 2.0 * half > span:
            found[j] = ('not identified by these logs (95 % interval wider than the valid '
                        f'range){weak_reason(parameters[j].key, "; ")}')
        elif fitted != 0.0 and half > RELATIVE_CI_REJECT * abs(fitted):
            found[j] = ('not identified by these logs (95 % interval wider than +-50 %)'
                        f'{weak_reason(parameters[j].key, "; ")}')
    return found


def _separating_data(a: str, b: str) -> str:
    """Say what kind of drive would tell the parameters ``a`` and ``b`` apart."""
    names = (a.split('.')[-1], b.split('.')[-1])

    def has(word):
        return any(word in name for name in names)
    if has('no_load_current') and has('rolling_resistance'):
        return ('both oppose the motion with a constant force on flat ground (I0 sgn(omega) '
                'and k1 N sgn(v)); drives that change the normal load N separate them: '
                'slopes driven with heading changes (up, down and across), load changes')
    if has('torque_constant') or has('drivetrain_efficiency'):
        return ('drives with a wide range of torques (accelerations and slopes, motoring '
                'and braking) separate them')
    if has('scrub_torque_scale') and has('friction_coefficient'):
        return 'they enter only as a product (the scrub torques M1, M2): fit one of them'
    return ('drives that excite them differently separate them (accelerations, turns and '
            'spins, slopes with heading changes, load changes)')


def no_effect_reason(key: str, datasets) -> str:
    if key.startswith('motor.') and all(d.torque_source == 'effort' for d in datasets):
        return ('no effect: the logs give wheel torque directly (JointState effort), not '
                'motor current, so the motor parameters do not enter (fit a per-wheel '
                'torque_scale_left/right instead)')
    if key in ('body.yaw_inertia',):
        return 'no effect: the logs have no yaw acceleration (straight driving only)'
    return 'no effect on the residuals of these logs'


def weak_reason(key: str, separator: str) -> str:
    hints = {
        'body.yaw_inertia': 'little yaw acceleration in these logs (drive turns and spins)',
        'drive_wheels.scrub_torque_scale': 'little turning in these logs',
        'drive_wheels.friction_coefficient': 'little turning in these logs (it enters '
                                             'through the scrub torques M1, M2)',
        'casters.relaxation_angle': 'few caster swivels (curvature changes) in these logs',
    }
    return separator + hints[key] if key in hints else ''
