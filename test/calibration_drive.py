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
The calibration tests' drive: the "true" robot's differences from Nico Bot, and the profile.

``TRUTH`` (the rolling resistances and the yaw inertia of the true robot), ``SLOPE`` (the
12 deg slope it drives on) and ``PROFILE``: [s], forward speed [m/s], yaw rate [rad/s];
the node's limiter ramps between them with config/nico_bot.yaml's limits (``LINEAR_LIMITS``
and ``ANGULAR_LIMITS``: 0.5 m/s^2 and 1 rad/s^2 up, 1 m/s^2 and 2 rad/s^2 down).
"""

import math

from ddmr_twin.control.limiter import AxisLimits

K1L, K1R = 'drive_wheels.rolling_resistance_left', 'drive_wheels.rolling_resistance_right'
IG = 'body.yaw_inertia'
TRUTH = {K1L: 0.13, K1R: 0.14, IG: 16.0}          # nominal 0.096, 0.172, 13.1
SLOPE = math.radians(12.0)
PROFILE = ((0.5, 0.0, 0.0), (2.0, 0.6, 0.0), (1.2, 0.0, 0.0), (2.0, 0.0, 1.0),
           (2.0, 0.5, 0.5), (1.0, 0.0, 0.0), (2.0, 0.0, -1.0), (1.5, -0.4, 0.0),
           (2.0, 0.5, -0.6), (0.8, 0.0, 0.0))
LINEAR_LIMITS = AxisLimits(max_acceleration=0.5, max_deceleration=1.0)
ANGULAR_LIMITS = AxisLimits(max_acceleration=1.0, max_deceleration=2.0)
