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
Inverse dynamics: prescribed motion in, the drive forces it needs (3.36)/(3.37) out.

The caster angles (3.16)/(3.17) and the pose are integrated along the motion (RK4), since
the caster reactions depend on them. The sign function is exact here (sgn(0) = 0: a wheel
that does not turn has no rolling resistance), as docs/MODEL.md's reading decisions say.
"""

from __future__ import annotations

import math
from typing import Sequence

from ddmr_twin.config import RobotParameters
from ddmr_twin.errors import ModelError
from ddmr_twin.model import kernels as k
from ddmr_twin.model.forward import check_record_memory
from ddmr_twin.model.parameters import pack, pack_many
from ddmr_twin.model.results import FiguresOfMerit, InverseResult, Samples
from ddmr_twin.model.trajectories import Motion
import numpy as np


def _arrays(motion: Motion) -> tuple:
    arrays = tuple(np.ascontiguousarray(a, dtype=float) for a in (
        motion.speed, motion.yaw_rate, motion.accel, motion.yaw_accel))
    if any(a.shape != arrays[0].shape or a.ndim != 1 or a.size % 2 != 1 for a in arrays):
        raise ModelError('motion: expected four 1-D arrays of 2 n + 1 half-step samples')
    if not all(np.all(np.isfinite(a)) for a in arrays):
        raise ModelError('motion: values must be finite')
    return arrays


def inverse_dynamics(robot: RobotParameters, motion: Motion, initial_heading: float = 0.0,
                     caster_angles: tuple = (0.0, 0.0), record_every: int = 1,
                     standstill_speed: float = 0.0) -> InverseResult:
    """
    Drive forces, casters and loads along ``motion`` (every ``record_every`` steps).

    ``standstill_speed`` > 0 uses the forward model's regularised sign instead of sgn.
    """
    speed, yaw_rate, accel, yaw_accel = _arrays(motion)
    if record_every < 1:
        raise ModelError(f'record_every = {record_every!r}: must be >= 1')
    n = motion.n_steps
    n_rec = n // record_every + (1 if n % record_every else 0) + 1
    check_record_memory(n_rec, 5 + k.N_CHANNELS, 'inverse_dynamics')
    kin = np.empty((n_rec, 5))
    samples = np.empty((n_rec, k.N_CHANNELS))
    summary = np.empty(k.N_SUMMARY)
    z0 = np.array([0.0, 0.0, initial_heading, caster_angles[0], caster_angles[1]])
    rec = k.simulate_inverse(z0, speed, yaw_rate, accel, yaw_accel, motion.dt, n, pack(robot),
                             float(standstill_speed), record_every, kin, samples, summary)
    steps = np.minimum(np.arange(rec) * record_every, n)
    return InverseResult(
        robot.name, steps * motion.dt, kin[:rec, 0], kin[:rec, 1], kin[:rec, 2],
        kin[:rec, 3], kin[:rec, 4], speed[2 * steps], yaw_rate[2 * steps],
        Samples(samples[:rec]), FiguresOfMerit.from_vector(summary))


def inverse_summary_batch(robots: Sequence[RobotParameters] | np.ndarray, motion: Motion,
                          initial_headings=0.0, caster_angles: tuple = (0.0, 0.0)) -> list:
    """
    Figures of merit of many variants along one motion (the sensitivity study's inner loop).

    Returns one :class:`FiguresOfMerit` per variant.
    """
    speed, yaw_rate, accel, yaw_accel = _arrays(motion)
    ps = robots if isinstance(robots, np.ndarray) else pack_many(robots)
    n_var = ps.shape[0]
    z0s = np.zeros((n_var, 5))
    z0s[:, 2] = initial_headings
    z0s[:, 3] = caster_angles[0]
    z0s[:, 4] = caster_angles[1]
    summaries = np.empty((n_var, k.N_SUMMARY))
    k.simulate_inverse_batch(z0s, speed, yaw_rate, accel, yaw_accel, motion.dt,
                             motion.n_steps, ps, 0.0, summaries)
    return [FiguresOfMerit.from_vector(s) for s in summaries]


class InverseDynamicsTracker:
    """
    Online inverse dynamics along a measured motion (the node, in sim and hardware alike).

    Each :meth:`update` integrates pose and casters over ``dt`` with the motion varying
    linearly from the previous values, then returns every channel for the new instant:
    the drive forces the model says the measured motion needs.
    """

    def __init__(self, robot: RobotParameters, initial_heading: float = 0.0,
                 caster_angles: tuple = (0.0, 0.0),
                 standstill_speed: float | None = None) -> None:
        self.robot = robot
        self._p = pack(robot)
        self._eps = robot.model.standstill_speed if standstill_speed is None \
            else float(standstill_speed)
        self._z = np.array([0.0, 0.0, initial_heading, caster_angles[0], caster_angles[1]])
        self._last = (0.0, 0.0)
        self._out = np.empty(k.N_CHANNELS)
        self._zdot = [np.empty(5) for _ in range(4)]
        self._tmp = np.empty(5)

    @property
    def heading(self) -> float:
        return float(self._z[2])

    @property
    def caster_angles(self) -> tuple:
        return float(self._z[3]), float(self._z[4])

    def set_robot(self, robot: RobotParameters) -> None:
        """Use new parameters (e.g. a changed slope) from the next update on."""
        self.robot = robot
        self._p = pack(robot)

    def _integrate(self, dt: float, v0: float, w0: float, v1: float, w1: float) -> None:
        """One RK4 step of pose and casters over ``dt`` with (v3, w) linear in time."""
        vm, wm = 0.5 * (v0 + v1), 0.5 * (w0 + w1)
        z, tmp = self._z, self._tmp
        k1, k2, k3, k4 = self._zdot
        k._kinematic_rates(z, v0, w0, self._p, k1)
        tmp[:] = z + 0.5 * dt * k1
        k._kinematic_rates(tmp, vm, wm, self._p, k2)
        tmp[:] = z + 0.5 * dt * k2
        k._kinematic_rates(tmp, vm, wm, self._p, k3)
        tmp[:] = z + dt * k3
        k._kinematic_rates(tmp, v1, w1, self._p, k4)
        z += dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    def update_interval(self, dt: float, speed: float, yaw_rate: float,
                        distance: float | None = None,
                        heading_change: float | None = None) -> Samples:
        """
        Return the sample at the middle of the interval ending now (mean accelerations).

        ``speed``, ``yaw_rate`` are v3, theta_1 dot at the end of the ``dt`` [s] since the
        last call. The accelerations are the interval's means, ``(v3 - v3_last) / dt``: what
        the interval's mean drive force (the wheel torque impulse over ``dt``, divided by
        ``dt``) is balanced against, so the comparison has no differentiation lag. The
        casters and the pose are integrated to the midpoint, sampled, then on to the end.

        With the encoders' ``distance`` [m] and ``heading_change`` [rad] over the interval,
        the casters follow those exactly: their rates (3.16)/(3.17) are linear in (v3, w),
        so a caster angle depends on the path, not on its timing, and the increments are
        more exact than an interpolation of the end speeds. The caster forces are very
        sensitive to the caster angles (the relaxation (4.2) is steep below theta_F).
        """
        values = (dt, speed, yaw_rate)
        if not all(math.isfinite(v) for v in values) or dt <= 0.0:
            raise ModelError(f'inverse tracker: non-finite or non-positive input {values}')
        v0, w0 = self._last
        v1, w1 = float(speed), float(yaw_rate)
        if distance is None or heading_change is None:
            vm, wm = 0.5 * (v0 + v1), 0.5 * (w0 + w1)
            self._integrate(0.5 * dt, v0, w0, vm, wm)
            second = (vm, wm, v1, w1)
        else:
            if not (math.isfinite(distance) and math.isfinite(heading_change)):
                raise ModelError('inverse tracker: non-finite encoder increments')
            vm, wm = distance / dt, heading_change / dt
            self._integrate(0.5 * dt, vm, wm, vm, wm)
            second = (vm, wm, vm, wm)
        z = self._z
        k.inverse_sample(z[2], vm, wm, z[3], z[4], (v1 - v0) / dt, (w1 - w0) / dt,
                         self._p, self._eps, self._out)
        self._integrate(0.5 * dt, *second)
        self._last = (v1, w1)
        return Samples(self._out)

    def update(self, dt: float, speed: float, yaw_rate: float, accel: float,
               yaw_accel: float) -> Samples:
        """Advance by ``dt`` to the measured (v3, w, v3dot, wdot) and return the sample."""
        values = (dt, speed, yaw_rate, accel, yaw_accel)
        if not all(math.isfinite(v) for v in values) or dt < 0.0:
            raise ModelError(f'inverse tracker: non-finite or negative input {values}')
        if dt > 0.0:
            self._integrate(dt, *self._last, float(speed), float(yaw_rate))
        self._last = (float(speed), float(yaw_rate))
        z = self._z
        k.inverse_sample(z[2], float(speed), float(yaw_rate), z[3], z[4], float(accel),
                         float(yaw_accel), self._p, self._eps, self._out)
        return Samples(self._out)
