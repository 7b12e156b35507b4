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
One drive interface for sim and hardware, chosen by name and imported lazily.

Like python-can's interface registry (``can/interfaces/__init__.py``): the mode name maps
to ``module:Class``, and only the chosen backend is imported, so sim mode never imports
python-can and the CAN backend never imports the model's integrator.

>>> drive = create_drive('sim', load_robot('archie_junior'), physics_rate=1000.0)  # +SKIP
"""

from __future__ import annotations

import importlib

from ddmr_twin.drive.base import DriveInterface, GroundTruth, LoopTiming, WheelStates
from ddmr_twin.errors import ConfigError

# mode -> 'module:Class' (hardware: ODrive or DBC motor controllers over CAN)
BACKENDS = {
    'sim': 'ddmr_twin.drive.sim:SimDrive',
    'hardware': 'ddmr_twin.drive.hardware:CanDrive',
}

__all__ = ['BACKENDS', 'create_drive', 'drive_class', 'DriveInterface', 'GroundTruth',
           'LoopTiming', 'WheelStates']


def drive_class(mode: str) -> type:
    """Return the DriveInterface subclass of ``mode`` (imported now)."""
    try:
        module_name, class_name = BACKENDS[mode].split(':')
    except KeyError:
        raise ConfigError(f'mode = {mode!r}: expected one of {", ".join(BACKENDS)}') from None
    return getattr(importlib.import_module(module_name), class_name)


def create_drive(mode: str, robot, **options) -> DriveInterface:
    """Build the drive of ``mode`` for ``robot``; options are the backend's keyword args."""
    return drive_class(mode)(robot, **options)
