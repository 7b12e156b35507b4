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
The node's control and estimation, in plain Python (no ROS, no CAN): floats in SI units.

What the room holds:

* ``command``: the command gate (validation, staleness, timeout) in front of ``limiter``,
  the speed, acceleration and jerk limits (diff_drive_controller's SpeedLimiter);
* ``odometry``: wheel odometry (exact arcs, REP-105 ``odom`` -> ``base_link``);
* ``readings``: what a drive reports (wheel states, ground truth, loop timing);
* ``tracking``: measured drive forces against the inverse model, per read interval;
* ``estimator``: one publish tick's estimate from a reading (odometry, forces, caster
  swivel and spin, power, energy);
* ``diagnostics``: the statuses' windows and thresholds; ``node_diagnostics`` assembles
  the node's /diagnostics statuses from them;
* ``clock``, ``periodic``: the node's clock, the model pacer, periodic threads;
* ``filters``: histograms, percentiles, a filtered derivative;
* ``wheel_controller``: the PI wheel velocity loop of the sim drive.

The package imports its light modules below; ``wheel_controller``, ``tracking`` and
``estimator`` load the model (compiled kernels) and are imported from their modules, so
the CAN backend, which imports ``ddmr_twin.control.diagnostics``, does not load the model.
"""

from ddmr_twin.control.command import CommandGate, CommandStatistics, VelocityCommand
from ddmr_twin.control.diagnostics import DiagnosticLevel, DiagnosticsWindow, \
    DiagnosticThresholds, StatusReport
from ddmr_twin.control.filters import FilteredDerivative, Histogram
from ddmr_twin.control.limiter import AxisLimits, SpeedLimiter
from ddmr_twin.control.odometry import OdometryPose, WheelOdometry
from ddmr_twin.control.readings import GroundTruth, LoopTiming, WheelStates

__all__ = [
    'AxisLimits', 'CommandGate', 'CommandStatistics', 'DiagnosticLevel', 'DiagnosticsWindow',
    'DiagnosticThresholds', 'FilteredDerivative', 'GroundTruth', 'Histogram', 'LoopTiming',
    'OdometryPose', 'SpeedLimiter', 'StatusReport', 'VelocityCommand', 'WheelOdometry',
    'WheelStates',
]
