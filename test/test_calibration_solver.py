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
The fit's solver on linear models, where everything has a closed form.

Residuals r = A u - b split into units: the reductions the workers return (the robust cost,
J^T W f, J^T W J, the sandwich's block scores) against their formulas, the same sums
whatever the split; the Levenberg-Marquardt iteration against the least-squares solution
(``numpy.linalg.lstsq``), with a bound active (the constrained optimum), and with the
soft_l1 loss against ``scipy.optimize.least_squares`` minimising the same cost (an
independent implementation of the same objective).
"""

from ddmr_twin.calibration.dataset import FitOptions
from ddmr_twin.calibration.problem import (loss_cost, perturbed_vectors, relative_steps,
                                           UnitProblem)
from ddmr_twin.calibration.solver import levenberg_marquardt
from ddmr_twin.errors import CalibrationError
import numpy as np
import pytest

SIGMA = 0.5


class LinearUnits(UnitProblem):
    """Units of residuals A_q u - b_q; the samples' times set the sandwich's blocks."""

    def __init__(self, a, b, time, splits, options=FitOptions()):
        super().__init__()
        edges = np.concatenate([[0], np.cumsum(splits)])
        self.parts = [(a[i:j], b[i:j], time[i:j]) for i, j in zip(edges[:-1], edges[1:])]
        self.options = options
        self.duration = float(time[-1])
        self.computed = 0           # vectors evaluated afresh

    def residuals(self, u):
        self.computed += 1
        return [a @ u - b for a, b, _ in self.parts]

    def unit_labels(self, length):
        return [np.floor(t / length).astype(np.int64) for _, _, t in self.parts]

    def durations(self):
        return [self.duration]


def _data(m=600, seed=0, outliers=0.0):
    rng = np.random.default_rng(seed)
    a = np.column_stack([np.ones(m), rng.normal(size=m), rng.normal(size=m)])
    a[:, 2] += 0.9 * a[:, 1]            # correlated regressors: conditioning ~ 20
    truth = np.array([1.5, -0.7, 0.4])
    b = a @ truth + rng.normal(scale=SIGMA, size=m)
    if outliers:
        bad = rng.random(m) < outliers
        b[bad] += rng.choice([-1.0, 1.0], bad.sum()) * 30.0 * SIGMA
    return a, b, np.linspace(0.0, 60.0, m), truth


def _jacobian_round(problem, u):
    vectors, dx = perturbed_vectors(u, relative_steps(u, u + 10.0), np.arange(u.size))
    return vectors, dx


@pytest.mark.parametrize('loss', ['linear', 'soft_l1'])
def test_normal_equations_are_those_of_the_model(loss):
    a, b, time, _ = _data()
    problem = LinearUnits(a, b, time, [600])
    u = np.array([1.0, 0.0, 0.0])
    c = 3.0
    normal = problem.normal(u, *_jacobian_round(problem, u), SIGMA, loss, c)
    f = (a @ u - b) / SIGMA
    w = np.ones_like(f) if loss == 'linear' else 1.0 / np.sqrt(1.0 + (f / c) ** 2)
    jac = a / SIGMA                     # forward differences of a linear model: exact
    # rounding of steps of 1e-4 relative on residuals of order 1: about 1e-11
    np.testing.assert_allclose(normal.hessian, jac.T @ (w[:, None] * jac), rtol=1e-7)
    np.testing.assert_allclose(normal.gradient, jac.T @ (w * f), rtol=1e-7)
    expected = 0.5 * f @ f if loss == 'linear' else c * c * np.sum(np.sqrt(1 + (f / c) ** 2) - 1)
    assert normal.cost == pytest.approx(expected, rel=1e-12)
    assert normal.count == 600


def test_the_sums_are_the_same_however_the_units_split():
    from ddmr_twin.calibration.problem import block_length, Sandwich
    a, b, time, _ = _data()
    whole, split = LinearUnits(a, b, time, [600]), LinearUnits(a, b, time, [140, 270, 190])
    u = np.array([1.2, -0.3, 0.1])
    x, y = (p.normal(u, *_jacobian_round(p, u), SIGMA, 'soft_l1', 3.0) for p in (whole, split))
    np.testing.assert_allclose(x.hessian, y.hessian, rtol=1e-12)
    np.testing.assert_allclose(x.gradient, y.gradient, rtol=1e-11)
    assert x.cost == pytest.approx(y.cost, rel=1e-12) and x.count == y.count
    assert whole.costs([u], SIGMA, 'linear', 1.0)[0] == pytest.approx(
        split.costs([u], SIGMA, 'linear', 1.0)[0], rel=1e-12)
    # parts of one dataset (the forward method's windows on several workers) are added
    # block by block: the units meet inside blocks (at 14 and 41 s of 5 s blocks), whose
    # scores add up to those of the whole
    length = block_length(whole.durations(), whole.options)
    [one] = whole.unit_sandwiches(u, *_jacobian_round(whole, u), SIGMA, 'soft_l1', 3.0, length)
    parts = Sandwich.combine(split.unit_sandwiches(u, *_jacobian_round(split, u), SIGMA,
                                                   'soft_l1', 3.0, length))
    labels = split.unit_labels(length)
    assert length == 5.0 and labels[0][-1] == labels[1][0] and labels[1][-1] == labels[2][0]
    np.testing.assert_array_equal(one.labels, parts.labels)
    np.testing.assert_allclose(one.hessian, parts.hessian, rtol=1e-12)
    np.testing.assert_allclose(one.scores, parts.scores, rtol=1e-10, atol=1e-12)
    # as datasets of their own, each unit's blocks stay apart
    assert whole.sandwich(u, *_jacobian_round(whole, u), SIGMA, 'soft_l1', 3.0).labels.size \
        < split.sandwich(u, *_jacobian_round(split, u), SIGMA, 'soft_l1', 3.0).labels.size


def test_a_jacobian_round_reuses_the_residuals_of_the_vector_just_evaluated():
    a, b, time, _ = _data()
    problem = LinearUnits(a, b, time, [300, 300])
    u = np.array([1.0, 0.0, 0.0])
    problem.costs([u], SIGMA, 'linear', 1.0)
    problem.normal(u, *_jacobian_round(problem, u), SIGMA, 'linear', 1.0)
    assert problem.evaluations == 4 and problem.computed == 4      # 1 + 3 columns
    other = u + 0.1
    problem.normal(other, *_jacobian_round(problem, other), SIGMA, 'linear', 1.0)
    assert problem.evaluations == 8 and problem.computed == 8      # its residuals too


def _fit(problem, u0, low, high, loss='linear', sigma=SIGMA):
    options = FitOptions(loss=loss, tolerance=1e-10, max_evaluations=200)
    index = np.arange(u0.size)
    return levenberg_marquardt(problem, u0, low, high, index, sigma, options)


def test_levenberg_marquardt_finds_the_least_squares_solution():
    a, b, time, _ = _data()
    problem = LinearUnits(a, b, time, [200, 400])
    low, high = np.full(3, -10.0), np.full(3, 10.0)
    found = _fit(problem, np.zeros(3), low, high)
    exact = np.linalg.lstsq(a, b, rcond=None)[0]
    np.testing.assert_allclose(found, exact, rtol=1e-8, atol=1e-10)


def test_a_bound_holds_and_the_rest_is_the_constrained_optimum():
    a, b, time, _ = _data()
    problem = LinearUnits(a, b, time, [600])
    exact = np.linalg.lstsq(a, b, rcond=None)[0]
    high = np.array([10.0, 10.0, exact[2] - 0.3])          # the optimum lies beyond it
    found = _fit(problem, np.zeros(3), np.full(3, -10.0), high)
    assert found[2] == high[2]
    rest = np.linalg.lstsq(a[:, :2], b - a[:, 2] * high[2], rcond=None)[0]
    np.testing.assert_allclose(found[:2], rest, rtol=1e-8)


def test_soft_l1_minimises_the_cost_scipy_minimises():
    from scipy.optimize import least_squares
    a, b, time, truth = _data(outliers=0.05, seed=3)
    problem = LinearUnits(a, b, time, [600], FitOptions(loss='soft_l1'))
    low, high = np.full(3, -10.0), np.full(3, 10.0)
    found = _fit(problem, np.zeros(3), low, high, loss='soft_l1')
    theirs = least_squares(lambda u: (a @ u - b) / SIGMA, np.zeros(3), loss='soft_l1',
                           f_scale=3.0, bounds=(low, high), xtol=1e-12, ftol=1e-12,
                           gtol=1e-12)
    ours = loss_cost((a @ found - b) / SIGMA, 'soft_l1', 3.0)
    assert ours == pytest.approx(theirs.cost, rel=1e-9)
    np.testing.assert_allclose(found, theirs.x, rtol=1e-5, atol=1e-7)
    # the robust loss at work: 5 % of gross outliers move the plain fit, not this one
    plain = np.linalg.lstsq(a, b, rcond=None)[0]
    assert np.linalg.norm(found - truth) < 0.5 * np.linalg.norm(plain - truth)


def test_an_unknown_loss_is_an_error():
    from ddmr_twin.calibration.solver import solve
    a, b, time, _ = _data()
    problem = LinearUnits(a, b, time, [600], FitOptions(loss='huber'))
    with pytest.raises(CalibrationError, match="loss 'huber': expected one of soft_l1, linear"):
        solve(problem, np.zeros(3), np.full(3, -1.0), np.full(3, 1.0), np.arange(3), SIGMA,
              problem.options)


def _holders(x, parts):
    """Split ``x`` among holders; the count and value rounds over them, as the workers'."""
    from ddmr_twin.calibration import selection
    chunks = np.array_split(x, parts)

    def count_round(requests):
        return selection.merge_counts([selection.counts(c, requests) for c in chunks])

    def value_round(chains):
        return selection.merge_values([selection.values(c, chains) for c in chunks])
    return count_round, value_round


@pytest.mark.parametrize('case', ['odd', 'even', 'ties', 'outliers', 'constant'])
@pytest.mark.parametrize('fetch', [1 << 16, 7])
def test_the_median_of_numbers_held_elsewhere_is_numpys(case, fetch, monkeypatch):
    from ddmr_twin.calibration import selection
    monkeypatch.setattr(selection, 'FETCH', fetch)      # 7: bins cut again, several levels
    rng = np.random.default_rng(11)
    x = {'odd': rng.normal(size=10_001), 'even': rng.normal(size=10_000),
         'ties': rng.integers(-3, 4, size=9_999).astype(float),
         'outliers': np.concatenate([rng.normal(size=5_000), 1e9 * rng.normal(size=50)]),
         'constant': np.full(1_000, 0.25)}[case]
    lo, hi = float(x.min()), float(x.max())
    found = selection.median(x.size, lo, hi, *_holders(x, 5))
    assert found == np.median(x)            # exactly: the same numbers, the same mean of two
    ranks = [0, 1, x.size // 3, x.size - 1]
    statistics = selection.order_statistics(ranks, lo, hi, *_holders(x, 3))
    assert [statistics[r] for r in ranks] == [float(v) for v in np.sort(x)[ranks]]


def test_the_robust_scale_is_the_median_absolute_deviation():
    a, b, time, _ = _data(outliers=0.05, seed=5)
    problem = LinearUnits(a, b, time, [100, 333, 167])
    u = np.array([1.0, -0.5, 0.5])
    r = a @ u - b
    sigma, n = problem.robust_scale(u)
    assert n == 600 and sigma == 1.4826 * np.median(np.abs(r - np.median(r)))
    assert problem.evaluations == 1 and problem.computed == 1      # one evaluation, reused
