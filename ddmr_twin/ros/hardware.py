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

"""The node's glue to the drive backends: their options and services (faults, e-stop, axes)."""

from __future__ import annotations

from pathlib import Path

from ddmr_twin.errors import DdmrError


def drive_options(settings) -> dict:
    """Keyword arguments of ``create_drive`` for the node's ``NodeSettings``."""
    if settings.mode == 'hardware':
        return {'can': settings.can, 'control_rate': settings.control_rate,
                'lateness_limit': settings.thresholds.loop_lateness_limit,
                'acceleration_limits': (settings.linear.max_acceleration,
                                        settings.angular.max_acceleration),
                'velocity_limits': (settings.linear.max_velocity,
                                    settings.angular.max_velocity)}
    return {'physics_rate': settings.physics_rate,
            'controller_bandwidth': settings.controller_bandwidth,
            'controller_damping': settings.controller_damping,
            'initial_heading': settings.initial_heading,
            'setpoint_period': 1.0 / settings.control_rate,
            'lateness_limit': settings.thresholds.loop_lateness_limit}


def drive_summary(settings) -> str:
    """Describe the drive loop for the node's start-up line: physics (sim) or the CAN bus."""
    if settings.mode != 'hardware':
        return f'physics {settings.physics_rate:g} Hz'
    can = settings.can
    if can.protocol == 'odrive':
        protocol = f'ODrive CAN Simple {can.odrive_firmware}'
    else:
        protocol = f'DBC {Path(can.dbc.file).name}' if can.dbc.file else 'DBC'
    if can.emulator:
        bus = 'the in-node emulator (virtual bus)'
    else:
        bus = f'{can.interface} {can.channel}, {can.bitrate / 1000:g} kbit/s' + (
            ', CAN FD' if can.fd else '')
    return f'control {settings.control_rate:g} Hz, {protocol} on {bus}'


def loop_rate(settings) -> tuple[float, str]:
    """Rate [Hz] and name of the loop the drive times: the physics (sim) or the set-points."""
    if settings.mode == 'hardware':
        return settings.control_rate, 'control_rate'
    return settings.physics_rate, 'physics_rate'


def clear_faults(drive, response):
    """Fill a ``std_srvs/Trigger`` response: clear the drive's faults and re-arm it."""
    if drive is None:
        response.success = False
        response.message = 'no drive (the node is not configured)'
        return response
    before = drive.read().fault
    try:
        result = drive.clear_fault()
    except DdmrError as err:
        response.success = False
        response.message = f'clearing faults failed: {err}'
        return response
    if isinstance(result, tuple):           # the drive says what it did (hardware)
        response.success, response.message = bool(result[0]), str(result[1])
        return response
    response.success = True
    response.message = (f'cleared: {before}; re-arming' if before else
                        'no fault active; errors cleared and controllers re-armed')
    return response


def estop(drive, response):
    """Fill a ``std_srvs/Trigger`` response: the drive's emergency stop (latched)."""
    if drive is None or not drive.has_motor_controllers:
        response.success = False
        response.message = 'no hardware drive (the node is not configured in hardware mode)'
        return response
    try:
        response.success, response.message = drive.estop()
    except DdmrError as err:
        response.success = False
        response.message = f'emergency stop failed: {err}'
    return response


AXIS_SIDES = ('left', 'right')
AXIS_REQUESTS = ('idle', 'closed_loop', 'full_calibration')


def axis_state(drive, side: int, state: str, response):
    """Fill a ``std_srvs/Trigger`` response of ``~/axis_state/<side>/<state>``."""
    if drive is None or not drive.has_motor_controllers:
        response.success = False
        response.message = 'no hardware drive (the node is not configured in hardware mode)'
        return response
    try:
        response.success, response.message = drive.request_axis_state(side, state)
    except DdmrError as err:
        response.success = False
        response.message = f'axis state request failed: {err}'
    return response


def create_drive_services(node) -> list:
    """
    Create ``~/clear_faults`` and, for motor controllers, ``~/estop`` and ``~/axis_state/*``.

    Each service reads ``node.drive`` when called; returns the services (to destroy).
    """
    from std_srvs.srv import Trigger
    services = [node.create_service(
        Trigger, '~/clear_faults', lambda request, response: clear_faults(node.drive,
                                                                          response))]
    if node.drive.has_motor_controllers:    # hardware mode
        services.append(node.create_service(
            Trigger, '~/estop', lambda request, response: estop(node.drive, response)))
        for side, side_name in enumerate(AXIS_SIDES):
            for state in AXIS_REQUESTS:
                services.append(node.create_service(
                    Trigger, f'~/axis_state/{side_name}/{state}',
                    lambda request, response, side=side, state=state: axis_state(
                        node.drive, side, state, response)))
    return services
