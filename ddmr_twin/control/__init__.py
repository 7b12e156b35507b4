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

The names below are imported on first use (PEP 562 module ``__getattr__``), not when the
package is: ``wheel_controller`` compiles its PI step with the model's JIT helper, and the
CAN backend, which imports ``ddmr_twin.control.diagnostics``, must not load the model.
"""

from __future__ import annotations

import importlib

# public name -> the submodule that defines it
_EXPORTS = {
    'CommandGate': 'command', 'CommandStatistics': 'command', 'VelocityCommand': 'command',
    'DiagnosticLevel': 'diagnostics', 'DiagnosticsWindow': 'diagnostics',
    'DiagnosticThresholds': 'diagnostics', 'StatusReport': 'diagnostics',
    'FilteredDerivative': 'filters', 'Histogram': 'filters',
    'AxisLimits': 'limiter', 'SpeedLimiter': 'limiter',
    'OdometryPose': 'odometry', 'WheelOdometry': 'odometry',
    'PIController': 'wheel_controller', 'PIGains': 'wheel_controller',
    'wheel_controller_gains': 'wheel_controller',
}

__all__ = sorted(_EXPORTS, key=str.lower)


def __getattr__(name: str):
    """Import the submodule defining ``name`` on first access (PEP 562)."""
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}') from None
    value = getattr(importlib.import_module(f'{__name__}.{module}'), name)
    globals()[name] = value         # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    """List the lazily imported names too."""
    return sorted(set(globals()) | set(_EXPORTS))
