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
The residuals of the two methods, per dataset, for one set of fitted parameters.

``inverse``: the drive forces the inverse model needs for the measured motion
(:func:`~ddmr_twin.calibration.dataset.inverse_forces`) against the measured ones (wheel
torque / r1). ``forward``: the forward model driven by the measured torques over short
shooting windows, each re-initialised from the measured state, its wheel speeds against the
measured ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

from ddmr_twin.calibration.dataset import (Dataset, FitOptions, inverse_forces, motion, robot_for,
                                           savgol, wheel_torque_from_current)
from ddmr_twin.config import RobotParameters
from ddmr_twin.errors import CalibrationError
from ddmr_twin.model import kernels as k
from ddmr_twin.model.parameters import pack
import numpy as np


def measured_torque(dataset: Dataset, robot: RobotParameters, scales: tuple,
                    smooth: bool = True) -> np.ndarray:
    """Measured wheel torques (n, 2) [N m]: effort, or rebuilt from current (Sec. 4.3.1.1)."""
    if dataset.torque_source == 'current':
        torque = wheel_torque_from_current(robot.motor, dataset.current,
                                           dataset.wheel_speed_raw)
    else:
        torque = dataset.effort
    torque = torque * np.asarray(scales)
    if smooth:
        # non-finite samples and their smoothing neighbourhood are masked (prepare): the
        # filling only keeps the filter's arithmetic finite
        filled = np.where(np.isfinite(torque), torque, 0.0)
        torque = savgol(filled, dataset.smoothing_samples,
                        3 if dataset.smoothing_samples > 4 else 1)
    return torque


def inverse_residual(dataset: Dataset, robot: RobotParameters, scales: tuple) -> np.ndarray:
    """Model minus measured drive force [N] at the masked samples, both wheels (m, 2)."""
    model, _, _ = inverse_forces(dataset, robot)
    measured = measured_torque(dataset, robot, scales) / robot.drive_wheels.radius
    return (model - measured)[dataset.mask]


@dataclass
class ShootingWindows:
    """The forward method's windows of one dataset: start rows and initial states."""

    starts: np.ndarray          # (B,) grid index of each window's first sample
    length: int                 # samples per window (including the first)
    substeps: int               # integration steps per grid step
    states: np.ndarray          # (B, N_STATE) initial states
    mask: np.ndarray            # (B, length) compared samples
    torque_cache: dict = field(default_factory=dict)


def shooting_windows(dataset: Dataset, robot: RobotParameters,
                     options: FitOptions) -> ShootingWindows:
    """Windows of ``options.window`` seconds, initialised from the measured motion."""
    robot = robot_for(dataset, robot)
    length = max(3, int(round(options.window / dataset.dt)) + 1)
    substeps = max(1, int(math.ceil(dataset.dt / options.forward_dt - 1e-9)))
    n = dataset.time.size
    _, kin, _ = inverse_forces(dataset, robot)
    v, w, _, _ = motion(dataset, robot)
    starts = []
    start = 0
    while start + length <= n:
        if dataset.valid[start:start + length].all():
            starts.append(start)
            start += length - 1
        else:
            start += 1
    if not starts:
        raise CalibrationError(f'{dataset.source}: no gap-free window of {options.window} s')
    starts = np.array(starts)
    states = np.zeros((starts.size, k.N_STATE))
    states[:, k.X_YAW] = kin[starts, 2]
    states[:, k.X_V] = v[starts]
    states[:, k.X_W] = w[starts]
    states[:, k.X_CASTER_LEFT] = kin[starts, 3]
    states[:, k.X_CASTER_RIGHT] = kin[starts, 4]
    rows = starts[:, None] + np.arange(length)[None, :]
    mask = dataset.valid[rows].copy()
    mask[:, 0] = False
    return ShootingWindows(starts, length, substeps, states, mask)


def forward_speeds(dataset: Dataset, robot: RobotParameters, scales: tuple,
                   windows: ShootingWindows) -> np.ndarray:
    """Return the simulated wheel speeds (B, length, 2) [rad/s] of every window."""
    robot_d = robot_for(dataset, robot)
    steps = (windows.length - 1) * windows.substeps
    fine = dataset.dt / windows.substeps
    key = (tuple(scales), robot_d.motor) if dataset.torque_source == 'current' \
        else tuple(scales)
    cached = windows.torque_cache.get(key)
    if cached is None:
        # the torques per half step of every window (they change only with the torque
        # scales or the motor parameters: cached)
        torque = measured_torque(dataset, robot_d, scales)
        local = np.arange(2 * steps + 1) * (0.5 * fine)
        t = (dataset.time[windows.starts][:, None] + local[None, :]).ravel()
        cached = np.empty((windows.starts.size, 2 * steps + 1, 2))
        for side in (0, 1):
            cached[:, :, side] = np.interp(t, dataset.time, torque[:, side]).reshape(
                windows.starts.size, -1)
        if len(windows.torque_cache) > 64:
            windows.torque_cache.clear()
        windows.torque_cache[key] = cached
    table = cached
    p = pack(robot_d)
    ps = np.ascontiguousarray(np.broadcast_to(p, (windows.starts.size, p.size)))
    x = windows.states.copy()
    n_rec = windows.length
    states = np.empty((windows.starts.size, n_rec, k.N_STATE))
    samples = np.empty((windows.starts.size, n_rec, k.N_CHANNELS))
    k.simulate_forward_batch(x, table, fine, steps, k.METHOD_RK4, ps, windows.substeps,
                             states, samples)
    r1 = robot_d.drive_wheels.radius
    l2 = robot_d.drive_wheels.half_track
    v, w = states[:, :, k.X_V], states[:, :, k.X_W]
    return np.stack([(v - l2 * w) / r1, (v + l2 * w) / r1], axis=-1)


def forward_residual(dataset: Dataset, robot: RobotParameters, scales: tuple,
                     windows: ShootingWindows) -> np.ndarray:
    """Return simulated minus measured wheel speed [rad/s] at the compared samples."""
    simulated = forward_speeds(dataset, robot, scales, windows)
    rows = windows.starts[:, None] + np.arange(windows.length)[None, :]
    measured = dataset.wheel_speed[rows]
    diff = simulated - measured
    if not np.all(np.isfinite(diff)):
        diff = np.where(np.isfinite(diff), diff, 1e3)
    return diff[windows.mask]
