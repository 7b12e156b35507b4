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

"""CAN codecs on fixed byte strings: ODrive CAN Simple 0.6 / 0.5 and the shipped DBC."""

import math
import struct
import subprocess
import sys

import can
from ddmr_twin.config import load_robot
from ddmr_twin.drive.can import odrive
from ddmr_twin.drive.can.codec import BusFeedback, CurrentFeedback, EncoderFeedback, \
    MalformedFrame, StatusFeedback, UnexpectedFrame
from ddmr_twin.drive.can.dbc import DbcCodec, DbcMapping
from ddmr_twin.drive.can.settings import can_settings_from_values, can_warnings, CanSettings
from ddmr_twin.drive.can.units import current_from_wheel_torque, wheel_torque_from_current
from ddmr_twin.errors import ConfigError
import pytest


def frame(arbitration_id, data, **kw):
    return can.Message(arbitration_id=arbitration_id, is_extended_id=False, data=data, **kw)


def imported_modules(statement):
    """Return the ddmr_twin / rclpy / python-can modules ``statement`` loads in a fresh process."""
    code = (f'import sys\n{statement}\n'
            'print(" ".join(m for m in sys.modules if m == "rclpy" or m == "can"'
            ' or m.startswith(("ddmr_twin.", "can."))))\n')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            check=True)
    return set(result.stdout.split())


def test_codecs_and_transport_import_neither_ros_nor_the_model():
    loaded = imported_modules('import ddmr_twin.drive.can.odrive, ddmr_twin.drive.can.dbc\n'
                              'import ddmr_twin.drive.can.transport, ddmr_twin.drive.can.settings')
    assert 'can' in loaded          # the check sees what was imported
    assert not {m for m in loaded if m == 'rclpy' or m.startswith('ddmr_twin.model')}


def test_hardware_drive_imports_no_model_and_sim_drive_no_python_can():
    # STYLE's layering: the CAN backend never imports the model's integrator (nor ROS), only
    # the motor law; sim mode never imports python-can
    hardware = imported_modules('import ddmr_twin.drive.hardware')
    assert 'ddmr_twin.drive.hardware' in hardware and 'ddmr_twin.control.diagnostics' in hardware
    assert 'ddmr_twin.model.motor' in hardware
    assert not {m for m in hardware if m == 'rclpy' or m.startswith('ddmr_twin.model.')
                and m != 'ddmr_twin.model.motor'}, hardware
    sim = imported_modules('import ddmr_twin.drive.sim')
    assert 'ddmr_twin.model.forward' in sim     # the sim drive does load the model
    assert not {m for m in sim if m == 'can' or m.startswith('can.')}, sim


# ODrive 0.6: ids and byte layouts of can_simple_messages.hpp ---------------------------------
def test_odrive_ids_are_node_id_shifted_by_five_or_command_id():
    assert odrive.arbitration_id(1, 0x0C) == 0x2C          # the ODrive docs' example
    assert odrive.set_input_vel(3, 1.0).arbitration_id == 3 << 5 | 0x0D


def test_odrive_06_command_frames_byte_for_byte():
    assert bytes(odrive.set_input_vel(0, 1.5, 0.25).data) == struct.pack('<ff', 1.5, 0.25)
    assert bytes(odrive.set_input_vel(0, -2.0).data).hex() == '000000c000000000'
    state = odrive.set_axis_state(1, odrive.CLOSED_LOOP_CONTROL)
    assert state.arbitration_id == 0x27 and bytes(state.data).hex() == '0800000000000000'
    mode = odrive.set_controller_mode(0)
    assert mode.arbitration_id == 0x0B and bytes(mode.data).hex() == '0200000001000000'
    clear = odrive.clear_errors(0)
    assert clear.arbitration_id == 0x18 and bytes(clear.data) == b'\x00'
    request = odrive.rtr(1, odrive.GET_IQ)
    assert request.is_remote_frame and request.arbitration_id == 0x34 and request.dlc == 8


def test_odrive_05_layouts_differ_where_the_firmware_differs():
    assert bytes(odrive.set_axis_state(0, 1, '0.5').data).hex() == '01000000'
    assert bytes(odrive.clear_errors(0, '0.5').data) == b''
    codec = odrive.OdriveCodec((0, 1), '0.5')
    # 0.5 heartbeat: u32 error, u8 state, then the motor/encoder/controller error flags
    beat = codec.decode(frame(0x21, bytes.fromhex('000800000801' + '0000')))
    assert beat == StatusFeedback(1, 'CLOSED_LOOP_CONTROL', True,
                                  ('WATCHDOG_TIMER_EXPIRED',), 0x800)


def test_odrive_06_feedback_decodes_from_fixed_bytes():
    codec = odrive.OdriveCodec((0, 1))
    encoder = codec.decode(frame(0x09, bytes.fromhex('0000204100002040')))   # 10.0, 2.5
    assert encoder == EncoderFeedback(0, 10.0, 2.5)
    current = codec.decode(frame(0x34, struct.pack('<ff', 3.0, -1.5)))
    assert current == CurrentFeedback(1, -1.5, 3.0)
    bus = codec.decode(frame(0x17, struct.pack('<ff', 48.0, 2.0)))
    assert bus == BusFeedback(0, 48.0, 2.0)
    # axis error DRV_FAULT | WATCHDOG_TIMER_EXPIRED, state IDLE, procedure result 0
    beat = codec.decode(frame(0x01, bytes.fromhex('2000000101000000')))
    assert beat.state == 'IDLE' and not beat.running
    assert beat.errors == ('DRV_FAULT', 'WATCHDOG_TIMER_EXPIRED')
    assert codec.decode(frame(0x21, bytes.fromhex('0000000008000000'))).running


@pytest.mark.parametrize('message, error', [
    (frame(0x01, b'\x01\x02\x03'), MalformedFrame),                          # short
    (frame(0x09, bytes(9)[:8] + b''), None),                                 # zeros: fine
    (frame(0x09, bytes.fromhex('0000c07f00000000')), MalformedFrame),        # NaN position
    (frame(0x14, bytes.fromhex('000000000000807f')), MalformedFrame),        # +Inf Iq
    (frame(0x09, bytes(12)), MalformedFrame),                                # too long
    (frame(0x1E, bytes(8)), UnexpectedFrame),                                # unknown cmd
])
def test_odrive_malformed_and_unknown_frames_raise(message, error):
    codec = odrive.OdriveCodec((0, 1))
    if error is None:
        assert codec.decode(message) == EncoderFeedback(0, 0.0, 0.0)
    else:
        with pytest.raises(error):
            codec.decode(message)


def test_odrive_host_commands_rtr_other_nodes_and_error_frames_are_not_feedback():
    codec = odrive.OdriveCodec((0, 1))
    assert codec.decode(odrive.set_input_vel(0, 1.0)) is None               # own echo
    assert codec.decode(odrive.rtr(1, odrive.GET_IQ)) is None               # a request
    assert codec.decode(frame(5 << 5 | 0x09, bytes(8))) is None              # another node
    assert codec.decode(can.Message(arbitration_id=0x4, is_error_frame=True)) is None
    # 0.5: Get_Motor_Error (the id of 0.6's Get_Error) is known, not used
    assert odrive.OdriveCodec((0, 1), '0.5').decode(frame(0x03, bytes(8))) is None


def test_odrive_06_get_error_temperature_limits_and_estop():
    from ddmr_twin.drive.can.codec import ErrorFeedback, TemperatureFeedback
    codec = odrive.OdriveCodec((0, 1))
    # Get_Error: active errors, disarm reason (ODriveError bits)
    assert codec.decode(odrive.get_error(1, 0x20, 0x1000020)) == \
        ErrorFeedback(1, ('DRV_FAULT',), ('DRV_FAULT', 'WATCHDOG_TIMER_EXPIRED'))
    assert codec.decode(odrive.temperature(0, 41.5, math.nan)).fet == 41.5
    assert math.isnan(codec.decode(odrive.temperature(0, 41.5, math.nan)).motor)
    assert isinstance(codec.decode(odrive.temperature(0, 1.0, 2.0)), TemperatureFeedback)
    with pytest.raises(MalformedFrame):
        codec.decode(odrive.temperature(0, math.inf, 2.0))
    limits = codec.limits(1, 25.0, 40.0)[0]
    assert limits.arbitration_id == 1 << 5 | 0x0F
    assert struct.unpack('<ff', bytes(limits.data)) == (25.0, 40.0)
    stop = codec.estop(0)[0]
    assert stop.arbitration_id == 0x02 and bytes(stop.data) == b''
    assert odrive.decode_command(bytes(limits.data), 0x0F) == ('limits', (25.0, 40.0))


def test_odrive_round_trip_through_the_device_encoders():
    codec = odrive.OdriveCodec((4, 7))
    assert codec.decode(odrive.encoder_estimates(7, -123.25, 4.5)) == \
        EncoderFeedback(1, -123.25, 4.5)
    assert codec.decode(odrive.iq(4, 1.0, 2.0)) == CurrentFeedback(0, 2.0, 1.0)
    name, values = odrive.decode_command(bytes(codec.velocity_command(1, 3.5).data),
                                         odrive.SET_INPUT_VEL)
    assert name == 'input_vel' and values == (3.5, 0.0)
    frames = codec.activation(0)
    assert [f.arbitration_id & 0x1F for f in frames] == [0x0B, 0x07]
    assert [f.arbitration_id & 0x1F for f in codec.deactivation(1)] == [0x07]


def test_odrive_configuration_errors_name_the_parameter():
    with pytest.raises(ConfigError, match='can.odrive.firmware'):
        odrive.OdriveCodec((0, 1), '0.4')
    with pytest.raises(ConfigError, match='can.right.node_id'):
        odrive.OdriveCodec((0, 64))
    with pytest.raises(ConfigError, match='different node ids'):
        odrive.OdriveCodec((2, 2))


# DBC --------------------------------------------------------------------------------------
def dbc_codec(**changes):
    return DbcCodec(DbcMapping(file='generic_motor_controller.dbc', **changes))


def test_dbc_feedback_from_fixed_bytes():
    codec = dbc_codec()
    # EncoderCount 0x0800 = 2048 counts = 0.5 rev; Speed -600 * 0.1 = -60 rpm = -1 rev/s;
    # Current 125 * 0.01 = 1.25 A
    encoder, current = codec.decode(frame(0x111, bytes.fromhex('0008a8fd7d000000'),
                                          timestamp=1.0))
    assert encoder == EncoderFeedback(1, 0.5, -1.0)
    assert current == CurrentFeedback(1, 1.25)
    status, bus = codec.decode(frame(0x120, bytes.fromhex('0201c012' + '00000000')))
    assert status.errors == ('OVER_TEMPERATURE',) and not status.running
    assert bus.voltage == pytest.approx(48.0)
    assert codec.decode(frame(0x130, bytes(8))) is None                       # not ours


def test_dbc_counter_unwraps_in_both_directions():
    codec = dbc_codec()
    payload = lambda count: struct.pack('<HhhH', count, 0, 0, 0)  # noqa: E731
    counts = [65000, 65500, 200, 900, 100, 65300, 64000]            # across the wrap, both ways
    positions = [codec.decode(frame(0x110, payload(c)))[0].position for c in counts]
    expected = [65000, 65500, 65736, 66436, 65636, 65300, 64000]
    assert positions == pytest.approx([e / 4096.0 for e in expected], abs=1e-12)


def test_dbc_command_encoding_and_the_emulator_side_round_trip():
    codec = dbc_codec()
    command = codec.velocity_command(1, 2.0)                # 2 rev/s = 120 rpm = 12000 raw
    assert command.arbitration_id == 0x101
    assert bytes(command.data) == struct.pack('<iB3x', 12000, 1)
    assert codec.device_decode_command(command) == (1, pytest.approx(2.0), True)
    stop = codec.deactivation(0)[0]
    assert codec.device_decode_command(stop) == (0, 0.0, False)
    frames = codec.device_frames(0, position=17.25, velocity=-3.0, current=-2.5, fault=0)
    decoded = [codec.decode(f) for f in frames]
    encoder, current = decoded[0]
    # 17.25 rev = 70656 counts, wrapped to 5120: the first reading is 1.25 rev
    assert encoder.position == pytest.approx(1.25) and encoder.velocity == pytest.approx(-3.0)
    assert current.current == pytest.approx(-2.5)
    assert decoded[1][0].running


def test_dbc_malformed_frames_and_bad_mappings():
    codec = dbc_codec()
    with pytest.raises(MalformedFrame):
        codec.decode(frame(0x110, b'\x01\x02'))
    with pytest.raises(ConfigError, match='can.dbc.velocity'):
        dbc_codec(velocity='MotorFeedback.NoSuchSignal')
    with pytest.raises(ConfigError, match='can.dbc.file'):
        DbcCodec(DbcMapping(file='no_such_file.dbc'))
    with pytest.raises(ConfigError, match='position_unit'):
        DbcMapping(position_unit='furlongs')


def test_dbc_without_position_integrates_the_velocity_with_frame_timestamps():
    codec = dbc_codec(position='')
    speed = lambda rpm: struct.pack('<Hhh2x', 0, int(rpm * 10), 0)  # noqa: E731
    codec.decode(frame(0x110, speed(60.0), timestamp=10.0))
    encoder = codec.decode(frame(0x110, speed(60.0), timestamp=10.5))[0]
    assert encoder.position == pytest.approx(0.5)          # 1 rev/s for 0.5 s


# settings and the torque formula -----------------------------------------------------------
def test_can_settings_validation_names_the_parameter():
    with pytest.raises(ConfigError, match='can.left.direction'):
        can_settings_from_values({'can.left.direction': 2})
    with pytest.raises(ConfigError, match='can.protocol'):
        can_settings_from_values({'can.protocol': 'canopen'})
    with pytest.raises(ConfigError, match=r'can.feedback_timeout = 0.0: allowed range is '
                       r'\[0.005, 10\] s'):
        can_settings_from_values({'can.feedback_timeout': 0.0})
    with pytest.raises(ConfigError, match="can.fault_recovery = 'never': expected 'latch'"):
        can_settings_from_values({'can.fault_recovery': 'never'})
    with pytest.raises(ConfigError, match=r'can.auto_recovery_limit = -1: expected an integer '
                       r'in \[0, 1000\]'):
        can_settings_from_values({'can.auto_recovery_limit': -1})
    assert can_settings_from_values({}) == CanSettings()
    assert CanSettings().fault_recovery == 'latch'
    # -p can.odrive.firmware:=0.5 arrives as a number: taken as the firmware it names
    assert can_settings_from_values({'can.odrive.firmware': 0.5}).odrive_firmware == '0.5'
    assert can_settings_from_values({'can.odrive.firmware': 0.6}).odrive_firmware == '0.6'
    with pytest.raises(ConfigError, match='can.odrive.firmware = 0.7: expected 0.6 or 0.5'):
        can_settings_from_values({'can.odrive.firmware': 0.7})
    # can.auto_rearm is deprecated: the automatic policy, with a WARN
    assert can_settings_from_values({'can.auto_rearm': True}).fault_recovery == 'auto'
    assert 'deprecated' in can_warnings({'can.auto_rearm': True})[0]
    assert can_warnings({'can.auto_rearm': False}) == []


def test_every_can_range_is_in_the_node_parameter_table():
    # one spec: the ranges the settings check are the node's declared ranges
    from ddmr_twin.drive.can.settings import RANGES
    from ddmr_twin.ros.interface import parameter_table_markdown
    from ddmr_twin.ros.parameters import PARAMETER_INDEX
    table = parameter_table_markdown()
    for name, (low, high) in RANGES.items():
        assert (PARAMETER_INDEX[name].low, PARAMETER_INDEX[name].high) == (low, high)
        assert f'| `{name}` |' in table and f'[{low:g}, {high:g}]' in table
    assert PARAMETER_INDEX['can.odrive.firmware'].any_type


def test_wheel_torque_formula_and_its_inverse():
    motor = load_robot('nico_bot').motor
    # tau = G eta k_t (I - I0 sgn w): 30 * 0.85 * 0.05 * (10 - 2.55) for the left motor
    assert wheel_torque_from_current(motor, 0, 10.0, 1.0) == pytest.approx(
        30 * 0.85 * 0.05 * (10.0 - 2.55))
    assert wheel_torque_from_current(motor, 1, -10.0, -1.0) == pytest.approx(
        30 * 0.85 * 0.05 * (-10.0 + 2.75))
    assert wheel_torque_from_current(motor, 0, 1.0, 0.0) == pytest.approx(30 * 0.85 * 0.05)
    for torque, speed in ((5.0, 2.0), (-3.0, 2.0), (4.0, -1.0), (0.0, 0.0)):
        current = current_from_wheel_torque(motor, 1, torque, speed)
        assert wheel_torque_from_current(motor, 1, current, speed) == pytest.approx(torque)
    assert math.isfinite(current)
