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
The calibration's name for :mod:`ddmr_twin.recording.drive_log` (bags read there only).

Reading bags (MCAP, rosbag2 sqlite3, ROS 1) is the recording package's job, shared by
``log``, ``replay`` and ``calibrate``; this module keeps the calibration's imports working.
"""

from ddmr_twin.recording.drive_log import *  # noqa: F401,F403 - the same names
from ddmr_twin.recording.drive_log import __all__  # noqa: F401
