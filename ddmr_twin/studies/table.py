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
The sensitivity summary (Sec. 5.3; docs/MODEL.md, reading decisions, "Figures of merit").

The sensitivity of a dimension is the relative change of a figure of merit between the
dimension's reference value and the reference +- ``step`` (0.2 m in the thesis), the other
dimensions at their defaults, on each trajectory of Table 5.3. The reference is the robot's
default, except Archie Junior's wheel base, whose reference is 3.5 m (the top of the Table
5.4 range, docs/MODEL.md: "wheel base 3.5 -> 3.3 m"). A direction whose value the
configuration rejects (a trail below zero, say) is left out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from ddmr_twin.config import RobotParameters
from ddmr_twin.errors import ConfigError
from ddmr_twin.model.trajectories import TRAJECTORIES
from ddmr_twin.studies.common import com_outside_support, FIGURES, Progress, \
    resolve_dimension, run_trajectory_cases, SYMBOLS
from ddmr_twin.studies.sensitivity import check_trajectory, variants

# (robot name, symbol) -> reference value [m] where it is not the robot's default
REFERENCE_VALUES = {('archie_junior', 'd3'): 3.5}


@dataclass(frozen=True)
class TableRow:
    """One dimension moved one way: relative changes per trajectory and figure."""

    symbol: str
    direction: str              # '+' or '-'
    reference: float            # [m]
    value: float                # reference +- step [m]
    com_outside_support: bool
    # change[figure][trajectory] = (changed - reference) / |reference| [-]
    change: dict
    reference_figures: dict     # [figure][trajectory] at the reference value
    changed_figures: dict       # [figure][trajectory] at the changed value

    def most_sensitive(self, figure: str) -> int:
        """Return the trajectory with the largest |relative change| of ``figure``."""
        values = self.change[figure]
        return max(values, key=lambda n: abs(values[n]))


@dataclass(frozen=True)
class SummaryTable:
    """The sensitivity summary of one robot."""

    robot: str
    step: float
    trajectories: tuple
    rows: tuple

    def most_sensitive(self, symbol: str, figure: str) -> tuple:
        """(trajectory, direction, relative change) where ``symbol`` matters most."""
        best = None
        for row in self.rows:
            if row.symbol != symbol:
                continue
            n = row.most_sensitive(figure)
            if best is None or abs(row.change[figure][n]) > abs(best[2]):
                best = (n, row.direction, row.change[figure][n])
        return best

    def as_dict(self) -> dict:
        return {
            'robot': self.robot, 'step': self.step, 'trajectories': list(self.trajectories),
            'rows': [{'symbol': r.symbol, 'direction': r.direction, 'reference': r.reference,
                      'value': r.value, 'com_outside_support': r.com_outside_support,
                      'relative_change': r.change, 'reference_figures': r.reference_figures,
                      'changed_figures': r.changed_figures} for r in self.rows],
            'most_sensitive': {
                s: {f: dict(zip(('trajectory', 'direction', 'relative_change'),
                                self.most_sensitive(s, f))) for f in FIGURES}
                for s in sorted({r.symbol for r in self.rows})},
        }


def summary_table(robot: RobotParameters, trajectories: Sequence[int] = tuple(TRAJECTORIES),
                  step: float = 0.2, symbols: Sequence[str] = SYMBOLS, dt: float = 1e-3,
                  workers: int = 1, progress: Progress | None = None) -> SummaryTable:
    """Move each dimension by +-``step`` [m] from its reference on each trajectory."""
    if not (step > 0.0 and step < 1e3):
        raise ConfigError(f'--step {step!r}: must be > 0 m (and sensible)')
    plan = []   # (symbol, dimension, reference, [(direction, value)])
    for symbol in symbols:
        dim = resolve_dimension(symbol)
        reference = REFERENCE_VALUES.get((robot.name, dim.symbol), dim.value_of(robot))
        moves = []
        for direction, value in (('+', reference + step), ('-', reference - step)):
            value = round(value, 10)
            try:
                dim.apply(robot, value)
            except ConfigError:
                continue
            moves.append((direction, value))
        if not moves:
            raise ConfigError(f'{symbol}: neither {reference:g} + {step:g} nor - {step:g} m '
                              'is a valid value')
        plan.append((symbol, dim, reference, moves))
    for number in trajectories:
        check_trajectory(number)
    cases = []
    for number in trajectories:
        for _, dim, reference, moves in plan:
            values = [reference] + [v for _, v in moves]
            cases.append((number, variants(robot, number, dim, values)))
    results = iter(run_trajectory_cases(cases, dt, workers, progress))
    figures = {}   # (symbol, trajectory) -> list of FiguresOfMerit: reference, moves...
    for number in trajectories:
        for symbol, _, _, _ in plan:
            figures[(symbol, number)] = next(results)
    rows = []
    for symbol, dim, reference, moves in plan:
        for i, (direction, value) in enumerate(moves, start=1):
            change, ref_fig, new_fig = {}, {}, {}
            for f in FIGURES:
                change[f], ref_fig[f], new_fig[f] = {}, {}, {}
                for number in trajectories:
                    base = getattr(figures[(symbol, number)][0], f)
                    new = getattr(figures[(symbol, number)][i], f)
                    ref_fig[f][number] = base
                    new_fig[f][number] = new
                    change[f][number] = (new - base) / abs(base) if base != 0.0 \
                        else float('nan')
            rows.append(TableRow(symbol, direction, reference, value,
                                 com_outside_support(dim.apply(robot, value)), change,
                                 ref_fig, new_fig))
    return SummaryTable(robot.name, step, tuple(trajectories), tuple(rows))
