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
Names, thesis symbols and units of every quantity the model reports.

The order is the order of the ``C_*`` indices in ``kernels.py``; a test keeps them in step.
"""

from typing import NamedTuple


class Channel(NamedTuple):
    """One reported quantity."""

    name: str
    symbol: str
    unit: str
    meaning: str


CHANNELS = (
    Channel('drive_force_left', 'F1', 'N', 'drive force of the left wheel W1 (torque / r1)'),
    Channel('drive_force_right', 'F2', 'N', 'drive force of the right wheel W2'),
    Channel('wheel_resistance_left', 'F3', 'N', 'W1 reaction: wheel inertia + rolling resistance'),
    Channel('wheel_resistance_right', 'F4', 'N',
            'W2 reaction: wheel inertia + rolling resistance'),
    Channel('wheel_lateral_force_left', 'F5', 'N', 'W1 lateral ground force, +right (F5 = F6)'),
    Channel('wheel_lateral_force_right', 'F6', 'N', 'W2 lateral ground force, +right'),
    Channel('slope_force_lateral', 'F7', 'N', 'gravity along the slope, +right'),
    Channel('slope_force_longitudinal', 'F8', 'N', 'gravity along the slope, +backward'),
    Channel('caster_longitudinal_force_left', 'F9', 'N', 'C1 king pin force, +backward'),
    Channel('caster_longitudinal_force_right', 'F10', 'N', 'C2 king pin force, +backward'),
    Channel('caster_lateral_force_left', 'F11', 'N', 'C1 king pin force, +right'),
    Channel('caster_lateral_force_right', 'F12', 'N', 'C2 king pin force, +right'),
    Channel('caster_rolling_force_left', 'F13', 'N', 'C1 rolling resistance along the wheel'),
    Channel('caster_scrub_force_left', 'F14', 'N', 'C1 force from the ground reaction torque'),
    Channel('caster_rolling_force_right', 'F15', 'N', 'C2 rolling resistance along the wheel'),
    Channel('caster_scrub_force_right', 'F16', 'N', 'C2 force from the ground reaction torque'),
    Channel('chassis_shear_force', 'F17', 'N', 'half the left-right net longitudinal force'),
    Channel('chassis_splay_force', 'F18', 'N', '(F11 - F12) / 2: + compresses, - splays'),
    Channel('normal_load_drive_left', 'N1', 'N', 'normal load on W1'),
    Channel('normal_load_drive_right', 'N2', 'N', 'normal load on W2'),
    Channel('normal_load_caster_left', 'N3', 'N', 'normal load on C1'),
    Channel('normal_load_caster_right', 'N4', 'N', 'normal load on C2'),
    Channel('scrub_torque_drive_left', 'M1', 'N m', 'W1 ground reaction torque, opposes yaw'),
    Channel('scrub_torque_drive_right', 'M2', 'N m', 'W2 ground reaction torque, opposes yaw'),
    Channel('scrub_torque_caster_left', 'tau3', 'N m', 'C1 ground reaction torque magnitude'),
    Channel('scrub_torque_caster_right', 'tau4', 'N m', 'C2 ground reaction torque magnitude'),
    Channel('rolling_resistance_left', 'N1 k1 sgn', 'N', 'W1 rolling resistance (part of F3)'),
    Channel('rolling_resistance_right', 'N2 k1 sgn', 'N', 'W2 rolling resistance (part of F4)'),
    Channel('kingpin_direction_left', 'theta7', 'rad', 'C1 king pin velocity direction'),
    Channel('kingpin_direction_right', 'theta8', 'rad', 'C2 king pin velocity direction'),
    Channel('caster_misalignment_left', 'theta9', 'rad', 'theta7 - theta5'),
    Channel('caster_misalignment_right', 'theta10', 'rad', 'theta8 - theta6'),
    Channel('forward_acceleration', 'v3dot', 'm/s^2', 'acceleration of A along x'),
    Channel('yaw_acceleration', 'theta1ddot', 'rad/s^2', 'yaw acceleration'),
    Channel('drive_power', 'F1 v9 + F2 v10', 'W', 'mechanical drive power (3.79)'),
    Channel('traction_margin_left', '1 - |F1|/(mu N1)', '1', 'W1 traction margin; < 0 slips'),
    Channel('traction_margin_right', '1 - |F2|/(mu N2)', '1', 'W2 traction margin; < 0 slips'),
)

CHANNEL_INDEX = {c.name: i for i, c in enumerate(CHANNELS)}
SYMBOL_INDEX = {c.symbol: i for i, c in enumerate(CHANNELS)}


def channel_index(name_or_symbol: str) -> int:
    """Index of a channel by its name (``drive_force_left``) or thesis symbol (``F1``)."""
    if name_or_symbol in CHANNEL_INDEX:
        return CHANNEL_INDEX[name_or_symbol]
    if name_or_symbol in SYMBOL_INDEX:
        return SYMBOL_INDEX[name_or_symbol]
    raise KeyError(f'unknown channel {name_or_symbol!r}; known: {", ".join(CHANNEL_INDEX)}')
