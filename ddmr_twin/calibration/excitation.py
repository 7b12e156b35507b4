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
Is there enough of the motion the fitted parameters need? Warnings before the fit.

Counts the usable samples and measures the excitation (speed, acceleration, turn rate) that
each fitted parameter needs, and warns when the data cover too little of it.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from ddmr_twin.calibration.dataset import Dataset, motion
from ddmr_twin.config import RobotParameters
import numpy as np

MIN_SAMPLES = 200              # fewer usable samples than this: a warning
MIN_USED_FRACTION = 0.1         # a smaller share of the samples usable: a warning
#: what a parameter needs to be seen: (motion, p90 threshold, unit, what to drive)
EXCITATION = {
    'body.yaw_inertia': ('yaw acceleration', 0.1, 'rad/s^2', 'turns and spins that start '
                         'and stop'),
    'body.mass': ('acceleration', 0.1, 'm/s^2', 'accelerations and braking'),
    'drive_wheels.inertia': ('acceleration', 0.1, 'm/s^2', 'accelerations and braking'),
    'motor.torque_constant': ('acceleration', 0.1, 'm/s^2', 'accelerations, braking and '
                              'slopes'),
    'motor.drivetrain_efficiency': ('acceleration', 0.1, 'm/s^2', 'accelerations, braking '
                                    'and slopes'),
    'drive_wheels.scrub_torque_scale': ('yaw rate', 0.1, 'rad/s', 'turns and spins'),
    'drive_wheels.friction_coefficient': ('yaw rate', 0.1, 'rad/s', 'turns and spins'),
    'casters.relaxation_angle': ('yaw rate', 0.1, 'rad/s', 'curvature changes'),
}


def _excitation_thresholds() -> dict:
    """Per motion of :data:`EXCITATION`, the thresholds some parameter needs."""
    out: dict = {}
    for what, threshold, _, _ in EXCITATION.values():
        out.setdefault(what, set()).add(threshold)
    return {what: sorted(values) for what, values in out.items()}


@dataclass(frozen=True)
class ExcitationStatistics:
    """
    What one dataset holds of the motions the parameters need, in mergeable numbers.

    ``counts[what][t]``: (usable samples, how many reach ``t``, the largest value below
    ``t``, the smallest value that reaches it) of the magnitude of motion ``what``: enough
    to decide exactly whether the 90th percentile over all datasets together reaches ``t``
    (and to give it where it lies between those two values), wherever the datasets are.
    """

    samples: int
    used: int
    counts: dict


def excitation_statistics(dataset: Dataset, robot: RobotParameters) -> ExcitationStatistics:
    """Return the :class:`ExcitationStatistics` of one dataset (run where its data are)."""
    v, w, vd, wd = motion(dataset, robot)
    mask = dataset.mask
    values = {'acceleration': np.abs(vd[mask]), 'yaw acceleration': np.abs(wd[mask]),
              'yaw rate': np.abs(w[mask])}
    counts = {}
    for what, thresholds in _excitation_thresholds().items():
        x = values[what]
        counts[what] = {}
        for t in thresholds:
            below, above = x[x < t], x[x >= t]
            counts[what][t] = (int(x.size), int(above.size),
                               float(below.max()) if below.size else -math.inf,
                               float(above.min()) if above.size else math.inf)
    return ExcitationStatistics(int(dataset.time.size), int(mask.sum()), counts)


def _p90_below(parts: list, t: float) -> tuple:
    """
    Tell whether the 90th percentile is below ``t`` (and its value where known).

    Exactly as ``np.quantile(all values, 0.9) < t``: with n values sorted, c of them >= t,
    the percentile interpolates the values k = floor(0.9 (n - 1)) and k + 1; it is below t
    when value k + 1 is (c < n - k - 1), not when value k reaches t (c > n - k - 1), and in
    between it lies between the largest value below t and the smallest that reaches it.
    """
    n = sum(p[0] for p in parts)
    if n == 0:
        return True, 0.0
    c = sum(p[1] for p in parts)
    virtual = 0.9 * (n - 1)
    k = int(math.floor(virtual))
    if k + 1 > n - 1:
        if c == 0:
            return True, max(p[2] for p in parts)       # the largest value, below t
        return False, None
    if c < n - k - 1:
        return True, None
    if c > n - k - 1:
        return False, None
    a = max(p[2] for p in parts)
    b = min(p[3] for p in parts)
    g = virtual - k
    q = b - (b - a) * (1.0 - g) if g >= 0.5 else a + (b - a) * g     # numpy's lerp
    return q < t, q


def excitation_warnings(datasets, robot: RobotParameters, keys) -> list:
    """
    Warnings when the usable samples are few, or cover little of what the keys need.

    The usable samples are those of the inverse fit (moving, settled, no gaps or non-finite
    torques); 97 % standstill leaves a handful, and an interval computed from them rests
    on little. Per parameter the 90th percentile of the motion it needs (yaw acceleration
    for the yaw inertia, acceleration for masses, yaw rate for scrub torques) over those
    samples must reach a minimum. ``datasets``: :class:`Dataset` objects, or their
    :class:`ExcitationStatistics` (computed on the workers that hold the data).
    """
    stats = [d if isinstance(d, ExcitationStatistics) else excitation_statistics(d, robot)
             for d in datasets]
    out = []
    total = sum(s.samples for s in stats)
    used = sum(s.used for s in stats)
    if used < MIN_SAMPLES or used < MIN_USED_FRACTION * total:
        out.append(f'only {used} of {total} samples are usable (the rest at standstill, in '
                   'gaps, settling casters or non-finite): the intervals rest on little '
                   'data; drive more (straight runs, turns, accelerations)')
    for key in keys:
        need = EXCITATION.get(key)
        if need is None:
            continue
        what, threshold, unit, drive = need
        parts = [s.counts[what][threshold] for s in stats]
        below, value = _p90_below(parts, threshold)
        if below:
            n = sum(p[0] for p in parts)
            share = 100.0 * sum(p[1] for p in parts) / n if n else 0.0
            seen = f'90th percentile {value:.3g} {unit}' if value is not None else \
                f'90th percentile below it, {share:.3g} % of them reach it'
            out.append(f'{key}: little {what} in the usable samples ({seen}; needs '
                       f'{threshold:g} {unit}): drive {drive}')
    return out
