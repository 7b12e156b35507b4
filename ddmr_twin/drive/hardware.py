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
Hardware mode: motor controllers over CAN with python-can (a later issue).

The slot is here so that ``mode: hardware`` fails clearly today and the CAN backend slots in
behind :class:`~ddmr_twin.drive.base.DriveInterface` without changing the node.
"""

from __future__ import annotations

from ddmr_twin.drive.base import DriveInterface
from ddmr_twin.errors import ConfigError


class CanDrive(DriveInterface):
    """Placeholder for the CAN backend: constructing it raises ConfigError."""

    def __init__(self, robot, **options) -> None:
        raise ConfigError('mode = hardware: hardware mode (CAN motor controllers) is not '
                          'available yet; use mode: sim')

    def open(self) -> None:  # noqa: A003 # pragma: no cover - never constructed
        raise NotImplementedError

    start = stop = close = open

    def set_wheel_velocities(self, left, right, source_stamp_ns=0):  # pragma: no cover
        raise NotImplementedError

    def read(self):  # pragma: no cover
        raise NotImplementedError

    def timing(self):  # pragma: no cover
        raise NotImplementedError
