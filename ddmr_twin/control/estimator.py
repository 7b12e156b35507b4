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
The twin's estimate of one publish tick: wheel states in, one :class:`Estimate` out.

Everything the node publishes after the drive, in both modes, and without ROS:

* odometry (:class:`ddmr_twin.control.odometry.WheelOdometry`) in diff_drive_controller's
  three modes: wheel angles, wheel speeds x dt, or the limited command (open loop);
* the drive forces against the inverse model over the read interval
  (:class:`ddmr_twin.control.tracking.DriveForceTracker`), with the interval's mean wheel
  torques and motor currents;
* the caster swivel angles theta_5, theta_6 (the simulation's truth, else the inverse
  model's) and the caster wheels' spin (:class:`CasterWheelIntegrator`);
* the mechanical power tau3 theta_3 dot + tau4 theta_4 dot and the electrical power from
  the motor currents (:meth:`ddmr_twin.model.MotorModel.power_from_current`), each
  integrated to an energy with the trapezoidal rule.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from ddmr_twin.config import RobotParameters
from ddmr_twin.control.odometry import OdometryPose, WheelOdometry
from ddmr_twin.control.readings import WheelStates
from ddmr_twin.control.tracking import DriveForceTracker, TrackedInterval
from ddmr_twin.errors import ModelError
from ddmr_twin.model import MotorModel


class CasterWheelIntegrator:
    """
    Spin angles of the caster wheels from the chassis motion and the swivel angles.

    A caster wheel rolls with the velocity of its king pin along its heading: the swivel
    motion moves the contact point across the wheel only, so the rolling speed is the king
    pin velocity (v3 - y_k w, d3 w) in base_link dotted with (cos theta_5, sin theta_5),
    divided by the caster wheel radius.
    """

    def __init__(self, wheel_base: float, half_track: float, wheel_radius: float) -> None:
        self.wheel_base = float(wheel_base)         # d3 [m]
        self.half_track = float(half_track)         # L3 [m]
        self.wheel_radius = float(wheel_radius)     # caster wheel radius [m]
        self.angles = [0.0, 0.0]
        self.speeds = [0.0, 0.0]

    def reset(self) -> None:
        self.angles = [0.0, 0.0]
        self.speeds = [0.0, 0.0]

    def update(self, dt: float, linear: float, angular: float, swivel_angles) -> tuple:
        """Advance by ``dt`` [s] at (v3, w); return the spin angles [rad]."""
        for side, lateral in ((0, self.half_track), (1, -self.half_track)):
            along = linear - lateral * angular
            across = self.wheel_base * angular
            theta = swivel_angles[side]
            rolling = along * math.cos(theta) + across * math.sin(theta)
            speed = rolling / self.wheel_radius
            if dt > 0.0:
                self.angles[side] += 0.5 * dt * (speed + self.speeds[side])
            self.speeds[side] = speed
        return tuple(self.angles)


@dataclass(slots=True)
class Estimate:
    """The twin's view after one reading (index 0 left, 1 right)."""

    dt: float                   # the read interval [s] (0 for the first reading)
    pose: OdometryPose          # odom -> base_link
    tracked: TrackedInterval    # the inverse model (channel values) and the measured forces
    caster_angles: tuple        # theta_5, theta_6 [rad]
    caster_spins: tuple         # caster wheel spin angles [rad]
    caster_spin_speeds: list    # [rad/s]
    torque: tuple               # the interval's mean wheel torques tau3, tau4 [N m]
    current: tuple              # the interval's mean motor currents [A]
    mechanical_power: float     # tau3 theta_3 dot + tau4 theta_4 dot [W]
    electrical_power: float     # from the motor currents [W]
    energy: list                # [mechanical, electrical] since start or reset [J]


class TwinEstimator:
    """
    Odometry, force tracking, caster swivel and spin, power and energy of one robot.

    ``odometry`` selects diff_drive_controller's mode: ``'position'`` (wheel angles),
    ``'velocity'`` (wheel speeds x dt) or ``'open_loop'`` (the limited command).
    """

    def __init__(self, robot: RobotParameters, caster_wheel_radius: float,
                 initial_heading: float = 0.0, odometry: str = 'position',
                 rolling_window: int = 1) -> None:
        if odometry not in ('position', 'velocity', 'open_loop'):
            raise ValueError(f'odometry = {odometry!r}: position, velocity or open_loop')
        wheels = robot.drive_wheels
        self.odometry_mode = odometry
        self.odometry = WheelOdometry(wheels.radius, wheels.track_width,
                                      rolling_window=rolling_window)
        self.force_tracker = DriveForceTracker(robot, initial_heading)
        self.caster_wheels = CasterWheelIntegrator(robot.casters.wheel_base,
                                                   robot.casters.half_track,
                                                   caster_wheel_radius)
        self.motor = MotorModel(robot.motor)
        self.energy = [0.0, 0.0]            # mechanical, electrical [J]
        self.model_fault: str | None = None     # the inverse model's last error, or None
        self._last_read_ns: int | None = None
        self._last_power: tuple | None = None

    def set_geometry(self, wheel_separation: float, left_radius: float,
                     right_radius: float) -> None:
        """Odometry with calibrated geometry (diff_drive_controller's multipliers)."""
        self.odometry.set_geometry(wheel_separation, left_radius, right_radius)

    def set_robot(self, robot: RobotParameters) -> None:
        """Take a changed robot (new slopes) into the inverse model."""
        self.force_tracker.set_robot(robot)

    def start(self, states: WheelStates) -> None:
        """Take ``states`` as odometry's reference (encoders need not start at zero)."""
        self.odometry.update(*states.position, *states.velocity)
        self._last_read_ns = states.stamp_ns

    def reset(self) -> None:
        """Odometry to the origin, energies to zero (``~/reset_odometry``)."""
        self.odometry.reset()
        self.energy = [0.0, 0.0]

    def update(self, states: WheelStates, command: tuple = (0.0, 0.0)) -> Estimate | None:
        """
        Estimate from a new reading; ``command`` is the limited (v, w) (open-loop odometry).

        None when the inverse model fails (:attr:`model_fault` says why; odometry has
        advanced).
        """
        last = self._last_read_ns
        dt = 0.0 if last is None else (states.stamp_ns - last) * 1e-9
        self._last_read_ns = states.stamp_ns
        pose = self._update_odometry(states, command, dt)
        try:
            tracked = self.force_tracker.update(states)
            self.model_fault = None
        except ModelError as err:
            self.model_fault = str(err)
            return None
        truth = states.ground_truth
        casters = truth.caster_angles if truth is not None else \
            self.force_tracker.caster_angles
        caster_wheels = self.caster_wheels
        spins = caster_wheels.update(dt, tracked.speed, tracked.yaw_rate, casters)
        # the interval's means (the drive integrates them), not one instant of the PI
        # loops' ripple
        torque, current = tracked.mean_torque, tracked.mean_current
        velocity = states.velocity
        mechanical = torque[0] * velocity[0] + torque[1] * velocity[1]
        # from the drive's motor currents: modelled in sim, measured on hardware
        power_from_current = self.motor.power_from_current
        electrical = float(power_from_current(current[0], velocity[0])) + \
            float(power_from_current(current[1], velocity[1]))
        energy = self.energy
        if self._last_power is not None and dt > 0.0:
            energy[0] += 0.5 * dt * (mechanical + self._last_power[0])
            energy[1] += 0.5 * dt * (electrical + self._last_power[1])
        self._last_power = (mechanical, electrical)
        return Estimate(dt, pose, tracked, casters, spins, caster_wheels.speeds, torque,
                        current, mechanical, electrical, energy)

    def _update_odometry(self, states: WheelStates, command: tuple,
                         dt: float) -> OdometryPose:
        mode = self.odometry_mode
        if mode == 'open_loop':
            return self.odometry.update_open_loop(command[0], command[1], dt)
        if mode == 'position':
            return self.odometry.update(*states.position, *states.velocity)
        return self.odometry.update_from_velocity(*states.velocity, dt)


def warm_up_force_model(robot: RobotParameters) -> None:
    """
    Load the compiled force model now (the node's configure), not on the first reading.

    A first ``DriveForceTracker.update`` loads (or compiles) the inverse model's numba
    functions, holding the GIL for a good part of a second; in hardware mode that would
    stall the command input and the set-points (their watchdog) right after activation. A
    throwaway tracker over a few moving readings takes that here.
    """
    tracker = DriveForceTracker(robot)
    radius = robot.drive_wheels.radius
    for step, speed in enumerate((0.0, 0.05, 0.1, 0.15)):
        t = 0.02 * step
        angle = speed * t / radius
        tracker.update(WheelStates(int(t * 1e9), (angle, angle), (speed / radius,) * 2,
                                   (1.0, 1.0), (0.5, 0.5), 0, None))


__all__ = ['CasterWheelIntegrator', 'Estimate', 'TwinEstimator', 'warm_up_force_model']
