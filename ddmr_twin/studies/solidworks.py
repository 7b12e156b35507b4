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
The Solidworks Motion comparison, Sec. 4.2.1 / Table 4.4: eight torque tests.

The simplified vehicle of Table 4.3 (casters, rolling resistance and contact patches
ignored) is driven from rest by constant wheel torques tau_1 (left) and tau_2 (right) from
theta_1i = 0 on level ground or on a 2 deg slope (theta_1 = 0 drives across it, downhill on
the right). The thesis does not give the run length: :data:`DURATION` = 10 s. Paths are in
the thesis's global frame: y1 the initial direction of travel, x1 to its right (downhill).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from ddmr_twin.config import RobotParameters
import numpy as np

# test -> (tau_1 [N m], tau_2 [N m], theta_1i [rad], theta_2 [deg])
TABLE_4_4 = {
    1: (100.0, 100.0, 0.0, 0.0),
    2: (-100.0, -100.0, 0.0, 0.0),
    3: (25.0, 250.0, 0.0, 0.0),
    4: (-100.0, 100.0, 0.0, 0.0),
    5: (100.0, 100.0, 0.0, 2.0),
    6: (-100.0, -100.0, 0.0, 2.0),
    7: (25.0, 250.0, 0.0, 2.0),
    8: (-100.0, 100.0, 0.0, 2.0),
}
DURATION = 10.0     # [s]


@dataclass(frozen=True)
class SolidworksRun:
    """One test: the path and the final state."""

    test: int
    torques: tuple              # (tau_1, tau_2) [N m]
    heading: float              # theta_1i [rad]
    slope_deg: float            # theta_2 [deg]
    time: np.ndarray            # [s]
    x1: np.ndarray              # [m]
    y1: np.ndarray              # [m]
    heading_change: np.ndarray  # theta_1 - theta_1i [rad]
    forward_speed: np.ndarray   # v3 [m/s]
    yaw_rate: np.ndarray        # [rad/s]

    def final(self) -> dict:
        return {'test': self.test, 'tau_1': self.torques[0], 'tau_2': self.torques[1],
                'theta_1i': self.heading, 'theta_2_deg': self.slope_deg,
                'x1': float(self.x1[-1]), 'y1': float(self.y1[-1]),
                'heading_change': float(self.heading_change[-1]),
                'forward_speed': float(self.forward_speed[-1]),
                'yaw_rate': float(self.yaw_rate[-1])}


def run_test(robot: RobotParameters, test: int, duration: float = DURATION,
             dt: float = 1e-3, record_every: int = 10) -> SolidworksRun:
    """Table 4.4 test ``test`` (1-8) on ``robot`` (normally solidworks_test_vehicle)."""
    from ddmr_twin.model import kernels as k, simulate
    from ddmr_twin.studies.stability import thesis_global
    tau1, tau2, heading, slope_deg = TABLE_4_4[test]
    variant = robot.replace(**{'terrain.slope_primary': math.radians(slope_deg)})
    result = simulate(variant, (tau1, tau2), duration, dt=dt, initial_heading=heading,
                      record_every=record_every)
    st = result.states
    full = np.zeros((st.time.size, k.N_STATE))
    full[:, k.X_X], full[:, k.X_Y], full[:, k.X_YAW] = st.x, st.y, st.yaw
    x1, y1, dyaw = thesis_global(full)
    return SolidworksRun(test, (tau1, tau2), heading, slope_deg, st.time, x1, y1, dyaw,
                         st.forward_speed, st.yaw_rate)
