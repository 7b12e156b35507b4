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

"""The node's glue to the drive backends: their options and the ``~/clear_faults`` service."""

from __future__ import annotations

from ddmr_twin.errors import DdmrError


def drive_options(settings) -> dict:
    """Keyword arguments of ``create_drive`` for the node's ``NodeSettings``."""
    if settings.mode == 'hardware':
        return {'can': settings.can, 'control_rate': settings.control_rate,
                'lateness_limit': settings.thresholds.loop_lateness_limit}
    return {'physics_rate': settings.physics_rate,
            'controller_bandwidth': settings.controller_bandwidth,
            'controller_damping': settings.controller_damping,
            'initial_heading': settings.initial_heading,
            'lateness_limit': settings.thresholds.loop_lateness_limit}


def clear_faults(drive, response):
    """Fill a ``std_srvs/Trigger`` response: clear the drive's faults and re-arm it."""
    if drive is None:
        response.success = False
        response.message = 'no drive (the node is not configured)'
        return response
    before = drive.read().fault
    try:
        drive.clear_fault()
    except DdmrError as err:
        response.success = False
        response.message = f'clearing faults failed: {err}'
        return response
    response.success = True
    response.message = (f'cleared: {before}; re-arming' if before else
                        'no fault active; errors cleared and controllers re-armed')
    return response
