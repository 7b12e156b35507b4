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
The caster reaction-force rig of Sec. 4.1: one loaded caster pulled in a straight line.

The king pin moves along the rig at constant speed, so theta_7 = 0 and the caster angle is
the misalignment. The swivel follows (3.16) with zero yaw rate,
``theta_5 dot = -(v / d4) sin theta_5``, whose closed form
``tan(theta_5 / 2) = tan(theta_5i / 2) exp(-v t / d4)`` the tests use.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from ddmr_twin.errors import ModelError
from ddmr_twin.model import kernels as k
from ddmr_twin.model._jit import njit
from ddmr_twin.model.parameters import scrub_coefficient
import numpy as np

# Table 4.1: configuration -> (caster load N_c [N], trail d4 [m])
RIG_CONFIGURATIONS = {
    i + 1: (load, trail)
    for i, (trail, load) in enumerate(
        (t, n) for t in (0.075, 0.1, 0.125) for n in (82.3, 131.3, 180.4, 229.4, 278.5))
}
RIG_SPEEDS = (0.0095, 0.0122, 0.025)    # [m/s], Sec. 4.1.1.4


@dataclass(frozen=True)
class RigTire:
    """The rig's caster tire, Table 4.2."""

    radius: float = 0.125                   # [m]
    tire_pressure: float = 55158.0          # [Pa]
    friction_coefficient: float = 0.546     # dynamic COF, Table 4.2
    rolling_resistance: float = 0.029       # k2
    relaxation_angle: float = math.radians(14.5)   # theta_F11,12max, Sec. 4.1.2.3
    speed_dependent_friction: bool = True


@dataclass(frozen=True)
class RigResult:
    """Caster angle and king-pin reaction forces over time."""

    time: np.ndarray                # [s]
    caster_angle: np.ndarray        # theta_5 [rad]
    longitudinal_force: np.ndarray  # F9 [N], + against the direction of pull
    lateral_force: np.ndarray       # F11 [N]
    load: float
    trail: float
    speed: float

    @property
    def peak_longitudinal_force(self) -> float:
        return float(np.max(np.abs(self.longitudinal_force)))

    @property
    def peak_lateral_force(self) -> float:
        return float(np.max(np.abs(self.lateral_force)))


def rig_parameters(trail: float, tire: RigTire) -> np.ndarray:
    """Build a kernel parameter vector holding only what one caster on the rig needs."""
    p = np.zeros(k.N_PARAMS)
    p[k.P_D3] = 1.0
    p[k.P_L3] = 0.0
    p[k.P_D4] = trail
    p[k.P_K2] = tire.rolling_resistance
    p[k.P_MU_CASTER] = tire.friction_coefficient
    p[k.P_SCRUB_CASTER] = scrub_coefficient(tire.tire_pressure, 1.0)
    p[k.P_THETA_F] = tire.relaxation_angle
    p[k.P_SPEED_FRICTION] = 1.0 if tire.speed_dependent_friction else 0.0
    p[k.P_CASTERS_ON] = 1.0
    return p


@njit
def _run_rig(theta0, load, speed, dt, n_steps, p, angle, f_long, f_lat):
    out = np.empty(k.N_CHANNELS)
    theta = theta0
    for i in range(n_steps + 1):
        geo = k._caster_geometry(speed, 0.0, math.sin(theta), math.cos(theta), 0.0, p, 0.0)
        k._caster_forces(geo, load, p, out, k.C_F9, k.C_F11, k.C_F13, k.C_F14, k.C_TAU3,
                         k.C_THETA7, k.C_THETA9, False)
        angle[i] = theta
        f_long[i] = out[k.C_F9]
        f_lat[i] = out[k.C_F11]
        r1, _ = k.caster_rates(speed, 0.0, theta, theta, p)
        r2, _ = k.caster_rates(speed, 0.0, theta + 0.5 * dt * r1, theta, p)
        r3, _ = k.caster_rates(speed, 0.0, theta + 0.5 * dt * r2, theta, p)
        r4, _ = k.caster_rates(speed, 0.0, theta + dt * r3, theta, p)
        theta += dt / 6.0 * (r1 + 2.0 * r2 + 2.0 * r3 + r4)


def simulate_caster_rig(load: float, trail: float, speed: float = RIG_SPEEDS[0],
                        initial_angle: float = math.radians(175.0), duration: float = 100.0,
                        dt: float = 1e-3, tire: RigTire = RigTire()) -> RigResult:
    """Pull one caster at ``speed`` [m/s] with load [N] and trail [m] from ``initial_angle``."""
    for name, value in (('load', load), ('trail', trail), ('speed', speed)):
        if not (math.isfinite(value) and value > 0.0):
            raise ModelError(f'{name} = {value!r}: must be finite and > 0')
    n = int(round(duration / dt))
    angle = np.empty(n + 1)
    f_long = np.empty(n + 1)
    f_lat = np.empty(n + 1)
    _run_rig(float(initial_angle), float(load), float(speed), float(dt), n,
             rig_parameters(trail, tire), angle, f_long, f_lat)
    return RigResult(np.arange(n + 1) * dt, angle, f_long, f_lat, load, trail, speed)


def caster_angle_closed_form(time, initial_angle: float, speed: float, trail: float):
    """theta_5(t) of the rig: ``2 atan(tan(theta_5i / 2) exp(-v t / d4))``."""
    decay = np.exp(-speed * np.asarray(time) / trail)
    return 2.0 * np.arctan(math.tan(initial_angle / 2.0) * decay)
