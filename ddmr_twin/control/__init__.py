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
Pure control building blocks of the node (no ROS): command limits, timeout, PI, odometry.

Everything here takes plain floats and SI units, so it is unit-tested without rclpy and
shared by the sim and hardware modes.
"""

from ddmr_twin.control.command import CommandGate, CommandStatistics, VelocityCommand
from ddmr_twin.control.diagnostics import DiagnosticLevel, DiagnosticsWindow, \
    DiagnosticThresholds, StatusReport
from ddmr_twin.control.filters import FilteredDerivative, Histogram
from ddmr_twin.control.limiter import AxisLimits, SpeedLimiter
from ddmr_twin.control.odometry import OdometryPose, WheelOdometry
from ddmr_twin.control.wheel_controller import PIController, PIGains, wheel_controller_gains

__all__ = [
    'AxisLimits', 'CommandGate', 'CommandStatistics', 'DiagnosticLevel',
    'DiagnosticThresholds', 'DiagnosticsWindow', 'FilteredDerivative', 'Histogram',
    'OdometryPose', 'PIController', 'PIGains', 'SpeedLimiter', 'StatusReport',
    'VelocityCommand', 'WheelOdometry', 'wheel_controller_gains',
]
