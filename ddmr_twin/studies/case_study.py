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
The Archie Junior case study, Sec. 5.6: turning on the spot on soft, wet soil.

Trajectories 6 and 7 (on the spot anticlockwise, level and 5 deg) with mu = 0.37 for every
tire and 80 % drivetrain efficiency. The drive forces F1, F2 of the inverse model are
compared with the traction force mu N1, mu N2 (mu0 of the drive tires and the normal loads
of the samples, as the model's traction margin) and with the motor forces at the wheel,
nominal and maximum (wheel torque / r1, :class:`~ddmr_twin.model.MotorModel`, which includes
the drivetrain efficiency).

The run fails where a drive force exceeds the traction force (the wheel slips) or the
maximum motor force; running above the nominal force is reported, not failed. If a
trajectory fails, each key dimension is swept over its Table 5.4 range (others at their
defaults) and the values with which both trajectories pass are listed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from ddmr_twin.config import RobotParameters
from ddmr_twin.studies.common import default_values, Progress, resolve_dimension, \
    run_trajectory_cases, SYMBOLS, with_slope
from ddmr_twin.studies.sensitivity import trajectory_slope
import numpy as np

FRICTION = 0.37         # mu, soft/wet soil
EFFICIENCY = 0.8        # drivetrain efficiency
TRAJECTORIES = (6, 7)


def case_robot(robot: RobotParameters, friction: float = FRICTION,
               efficiency: float = EFFICIENCY) -> RobotParameters:
    """``robot`` with mu on every tire and the drivetrain efficiency of Sec. 5.6."""
    return robot.replace(**{'drive_wheels.friction_coefficient': friction,
                            'casters.friction_coefficient': friction,
                            'motor.drivetrain_efficiency': efficiency})


def motor_forces(robot: RobotParameters) -> tuple:
    """(nominal, maximum) drive force at the wheel [N] = motor wheel torque / r1."""
    from ddmr_twin.model import MotorModel
    motor = MotorModel(robot.motor)
    r1 = robot.drive_wheels.radius
    return motor.wheel_nominal_torque / r1, motor.wheel_peak_torque / r1


@dataclass(frozen=True)
class CaseRun:
    """One trajectory of the case study, over time and summarised."""

    trajectory: int
    time: np.ndarray                # [s]
    drive_force: np.ndarray         # (records, 2) F1, F2 [N]
    traction_force: np.ndarray      # (records, 2) mu N1, mu N2 [N]
    nominal_force: float            # [N]
    maximum_force: float            # [N]
    peak_drive_force: float         # max |F1|, |F2| over every step [N]
    min_traction_margin: float      # min 1 - |F| / (mu N) over every step [-]

    @property
    def slips(self) -> bool:
        return self.min_traction_margin < 0.0

    @property
    def over_maximum(self) -> bool:
        return self.peak_drive_force > self.maximum_force

    @property
    def over_nominal(self) -> bool:
        return self.peak_drive_force > self.nominal_force

    @property
    def passes(self) -> bool:
        return not (self.slips or self.over_maximum)

    def first_time(self, condition: np.ndarray) -> float | None:
        hits = np.flatnonzero(condition)
        return float(self.time[hits[0]]) if hits.size else None

    def summary(self) -> dict:
        f = np.abs(self.drive_force)
        slip = f > self.traction_force
        return {
            'trajectory': self.trajectory, 'passes': self.passes, 'slips': self.slips,
            'over_maximum_force': self.over_maximum, 'over_nominal_force': self.over_nominal,
            'peak_drive_force': self.peak_drive_force,
            'min_traction_margin': self.min_traction_margin,
            'nominal_force': self.nominal_force, 'maximum_force': self.maximum_force,
            'first_slip_time': self.first_time(slip.any(axis=1)),
            'slip_fraction_of_time': float(slip.any(axis=1).mean()),
            'first_over_maximum_time': self.first_time((f > self.maximum_force).any(axis=1)),
            'over_nominal_fraction_of_time': float((f > self.nominal_force).any(axis=1).mean()),
        }


def run_trajectory(robot: RobotParameters, trajectory: int, dt: float = 1e-3,
                   record_every: int = 10) -> CaseRun:
    """Run the case study's robot (see :func:`case_robot`) on trajectory 6 or 7."""
    from ddmr_twin.model import inverse_dynamics, study_trajectory
    motion, slope, heading = study_trajectory(trajectory, dt)
    result = inverse_dynamics(with_slope(robot, slope), motion, heading,
                              record_every=record_every)
    s = result.samples
    mu = robot.drive_wheels.friction_coefficient
    traction = mu * np.maximum(np.stack([s.N1, s.N2], axis=1), 0.0)
    nominal, maximum = motor_forces(robot)
    return CaseRun(trajectory, result.time, np.array(s.drive_forces), traction, nominal,
                   maximum, result.summary.peak_drive_force, result.summary.min_traction_margin)


def find_fixes(robot: RobotParameters, trajectories: Sequence[int] = TRAJECTORIES,
               symbols: Sequence[str] = SYMBOLS, dt: float = 1e-3, workers: int = 1,
               progress: Progress | None = None) -> dict:
    """
    Sweep each dimension over its Table 5.4 range on ``trajectories``.

    Returns {symbol: [{'value', 'passes', 'peak_drive_force', 'min_traction_margin'}]}, the
    worst over the trajectories; ``passes`` needs traction and the maximum motor force on
    every trajectory.
    """
    _, maximum = motor_forces(robot)
    plan, cases = [], []
    for symbol in symbols:
        dim = resolve_dimension(symbol)
        values = default_values(robot, dim)
        for n in trajectories:
            base = with_slope(robot, trajectory_slope(n))
            cases.append((n, [dim.apply(base, v) for v in values]))
        plan.append((symbol, values))
    results = iter(run_trajectory_cases(cases, dt, workers, progress))
    out = {}
    for symbol, values in plan:
        per_trajectory = [next(results) for _ in trajectories]
        rows = []
        for i, value in enumerate(values):
            peak = max(r[i].peak_drive_force for r in per_trajectory)
            margin = min(r[i].min_traction_margin for r in per_trajectory)
            rows.append({'value': value, 'passes': bool(margin >= 0.0 and peak <= maximum),
                         'peak_drive_force': peak, 'min_traction_margin': margin})
        out[symbol] = rows
    return out


def describe_fix(rows: list) -> str:
    """List the passing values as ``'0.44, 0.48'``, or ``'none'``."""
    passing = [r['value'] for r in rows if r['passes']]
    return ', '.join(f'{v:g}' for v in passing) if passing else 'none'
