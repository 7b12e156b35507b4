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

"""Packing of :class:`~ddmr_twin.config.RobotParameters` into the kernels' parameter vector."""

import math

from ddmr_twin.config import RobotParameters
from ddmr_twin.model import kernels as k
import numpy as np


def scrub_coefficient(tire_pressure: float, scale: float) -> float:
    """``scale * 2 / (3 sqrt(pi p))`` [Pa^-1/2]: tau = coefficient * mu * N^1.5, (3.44)."""
    return scale * 2.0 / (3.0 * math.sqrt(math.pi * tire_pressure))


def pack(robot: RobotParameters) -> np.ndarray:
    """Return the parameter vector ``p`` of the kernels for ``robot`` (thesis symbols)."""
    p = np.zeros(k.N_PARAMS)
    body, drive, casters = robot.body, robot.drive_wheels, robot.casters
    p[k.P_MASS] = body.mass
    p[k.P_YAW_INERTIA] = body.yaw_inertia
    p[k.P_D1] = body.com_x
    p[k.P_L1] = -body.com_y
    p[k.P_H1] = body.com_height
    p[k.P_R1] = drive.radius
    p[k.P_L2] = drive.half_track
    p[k.P_IW] = drive.inertia
    p[k.P_D3] = casters.wheel_base
    p[k.P_L3] = casters.half_track
    p[k.P_D4] = casters.trail
    p[k.P_CASTERS_ON] = 1.0 if casters.enabled else 0.0
    p[k.P_K1_LEFT] = drive.rolling_resistance_left
    p[k.P_K1_RIGHT] = drive.rolling_resistance_right
    p[k.P_K2] = casters.rolling_resistance
    p[k.P_MU_DRIVE] = drive.friction_coefficient
    p[k.P_MU_CASTER] = casters.friction_coefficient
    p[k.P_SCRUB_DRIVE] = scrub_coefficient(drive.tire_pressure, drive.scrub_torque_scale)
    p[k.P_SCRUB_CASTER] = scrub_coefficient(casters.tire_pressure, casters.scrub_torque_scale)
    p[k.P_THETA_F] = casters.relaxation_angle
    p[k.P_SLOPE_P] = robot.terrain.slope_primary
    p[k.P_SLOPE_S] = robot.terrain.slope_secondary
    p[k.P_G] = robot.terrain.gravity
    p[k.P_EPS] = robot.model.standstill_speed
    p[k.P_SPEED_FRICTION] = 1.0 if robot.model.speed_dependent_friction else 0.0
    p[k.P_LOAD_PASSES] = float(robot.model.load_passes)
    p[k.P_SIN_SLOPE_P] = math.sin(robot.terrain.slope_primary)
    p[k.P_SIN_SLOPE_S] = math.sin(robot.terrain.slope_secondary)
    return p


def pack_many(robots) -> np.ndarray:
    """Stack :func:`pack` of several robots into a (B, N_PARAMS) matrix."""
    return np.ascontiguousarray(np.stack([pack(r) for r in robots]))
