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
Prescribed motions: the study trajectories of Sec. 5.2 / Table 5.3 and helpers.

A :class:`Motion` holds forward speed v3, yaw rate, and their derivatives sampled every
``dt / 2`` (so RK4's midpoints use prescribed values). The S-path follows the reading
decisions of docs/MODEL.md: speed ramps 0 -> 0.13 m/s at 0.1 m/s^2 and back at the end;
straight, U-turn left (pi), straight, U-turn right (pi), straight, the straights of equal
duration; each U-turn ramps the yaw rate 0 -> 0.061 rad/s at 0.01 rad/s^2, holds it and
ramps back so the heading changes by exactly pi; 160 s in all. Trajectories 6/7 turn on the
spot counter-clockwise: the yaw rate ramps to 0.061 rad/s at 0.01 rad/s^2 and is held to
106 s.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from ddmr_twin.errors import ModelError
import numpy as np

STUDY_SPEED = 0.13           # [m/s], Sec. 5.3.1
STUDY_ACCEL = 0.1            # [m/s^2]
STUDY_YAW_RATE = 0.061       # [rad/s]
STUDY_YAW_ACCEL = 0.01       # [rad/s^2]
S_PATH_DURATION = 160.0      # [s]
SPIN_DURATION = 106.0        # [s]
STUDY_SLOPE = math.radians(5.0)

# Table 5.3: trajectory -> (slope theta_2 [rad], path); path 1-4 headings of Fig. 5.2
PATH_HEADINGS = {1: 0.0, 2: math.pi, 3: math.pi / 2, 4: 3 * math.pi / 2}
TRAJECTORIES = {
    1: (0.0, 1), 2: (STUDY_SLOPE, 1), 3: (STUDY_SLOPE, 2), 4: (STUDY_SLOPE, 3),
    5: (STUDY_SLOPE, 4), 6: (0.0, 'spin'), 7: (STUDY_SLOPE, 'spin'),
}


@dataclass(frozen=True)
class Motion:
    """A prescribed motion of point A: values at t = 0, dt/2, dt, ... (2 n + 1 samples)."""

    dt: float
    speed: np.ndarray           # v3 [m/s]
    yaw_rate: np.ndarray        # theta_1 dot [rad/s]
    accel: np.ndarray           # v3 dot [m/s^2]
    yaw_accel: np.ndarray       # theta_1 ddot [rad/s^2]

    @property
    def n_steps(self) -> int:
        return (self.speed.shape[0] - 1) // 2

    @property
    def duration(self) -> float:
        return self.n_steps * self.dt

    @property
    def time(self) -> np.ndarray:
        """Return the times of the full steps [s]."""
        return np.arange(self.n_steps + 1) * self.dt

    def heading_change(self) -> float:
        """Integral of the yaw rate over the motion [rad] (Simpson on the half steps)."""
        w = self.yaw_rate
        return float(self.dt / 6.0 * (w[0:-1:2] + 4 * w[1::2] + w[2::2]).sum())

    @classmethod
    def from_samples(cls, time: np.ndarray, speed: np.ndarray, yaw_rate: np.ndarray,
                     dt: float) -> 'Motion':
        """Resample measured (t, v3, w) to a fixed step, differentiating for accelerations."""
        time = np.asarray(time, dtype=float)
        if time.ndim != 1 or time.size < 2 or np.any(np.diff(time) <= 0):
            raise ModelError('time: expected an increasing 1-D array of at least 2 values')
        n = int(math.floor((time[-1] - time[0]) / dt + 1e-9))
        half = time[0] + np.arange(2 * n + 1) * dt / 2
        v = np.interp(half, time, speed)
        w = np.interp(half, time, yaw_rate)
        return cls(dt, v, w, np.gradient(v, dt / 2), np.gradient(w, dt / 2))


def _ramp_profile(t: np.ndarray, segments) -> tuple:
    """Piecewise-constant acceleration: segments of (duration, rate); returns (value, slope)."""
    value = np.zeros_like(t)
    slope = np.zeros_like(t)
    start = 0.0
    level = 0.0
    for duration, rate in segments:
        inside = (t >= start) & (t < start + duration)
        value[inside] = level + rate * (t[inside] - start)
        slope[inside] = rate
        level += rate * duration
        start += duration
    value[t >= start] = level
    return value, slope


def s_path(dt: float = 1e-3, speed: float = STUDY_SPEED, accel: float = STUDY_ACCEL,
           yaw_rate: float = STUDY_YAW_RATE, yaw_accel: float = STUDY_YAW_ACCEL,
           duration: float = S_PATH_DURATION) -> Motion:
    """Build the vineyard S-path of Sec. 5.2 (paths 1-4 differ only in initial heading)."""
    ramp_w = yaw_rate / yaw_accel
    turn_hold = (math.pi - yaw_rate * ramp_w) / yaw_rate
    if turn_hold < 0:
        raise ModelError('yaw_rate and yaw_accel too small for a U-turn of pi')
    turn = 2 * ramp_w + turn_hold
    straight = (duration - 2 * turn) / 3.0
    ramp_v = speed / accel
    if straight < ramp_v:
        raise ModelError(f'duration = {duration}: too short for the S-path')
    n = int(round(duration / dt))
    t = np.arange(2 * n + 1) * dt / 2
    v, vdot = _ramp_profile(t, [(ramp_v, accel), (duration - 2 * ramp_v, 0.0),
                                (ramp_v, -accel)])
    w, wdot = _ramp_profile(t, [
        (straight, 0.0),
        (ramp_w, yaw_accel), (turn_hold, 0.0), (ramp_w, -yaw_accel),
        (straight, 0.0),
        (ramp_w, -yaw_accel), (turn_hold, 0.0), (ramp_w, yaw_accel),
    ])
    return Motion(dt, v, w, vdot, wdot)


def spin(dt: float = 1e-3, yaw_rate: float = STUDY_YAW_RATE,
         yaw_accel: float = STUDY_YAW_ACCEL, duration: float = SPIN_DURATION) -> Motion:
    """Build the turn on the spot, counter-clockwise (trajectories 6 and 7)."""
    n = int(round(duration / dt))
    t = np.arange(2 * n + 1) * dt / 2
    w, wdot = _ramp_profile(t, [(yaw_rate / yaw_accel, yaw_accel)])
    zeros = np.zeros_like(t)
    return Motion(dt, zeros, w, zeros.copy(), wdot)


def constant_motion(speed: float, yaw_rate: float, duration: float,
                    dt: float = 1e-3) -> Motion:
    """Constant v3 and yaw rate (steady straight line or circle)."""
    n = int(round(duration / dt))
    ones = np.ones(2 * n + 1)
    return Motion(dt, speed * ones, yaw_rate * ones, 0 * ones, 0 * ones)


def study_trajectory(number: int, dt: float = 1e-3) -> tuple:
    """Table 5.3 trajectory ``number`` (1-7): (Motion, slope theta_2 [rad], heading [rad])."""
    if number not in TRAJECTORIES:
        raise ModelError(f'trajectory = {number!r}: expected 1-7 (Table 5.3)')
    slope, path = TRAJECTORIES[number]
    if path == 'spin':
        return spin(dt), slope, 0.0
    return s_path(dt), slope, PATH_HEADINGS[path]
