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

"""Small signal helpers: a filtered derivative and a fixed-bin histogram for percentiles."""

from __future__ import annotations

import math

import numpy as np


class FilteredDerivative:
    """
    Derivative of a sampled signal through a first-order low-pass of ``cutoff`` [Hz].

    Used on the encoder speeds to get v3 dot and theta_1 ddot for the inverse model.
    """

    def __init__(self, cutoff: float) -> None:
        self.cutoff = float(cutoff)
        self._last = None
        self.value = 0.0

    def reset(self) -> None:
        self._last = None
        self.value = 0.0

    def update(self, sample: float, dt: float) -> float:
        if self._last is None or dt <= 0.0:
            self._last = sample
            return self.value
        raw = (sample - self._last) / dt
        self._last = sample
        alpha = 1.0 - math.exp(-2.0 * math.pi * self.cutoff * dt)
        self.value += alpha * (raw - self.value)
        return self.value


class Histogram:
    """Counts of values in fixed bins of ``resolution`` up to ``limit`` (overflow bin above)."""

    def __init__(self, resolution: float, limit: float) -> None:
        self.resolution = float(resolution)
        self.bins = [0] * (int(math.ceil(limit / resolution)) + 1)
        self.count = 0
        self.maximum = 0.0

    def add(self, value: float) -> None:
        index = int(value / self.resolution) if value > 0.0 else 0
        last = len(self.bins) - 1
        self.bins[index if index < last else last] += 1
        self.count += 1
        if value > self.maximum:
            self.maximum = value

    def snapshot(self) -> np.ndarray:
        return np.array(self.bins, dtype=np.int64)

    def percentile(self, fraction: float) -> float:
        """Upper edge of the bin holding the ``fraction`` quantile (NaN when empty)."""
        return percentile(self.snapshot(), self.resolution, fraction)


def percentile(counts: np.ndarray, resolution: float, fraction: float) -> float:
    """Upper edge of the bin of width ``resolution`` holding the ``fraction`` quantile."""
    total = int(counts.sum())
    if total == 0:
        return math.nan
    index = int(np.searchsorted(np.cumsum(counts), fraction * total))
    return (index + 1) * resolution
