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
The drive interface: wheel velocity set-points in, wheel states out.

Sim (:mod:`ddmr_twin.drive.sim`) and hardware (:mod:`ddmr_twin.drive.hardware`, CAN) both
implement it; the node only ever talks to this class, so everything downstream of "wheel
states and torques" (odometry, inverse model, forces, diagnostics) is shared.
"""

from __future__ import annotations

import abc

# the readings are control's data (its estimator consumes them): re-exported here
from ddmr_twin.control.readings import GroundTruth, LoopTiming, WheelStates  # noqa: F401


class DriveInterface(abc.ABC):
    """
    Both drive wheels of one robot.

    Life cycle: ``open`` (resources: bus, model), ``start`` (the control loop runs),
    ``stop`` (safe state: zero set-points, loop halted), ``close`` (release resources).


    Capabilities: what a drive can do beyond the abstract methods is declared here with a
    default that means "not this drive"; a drive that can overrides it. The node asks
    these, never ``hasattr``.
    """

    #: True when :meth:`read` fills ``ground_truth`` (sim)
    provides_ground_truth = False
    #: True when the drive steps on the node's clock (sim); False: it runs in real time
    #: whatever ROS time does, and the command gate also times out on the steady clock
    follows_node_clock = False
    #: True for motor controllers on a bus (hardware): ``~/motor_status``, ``~/estop``,
    #: ``~/axis_state/*`` and the raw frames of :meth:`add_frame_tap`
    has_motor_controllers = False

    @property
    def is_clock_source(self) -> bool:
        """Tell whether the drive is the node's clock (:meth:`now_ns`); default False."""
        return False

    def now_ns(self) -> int:
        """Return the drive's clock [ns] (only asked when :attr:`is_clock_source`)."""
        raise NotImplementedError(f'{type(self).__name__} is not a clock source')

    @property
    def clock_skips(self) -> int:
        """Count the re-anchorings of a drive's own clock to the node's (default 0)."""
        return 0

    @property
    def holding(self) -> bool:
        """Tell whether the motors are held at zero now (a fault, arming); default False."""
        return False

    def set_controller(self, bandwidth: float, damping: float) -> None:
        """Retune the wheel velocity loops (sim's PI loops); default: not tunable, ignored."""

    def set_terrain(self, slope_primary: float, slope_secondary: float) -> None:
        """Take new slopes theta_2p, theta_2s [rad] (sim's plane); default: ignored."""

    def take_notices(self) -> list:
        """Return and forget the (level, text) log lines of the drive (default none)."""
        return []

    def motor_status(self) -> list:
        """Statuses of each motor controller (``~/motor_status``); default none."""
        return []

    def add_frame_tap(self, tap) -> None:
        """Call ``tap(direction, message)`` ('rx'/'tx') for every bus frame; default: never."""

    def estop(self) -> tuple:
        """Emergency stop, latched: return (success, message); default: not available."""
        return False, 'no hardware drive (the node is not configured in hardware mode)'

    def request_axis_state(self, side: int, state: str) -> tuple:
        """Request a motor controller state: return (success, message); default: none."""
        return False, 'no hardware drive (the node is not configured in hardware mode)'

    @abc.abstractmethod
    def open(self) -> None:  # noqa: A003 - the life-cycle verb, as in python-can
        """Acquire resources (and compile / connect); may raise HardwareError."""

    @abc.abstractmethod
    def start(self) -> None:
        """Start following set-points."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Safe state: zero set-points, no torque demand; idempotent."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release resources; idempotent."""

    @abc.abstractmethod
    def set_wheel_velocities(self, left: float, right: float, source_stamp_ns: int = 0) -> None:
        """Set new wheel speed set-points theta_3,4 dot [rad/s] (finite: caller checks)."""

    @abc.abstractmethod
    def read(self) -> WheelStates:
        """Return the latest wheel states."""

    @abc.abstractmethod
    def timing(self) -> LoopTiming:
        """Loop timing statistics since start."""

    def clear_fault(self) -> None:
        """Leave the fault state if the cause is gone (default: nothing to clear)."""

    def diagnostic_reports(self) -> list:
        """Drive-specific statuses (``control.diagnostics.StatusReport``) for /diagnostics."""
        return []
