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

:func:`solve` minimises the robust cost (soft_l1 by default) in scaled parameters within
their valid ranges with a Levenberg-Marquardt iteration on the normal equations
(:func:`levenberg_marquardt`): the problem hands it the cost of a trial vector and, at an
accepted one, J^T W f and J^T W J of a forward-difference Jacobian
(:mod:`ddmr_twin.calibration.problem`), so that a fit on Dask workers moves a few numbers
per round, not the residuals. It returns the cluster-robust (sandwich) covariance over
blocks with Student's t for the number of blocks. :func:`not_identified` names the
parameters the data cannot tell apart: a pair with ``|rho| > CORRELATION_REJECT``, or an
interval wider than the parameter's range or than ``RELATIVE_CI_REJECT`` of its value; they
are left unchanged and reported with the reason and with what data would separate them.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from ddmr_twin.calibration.problem import check_loss, perturbed_vectors, relative_steps
import numpy as np

CORRELATION_WARN = 0.95         # |rho| above: the pair is reported as strongly correlated
CORRELATION_REJECT = 0.99       # |rho| above: neither is identified, both left unchanged
RELATIVE_CI_WARN = 0.25         # 95 % half-width above this fraction: poorly identified
RELATIVE_CI_REJECT = 0.5        # above this (or wider than the range): not identified
DAMPING_START = 1e-3            # Levenberg-Marquardt: the first damping (of diag J^T W J)
DAMPING_LIMIT = 1e12            # beyond this no step lowers the cost: the search stops


@dataclass
class Solution:
    """One least-squares fit of the parameters ``index`` (the others at their initials)."""

    index: np.ndarray
    u: np.ndarray               # all normalised parameters at the solution
    sd: np.ndarray              # standard deviations of the fitted ones (normalised)
    correlation: np.ndarray
    quantile: float             # Student's t for the 95 % interval


def _embed(u0: np.ndarray, index: np.ndarray, ua: np.ndarray) -> np.ndarray:
    """Return ``u0`` with the fitted parameters ``index`` set to ``ua``."""
    u = u0.copy()
    u[index] = ua
    return u


def levenberg_marquardt(problem, u0, low, high, index, sigma, options) -> np.ndarray:
    """
    Minimise the robust cost of ``problem`` over the parameters ``index``; the solution.

    The cost is 0.5 c^2 sum rho((r / sigma / c)^2) (``options.loss``, c =
    ``options.loss_scale``). A step solves (H + lambda diag H) d = -g with the problem's
    g = J^T W f and H = J^T W J; a parameter at a bound whose gradient points outwards is
    held there, and a step that would leave the range is cut at it. A step that lowers the
    cost is taken and lambda shrinks by the gain ratio (Nielsen's rule), else lambda grows.
    It stops when a well-predicted step lowers the cost by less than ``options.tolerance``
    of it, a step is shorter than ``tolerance`` (``tolerance`` + |u|), the largest gradient
    component is below ``tolerance``, or after ``options.max_evaluations`` trial vectors.
    """
    loss, c, tol = options.loss, options.loss_scale, options.tolerance

    def normal_at(ua):
        # one round: the Jacobian's vectors (the residuals at ua are reused where they are)
        u = _embed(u0, index, ua)
        vectors, dx = perturbed_vectors(u, relative_steps(u, high), index)
        return problem.normal(u, vectors, dx, sigma, loss, c)

    lower, upper = low[index], high[index]
    ua = np.clip(u0[index], lower, upper)
    normal = normal_at(ua)
    cost = normal.cost
    damping, growth = DAMPING_START, 2.0
    trials = 1
    while trials < options.max_evaluations and damping < DAMPING_LIMIT:
        g, hessian = normal.gradient, normal.hessian
        held = ((ua <= lower) & (g > 0)) | ((ua >= upper) & (g < 0))
        free = ~held
        if not free.any() or float(np.max(np.abs(g[free]))) < tol:
            break
        diagonal = np.diag(hessian)[free]
        diagonal = np.maximum(diagonal, 1e-12 * max(float(diagonal.max()), 1e-300))
        step = np.zeros_like(ua)
        try:
            step[free] = -np.linalg.solve(hessian[np.ix_(free, free)] +
                                          damping * np.diag(diagonal), g[free])
        except np.linalg.LinAlgError:
            damping, growth = damping * growth, growth * 2.0
            continue
        trial = np.clip(ua + step, lower, upper)
        step = trial - ua
        if np.linalg.norm(step) <= tol * (tol + np.linalg.norm(ua)):
            break
        predicted = -(g @ step + 0.5 * step @ hessian @ step)
        [new_cost] = problem.costs([_embed(u0, index, trial)], sigma, loss, c)
        trials += 1
        actual = cost - new_cost
        if math.isfinite(new_cost) and actual > 0.0 and predicted > 0.0:
            ratio = actual / predicted
            ua, cost = trial, new_cost
            damping *= max(1.0 / 3.0, 1.0 - (2.0 * ratio - 1.0) ** 3)
            growth = 2.0
            if (ratio > 0.25 and actual < tol * (cost + actual)) or \
                    np.linalg.norm(step) < tol * (tol + np.linalg.norm(ua)):
                break
            normal = normal_at(ua)
        else:
            damping, growth = damping * growth, growth * 2.0
    return ua


def solve(problem, u0, low, high, index, sigma0, options) -> Solution:
    """
    Fit the parameters ``index`` from ``u0``; the solution, its covariance and correlations.

    The robust loss is scaled by the residuals' noise: ``sigma0`` at the start, and once
    more from the residuals of the first solution if that differs by more than 25 %.
    """
    check_loss(options.loss)
    ua = u0[index]
    for _ in range(2):      # the second pass re-scales the robust loss to the fitted noise
        sigma = sigma0
        ua = levenberg_marquardt(problem, _embed(u0, index, ua), low, high, index, sigma,
                                 options)
        sigma0, _ = problem.robust_scale(_embed(u0, index, ua))
        if abs(sigma0 / sigma - 1.0) < 0.25:
            break           # the loss was scaled right already: no second pass needed
    u_fit = _embed(u0, index, ua)
    # cluster-robust (sandwich) covariance over blocks of a few seconds: residuals
    # of smoothed signals are correlated sample to sample, and a systematic misfit is
    # correlated with the regressors; both widen the interval, as they should
    vectors, dx = perturbed_vectors(u_fit, relative_steps(u_fit, high), index)
    pieces = problem.sandwich(u_fit, vectors, dx, sigma0, options.loss, options.loss_scale)
    blocks = pieces.labels.size
    meat = pieces.scores.T @ pieces.scores * (blocks / max(blocks - 1, 1))
    bread = np.linalg.pinv(pieces.hessian)
    covariance = bread @ meat @ bread
    # few blocks: Student's t with (blocks - 1) degrees of freedom instead of 1.96
    from scipy.special import stdtrit
    quantile = float(stdtrit(max(blocks - 1, 1), 0.975))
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
