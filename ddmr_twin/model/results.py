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

"""Results as small named objects: states over time and every reported channel."""

from __future__ import annotations

from dataclasses import dataclass
import math

from ddmr_twin.model import kernels as k
from ddmr_twin.model.channels import channel_index, CHANNELS
import numpy as np


class Samples:
    """
    Every channel of ``channels.CHANNELS``, for one instant (1-D) or over time (2-D).

    ``samples.drive_force_left`` and ``samples['F1']`` give the same values. Read-only.
    """

    __slots__ = ('values',)

    def __init__(self, values: np.ndarray) -> None:
        if values.shape[-1] != k.N_CHANNELS:
            raise ValueError(f'expected {k.N_CHANNELS} channels, got {values.shape[-1]}')
        values = np.array(values, dtype=float)
        values.setflags(write=False)
        object.__setattr__(self, 'values', values)

    def __getitem__(self, name_or_symbol: str):
        return self.values[..., channel_index(name_or_symbol)]

    def __getattr__(self, name: str):
        if name.startswith('__'):
            raise AttributeError(name)
        try:
            return self.values[..., channel_index(name)]
        except KeyError as err:
            raise AttributeError(str(err)) from None

    def __setattr__(self, name, value):
        raise AttributeError('Samples is read-only')

    def __len__(self) -> int:
        return self.values.shape[0] if self.values.ndim > 1 else 1

    def as_dict(self) -> dict:
        """Channel name -> value (float for one instant, array over time)."""
        cols = self.values
        if cols.ndim == 1:
            return {c.name: float(cols[i]) for i, c in enumerate(CHANNELS)}
        return {c.name: cols[:, i] for i, c in enumerate(CHANNELS)}

    @property
    def normal_loads(self) -> np.ndarray:
        """(..., 4) N1..N4 [N]: drive left, drive right, caster left, caster right."""
        return self.values[..., k.C_N1:k.C_N4 + 1]

    @property
    def drive_forces(self) -> np.ndarray:
        """(..., 2) F1, F2 [N]."""
        return self.values[..., k.C_F1:k.C_F2 + 1]


@dataclass(frozen=True)
class VehicleState:
    """
    The state of the forward model at one instant.

    Pose of ``base_link`` (point A) in the plane frame: +y up the primary slope, so ``yaw``
    is the thesis heading theta_1.
    """

    x: float                    # [m]
    y: float                    # [m]
    yaw: float                  # theta_1 [rad]
    forward_speed: float        # v3 [m/s]
    yaw_rate: float             # theta_1 dot [rad/s]
    caster_angle_left: float    # theta_5 [rad]
    caster_angle_right: float   # theta_6 [rad]
    wheel_angle_left: float     # theta_3 [rad]
    wheel_angle_right: float    # theta_4 [rad]
    drive_energy: float         # integral of F1 v9 + F2 v10 [J]

    @classmethod
    def from_vector(cls, x: np.ndarray) -> 'VehicleState':
        return cls(*(float(v) for v in x[:k.N_STATE]))

    def to_vector(self) -> np.ndarray:
        return np.array([self.x, self.y, self.yaw, self.forward_speed, self.yaw_rate,
                         self.caster_angle_left, self.caster_angle_right,
                         self.wheel_angle_left, self.wheel_angle_right, self.drive_energy])


@dataclass(frozen=True)
class StateSeries:
    """The forward model's states over time; each field is an array like ``time``."""

    time: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    forward_speed: np.ndarray
    yaw_rate: np.ndarray
    caster_angle_left: np.ndarray
    caster_angle_right: np.ndarray
    wheel_angle_left: np.ndarray
    wheel_angle_right: np.ndarray
    drive_energy: np.ndarray

    @classmethod
    def from_matrix(cls, time: np.ndarray, states: np.ndarray) -> 'StateSeries':
        cols = [np.ascontiguousarray(states[:, i]) for i in range(k.N_STATE)]
        return cls(time, *cols)

    def final(self) -> VehicleState:
        return VehicleState(*(float(getattr(self, f)[-1]) for f in (
            'x', 'y', 'yaw', 'forward_speed', 'yaw_rate', 'caster_angle_left',
            'caster_angle_right', 'wheel_angle_left', 'wheel_angle_right', 'drive_energy')))

    def in_start_frame(self, index: int = -1) -> tuple:
        """(x, y, yaw) of record ``index`` relative to the pose at t = 0 (REP-103)."""
        dx = self.x[index] - self.x[0]
        dy = self.y[index] - self.y[0]
        c, s = math.cos(self.yaw[0]), math.sin(self.yaw[0])
        return (float(c * dx + s * dy), float(-s * dx + c * dy),
                float(self.yaw[index] - self.yaw[0]))


@dataclass(frozen=True)
class SimulationResult:
    """A forward run: states and samples at the same instants."""

    robot: str
    states: StateSeries
    samples: Samples

    @property
    def time(self) -> np.ndarray:
        return self.states.time

    @property
    def forces(self) -> Samples:
        """Return the samples: forces by name or symbol (``forces.F9``)."""
        return self.samples

    @property
    def normal_loads(self) -> np.ndarray:
        return self.samples.normal_loads

    @property
    def energy(self) -> np.ndarray:
        return self.states.drive_energy


@dataclass(frozen=True)
class FiguresOfMerit:
    """The figures of merit of Chapter 5 for one run."""

    peak_drive_force: float     # max |F1|, |F2| [N]
    energy: float               # integral of F1 v9 + F2 v10 [J] (3.79), regeneration counted
    peak_shear_force: float     # max |F17| [N]
    peak_splay_force: float     # max |F18| [N]
    max_splay_force: float      # max F18 [N] (compression)
    min_splay_force: float      # min F18 [N] (splay)
    min_traction_margin: float  # min over both wheels [-]
    peak_drive_force_left: float
    peak_drive_force_right: float

    @classmethod
    def from_vector(cls, v: np.ndarray) -> 'FiguresOfMerit':
        return cls(*(float(x) for x in v[:k.N_SUMMARY]))


@dataclass(frozen=True)
class InverseResult:
    """An inverse run: prescribed motion, integrated pose and casters, samples, summary."""

    robot: str
    time: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    caster_angle_left: np.ndarray
    caster_angle_right: np.ndarray
    forward_speed: np.ndarray
    yaw_rate: np.ndarray
    samples: Samples
    summary: FiguresOfMerit

    @property
    def forces(self) -> Samples:
        return self.samples
