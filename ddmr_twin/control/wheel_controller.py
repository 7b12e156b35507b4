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
Per-wheel velocity controller: PI with feed-forward and anti-windup, torque out.

``tau = kp e + ki integral(e) + J omega_ref_dot``, clamped to the motor's peak torque; the
integrator only integrates while the output is not saturated in the direction of the error
(conditional integration), and is clamped so that ``ki integral`` alone never exceeds the
limit.

Set-points arrive as steps, one per control period of the node (``setpoint_period``, 10 ms
at the default 100 Hz), while the loop runs every physics tick (1 ms). The loop's reference
``omega_ref`` moves from where it is to a new set-point in a straight line over one
``setpoint_period`` (set-point interpolation, as motor controllers' velocity-ramp input
modes do), so the feed-forward ``J omega_ref_dot`` spreads a step's acceleration torque
evenly over the period: a ramp commanded in 10 ms steps gives a steady torque, not one tick
of ten times the torque and nine of none (the torque a 1 ms sample of the effort would
miss). ``setpoint_period = 0`` applies a step within one tick.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from ddmr_twin.config import RobotParameters
from ddmr_twin.model._jit import njit
import numpy as np


@dataclass(frozen=True)
class PIGains:
    """Gains of one wheel velocity loop."""

    proportional: float             # kp [N m / (rad/s)]
    integral: float                 # ki [N m / rad]
    inertia: float                  # J [kg m^2], feed-forward of the set-point's rate


def wheel_controller_gains(robot: RobotParameters, bandwidth: float,
                           damping: float = 1.0) -> PIGains:
    """
    Gains placing both closed-loop poles at ``bandwidth`` [rad/s] with ``damping``.

    The plant is the equivalent wheel inertia J = M r1^2 / 2 + I_W (half the vehicle mass
    rides on each drive wheel for common-mode motion): kp = 2 zeta omega J, ki = omega^2 J.
    """
    r1 = robot.drive_wheels.radius
    inertia = 0.5 * robot.body.mass * r1 * r1 + robot.drive_wheels.inertia
    return PIGains(2.0 * damping * bandwidth * inertia, bandwidth * bandwidth * inertia,
                   inertia)


STATE_SIZE = 6                  # integral, set-point, seen, reference, ramp rate, ramp ticks


@njit
def pi_step(state, proportional, integral_gain, inertia, limit, setpoint, measured, dt,
            setpoint_period):
    """
    Advance one PI loop by ``dt``; return the torque request [N m] (clamped to ``limit``).

    ``state`` is a float array of ``STATE_SIZE`` (integral of the speed error [rad], last
    set-point [rad/s], 1.0 once a set-point was seen, the reference [rad/s], its ramp rate
    [rad/s^2], ticks left of the ramp), updated in place. A new set-point starts a ramp of
    the reference to it over ``setpoint_period`` [s] (at least one tick). Compiled (numba)
    so that the sim drive runs it inside its compiled physics tick; :class:`PIController`
    wraps it.
    """
    if state[2] == 0.0:
        state[1] = setpoint
        state[2] = 1.0
        state[3] = setpoint
        state[4] = 0.0
        state[5] = 0.0
    elif setpoint != state[1] and dt > 0.0:
        state[1] = setpoint
        ticks = max(1.0, math.floor(setpoint_period / dt + 0.5))
        state[4] = (setpoint - state[3]) / (ticks * dt)
        state[5] = ticks
    rate = 0.0
    if state[5] > 0.0:
        rate = state[4]
        state[5] -= 1.0
        state[3] = state[1] if state[5] <= 0.0 else state[3] + rate * dt
    error = state[3] - measured
    feed_forward = inertia * rate
    unclamped = proportional * error + integral_gain * state[0] + feed_forward
    pushing_out = (unclamped >= limit and error > 0.0) or (unclamped <= -limit and error < 0.0)
    if not pushing_out and integral_gain > 0.0:
        bound = limit / integral_gain
        state[0] = max(-bound, min(bound, state[0] + error * dt))
    torque = proportional * error + integral_gain * state[0] + feed_forward
    if not math.isfinite(torque):
        for i in range(state.shape[0]):
            state[i] = 0.0
        return 0.0
    return max(-limit, min(limit, torque))


class PIController:
    """PI velocity loop of one wheel: set-point and measured speed [rad/s] -> torque [N m]."""

    def __init__(self, gains: PIGains, torque_limit: float, setpoint_period: float = 0.0) -> None:
        self.gains = gains
        self.torque_limit = float(torque_limit)
        self.setpoint_period = float(setpoint_period)   # [s] ramp of a set-point step
        self.state = np.zeros(STATE_SIZE)   # see pi_step

    @property
    def integral(self) -> float:
        """Integral of the speed error [rad]."""
        return float(self.state[0])

    @property
    def ramp_remaining(self) -> int:
        """Ticks the reference still ramps towards the last set-point (0: it is there)."""
        return int(self.state[5])

    def reset(self) -> None:
        self.state[:] = 0.0

    def update(self, setpoint: float, measured: float, dt: float) -> float:
        """Return the torque request for this step (before the motor model's own limit)."""
        g = self.gains
        return float(pi_step(self.state, g.proportional, g.integral, g.inertia,
                             self.torque_limit, float(setpoint), float(measured), float(dt),
                             self.setpoint_period))
