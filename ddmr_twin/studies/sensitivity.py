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
Dimensional sensitivity, Sec. 5.3.1: one dimension swept along one trajectory of Table 5.3.

The trajectory's motion (speed v3 and yaw rate, docs/MODEL.md) is prescribed and the
inverse model (3.36)/(3.37) gives the drive forces it needs, integrating the caster angles
theta_5,6 along the way. For each value of the dimension, with the others at the robot's
defaults, the figures of merit of Chapter 5 are kept: peak drive force max |F1|, |F2|,
energy (3.79) with regeneration counted, peak shear |F17| (3.77) and peak splay |F18| (3.78).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math
from typing import Sequence

from ddmr_twin.config import RobotParameters
from ddmr_twin.errors import ConfigError
from ddmr_twin.model.trajectories import TRAJECTORIES
from ddmr_twin.studies.common import com_outside_support, default_values, Dimension, \
    FIGURES, Progress, resolve_dimension, run_trajectory_cases, SYMBOLS, with_slope


@dataclass(frozen=True)
class SensitivityPoint:
    """The figures of merit at one value of the swept dimension."""

    value: float                # the dimension [m], in the meaning of its name
    peak_drive_force: float     # max |F1|, |F2| [N]
    energy: float               # (3.79) [J]
    peak_shear_force: float     # max |F17| [N]
    peak_splay_force: float     # max |F18| [N]
    max_splay_force: float      # max F18 [N], + compresses the chassis
    min_splay_force: float      # min F18 [N], - splays it
    min_traction_margin: float  # min 1 - |F|/(mu0 N) of both drive wheels [-]
    com_outside_support: bool   # G outside the wheel polygon (Table 5.4 extremes)


@dataclass(frozen=True)
class SensitivityResult:
    """One dimension swept along one trajectory."""

    robot: str
    trajectory: int
    dimension: str              # as given (thesis symbol or configuration name)
    symbol: str                 # thesis symbol
    default: float              # the robot's own value of the dimension [m]
    points: tuple

    def as_json(self) -> dict:
        """Return the exact ``sensitivity --json`` document."""
        return {'robot': self.robot, 'trajectory': self.trajectory, 'dimension': self.dimension,
                'results': [{'value': p.value, **{f: getattr(p, f) for f in FIGURES}}
                            for p in self.points]}

    def as_dict(self) -> dict:
        """Everything, for the results file."""
        return {'robot': self.robot, 'trajectory': self.trajectory, 'dimension': self.dimension,
                'symbol': self.symbol, 'default': self.default,
                'slope_deg': TRAJECTORY_SLOPES_DEG[self.trajectory],
                'results': [asdict(p) for p in self.points]}

    def column(self, name: str) -> list:
        return [getattr(p, name) for p in self.points]


TRAJECTORY_SLOPES_DEG = {n: round(math.degrees(slope), 6)
                         for n, (slope, _) in TRAJECTORIES.items()}


def trajectory_slope(number: int) -> float:
    """theta_2 [rad] of Table 5.3 trajectory ``number``."""
    return TRAJECTORIES[number][0]


def variants(robot: RobotParameters, trajectory: int, dimension: Dimension,
             values: Sequence[float]) -> list:
    """``robot`` on the trajectory's slope with ``dimension`` at each value (validated)."""
    base = with_slope(robot, trajectory_slope(trajectory))
    return [dimension.apply(base, v) for v in values]


def _points(values, robots, summaries) -> tuple:
    return tuple(SensitivityPoint(
        float(v), s.peak_drive_force, s.energy, s.peak_shear_force, s.peak_splay_force,
        s.max_splay_force, s.min_splay_force, s.min_traction_margin, com_outside_support(r))
        for v, r, s in zip(values, robots, summaries))


def check_trajectory(number: int) -> int:
    """Return ``number`` if it is a trajectory of Table 5.3, else raise ConfigError."""
    if number not in TRAJECTORIES:
        raise ConfigError(f'trajectory {number!r}: expected 1-7 (Table 5.3)')
    return number


def sweep(robot: RobotParameters, trajectory: int, dimension: str | Dimension,
          values: Sequence[float] | None = None, dt: float = 1e-3, workers: int = 1,
          progress: Progress | None = None) -> SensitivityResult:
    """
    Sweep ``dimension`` over ``values`` (default: Table 5.4 / 5.7) along ``trajectory``.

    Values outside the configuration's ranges raise ConfigError before anything runs.
    """
    dim = resolve_dimension(dimension) if isinstance(dimension, str) else dimension
    check_trajectory(trajectory)
    values = list(default_values(robot, dim) if values is None else values)
    robots = variants(robot, trajectory, dim, values)
    summaries = run_trajectory_cases([(trajectory, robots)], dt, workers, progress)[0]
    return SensitivityResult(robot.name, trajectory, dim.name, dim.symbol, dim.value_of(robot),
                             _points(values, robots, summaries))


def full_study(robot: RobotParameters, trajectories: Sequence[int] = tuple(TRAJECTORIES),
               symbols: Sequence[str] = SYMBOLS, values: dict | None = None,
               dt: float = 1e-3, workers: int = 1, progress: Progress | None = None,
               chunk: int | None = None) -> dict:
    """
    Every dimension of ``symbols`` over its range on every trajectory (Table 5.4 / 5.7).

    Returns {(trajectory, symbol): SensitivityResult}. This is the study the benchmark
    times: the (trajectory, dimension) cases are split into blocks of variants and run on
    ``workers`` (an :class:`ddmr_twin.parallel.Executor` or a number of local processes).
    """
    keys, cases, value_lists = [], [], []
    for number in trajectories:
        check_trajectory(number)
        for symbol in symbols:
            dim = resolve_dimension(symbol)
            vals = list(values[symbol]) if values and symbol in values \
                else default_values(robot, dim)
            keys.append((number, dim))
            value_lists.append(vals)
            cases.append((number, variants(robot, number, dim, vals)))
    results = run_trajectory_cases(cases, dt, workers, progress, chunk)
    out = {}
    for (number, dim), vals, (_, robots), summaries in zip(keys, value_lists, cases, results):
        out[(number, dim.name)] = SensitivityResult(
            robot.name, number, dim.name, dim.symbol, dim.value_of(robot),
            _points(vals, robots, summaries))
    return out
