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
ODrive "CAN Simple": frame layouts of firmware 0.6.x (default) and 0.5.x, both directions.

11-bit arbitration id ``node_id << 5 | cmd_id``; all multi-byte values little-endian.
Layouts, by the ODrive sources they were checked against:

* 0.6.x (ODrive Pro, S1, Micro): odriverobotics/ros_odrive,
  ``odrive_base/include/can_simple_messages.hpp`` (generated from ODrive's DBC) and
  ``odrive_base/include/odrive_enums.h`` (axis states, ``ODriveError`` bits).
* 0.5.x (ODrive v3.6): odriverobotics/ODrive, ``docs/can-protocol.rst`` with its message
  table ``docs/_static/can-protocol.csv`` (heartbeat flags, Get Motor Error as 64 bits, no
  Get_Error / Get_Torques), ``Firmware/odrive-interface.yaml`` (axis error bits; the high
  bits moved between 0.5.x releases, unknown bits are shown in hex).

======  ========================  =====================================================
cmd     name                      payload (offset: type)
======  ========================  =====================================================
0x01    Heartbeat                 0: u32 axis error, 4: u8 axis state, 0.6: 5: u8
                                  procedure result, 6 bit 0 trajectory done; 0.5: 5..7
                                  bit 0 motor/encoder/controller error flags
0x03    Get_Error (0.6)           0: u32 active errors, 4: u32 disarm reason
        Get_Motor_Error (0.5)     0: u64 motor error
0x07    Set_Axis_State            0: u32 requested state (0.6: 8 bytes, 0.5: 4 bytes)
0x09    Get_Encoder_Estimates     0: f32 position [rev], 4: f32 velocity [rev/s]
0x0B    Set_Controller_Mode       0: u32 control mode, 4: u32 input mode
0x0D    Set_Input_Vel             0: f32 velocity [rev/s], 4: f32 torque feed-forward
0x14    Get_Iq                    0: f32 Iq set-point [A], 4: f32 Iq measured [A]
0x17    Get_Bus_Voltage_Current   0: f32 bus voltage [V], 4: f32 bus current [A]
0x18    Clear_Errors              0.6: 0: u8 identify (1 byte); 0.5: empty
0x15    Get_Temperature (0.6)     0: f32 FET temperature, 4: f32 motor temperature [deg C]
0x0F    Set_Limits                0: f32 velocity limit [rev/s], 4: f32 current limit [A]
0x02    Estop                     empty: the axis disarms (ESTOP_REQUESTED)
0x04    RxSdo (0.6)               0: u8 opcode (0 read), 1: u16 endpoint id, 4: value
0x05    TxSdo (0.6)               1: u16 endpoint id, 4: value (the answer to a read)
0x1C    Get_Torques (0.6)         0: f32 torque target, 4: f32 torque estimate [N m]
======  ========================  =====================================================

Feedback messages are answered to an RTR request with the same id. The heartbeat and the
encoder estimates are cyclic by default (100 ms, 10 ms); Iq, bus voltage, errors and torques
only when their ``*_msg_rate_ms`` (0.6) / ``*_rate_ms`` (0.5) is set.
"""

from __future__ import annotations

import math
import struct

import can
from ddmr_twin.drive.can.codec import BUS, BusFeedback, CURRENT, CurrentFeedback, ENCODER, \
    EncoderFeedback, EndpointFeedback, ERROR, ErrorFeedback, HostCodec, MalformedFrame, \
    STATUS, StatusFeedback, TEMPERATURE, TemperatureFeedback, UnexpectedFrame
from ddmr_twin.errors import ConfigError

FIRMWARES = ('0.6', '0.5')

HEARTBEAT = 0x01
ESTOP = 0x02
GET_ERROR = 0x03                # 0.6; Get_Motor_Error in 0.5
GET_ENCODER_ERROR = 0x04        # 0.5; RxSdo (Read_Endpoint / Write_Endpoint) in 0.6
RX_SDO = 0x04                   # 0.6
TX_SDO = 0x05                   # 0.6: the answer to a Read_Endpoint
SET_AXIS_NODE_ID = 0x06
SET_AXIS_STATE = 0x07
GET_ENCODER_ESTIMATES = 0x09
GET_ENCODER_COUNT = 0x0A
SET_CONTROLLER_MODE = 0x0B
SET_INPUT_POS = 0x0C
SET_INPUT_VEL = 0x0D
SET_INPUT_TORQUE = 0x0E
SET_LIMITS = 0x0F
GET_IQ = 0x14
GET_TEMPERATURE = 0x15          # 0.6; Get_Sensorless_Estimates in 0.5
REBOOT = 0x16
GET_BUS_VOLTAGE_CURRENT = 0x17
CLEAR_ERRORS = 0x18
GET_TORQUES = 0x1C              # 0.6; Get_ADC_Voltage in 0.5
GET_POWERS = 0x1D               # 0.6; Get_Controller_Error in 0.5

AXIS_STATES = {
    0: 'UNDEFINED', 1: 'IDLE', 2: 'STARTUP_SEQUENCE', 3: 'FULL_CALIBRATION_SEQUENCE',
    4: 'MOTOR_CALIBRATION', 5: 'SENSORLESS_CONTROL', 6: 'ENCODER_INDEX_SEARCH',
    7: 'ENCODER_OFFSET_CALIBRATION', 8: 'CLOSED_LOOP_CONTROL', 9: 'LOCKIN_SPIN',
    10: 'ENCODER_DIR_FIND', 11: 'HOMING', 12: 'ENCODER_HALL_POLARITY_CALIBRATION',
    13: 'ENCODER_HALL_PHASE_CALIBRATION', 14: 'ANTICOGGING_CALIBRATION',
}
IDLE = 1
FULL_CALIBRATION_SEQUENCE = 3
CLOSED_LOOP_CONTROL = 8
VELOCITY_CONTROL = 2            # ControlMode
PASSTHROUGH = 1                 # InputMode: the host's limiter shapes the set-points

#: ODrive.Error bits of firmware 0.6 (odrive_enums.h)
ERRORS_06 = {
    0x1: 'INITIALIZING', 0x2: 'SYSTEM_LEVEL', 0x4: 'TIMING_ERROR', 0x8: 'MISSING_ESTIMATE',
    0x10: 'BAD_CONFIG', 0x20: 'DRV_FAULT', 0x40: 'MISSING_INPUT',
    0x100: 'DC_BUS_OVER_VOLTAGE', 0x200: 'DC_BUS_UNDER_VOLTAGE', 0x400: 'DC_BUS_OVER_CURRENT',
    0x800: 'DC_BUS_OVER_REGEN_CURRENT', 0x1000: 'CURRENT_LIMIT_VIOLATION',
    0x2000: 'MOTOR_OVER_TEMP', 0x4000: 'INVERTER_OVER_TEMP',
    0x8000: 'VELOCITY_LIMIT_VIOLATION', 0x10000: 'POSITION_LIMIT_VIOLATION',
    0x1000000: 'WATCHDOG_TIMER_EXPIRED', 0x2000000: 'ESTOP_REQUESTED',
    0x4000000: 'SPINOUT_DETECTED', 0x8000000: 'BRAKE_RESISTOR_DISARMED',
    0x10000000: 'THERMISTOR_DISCONNECTED', 0x40000000: 'CALIBRATION_ERROR',
}
#: AxisError bits of firmware 0.5.x (odrive-interface.yaml, 0.5.2 and later)
ERRORS_05 = {
    0x1: 'INVALID_STATE', 0x40: 'MOTOR_FAILED', 0x80: 'SENSORLESS_ESTIMATOR_FAILED',
    0x100: 'ENCODER_FAILED', 0x200: 'CONTROLLER_FAILED', 0x800: 'WATCHDOG_TIMER_EXPIRED',
    0x1000: 'MIN_ENDSTOP_PRESSED', 0x2000: 'MAX_ENDSTOP_PRESSED', 0x4000: 'ESTOP_REQUESTED',
    0x20000: 'HOMING_WITHOUT_ENDSTOP', 0x40000: 'OVER_TEMP', 0x80000: 'UNKNOWN_POSITION',
}
#: the watchdog bit of each firmware (the emulator sets it)
WATCHDOG_ERROR = {'0.6': 0x1000000, '0.5': 0x800}

_U32 = struct.Struct('<I')
_U32U32 = struct.Struct('<II')
_F32F32 = struct.Struct('<ff')
_HEARTBEAT_06 = struct.Struct('<IBBBx')
_HEARTBEAT_05 = struct.Struct('<IBBBB')
_U64 = struct.Struct('<Q')
_SDO = struct.Struct('<BHB4s')


def arbitration_id(node_id: int, cmd_id: int) -> int:
    """``node_id << 5 | cmd_id``."""
    return (node_id << 5) | cmd_id


def error_names(bits: int, firmware: str = '0.6') -> tuple:
    """Decode error bits into names (an unknown bit as its hex value)."""
    table = ERRORS_06 if firmware == '0.6' else ERRORS_05
    names = []
    bit = 1
    while bits >= bit:
        if bits & bit:
            names.append(table.get(bit, f'0x{bit:x}'))
        bit <<= 1
    return tuple(names)


def state_name(state: int) -> str:
    return AXIS_STATES.get(state, f'STATE_{state}')


def _message(node_id: int, cmd_id: int, data: bytes = b'', remote: bool = False,
             dlc: int | None = None) -> can.Message:
    return can.Message(arbitration_id=arbitration_id(node_id, cmd_id), is_extended_id=False,
                       data=data, is_remote_frame=remote,
                       dlc=len(data) if dlc is None else dlc)


def _finite_pair(data, what: str) -> tuple:
    first, second = _F32F32.unpack_from(data)
    if not (math.isfinite(first) and math.isfinite(second)):
        raise MalformedFrame(f'{what}: non-finite payload ({first}, {second})')
    return first, second


# host -> controller ---------------------------------------------------------------------
def set_input_vel(node_id: int, velocity: float, torque_ff: float = 0.0) -> can.Message:
    """Set_Input_Vel: velocity [rev/s], torque feed-forward [N m]."""
    return _message(node_id, SET_INPUT_VEL, _F32F32.pack(velocity, torque_ff))


def set_axis_state(node_id: int, state: int, firmware: str = '0.6') -> can.Message:
    data = _U32.pack(state) + (b'\0\0\0\0' if firmware == '0.6' else b'')
    return _message(node_id, SET_AXIS_STATE, data)


def set_controller_mode(node_id: int, control_mode: int = VELOCITY_CONTROL,
                        input_mode: int = PASSTHROUGH) -> can.Message:
    return _message(node_id, SET_CONTROLLER_MODE, _U32U32.pack(control_mode, input_mode))


def estop(node_id: int) -> can.Message:
    """Estop: the axis disarms with ESTOP_REQUESTED (latched until Clear_Errors)."""
    return _message(node_id, ESTOP)


def set_limits(node_id: int, velocity_limit: float, current_limit: float) -> can.Message:
    """Set_Limits: velocity limit [rev/s], current limit [A]."""
    return _message(node_id, SET_LIMITS, _F32F32.pack(velocity_limit, current_limit))


def read_endpoint(node_id: int, endpoint: int) -> can.Message:
    """Read_Endpoint, an RxSdo (0.6): opcode 0, endpoint id (u16), reserved, value 0."""
    return _message(node_id, RX_SDO, _SDO.pack(0, endpoint, 0, b'\0\0\0\0'))


def endpoint_value(node_id: int, endpoint: int, value: bytes) -> can.Message:
    """Answer a Read_Endpoint (0.6 TxSdo): reserved, endpoint id, reserved, 4 value bytes."""
    return _message(node_id, TX_SDO, _SDO.pack(0, endpoint, 0, bytes(value).ljust(4, b'\0')))


def temperature(node_id: int, fet: float, motor: float) -> can.Message:
    """Get_Temperature (0.6): FET and motor temperature [deg C]."""
    return _message(node_id, GET_TEMPERATURE, _F32F32.pack(fet, motor))


def clear_errors(node_id: int, firmware: str = '0.6') -> can.Message:
    return _message(node_id, CLEAR_ERRORS, b'\0' if firmware == '0.6' else b'')


def rtr(node_id: int, cmd_id: int) -> can.Message:
    """Build an RTR request of a feedback message (DLC of the answer, no data)."""
    return _message(node_id, cmd_id, remote=True, dlc=8)


# controller -> host (the emulator's side) ------------------------------------------------
def heartbeat(node_id: int, axis_error: int, axis_state: int, procedure_result: int = 0,
              firmware: str = '0.6', motor_error_flag: bool = False) -> can.Message:
    if firmware == '0.6':
        data = _HEARTBEAT_06.pack(axis_error, axis_state, procedure_result, 0)
    else:
        data = _HEARTBEAT_05.pack(axis_error, axis_state, int(motor_error_flag), 0, 0)
    return _message(node_id, HEARTBEAT, data)


def encoder_estimates(node_id: int, position: float, velocity: float) -> can.Message:
    return _message(node_id, GET_ENCODER_ESTIMATES, _F32F32.pack(position, velocity))


def iq(node_id: int, setpoint: float, measured: float) -> can.Message:
    return _message(node_id, GET_IQ, _F32F32.pack(setpoint, measured))


def bus_voltage_current(node_id: int, voltage: float, current: float) -> can.Message:
    return _message(node_id, GET_BUS_VOLTAGE_CURRENT, _F32F32.pack(voltage, current))


def get_error(node_id: int, active_errors: int, disarm_reason: int) -> can.Message:
    """Get_Error (0.6)."""
    return _message(node_id, GET_ERROR, _U32U32.pack(active_errors, disarm_reason))


def decode_command(data: bytes, cmd_id: int, firmware: str = '0.6'):
    """Decode a host command as ``(name, values)`` (the emulator's side); None if not one."""
    if cmd_id == SET_INPUT_VEL and len(data) == 8:
        return 'input_vel', _F32F32.unpack_from(data)
    if cmd_id == SET_AXIS_STATE and len(data) >= 4:
        return 'axis_state', _U32.unpack_from(data)
    if cmd_id == SET_CONTROLLER_MODE and len(data) == 8:
        return 'controller_mode', _U32U32.unpack_from(data)
    if cmd_id == CLEAR_ERRORS:
        return 'clear_errors', ()
    if cmd_id == ESTOP:
        return 'estop', ()
    if cmd_id == SET_LIMITS and len(data) == 8:
        return 'limits', _F32F32.unpack_from(data)
    if cmd_id == RX_SDO and firmware == '0.6' and len(data) == 8:
        opcode, endpoint, _, value = _SDO.unpack_from(data)
        return ('read_endpoint' if opcode == 0 else 'write_endpoint'), (endpoint, value)
    return None


# the host's codec -----------------------------------------------------------------------
#: commands a host sends (never feedback: on a shared bus they are ignored, not counted)
_HOST_COMMANDS = frozenset({ESTOP, SET_AXIS_NODE_ID, SET_AXIS_STATE, SET_CONTROLLER_MODE,
                            SET_INPUT_POS, SET_INPUT_VEL, SET_INPUT_TORQUE, SET_LIMITS,
                            REBOOT, CLEAR_ERRORS, 0x08, 0x10, 0x11, 0x12, 0x13, 0x19, 0x1A,
                            0x1B, 0x1F, 0x00})


class OdriveCodec(HostCodec):
    """Two ODrive axes (node ids ``node_ids``) in velocity control."""

    name = 'odrive'
    kinds = (ENCODER, CURRENT, STATUS, BUS)

    def __init__(self, node_ids: tuple = (0, 1), firmware: str = '0.6',
                 watchdog_endpoint: int = 0) -> None:
        if firmware not in FIRMWARES:
            raise ConfigError(f"can.odrive.firmware = {firmware!r}: expected '0.6' or '0.5'")
        for side, node_id in enumerate(node_ids):
            if isinstance(node_id, bool) or not isinstance(node_id, int) or \
                    not 0 <= node_id <= 0x3F:
                name = ('can.left.node_id', 'can.right.node_id')[side]
                raise ConfigError(f'{name} = {node_id!r}: expected an integer in [0, 63]')
        if node_ids[0] == node_ids[1]:
            raise ConfigError(f'can.left.node_id = can.right.node_id = {node_ids[0]}: the '
                              'two motors need different node ids')
        self.node_ids = tuple(node_ids)
        self.firmware = firmware
        self._side = {node_id: side for side, node_id in enumerate(node_ids)}
        self._feedback_ids = {GET_ENCODER_ESTIMATES, GET_IQ, HEARTBEAT,
                              GET_BUS_VOLTAGE_CURRENT}
        self._known = {GET_ERROR, GET_ENCODER_COUNT, GET_TEMPERATURE, GET_POWERS, GET_TORQUES,
                       GET_ENCODER_ERROR, 0x05}   # valid feedback this drive does not use
        self.watchdog_endpoint = watchdog_endpoint if firmware == '0.6' else 0
        if firmware == '0.6':       # the same ids mean other things on 0.5
            self._feedback_ids |= {GET_ERROR, GET_TEMPERATURE, TX_SDO}
            self._known -= {GET_ERROR, GET_TEMPERATURE, TX_SDO}
            self.kinds = (ENCODER, CURRENT, STATUS, BUS, TEMPERATURE, ERROR)
        self._heartbeat = _HEARTBEAT_06 if firmware == '0.6' else _HEARTBEAT_05
        self._errors = ERRORS_06 if firmware == '0.6' else ERRORS_05

    def filters(self) -> list:
        return [{'can_id': node_id << 5, 'can_mask': 0x7E0, 'extended': False}
                for node_id in self.node_ids]

    def describe(self, side: int) -> str:
        return f'node {self.node_ids[side]}'

    def decode(self, message):
        arbitration = message.arbitration_id
        if message.is_extended_id or message.is_remote_frame or message.is_error_frame:
            return None
        side = self._side.get(arbitration >> 5)
        if side is None:
            return None
        cmd_id = arbitration & 0x1F
        data = message.data
        if cmd_id in _HOST_COMMANDS:
            return None
        if cmd_id not in self._feedback_ids:
            if cmd_id in self._known:
                return None
            raise UnexpectedFrame(f'node {arbitration >> 5}: unexpected command id '
                                  f'0x{cmd_id:02x}')
        if len(data) != 8:
            raise MalformedFrame(f'node {arbitration >> 5} cmd 0x{cmd_id:02x}: {len(data)} '
                                 'bytes, expected 8')
        if cmd_id == GET_ENCODER_ESTIMATES:
            position, velocity = _finite_pair(data, 'encoder estimates')
            return EncoderFeedback(side, position, velocity)
        if cmd_id == GET_IQ:
            setpoint, measured = _finite_pair(data, 'Iq')
            return CurrentFeedback(side, measured, setpoint)
        if cmd_id == HEARTBEAT:
            error, state, *_ = self._heartbeat.unpack_from(data)
            return StatusFeedback(side, state_name(state), state == CLOSED_LOOP_CONTROL,
                                  error_names(error, self.firmware), error)
        if cmd_id == TX_SDO:
            _, endpoint, _, value = _SDO.unpack_from(data)
            return EndpointFeedback(side, endpoint, value)
        if cmd_id == GET_ERROR:
            active, reason = _U32U32.unpack_from(data)
            return ErrorFeedback(side, error_names(active, self.firmware),
                                 error_names(reason, self.firmware))
        if cmd_id == GET_TEMPERATURE:
            fet, motor = _F32F32.unpack_from(data)
            if math.isinf(fet) or math.isinf(motor):
                raise MalformedFrame(f'temperature: infinite payload ({fet}, {motor})')
            return TemperatureFeedback(side, fet, motor)    # NaN: no thermistor
        voltage, current = _finite_pair(data, 'bus voltage')
        return BusFeedback(side, voltage, current)

    def velocity_command(self, side: int, velocity: float, enable: bool = True) -> can.Message:
        return set_input_vel(self.node_ids[side], velocity)

    def activation(self, side: int) -> list:
        node_id = self.node_ids[side]
        return [set_controller_mode(node_id), set_axis_state(node_id, CLOSED_LOOP_CONTROL,
                                                             self.firmware)]

    def deactivation(self, side: int) -> list:
        return [set_axis_state(self.node_ids[side], IDLE, self.firmware)]

    def clear_errors(self, side: int) -> list:
        return [clear_errors(self.node_ids[side], self.firmware)]

    #: the ~/axis_state requests: name -> AxisState
    AXIS_REQUESTS = {'idle': IDLE, 'closed_loop': CLOSED_LOOP_CONTROL,
                     'full_calibration': FULL_CALIBRATION_SEQUENCE}

    def axis_state(self, side: int, state: int) -> list:
        """Build Set_Axis_State (with the velocity-control mode for closed loop)."""
        node_id = self.node_ids[side]
        if state == CLOSED_LOOP_CONTROL:
            return self.activation(side)
        return [set_axis_state(node_id, state, self.firmware)]

    def estop(self, side: int) -> list:
        return [estop(self.node_ids[side])]

    def watchdog_query(self, side: int) -> list:
        if not self.watchdog_endpoint:
            return []
        return [read_endpoint(self.node_ids[side], self.watchdog_endpoint)]

    def limits(self, side: int, velocity: float, current: float) -> list:
        return [set_limits(self.node_ids[side], velocity, current)]

    def poll(self, side: int, kind: str):
        cmd_id = {ENCODER: GET_ENCODER_ESTIMATES, CURRENT: GET_IQ, STATUS: HEARTBEAT,
                  BUS: GET_BUS_VOLTAGE_CURRENT, TEMPERATURE: GET_TEMPERATURE,
                  ERROR: GET_ERROR}[kind]
        return rtr(self.node_ids[side], cmd_id)
