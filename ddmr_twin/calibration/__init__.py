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
Bag replay and offline calibration of the model (numpy/scipy; never imports rclpy).

``bag`` reads drive logs from MCAP bags into arrays; ``fit`` calibrates robot parameters
from them; ``robot_file`` writes the calibrated values back into the robot YAML text;
``replay`` recomputes the node's estimates from a log; ``cli`` holds the ``replay`` and
``calibrate`` commands; ``remote`` keeps prepared bags on Dask workers (the data of a fit
on a cluster, :mod:`ddmr_twin.parallel`); ``fleet`` is the ``calibrate-fleet`` command.
"""
