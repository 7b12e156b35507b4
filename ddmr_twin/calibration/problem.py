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
The least-squares problem over many datasets, reduced where its data are.

:class:`Problem` maps a scaled parameter vector to the residuals of every dataset
(:mod:`ddmr_twin.calibration.remote` holds the same problem on Dask workers, next to their
data). The solver needs little of them: the robust cost of a trial vector
(:meth:`Problem.costs`), and at an accepted one the normal equations of the
finite-difference Jacobian, J^T W f and J^T W J, with W the robust loss's weights
(:meth:`Problem.normal`, all the Jacobian's vectors in one round), and at the solution the
sandwich covariance's pieces, J^T W J and the scores summed per block
(:meth:`Problem.sandwich`). Each is summed per unit (a dataset, or a part of one's shooting
windows) where the residuals are, and the units' sums are added in dataset order: a round
to the workers carries parameter vectors out and a few numbers per unit back, never the
residuals, and the sums are the same wherever the units were evaluated.
:func:`block_length` / :func:`block_labels` cut the samples into the blocks of the
cluster-robust covariance.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import reduce
import math
from typing import Callable, Sequence

from ddmr_twin.calibration import selection
from ddmr_twin.calibration.dataset import Dataset, FitOptions
from ddmr_twin.calibration.parameters import apply
from ddmr_twin.calibration.residuals import forward_residual, inverse_residual, shooting_windows
from ddmr_twin.errors import CalibrationError
import numpy as np

LOSSES = ('soft_l1', 'linear')      # robust losses of the fit, as least_squares names them
# finite-difference step of every Jacobian (the screen, the fit, the covariance), relative to
# max(1, |u|): the forward model's residuals are smooth only piecewise (sgn(v) of the rolling
# resistance near standstill, caster swivels), and steps near sqrt(eps) (scipy's rule) pick
# up their jumps: on 20 bags of 5 minutes the forward fit did not move off its start
RELATIVE_STEP = 1e-4
DATASET_LABELS = 10_000_000     # block labels of dataset i start at i x this (a range each)


def check_loss(loss: str) -> None:
    """Raise CalibrationError unless ``loss`` is one of :data:`LOSSES`."""
    if loss not in LOSSES:
        raise CalibrationError(f'loss {loss!r}: expected one of {", ".join(LOSSES)}')


def loss_weights(f: np.ndarray, loss: str, c: float) -> np.ndarray:
    """
    Return the robust loss's weights rho'(z), z = (f / c)^2, of scaled residuals ``f``.

    soft_l1: rho(z) = 2 (sqrt(1 + z) - 1), so rho' = 1 / sqrt(1 + z): residuals beyond
    about c count less (the weights of iteratively reweighted least squares).
    """
    if loss == 'linear':
        return np.ones_like(f)
    return 1.0 / np.sqrt(1.0 + (f / c) ** 2)


def loss_cost(f: np.ndarray, loss: str, c: float) -> float:
    """Return the robust cost 0.5 c^2 sum rho((f / c)^2) of scaled residuals ``f``."""
    if loss == 'linear':
        return 0.5 * float(np.dot(f, f))
    z = (f / c) ** 2
    # sqrt(1 + z) - 1 without the cancellation of small z
    return float(c * c * np.sum(z / (np.sqrt(1.0 + z) + 1.0)))


@dataclass
class Normal:
    """Sums over residuals f = r / sigma: the cost, J^T W f, J^T W J and their count."""

    cost: float
    gradient: np.ndarray        # (k,) J^T W f: the gradient of the cost
    hessian: np.ndarray         # (k, k) J^T W J: its Gauss-Newton Hessian
    count: int

    def __add__(self, other: 'Normal') -> 'Normal':
        return Normal(self.cost + other.cost, self.gradient + other.gradient,
                      self.hessian + other.hessian, self.count + other.count)


@dataclass
class Sandwich:
    """The sandwich covariance's pieces: J^T W J, and each block's summed scores J^T W r."""

    hessian: np.ndarray         # (k, k)
    labels: np.ndarray          # (blocks,) block labels, sorted
    scores: np.ndarray          # (blocks, k)

    @staticmethod
    def combine(pieces: Sequence['Sandwich']) -> 'Sandwich':
        """Add ``pieces`` in their order: the Hessians, and the scores of equal labels."""
        labels, where = np.unique(np.concatenate([p.labels for p in pieces]),
                                  return_inverse=True)
        scores = np.zeros((labels.size, pieces[0].scores.shape[1]))
        np.add.at(scores, where, np.concatenate([p.scores for p in pieces]))
        return Sandwich(total([p.hessian for p in pieces]), labels, scores)

    def shifted(self, offset: int) -> 'Sandwich':
        """Return these pieces with the block labels moved by ``offset`` (a dataset's range)."""
        return Sandwich(self.hessian, self.labels + offset, self.scores)


def _columns(r0: np.ndarray, perturbed: Sequence[np.ndarray], dx: Sequence[float]):
    """Forward-difference Jacobian columns of one unit's residuals (flattened)."""
    jac = np.empty((r0.size, len(perturbed)))
    for c, (r, d) in enumerate(zip(perturbed, dx)):
        jac[:, c] = (r.ravel() - r0) / d
    return jac


def unit_normal(r0: np.ndarray, perturbed: Sequence[np.ndarray], dx: Sequence[float],
                sigma: float, loss: str, c: float) -> Normal:
    """:class:`Normal` of one unit: residuals ``r0``, those of the perturbed vectors."""
    f0 = r0.ravel() / sigma
    jac = _columns(f0, [r / sigma for r in perturbed], dx)
    weighted = jac * loss_weights(f0, loss, c)[:, None]
    return Normal(loss_cost(f0, loss, c), weighted.T @ f0, weighted.T @ jac, f0.size)


def unit_sandwich(r0: np.ndarray, perturbed: Sequence[np.ndarray], dx: Sequence[float],
                  sigma: float, loss: str, c: float, labels: np.ndarray) -> Sandwich:
    """:class:`Sandwich` of one unit (unscaled residuals; weights of r / sigma)."""
    r = r0.ravel()
    jac = _columns(r, perturbed, dx)
    w = loss_weights(r / sigma, loss, c)
    blocks, where = np.unique(labels, return_inverse=True)
    scores = np.zeros((blocks.size, jac.shape[1]))
    np.add.at(scores, where, jac * (w * r)[:, None])
    return Sandwich((jac * w[:, None]).T @ jac, blocks, scores)


def perturbed_vectors(u: np.ndarray, h: np.ndarray, columns: np.ndarray) -> tuple:
    """Return the vectors u + h_j e_j of ``columns`` and their steps as represented."""
    vectors = []
    for j in columns:
        v = u.copy()
        v[j] = u[j] + h[j]
        vectors.append(v)
    return vectors, np.array([v[j] - u[j] for v, j in zip(vectors, columns)])


def relative_steps(u: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Return steps of :data:`RELATIVE_STEP` max(1, |u|), backwards where u + h > ``high``."""
    h = RELATIVE_STEP * np.maximum(1.0, np.abs(u))
    return np.where(u + h <= high, h, -h)


def total(items: Sequence):
    """Add ``items`` (floats, arrays, :class:`Normal`) in their order."""
    return reduce(lambda a, b: a + b, items)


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
    return np.repeat(block + index * DATASET_LABELS, 2)


class Reductions:
    """
    What the solver asks of a problem, one round each, whatever holds its units.

    A subclass gives :meth:`per_dataset` (run one of :class:`UnitProblem`'s ``unit_*``
    methods on every unit: its replies per dataset, the parts of a split dataset in part
    order), :meth:`durations` and ``options``; the sums are formed here, dataset by
    dataset in their order, the parts of each in theirs, so they are the same wherever the
    units were evaluated. It counts the model evaluations (one per parameter vector; a
    round at the vector just evaluated reuses its residuals and does not count it again).
    """

    options: FitOptions

    def __init__(self, progress: Callable[[int], None] | None = None) -> None:
        self.evaluations = 0
        self.progress = progress
        self._counted = None        # the last vector counted (as bytes)

    def per_dataset(self, name: str, *args) -> list:
        """Run ``unit_<name>`` on every unit: per dataset, its units' replies."""
        raise NotImplementedError

    def durations(self) -> list:
        """Length [s] of each dataset (for :func:`block_length`)."""
        raise NotImplementedError

    def count(self, us, base=None) -> None:
        """Count the evaluations of ``us`` (and of ``base`` unless it was the last one)."""
        n = len(us)
        if base is not None:
            key = np.asarray(base, dtype=float).tobytes()
            n += 0 if key == self._counted else 1
            self._counted = key
        elif n:
            self._counted = np.asarray(us[-1], dtype=float).tobytes()
        for _ in range(n):
            self.evaluations += 1
            if self.progress is not None:
                self.progress(self.evaluations)

    def costs(self, us, sigma: float, loss: str, c: float) -> list:
        """Return the robust cost of each vector of ``us`` (residuals / ``sigma``)."""
        self.count(us)
        per = self.per_dataset('costs', us, sigma, loss, c)
        return [total([total([unit[k] for unit in units]) for units in per])
                for k in range(len(us))]

    def normal(self, u, vectors, dx, sigma: float, loss: str, c: float) -> Normal:
        """:class:`Normal` at ``u`` with the Jacobian of ``vectors`` (steps ``dx``)."""
        self.count(vectors, base=u)
        return total([total(units) for units in
                      self.per_dataset('normals', u, vectors, dx, sigma, loss, c)])

    def sandwich(self, u, vectors, dx, sigma: float, loss: str, c: float) -> Sandwich:
        """:class:`Sandwich` at ``u``, each dataset's blocks a range of their own."""
        self.count(vectors, base=u)
        length = block_length(self.durations(), self.options)
        per = self.per_dataset('sandwiches', u, vectors, dx, sigma, loss, c, length)
        return Sandwich.combine([Sandwich.combine(units).shifted(i * DATASET_LABELS)
                                 for i, units in enumerate(per)])

    def squares(self, us) -> list:
        """Per vector of ``us``, per dataset: (sum of squared residuals per column, rows)."""
        self.count(us)
        per = self.per_dataset('squares', us)
        return [[combine_squares([unit[k] for unit in units]) for units in per]
                for k in range(len(us))]

    def robust_scale(self, u) -> tuple:
        """
        Return 1.4826 median |r - median r| of the residuals at ``u``, and their number.

        The robust loss's sigma, exact (``numpy.median``'s), from the holders' answers
        about their residuals (:mod:`ddmr_twin.calibration.selection`): a few rounds of a
        few kilobytes instead of the residuals.
        """
        self.count([], base=u)
        extents = [e for units in self.per_dataset('extents', u) for e in units]
        n = sum(e[0] for e in extents)
        if n == 0:
            return math.nan, 0
        lo, hi = min(e[1] for e in extents), max(e[2] for e in extents)
        if not (math.isfinite(lo) and math.isfinite(hi)):
            return math.nan, n

        def rounds(center):
            def count_round(requests):
                return selection.merge_counts(
                    [r for units in self.per_dataset('counts', u, center, requests)
                     for r in units])

            def value_round(chains):
                return selection.merge_values(
                    [r for units in self.per_dataset('values', u, center, chains)
                     for r in units])
            return count_round, value_round
        middle = selection.median(n, lo, hi, *rounds(None))
        deviation = selection.median(n, 0.0, max(hi - middle, middle - lo), *rounds(middle))
        return max(1.4826 * deviation, 1e-12), n


def dataset_residuals(datasets, windows, robot, scales, method: str) -> list:
    """Residuals of ``robot`` on each dataset by ``method`` (forward: on its ``windows``)."""
    if method == 'forward':
        return [forward_residual(d, robot, scales, w) for d, w in zip(datasets, windows)]
    return [inverse_residual(d, robot, scales) for d in datasets]


def sums_of_squares(r: np.ndarray) -> tuple:
    """Return the squared residuals ``r`` summed per column (wheel), and their rows."""
    return np.sum(r ** 2, axis=0), r.shape[0]


def combine_squares(pieces: Sequence[tuple]) -> tuple:
    """Add :func:`sums_of_squares` of the parts of one dataset, in their order."""
    return total([q for q, _ in pieces]), sum(rows for _, rows in pieces)


def rms(squares: list) -> float:
    """RMS of all the residuals, from :meth:`Reductions.squares` of one vector."""
    total_squares = sum(float(np.sum(s)) for s, _ in squares)
    values = sum(rows * np.size(s) for s, rows in squares)
    return math.sqrt(total_squares / values) if values else math.nan


def rms_per_column(squares: list) -> tuple:
    """RMS of each column (wheel) of the residuals, from :meth:`Reductions.squares`."""
    rows = sum(r for _, r in squares)
    column = total([s for s, _ in squares])
    return tuple(float(math.sqrt(v / rows)) if rows else math.nan for v in np.atleast_1d(column))


def _deviations(r: np.ndarray, center) -> np.ndarray:
    x = r.ravel()
    return x if center is None else np.abs(x - center)


class UnitProblem(Reductions):
    """
    Residuals split into units, evaluated in this process; every unit one dataset.

    A subclass gives :meth:`residuals` (per unit, of one parameter vector),
    :meth:`unit_labels` (the block label of every residual of each unit, from 0),
    :meth:`durations` and ``options`` (:class:`FitOptions`). The ``unit_*`` methods are what
    a Dask worker computes of its share (:mod:`ddmr_twin.calibration.remote`). The residuals
    of the last vector evaluated are kept: a Jacobian round at an accepted vector, and the
    robust scale at the solution, reuse them.
    """

    def __init__(self, progress: Callable[[int], None] | None = None) -> None:
        super().__init__(progress)
        self._last = None           # (vector as bytes, its residuals per unit)

    def residuals(self, u) -> list:
        """Residuals per unit of ``u``, computed afresh (what :meth:`local` keeps)."""
        raise NotImplementedError

    def unit_labels(self, length: float) -> list:
        """Block label of every residual of each unit (blocks of ``length`` seconds)."""
        raise NotImplementedError

    def per_dataset(self, name: str, *args) -> list:
        return [[reply] for reply in getattr(self, f'unit_{name}')(*args)]

    def many(self, us) -> list:
        """Residuals per unit of each parameter vector of ``us``."""
        self.count(us)
        return [self.local(u) for u in us]

    def local(self, u) -> list:
        """Residuals per unit of ``u``, kept until another vector is evaluated here."""
        key = np.asarray(u, dtype=float).tobytes()
        if self._last is None or self._last[0] != key:
            self._last = (key, self.residuals(u))
        return self._last[1]

    # --- per unit (what a worker computes of its share) -----------------------------------

    def unit_costs(self, us, sigma: float, loss: str, c: float) -> list:
        """Per unit, the cost of each vector of ``us``."""
        per_vector = [[loss_cost(r.ravel() / sigma, loss, c) for r in self.local(u)]
                      for u in us]
        return [list(unit) for unit in zip(*per_vector)]

    def unit_normals(self, u, vectors, dx, sigma: float, loss: str, c: float) -> list:
        """:class:`Normal` of each unit."""
        base = self.local(u)
        columns = [self.residuals(v) for v in vectors]
        return [unit_normal(r0, [col[q] for col in columns], dx, sigma, loss, c)
                for q, r0 in enumerate(base)]

    def unit_sandwiches(self, u, vectors, dx, sigma: float, loss: str, c: float,
                        length: float) -> list:
        """:class:`Sandwich` of each unit, its block labels its own (from 0)."""
        base = self.local(u)
        columns = [self.residuals(v) for v in vectors]
        return [unit_sandwich(r0, [col[q] for col in columns], dx, sigma, loss, c, labels)
                for q, (r0, labels) in enumerate(zip(base, self.unit_labels(length)))]

    def unit_squares(self, us) -> list:
        """Per unit, per vector of ``us``: (sum of squared residuals per column, rows)."""
        per_vector = [[sums_of_squares(r) for r in self.local(u)] for u in us]
        return [list(unit) for unit in zip(*per_vector)]

    def unit_extents(self, u) -> list:
        return [selection.extent(r.ravel()) for r in self.local(u)]

    def unit_counts(self, u, center, requests) -> list:
        return [selection.counts(_deviations(r, center), requests) for r in self.local(u)]

    def unit_values(self, u, center, chains) -> list:
        return [selection.values(_deviations(r, center), chains) for r in self.local(u)]


class Problem(UnitProblem):
    """Residuals of every dataset (a unit each) for a vector of normalised parameters."""

    def __init__(self, datasets, robot, parameters, options, progress=None, windows=None):
        super().__init__(progress)
        self.datasets = datasets
        self.robot = robot
        self.parameters = parameters
        self.options = options
        self.scale = np.array([p.scale for p in parameters])
        self.windows = windows
        if options.method == 'forward' and windows is None:
            self.windows = [shooting_windows(d, robot, options) for d in datasets]

    def durations(self) -> list:
        return [float(d.time[-1]) for d in self.datasets]

    def values(self, u):
        return np.asarray(u) * self.scale

    def unit_labels(self, length: float) -> list:
        windows = self.windows if self.options.method == 'forward' else \
            [None] * len(self.datasets)
        return [block_labels(d, w, length, 0) for d, w in zip(self.datasets, windows)]

    def residuals(self, u) -> list:
        robot, scales = apply(self.robot, self.parameters, self.values(u))
        return dataset_residuals(self.datasets, self.windows, robot, scales,
                                 self.options.method)
