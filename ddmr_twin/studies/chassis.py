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
Worst-case chassis loading, Sec. 5.4 / Table 5.10: splay and compression against trail.

The casters start turned in (theta_5i = 175, theta_6i = 185 deg, test 1) or turned out (185,
175 deg, test 2) and the vehicle accelerates from rest along a straight line at 0.1 m/s^2 on
level ground. The motion is prescribed and the inverse model gives the drive forces that
produce it ("drive forces were applied to accelerate the vehicle at 0.1 m/s^2"), so both
tests see exactly the same motion while the casters swing round. The thesis does not give
the duration; :data:`DURATION` (10 s, 5 m travelled) lets the casters of the longest trail
(0.3 m) realign. F18 = (F11 - F12) / 2 (3.78): positive compresses, negative splays.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

from ddmr_twin.config import RobotParameters
import numpy as np

TRAILS = (0.001, 0.01) + tuple(round(0.03 * i, 10) for i in range(1, 11))   # [m]
TESTS = {1: ('turned in', 175.0, 185.0), 2: ('turned out', 185.0, 175.0)}   # theta_5i, 6i
ACCELERATION = 0.1      # [m/s^2]
DURATION = 10.0         # [s]


def straight_acceleration(acceleration: float = ACCELERATION, duration: float = DURATION,
                          dt: float = 1e-3):
    """Return a Motion from rest along a straight line at ``acceleration`` [m/s^2]."""
    from ddmr_twin.model import Motion
    n = int(round(duration / dt))
    t = np.arange(2 * n + 1) * dt / 2
    zeros = np.zeros_like(t)
    return Motion(dt, acceleration * t, zeros, np.full_like(t, acceleration), zeros.copy())


@dataclass(frozen=True)
class ChassisRun:
    """One test of Table 5.10 over the trails."""

    test: int
    label: str
    caster_angles_deg: tuple
    trails: tuple
    max_splay_force: list       # max F18 [N] (compression)
    min_splay_force: list       # min F18 [N] (splay)
    peak_drive_force: list      # [N]

    def as_dict(self) -> dict:
        return {'test': self.test, 'label': self.label,
                'caster_angles_deg': list(self.caster_angles_deg), 'trails': list(self.trails),
                'max_splay_force': self.max_splay_force,
                'min_splay_force': self.min_splay_force,
                'peak_drive_force': self.peak_drive_force}


def run_test(robot: RobotParameters, test: int, trails: Sequence[float] = TRAILS,
             duration: float = DURATION, dt: float = 1e-3) -> ChassisRun:
    """Table 5.10 test ``test`` (1 turned in, 2 turned out) for each trail."""
    from ddmr_twin.model import inverse_summary_batch
    label, left, right = TESTS[test]
    motion = straight_acceleration(duration=duration, dt=dt)
    robots = [robot.replace(**{'casters.trail': float(d4)}) for d4 in trails]
    summaries = inverse_summary_batch(robots, motion, initial_headings=0.0,
                                      caster_angles=(math.radians(left), math.radians(right)))
    return ChassisRun(test, label, (left, right), tuple(trails),
                      [s.max_splay_force for s in summaries],
                      [s.min_splay_force for s in summaries],
                      [s.peak_drive_force for s in summaries])


def splay_series(robot: RobotParameters, test: int, trail: float, duration: float = DURATION,
                 dt: float = 1e-3, record_every: int = 10) -> tuple:
    """(time [s], F18 [N]) of one test at one trail, for the plots."""
    from ddmr_twin.model import inverse_dynamics
    _, left, right = TESTS[test]
    result = inverse_dynamics(robot.replace(**{'casters.trail': float(trail)}),
                              straight_acceleration(duration=duration, dt=dt), 0.0,
                              (math.radians(left), math.radians(right)),
                              record_every=record_every)
    return result.time, result.samples.F18
