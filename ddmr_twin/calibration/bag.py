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
The calibration's names for the bag reading of :mod:`ddmr_twin.recording` (read there only).

Reading bags (MCAP, rosbag2 sqlite3, ROS 1) is the recording package's job, shared by
``log``, ``replay`` and ``calibrate``; this module keeps the calibration's imports working.
"""

from ddmr_twin.recording.bag_messages import (bag_files, BagContents, BagMessage, iter_messages,
                                              list_topics)
from ddmr_twin.recording.can_currents import can_currents
from ddmr_twin.recording.cdr import decode_joint_state
from ddmr_twin.recording.drive_log import (DEFAULT_JOINTS, DEFAULT_TOPIC, DriveLog, INTERVAL_MEAN,
                                           read_drive_log, recorded_terrain, RecordedTerrain,
                                           recording_robot)

__all__ = ['BagContents', 'BagMessage', 'bag_files', 'can_currents', 'decode_joint_state',
           'DEFAULT_JOINTS', 'DEFAULT_TOPIC', 'DriveLog', 'INTERVAL_MEAN', 'iter_messages',
           'list_topics', 'read_drive_log', 'recorded_terrain', 'RecordedTerrain',
           'recording_robot']
