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
The caster reaction-force rig, Sec. 4.1: Table 4.1 configurations at the rig speeds.

One loaded caster is pulled along a straight line from an initial caster angle theta_5i
(the thesis does not give it: :data:`INITIAL_ANGLE_DEG` = 175 deg, a caster nearly
reversed, as in Sec. 5.4). Each run lasts until the closed form of (3.16),
``tan(theta_5 / 2) = tan(theta_5i / 2) exp(-v t / d4)``, is below
:data:`FINAL_ANGLE_DEG`, plus 20 %. Reported: peak longitudinal |F9| and lateral |F11|
king-pin forces against load (Figs. 4.15/4.16) and against trail at 278.5 N (Figs.
4.20/4.21), and caster angle against time at the three speeds of Sec. 4.1.1.4 (Figs.
4.22-4.24, configuration 5: 278.5 N, 0.075 m).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

from ddmr_twin.model.caster_rig import RIG_CONFIGURATIONS, RIG_SPEEDS

INITIAL_ANGLE_DEG = 175.0
FINAL_ANGLE_DEG = 0.1
TIME_SERIES_CONFIGURATION = 5


def run_duration(trail: float, speed: float, initial_deg: float = INITIAL_ANGLE_DEG) -> float:
    """Time [s] for the caster to swing to FINAL_ANGLE_DEG (closed form), plus 20 %."""
    ratio = math.tan(math.radians(initial_deg) / 2) / math.tan(math.radians(FINAL_ANGLE_DEG) / 2)
    return 1.2 * trail / speed * math.log(abs(ratio))


@dataclass(frozen=True)
class RigPeak:
    """Peak forces of one configuration at one speed."""

    configuration: int
    load: float                 # N_c [N]
    trail: float                # d4 [m]
    speed: float                # [m/s]
    peak_longitudinal_force: float  # max |F9| [N]
    peak_lateral_force: float       # max |F11| [N]
    duration: float             # [s]


def run_all(configurations: Sequence[int] = tuple(RIG_CONFIGURATIONS),
            speeds: Sequence[float] = RIG_SPEEDS, dt: float = 1e-3,
            initial_deg: float = INITIAL_ANGLE_DEG, keep=()) -> tuple:
    """
    Peaks of every configuration at every speed.

    Returns (list of RigPeak, {(configuration, speed): RigResult} for the pairs in ``keep``).
    """
    from ddmr_twin.model import simulate_caster_rig
    peaks, kept = [], {}
    for c in configurations:
        load, trail = RIG_CONFIGURATIONS[c]
        for v in speeds:
            duration = run_duration(trail, v, initial_deg)
            result = simulate_caster_rig(load, trail, v, math.radians(initial_deg), duration, dt)
            peaks.append(RigPeak(c, load, trail, v, result.peak_longitudinal_force,
                                 result.peak_lateral_force, duration))
            if (c, v) in keep:
                kept[(c, v)] = result
    return peaks, kept
