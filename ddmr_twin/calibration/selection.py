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
Exact order statistics (the median) of numbers spread over many holders, in small rounds.

The robust loss is scaled by the residuals' median absolute deviation, and the residuals
stay where they were computed (the Dask workers). The holders answer three kinds of
question about their numbers x: their count and range (:func:`extent`), how many fall in
each of :data:`BINS` equal bins of a range (:func:`counts`), and the distinct values with
their multiplicities inside a bin (:func:`values`). A bin is named by its chain: the
bins it lies in at every level (:func:`member` decides membership the same way on every
holder), so a rank found in a bin is exact; a bin with more than :data:`FETCH` numbers is
cut into bins again (at most :data:`LEVELS` deep). :func:`median` is ``numpy.median`` of
all the numbers, in about three rounds of a few kilobytes.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

BINS = 4096                 # bins of one counting round
FETCH = 1 << 16             # at most this many numbers in a bin whose values are fetched
LEVELS = 6                  # a bin this deep is 4096^-6 of the range: fetch its values


def bin_of(x: np.ndarray, lo: float, hi: float, bins: int = BINS) -> np.ndarray:
    """Bin index of each of ``x`` in ``bins`` equal bins of [lo, hi] (ends clipped in)."""
    if not hi > lo:
        return np.zeros(x.size, dtype=np.int64)
    with np.errstate(over='ignore', invalid='ignore'):     # far outside a narrow range
        return np.clip((x - lo) / (hi - lo) * bins, 0, bins - 1).astype(np.int64)


def member(x: np.ndarray, chain: Sequence[tuple]) -> np.ndarray:
    """Which of ``x`` lie in the bin ``chain`` names: ((lo, hi, bin), ...) level by level."""
    keep = np.ones(x.size, dtype=bool)
    for lo, hi, index in chain:
        keep &= bin_of(x, lo, hi) == index
    return keep


def extent(x: np.ndarray) -> tuple:
    """Return the count, smallest and largest of ``x`` (a holder's answer)."""
    if x.size == 0:
        return 0, np.inf, -np.inf
    return x.size, float(np.min(x)), float(np.max(x))


def counts(x: np.ndarray, requests: Sequence[tuple]) -> list:
    """Per request (chain, lo, hi): how many of ``x`` in the chain fall in each bin of [lo, hi]."""
    out = []
    for chain, lo, hi in requests:
        inside = x[member(x, chain)]
        out.append(np.bincount(bin_of(inside, lo, hi), minlength=BINS))
    return out


def values(x: np.ndarray, chains: Sequence[Sequence[tuple]]) -> list:
    """Per chain: the distinct values of ``x`` in it and how often each occurs."""
    return [np.unique(x[member(x, chain)], return_counts=True) for chain in chains]


def order_statistics(ranks: Sequence[int], lo: float, hi: float,
                     count_round: Callable[[list], list],
                     value_round: Callable[[list], list]) -> dict:
    """
    Return the ``ranks``-th smallest numbers (0-based) of numbers in [lo, hi] held elsewhere.

    ``count_round(requests)`` sums the holders' :func:`counts`, ``value_round(chains)``
    merges their :func:`values` (both in request order); each is one round.
    """
    found: dict = {}
    pending = {r: ((), lo, hi, r) for r in ranks}     # rank -> (chain, range, rank in it)
    while pending:
        requests = sorted({(chain, a, b) for chain, a, b, _ in pending.values()})
        tallies = dict(zip(requests, count_round(list(requests))))
        fetch, deeper = {}, {}
        for rank, (chain, a, b, within) in pending.items():
            cumulative = np.cumsum(tallies[(chain, a, b)])
            index = int(np.searchsorted(cumulative, within, side='right'))
            below = int(cumulative[index - 1]) if index else 0
            width = (b - a) / BINS
            inner = (chain + ((a, b, index),), a + index * width, a + (index + 1) * width,
                     within - below)
            crowded = cumulative[index] - below > FETCH
            if crowded and len(inner[0]) < LEVELS and inner[2] > inner[1]:
                deeper[rank] = inner
            else:
                fetch[rank] = inner
        if fetch:
            chains = sorted({entry[0] for entry in fetch.values()})
            merged = dict(zip(chains, value_round(list(chains))))
            for rank, (chain, _, _, within) in fetch.items():
                distinct, multiplicity = merged[chain]
                found[rank] = float(distinct[np.searchsorted(np.cumsum(multiplicity), within,
                                                             side='right')])
        pending = deeper
    return found


def median(n: int, lo: float, hi: float, count_round: Callable[[list], list],
           value_round: Callable[[list], list]) -> float:
    """Return ``numpy.median`` of ``n`` numbers in [lo, hi] held elsewhere (one per rank)."""
    low, high = (n - 1) // 2, n // 2
    found = order_statistics(sorted({low, high}), lo, hi, count_round, value_round)
    return found[low] if low == high else float(np.mean([found[low], found[high]]))


def merge_counts(replies: Sequence[list]) -> list:
    """Add the holders' :func:`counts` replies, request by request."""
    return [np.sum([reply[k] for reply in replies], axis=0) for k in range(len(replies[0]))]


def merge_values(replies: Sequence[list]) -> list:
    """Merge the holders' :func:`values` replies, chain by chain: distinct values, counts."""
    out = []
    for k in range(len(replies[0])):
        distinct, where = np.unique(np.concatenate([reply[k][0] for reply in replies]),
                                    return_inverse=True)
        multiplicity = np.zeros(distinct.size, dtype=np.int64)
        np.add.at(multiplicity, where, np.concatenate([reply[k][1] for reply in replies]))
        out.append((distinct, multiplicity))
    return out


__all__ = ['BINS', 'bin_of', 'counts', 'extent', 'FETCH', 'LEVELS', 'median', 'member',
           'merge_counts', 'merge_values', 'order_statistics', 'values']
