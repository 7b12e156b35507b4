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

"""The fitted parameters: robot-file keys within their valid ranges, per-wheel torque scales."""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

from ddmr_twin.config import parameter_range, RobotParameters
from ddmr_twin.errors import CalibrationError, ConfigError

TORQUE_SCALE_KEYS = ('torque_scale_left', 'torque_scale_right')
TORQUE_SCALE_RANGE = (0.2, 5.0)


@dataclass(frozen=True)
class FitParameter:
    """One fitted key with its initial value, bounds and scale."""

    key: str
    initial: float
    low: float
    high: float
    scale: float


def fit_parameters(robot: RobotParameters, keys: Sequence[str]) -> list:
    """Check the ``--fit`` keys against the robot; ConfigError names an unknown one."""
    out = []
    seen = set()
    for key in keys:
        key = key.strip()
        if key.startswith('robot.'):
            key = key[len('robot.'):]
        if not key or key in seen:
            continue
        seen.add(key)
        if key in TORQUE_SCALE_KEYS:
            low, high, low_open, high_open = (*TORQUE_SCALE_RANGE, False, False)
            value = 1.0
        else:
            low, high, low_open, high_open = parameter_range(key)
            group, _, name = key.partition('.')
            value = getattr(getattr(robot, group), name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f'robot.{key}: not a numeric parameter')
            value = float(value)
        span = high - low
        margin = 1e-9 * max(1.0, abs(low), abs(high)) if math.isfinite(span) else 1e-9
        low_b = low + margin if low_open else low
        high_b = high - margin if high_open else high
        scale = abs(value) if value != 0.0 else min(1.0, 0.1 * span)
        initial = min(max(value, low_b), high_b)
        out.append(FitParameter(key, initial, low_b, high_b, scale))
    if not out:
        raise ConfigError('--fit: no parameter given')
    return out


def apply(robot: RobotParameters, parameters: Sequence[FitParameter], values) -> tuple:
    """(robot with the values, per-wheel torque scales)."""
    changes = {}
    scales = [1.0, 1.0]
    for parameter, value in zip(parameters, values):
        if parameter.key in TORQUE_SCALE_KEYS:
            scales[TORQUE_SCALE_KEYS.index(parameter.key)] = float(value)
        else:
            changes[parameter.key] = float(value)
    try:
        return (robot.replace(**changes) if changes else robot), tuple(scales)
    except ConfigError as err:
        raise CalibrationError(f'parameters left the valid region: {err}') from err
