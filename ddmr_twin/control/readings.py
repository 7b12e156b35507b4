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
What a drive reports: wheel states (with a simulation's ground truth) and loop timing.

Plain frozen dataclasses: a drive (:class:`ddmr_twin.drive.base.DriveInterface`) returns
them, the estimation of this package (:mod:`ddmr_twin.control.estimator`) takes them. They
live here, below both, so ``control`` does not import ``drive``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GroundTruth:
    """What only a simulation knows: the true pose and the forward model's channels."""

    x: float                    # base_link in the plane frame [m]
    y: float                    # [m]
    yaw: float                  # theta_1 [rad]
    forward_speed: float        # v3 [m/s]
    yaw_rate: float             # theta_1 dot [rad/s]
    caster_angles: tuple        # (theta_5, theta_6) [rad]
    drive_energy: float         # integral of F1 v9 + F2 v10 [J]
    samples: object             # ddmr_twin.model.Samples of the forward model


@dataclass(frozen=True)
class WheelStates:
    """One reading of both drive wheels (index 0 left W1, 1 right W2)."""

    stamp_ns: int               # acquisition time, ROS system clock [ns]
    position: tuple             # theta_3, theta_4 [rad] (encoders)
    velocity: tuple             # theta_3 dot, theta_4 dot [rad/s]
    effort: tuple               # wheel torque [N m] (motor torque through the gearbox)
    current: tuple              # motor current [A]
    saturated_steps: int = 0    # control steps with the torque request above peak, total
    fault: str | None = None    # a drive fault (the drive is in its safe state) or None
    ground_truth: GroundTruth | None = None     # sim only
    # integral of the wheel torques since open() [N m s]: the node takes the mean torque of
    # the interval between two readings from it (None: the drive only has samples)
    effort_impulse: tuple | None = None
    # integral of the motor currents since open() [A s], likewise for the mean current
    current_impulse: tuple | None = None


@dataclass(frozen=True)
class LoopTiming:
    """Timing of the drive's control loop, as cumulative histograms."""

    period: float               # nominal period [s]
    resolution: float           # histogram bin width [s]
    lateness_counts: np.ndarray  # ticks per lateness bin (actual - scheduled start)
    latency_counts: np.ndarray  # set-points per cmd_vel-stamp-to-applied latency bin
    overruns: int               # ticks later than the lateness limit
    ticks: int


__all__ = ['GroundTruth', 'LoopTiming', 'WheelStates']
