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
Large against small scale, Sec. 5.3.2: Archie Junior and Nico Bot on normalised axes.

For each dimension the peak drive force ratio ``|F1,2max| / |F1,2max|_i`` is plotted
against the normalised dimension ``d1 / d3default``, ``d3 / d3default``, ``d4 / d4default``,
``L1 / L2default`` and ``2L2 / 2L2default`` for both robots, over their Table 5.4 and 5.7
ranges. ``|F1,2max|_i`` is the peak at the first value of the range (the "initial" value).
Each dimension is run on the trajectory where it has the most influence on Archie Junior
(largest relative spread ``(max - min) / min`` of the peak drive force over the range), as
the thesis does, unless a trajectory is given.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from ddmr_twin.config import RobotParameters
from ddmr_twin.model.trajectories import TRAJECTORIES
from ddmr_twin.studies.common import Progress, SYMBOLS
from ddmr_twin.studies.sensitivity import full_study, SensitivityResult

# symbol -> (normalising dimension symbol, factor): the x axis is value / (factor * that)
NORMALISERS = {'d1': ('d3', 1.0), 'd3': ('d3', 1.0), 'd4': ('d4', 1.0), 'L1': ('2L2', 0.5),
               '2L2': ('2L2', 1.0)}
AXIS_LABELS = {'d1': 'd1 / d3,default', 'd3': 'd3 / d3,default', 'd4': 'd4 / d4,default',
               'L1': 'L1 / L2,default', '2L2': '2L2 / 2L2,default'}


@dataclass(frozen=True)
class ScaleCurve:
    """One robot, one dimension: normalised dimension and peak-force ratio."""

    robot: str
    symbol: str
    trajectory: int
    values: list                # [m]
    normalised: list            # [-]
    peak_drive_force: list      # [N]
    ratio: list                 # |F1,2max| / |F1,2max|_i [-]


def influence(result: SensitivityResult) -> float:
    """Relative spread of the peak drive force over the range, (max - min) / min."""
    peaks = result.column('peak_drive_force')
    return (max(peaks) - min(peaks)) / min(peaks)


def _curve(robot: RobotParameters, result: SensitivityResult) -> ScaleCurve:
    from ddmr_twin.studies.common import resolve_dimension
    norm_symbol, factor = NORMALISERS[result.symbol]
    reference = factor * resolve_dimension(norm_symbol).value_of(robot)
    peaks = result.column('peak_drive_force')
    values = result.column('value')
    return ScaleCurve(robot.name, result.symbol, result.trajectory, values,
                      [v / reference for v in values], peaks, [p / peaks[0] for p in peaks])


def compare_scale(large: RobotParameters, small: RobotParameters,
                  trajectory: int | None = None, symbols: Sequence[str] = SYMBOLS,
                  dt: float = 1e-3, workers: int = 1, progress: Progress | None = None) -> dict:
    """
    Normalised peak-force curves of both robots: {symbol: (large curve, small curve)}.

    Also returns, under ``'influence'``, Archie Junior's spread per (symbol, trajectory)
    used to choose the trajectories.
    """
    trajectories = tuple(TRAJECTORIES) if trajectory is None else (trajectory,)
    big = full_study(large, trajectories, symbols, dt=dt, workers=workers, progress=progress)
    chosen, spreads = {}, {}
    for symbol in symbols:
        spreads[symbol] = {n: influence(big[(n, symbol)]) for n in trajectories}
        chosen[symbol] = max(spreads[symbol], key=spreads[symbol].get)
    curves = {}
    for symbol in symbols:
        n = chosen[symbol]
        little = full_study(small, (n,), (symbol,), dt=dt, workers=1)[(n, symbol)]
        curves[symbol] = (_curve(large, big[(n, symbol)]), _curve(small, little))
    return {'curves': curves, 'influence': spreads, 'trajectory': chosen}
