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
Vehicle stability, Sec. 5.4: caster trail (Table 5.8) and lateral COM position (Table 5.9).

The forward model is driven from rest with constant drive forces F1, F2 (wheel torques
``tau = F r1``) from the initial caster angles theta_5,6i and heading theta_1i of the
tables, on level ground. The deviations are measured in the thesis's global frame: at
theta_1 = 0 the vehicle moves along y1 and x1 points to its right, so x1 is the lateral
deviation from the initial line of travel (every test starts moving along +y1, forwards at
theta_1i = 0 or backwards at theta_1i = 180 deg). In the model's plane frame
``x1 = -(y - y0)`` and ``y1 = x - x0``. The maxima of |x1| and |theta_1 - theta_1i| over
the run are reported.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

from ddmr_twin.config import RobotParameters
from ddmr_twin.studies.common import com_outside_support, resolve_dimension
import numpy as np


def _range(start, stop, step):
    n = int(round((stop - start) / step)) + 1
    return [round(start + i * step, 10) for i in range(n)]


@dataclass(frozen=True)
class StabilityTest:
    """One row of Table 5.8 or 5.9."""

    number: int
    symbol: str                 # swept dimension: 'd4' or 'L1'
    values: tuple               # [m]
    drive_force: float          # F1 = F2 [N]
    caster_angle_deg: float     # theta_5,6i [deg]
    heading_deg: float          # theta_1i [deg]
    duration: float             # [s]
    label: str


_TRAILS = tuple(_range(0.1, 1.0, 0.05))
_L1_POS = tuple(_range(0.1, 0.9, 0.1))
_L1_NEG = tuple(-v for v in _L1_POS)

TABLE_5_8 = (
    StabilityTest(1, 'd4', _TRAILS, 850.0, 175.0, 0.0, 6.0, 'casters leading, 175 deg'),
    StabilityTest(2, 'd4', _TRAILS, 850.0, 185.0, 0.0, 6.0, 'casters leading, 185 deg'),
    StabilityTest(3, 'd4', _TRAILS, -850.0, -5.0, 180.0, 6.0, 'casters trailing, -5 deg'),
    StabilityTest(4, 'd4', _TRAILS, -850.0, 5.0, 180.0, 6.0, 'casters trailing, 5 deg'),
)
TABLE_5_9 = (
    StabilityTest(1, 'L1', _L1_POS, 447.3, 0.0, 0.0, 14.14, 'COM leading, L1 > 0'),
    StabilityTest(2, 'L1', _L1_NEG, 447.3, 0.0, 0.0, 14.14, 'COM leading, L1 < 0'),
    StabilityTest(3, 'L1', _L1_NEG, -447.3, 180.0, 180.0, 14.14, 'COM trailing, L1 < 0'),
    StabilityTest(4, 'L1', _L1_POS, -447.3, 180.0, 180.0, 14.14, 'COM trailing, L1 > 0'),
)


@dataclass(frozen=True)
class StabilityRun:
    """One test of Table 5.8 or 5.9 over its values."""

    test: StabilityTest
    max_lateral_deviation: list     # max |x1| [m] per value
    max_heading_deviation: list     # max |theta_1 - theta_1i| [rad] per value
    final_x1: list                  # [m]
    final_y1: list                  # [m]
    com_outside_support: list
    time: np.ndarray                # [s]
    x1: np.ndarray                  # (values, records) [m]
    y1: np.ndarray
    heading_deviation: np.ndarray   # (values, records) [rad]

    def as_dict(self) -> dict:
        t = self.test
        return {'test': t.number, 'dimension': t.symbol, 'label': t.label,
                'drive_force': t.drive_force, 'caster_angle_deg': t.caster_angle_deg,
                'heading_deg': t.heading_deg, 'duration': t.duration,
                'values': list(t.values), 'max_lateral_deviation': self.max_lateral_deviation,
                'max_heading_deviation': self.max_heading_deviation,
                'final_x1': self.final_x1, 'final_y1': self.final_y1,
                'com_outside_support': self.com_outside_support}


def thesis_global(states: np.ndarray) -> tuple:
    """(x1, y1, theta_1 - theta_1i) over time from (records, N_STATE) plane-frame states."""
    from ddmr_twin.model import kernels as k
    x1 = -(states[:, k.X_Y] - states[0, k.X_Y])
    y1 = states[:, k.X_X] - states[0, k.X_X]
    return x1, y1, states[:, k.X_YAW] - states[0, k.X_YAW]


def run_test(robot: RobotParameters, test: StabilityTest, dt: float = 1e-3,
             record_every: int = 10, values: Sequence[float] | None = None) -> StabilityRun:
    """Run one test of Table 5.8 / 5.9 (all its values as one forward batch)."""
    from ddmr_twin.model import initial_state, simulate_batch
    dim = resolve_dimension(test.symbol)
    values = tuple(test.values if values is None else values)
    robots = [dim.apply(robot, v) for v in values]
    angle = math.radians(test.caster_angle_deg)
    x0s = np.array([initial_state(math.radians(test.heading_deg), angle, angle)
                    for _ in robots])
    torques = np.array([[test.drive_force * r.drive_wheels.radius] * 2 for r in robots])
    batch = simulate_batch(robots, torques, test.duration, dt=dt, x0s=x0s,
                           record_every=record_every)
    x1s, y1s, dys = [], [], []
    for b in range(len(robots)):
        x1, y1, dy = thesis_global(batch.states[b])
        x1s.append(x1)
        y1s.append(y1)
        dys.append(dy)
    x1s, y1s, dys = np.array(x1s), np.array(y1s), np.array(dys)
    return StabilityRun(
        StabilityTest(
            test.number, test.symbol, values, test.drive_force, test.caster_angle_deg,
            test.heading_deg, test.duration, test.label),
        [float(v) for v in np.abs(x1s).max(axis=1)], [float(v) for v in np.abs(dys).max(axis=1)],
        [float(v) for v in x1s[:, -1]], [float(v) for v in y1s[:, -1]],
        [com_outside_support(r) for r in robots], batch.time, x1s, y1s, dys)


def reference_distance(robot: RobotParameters, dt: float = 1e-3) -> float:
    """Distance [m] the default robot covers with 447.3 N per wheel in 14.14 s (about 10 m)."""
    from ddmr_twin.model import simulate
    tau = 447.3 * robot.drive_wheels.radius
    states = simulate(robot, (tau, tau), 14.14, dt=dt, record_every=14140).states
    return float(math.hypot(states.x[-1] - states.x[0], states.y[-1] - states.y[0]))
