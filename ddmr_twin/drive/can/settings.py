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
The bus and controller settings of hardware mode (the node's ``can.*`` parameters).

Plain validated dataclasses over one table, :data:`CAN_PARAMETERS` (each a
:class:`ddmr_twin.parameter_spec.ParameterSpec`: type, default, unit, range, choices), which
the node's parameter table includes. Importing this module imports neither python-can nor
cantools (the node's parameters use it in sim mode too).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ddmr_twin.errors import ConfigError
from ddmr_twin.parameter_spec import ParameterSpec

PROTOCOLS = ('odrive', 'dbc')
RECOVERY_POLICIES = ('latch', 'auto')


_DBC_FIELDS = ('file', 'left_id_offset', 'right_id_offset', 'velocity_setpoint',
               'velocity_setpoint_scale', 'enable', 'position', 'position_unit',
               'counts_per_revolution', 'counter_bits', 'velocity', 'velocity_scale',
               'current', 'current_scale', 'fault', 'bus_voltage')


@dataclass(frozen=True)
class DbcMapping:
    """Which DBC signals carry what (``Message.Signal``; '' = not used)."""

    file: str = ''
    left_id_offset: int = 0
    right_id_offset: int = 1
    velocity_setpoint: str = 'MotorCommand.VelocitySetpoint'
    velocity_setpoint_scale: float = 60.0
    enable: str = 'MotorCommand.Enable'
    position: str = 'MotorFeedback.EncoderCount'
    position_unit: str = 'counts'
    counts_per_revolution: float = 4096.0
    counter_bits: int = 16
    velocity: str = 'MotorFeedback.Speed'
    velocity_scale: float = 60.0
    current: str = 'MotorFeedback.Current'
    current_scale: float = 1.0
    fault: str = 'MotorStatus.Fault'
    bus_voltage: str = 'MotorStatus.BusVoltage'

    def __post_init__(self) -> None:
        for name in _DBC_FIELDS:
            CAN_INDEX[f'can.dbc.{name}'].check(getattr(self, name))     # type, range, choice
        for name in ('velocity_setpoint_scale', 'counts_per_revolution', 'velocity_scale',
                     'current_scale'):
            if getattr(self, name) == 0:
                raise ConfigError(f'can.dbc.{name} = 0: expected a finite non-zero number')
        for name in ('left_id_offset', 'right_id_offset'):
            if getattr(self, name) < 0:
                raise ConfigError(f'can.dbc.{name} = {getattr(self, name)!r}: expected an '
                                  'integer >= 0')
        if self.left_id_offset == self.right_id_offset:
            raise ConfigError('can.dbc.left_id_offset = can.dbc.right_id_offset: the two '
                              'controllers need different ids')
        if not self.velocity_setpoint:
            raise ConfigError("can.dbc.velocity_setpoint = '': the set-point signal is "
                              'required')
        if not (self.position or self.velocity):
            raise ConfigError('can.dbc.position and can.dbc.velocity are both empty: one of '
                              'them is required')


@dataclass(frozen=True)
class CanSettings:
    """Validated ``can.*`` parameters."""

    interface: str = 'socketcan'
    channel: str = 'can0'
    bitrate: int = 500000
    fd: bool = False
    protocol: str = 'odrive'
    node_ids: tuple = (0, 1)            # can.left.node_id, can.right.node_id
    directions: tuple = (1, -1)         # can.left.direction, can.right.direction
    feedback_timeout: float = 0.1       # [s]
    odrive_firmware: str = '0.6'        # can.odrive.firmware
    odrive_watchdog_endpoint: int = 0   # can.odrive.watchdog_endpoint (0: not read)
    heartbeat_timeout: float = 0.3      # [s]
    fault_recovery: str = 'latch'       # 'latch' or 'auto'
    auto_recovery_limit: int = 3
    auto_recovery_window: float = 60.0  # [s]
    emulator: bool = False              # run the emulator in-process on a virtual bus
    emulator_robot: str = ''            # '' = the node's robot
    dbc: DbcMapping = field(default_factory=DbcMapping)

    def __post_init__(self) -> None:
        if not self.interface:
            raise ConfigError("can.interface = '': expected a python-can interface name")
        for name, value in (('can.bitrate', self.bitrate), ('can.protocol', self.protocol),
                            ('can.left.node_id', self.node_ids[0]),
                            ('can.right.node_id', self.node_ids[1]),
                            ('can.left.direction', self.directions[0]),
                            ('can.right.direction', self.directions[1]),
                            ('can.feedback_timeout', self.feedback_timeout),
                            ('can.heartbeat_timeout', self.heartbeat_timeout),
                            ('can.auto_recovery_window', self.auto_recovery_window),
                            ('can.auto_recovery_limit', self.auto_recovery_limit),
                            ('can.odrive.watchdog_endpoint', self.odrive_watchdog_endpoint),
                            ('can.odrive.firmware', self.odrive_firmware),
                            ('can.fault_recovery', self.fault_recovery)):
            CAN_INDEX[name].check(value)        # type, range, choices: the one table below
        if self.protocol == 'odrive' and self.node_ids[0] == self.node_ids[1]:
            raise ConfigError(f'can.left.node_id = can.right.node_id = {self.node_ids[0]}: '
                              'the two motors need different node ids')

    def bus_options(self) -> dict:
        """Keyword arguments of ``can.Bus`` (besides interface and channel)."""
        return {'bitrate': self.bitrate, 'fd': self.fd}


def _can(name: str, default, description: str, unit: str = '', low=None, high=None,
         choices: tuple = (), any_type: bool = False) -> ParameterSpec:
    return ParameterSpec(name, default, description, unit, low, high, read_only=True,
                         choices=choices, any_type=any_type)


#: the node's ``can.*`` parameters (read-only: the bus is opened at configure), checked
#: here and shown in the node's parameter table
CAN_PARAMETERS = (
    _can('can.interface', 'socketcan', 'python-can interface (socketcan, udp_multicast, '
         'virtual, pcan, ...)'),
    _can('can.channel', 'can0', 'python-can channel (can0, vcan0, a multicast group, ...)'),
    _can('can.bitrate', 500000, 'bus bit rate (ignored by virtual buses)', 'bit/s', 1000,
         8_000_000),
    _can('can.fd', False, 'CAN FD bus'),
    _can('can.protocol', 'odrive', "motor controller protocol: 'odrive' (CAN Simple) or "
         "'dbc'", choices=PROTOCOLS),
    _can('can.left.node_id', 0, 'ODrive node id of the left motor (W1)', '', 0, 63),
    _can('can.right.node_id', 1, 'ODrive node id of the right motor (W2)', '', 0, 63),
    _can('can.left.direction', 1, 'sign from forward rotation of the left wheel to its '
         "controller's positive direction (+1 or -1)", choices=(1, -1)),
    _can('can.right.direction', -1, 'the same for the right wheel (mirrored mounting: -1)',
         choices=(1, -1)),
    _can('can.feedback_timeout', 0.1, 'a motor without encoder feedback for this is a '
         'fault: both motors are commanded to zero', 's', 0.005, 10.0),
    _can('can.heartbeat_timeout', 0.3, 'a controller status (ODrive heartbeat, DBC status '
         'message) older than this is unknown: both motors at zero, a fault (ODrive sends '
         'its heartbeat every 0.1 s)', 's', 0.01, 10.0),
    _can('can.fault_recovery', 'latch', "'latch': every fault holds both motors at zero "
         "until ~/clear_faults; 'auto': feedback faults end with their cause and a "
         'controller fault is cleared and re-armed after 1 s, at most '
         'can.auto_recovery_limit times in can.auto_recovery_window, then it latches',
         choices=RECOVERY_POLICIES),
    _can('can.auto_recovery_limit', 3, 'automatic recoveries (can.fault_recovery auto) '
         'allowed in can.auto_recovery_window; the next fault latches', '', 0, 1000),
    _can('can.auto_recovery_window', 60.0, 'the window of can.auto_recovery_limit', 's', 1.0,
         86400.0),
    _can('can.odrive.firmware', '0.6', "ODrive frame layouts: '0.6' (Pro, S1, Micro) or "
         "'0.5' (v3.6); the numbers 0.6 and 0.5 are accepted too", choices=('0.6', '0.5'),
         any_type=True),
    _can('can.odrive.watchdog_endpoint', 0, 'endpoint id of <axis>.config.enable_watchdog '
         "in the firmware's flat_endpoints.json (0.6): read at arming (Read_Endpoint), a "
         'WARN when the watchdog is off; 0: not read (the ids depend on the firmware build), '
         'a WARN that it cannot be checked', '', 0, 65535),
    _can('can.auto_rearm', False, "deprecated: true is can.fault_recovery 'auto' (with a "
         'WARN)'),
    _can('can.emulator', False, 'run the CAN emulator in the node on a virtual bus (no '
         'hardware)'),
    _can('can.emulator_robot', '', "the emulator's robot ('' = the node's robot)"),
    _can('can.dbc.file', '', 'DBC file (path, or a name in config/), with can.protocol: '
         'dbc'),
    _can('can.dbc.left_id_offset', 0, 'added to every frame id of the DBC for the left '
         'controller'),
    _can('can.dbc.right_id_offset', 1, 'the same for the right controller'),
    _can('can.dbc.velocity_setpoint', 'MotorCommand.VelocitySetpoint', 'velocity set-point '
         'signal (Message.Signal)'),
    _can('can.dbc.velocity_setpoint_scale', 60.0, 'set-point signal units per motor rev/s '
         '(60: rpm)'),
    _can('can.dbc.enable', 'MotorCommand.Enable', "enable signal of the command message ('' "
         '= none)'),
    _can('can.dbc.position', 'MotorFeedback.EncoderCount', "encoder position signal ('' = "
         'integrate the velocity)'),
    _can('can.dbc.position_unit', 'counts', 'unit of the position signal',
         choices=('counts', 'revolutions')),
    _can('can.dbc.counts_per_revolution', 4096.0, 'encoder counts per motor revolution'),
    _can('can.dbc.counter_bits', 16, 'width of the wrapping counter (0: no wrap)', '', 0, 64),
    _can('can.dbc.velocity', 'MotorFeedback.Speed', "velocity signal ('' = differentiate "
         'the position)'),
    _can('can.dbc.velocity_scale', 60.0, 'velocity signal units per motor rev/s (60: rpm)'),
    _can('can.dbc.current', 'MotorFeedback.Current', "motor current signal ('' = none)"),
    _can('can.dbc.current_scale', 1.0, 'current signal units per ampere'),
    _can('can.dbc.fault', 'MotorStatus.Fault', "fault code signal, 0 = none ('' = none)"),
    _can('can.dbc.bus_voltage', 'MotorStatus.BusVoltage', "bus voltage signal ('' = none)"),
)
CAN_INDEX = {spec.name: spec for spec in CAN_PARAMETERS}
CAN_DEFAULTS = {spec.name: spec.default for spec in CAN_PARAMETERS}
#: the closed ranges [low, high] of the numeric ``can.*`` parameters
RANGES = {spec.name: (spec.low, spec.high) for spec in CAN_PARAMETERS if spec.low is not None}


def can_values_from_tree(tree: dict) -> dict:
    """Collect the ``can.*`` values of a ROS 2 parameter file tree."""
    values = {}

    def walk(node, prefix):
        for key, value in node.items():
            name = f'{prefix}.{key}'
            if isinstance(value, dict):
                walk(value, name)
            elif name in CAN_DEFAULTS:
                values[name] = value

    for section in (tree or {}).values():
        parameters = section.get('ros__parameters', {}) if isinstance(section, dict) else {}
        if isinstance(parameters.get('can'), dict):
            walk(parameters['can'], 'can')
    return values


def can_settings_from_values(values: dict) -> CanSettings:
    """Build CanSettings from ``can.*`` values (missing ones take their defaults)."""
    merged = dict(CAN_DEFAULTS)
    merged.update({k: v for k, v in values.items() if k in CAN_DEFAULTS})
    firmware = merged['can.odrive.firmware']
    if isinstance(firmware, float) and firmware in (0.5, 0.6):
        merged['can.odrive.firmware'] = f'{firmware:g}'    # -p can.odrive.firmware:=0.5
    elif not isinstance(firmware, str):
        raise ConfigError(f'can.odrive.firmware = {firmware!r}: expected 0.6 or 0.5 (or the '
                          "strings '0.6', '0.5')")
    for name, value in merged.items():
        merged[name] = CAN_INDEX[name].check(value)
    dbc = DbcMapping(**{name[len('can.dbc.'):]: value for name, value in merged.items()
                        if name.startswith('can.dbc.')})
    return CanSettings(
        interface=merged['can.interface'], channel=merged['can.channel'],
        bitrate=merged['can.bitrate'], fd=merged['can.fd'], protocol=merged['can.protocol'],
        node_ids=(merged['can.left.node_id'], merged['can.right.node_id']),
        directions=(merged['can.left.direction'], merged['can.right.direction']),
        feedback_timeout=merged['can.feedback_timeout'],
        odrive_firmware=merged['can.odrive.firmware'],
        odrive_watchdog_endpoint=merged['can.odrive.watchdog_endpoint'],
        heartbeat_timeout=merged['can.heartbeat_timeout'],
        fault_recovery='auto' if merged['can.auto_rearm'] else merged['can.fault_recovery'],
        auto_recovery_limit=merged['can.auto_recovery_limit'],
        auto_recovery_window=merged['can.auto_recovery_window'],
        emulator=merged['can.emulator'], emulator_robot=merged['can.emulator_robot'], dbc=dbc)


def can_warnings(values: dict) -> list:
    """Return the WARN lines of the ``can.*`` values (deprecated parameters)."""
    if values.get('can.auto_rearm') is True:
        return ["can.auto_rearm is deprecated: taken as can.fault_recovery 'auto' (at most "
                'can.auto_recovery_limit recoveries in can.auto_recovery_window, then the '
                'fault latches)']
    return []
