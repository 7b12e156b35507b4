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
The least-squares problem over many datasets and its finite-difference Jacobian.

:class:`Problem` maps a scaled parameter vector to the stacked residuals of every dataset
(:mod:`ddmr_twin.calibration.remote` holds the same problem on Dask workers, next to their
data); :func:`jacobian` evaluates all p + 1 vectors of one forward-difference Jacobian in
one round. :func:`block_length` / :func:`block_labels` cut the samples into the blocks of
the cluster-robust covariance.
"""

from __future__ import annotations

from typing import Sequence

from ddmr_twin.calibration.dataset import Dataset, FitOptions
from ddmr_twin.calibration.parameters import apply
from ddmr_twin.calibration.residuals import forward_residual, inverse_residual, shooting_windows
import numpy as np


def block_length(durations: Sequence[float], options: FitOptions) -> float:
    """
    Length [s] of the blocks of the cluster-robust covariance, for logs of ``durations``.

    Blocks are ``options.block`` seconds long, shorter (down to 1 s) when the logs hold
    fewer than ``options.min_blocks`` of them: the cluster-robust covariance needs many
    blocks, and residuals decorrelate within the smoothing window (0.3 s).
    """
    total = sum(float(d) for d in durations)
    return min(options.block, max(1.0, total / options.min_blocks))


def block_labels(dataset: Dataset, windows, length: float, index: int) -> np.ndarray:
    """Block label of every residual of one dataset (``windows``: the forward method's)."""
    if windows is not None:
        rows = (windows.starts[:, None] + np.arange(windows.length)[None, :])[windows.mask]
    else:
        rows = np.flatnonzero(dataset.mask)
    block = np.floor(dataset.time[rows] / length).astype(np.int64)
    return np.repeat(block + index * 10_000_000, 2)


class Problem:
    """Residuals of every dataset for a vector of normalised parameters, in this process."""

    def __init__(self, datasets, robot, parameters, options, progress=None, windows=None):
        self.datasets = datasets
        self.robot = robot
        self.parameters = parameters
        self.options = options
        self.scale = np.array([p.scale for p in parameters])
        self.evaluations = 0
        self.progress = progress
        self.windows = windows
        if options.method == 'forward' and windows is None:
            self.windows = [shooting_windows(d, robot, options) for d in datasets]

    def groups(self) -> np.ndarray:
        """Block label of every residual (:func:`block_length`, :func:`block_labels`)."""
        length = block_length([d.time[-1] for d in self.datasets], self.options)
        windows = self.windows if self.options.method == 'forward' else \
            [None] * len(self.datasets)
        return np.concatenate([block_labels(d, w, length, i) for i, (d, w)
                               in enumerate(zip(self.datasets, windows))])

    def values(self, u):
        return np.asarray(u) * self.scale

    def many(self, us) -> list:
        """Residuals per dataset of each parameter vector of ``us`` (one round)."""
        out = []
        for u in us:
            self.evaluations += 1
            if self.progress is not None:
                self.progress(self.evaluations)
            out.append(self.local(u))
        return out

    def per_dataset(self, u) -> list:
        return self.many([u])[0]

    def local(self, u) -> list:
        robot, scales = apply(self.robot, self.parameters, self.values(u))
        if self.options.method == 'forward':
            return [forward_residual(d, robot, scales, w)
                    for d, w in zip(self.datasets, self.windows)]
        return [inverse_residual(d, robot, scales) for d in self.datasets]

    def __call__(self, u) -> np.ndarray:
        return np.concatenate([r.ravel() for r in self.per_dataset(u)])


def _flat(parts: list) -> np.ndarray:
    return np.concatenate([r.ravel() for r in parts])


def _steps(u: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """
    Forward-difference steps: scipy's ``2-point`` rule (``least_squares`` default).

    ``sqrt(eps) max(1, |u|)``, with the sign of u, turned round where it would leave the
    bounds (or cut to the room there is) as ``scipy.optimize._numdiff`` does: the fit takes
    the same path as with ``jac='2-point'``, with all columns in one round.
    """
    sign = (u >= 0).astype(float) * 2 - 1
    h = np.finfo(float).eps ** 0.5 * sign * np.maximum(1.0, np.abs(u))
    lower, upper = u - low, high - u
    x = u + h
    violated = (x < low) | (x > high)
    fitting = np.abs(h) <= np.maximum(lower, upper)
    h[violated & fitting] *= -1
    forward = (upper >= lower) & ~fitting
    h[forward] = upper[forward]
    backward = (upper < lower) & ~fitting
    h[backward] = -lower[backward]
    return h


def jacobian(problem, u: np.ndarray, low: np.ndarray, high: np.ndarray,
             r0: np.ndarray | None = None, columns: np.ndarray | None = None,
             divide: float = 1.0, relative_step: float | None = 1e-4) -> tuple:
    """
    Forward-difference Jacobian of the residuals (/ ``divide``) in the normalised parameters.

    Steps of ``relative_step`` max(1, |u|) (backwards at the upper bound), or with None
    scipy's rule (:func:`_steps`). All the vectors (u itself unless ``r0`` is given, and
    one per column) go to ``problem.many`` at once: one round trip to the workers for the
    whole Jacobian.
    """
    columns = np.arange(u.size) if columns is None else np.asarray(columns)
    if relative_step is None:
        h = _steps(u, low, high)
    else:
        h = relative_step * np.maximum(1.0, np.abs(u))
        h = np.where(u + h <= high, h, -h)
    vectors = [] if r0 is not None else [u.copy()]
    for j in columns:
        uj = u.copy()
        uj[j] = u[j] + h[j]
        vectors.append(uj)
    replies = [_flat(parts) / divide for parts in problem.many(vectors)]
    if r0 is None:
        r0 = replies.pop(0)
    jac = np.empty((r0.size, columns.size))
    for c, (j, r) in enumerate(zip(columns, replies)):
        # scipy's rule divides by the step as represented (x + h - x), the other by h
        dx = vectors[-columns.size + c][j] - u[j] if relative_step is None else h[j]
        jac[:, c] = (r - r0) / dx
    return r0, jac
