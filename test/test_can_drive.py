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
The transport and CanDrive on python-can's ``virtual`` bus against the CAN emulator.

Real buses and real frames, in one process: every fault goes through the bus (a muted
controller, garbage frames, a peer whose receive queue is full, an axis error).
"""

import collections
import math
import os
import socket
import struct
import threading
import time

import can
from ddmr_twin.control.diagnostics import DiagnosticLevel
from ddmr_twin.drive.can import odrive
from ddmr_twin.drive.can.emulator import CanEmulator
from ddmr_twin.drive.can.settings import CanSettings
from ddmr_twin.drive.can.transport import CanTransport
from ddmr_twin.drive.hardware import CanDrive
from ddmr_twin.errors import HardwareError
import pytest

import can_fixtures  # noqa: I100 - the test tree's shared set-up
from can_fixtures import rigs, ROBOT, wait_for


def channel() -> str:
    return can_fixtures.channel('test_can_drive')


class Rig:
    """An emulator and a CanDrive on one virtual channel."""

    def __init__(self, settings=None, **emulator_options) -> None:
        self.channel = channel()
        # feedback_timeout 0.25 s: a loaded test machine can stall a thread for 0.1 s
        from dataclasses import replace
        self.settings = replace(settings or CanSettings(feedback_timeout=0.25),
                                interface='virtual', channel=self.channel,
                                heartbeat_timeout=0.5)
        self.emulator = CanEmulator(ROBOT, 'virtual', self.channel, self.settings,
                                    **emulator_options)
        self.emulator.start()
        # a fast release ramp (30 rad/s^2 at the wheels): the tests drive at once
        self.drive = CanDrive(ROBOT, self.settings, acceleration_limits=(5.0, 0.0))
        self.tx = []
        self.drive.add_frame_tap(lambda direction, m: direction == 'tx' and self.tx.append(m))
        self.drive.open()
        self.drive.start()

    def armed(self) -> bool:
        return self.drive.armed()

    def run(self, left: float, right: float, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.drive.set_wheel_velocities(left, right)
            time.sleep(0.01)

    def close(self) -> None:
        self.drive.close()
        self.emulator.stop()


@pytest.fixture
def rig():
    yield from rigs(Rig)


# the transport ------------------------------------------------------------------------------
@pytest.mark.filterwarnings('ignore::pytest.PytestUnhandledThreadExceptionWarning')
def test_reader_survives_bad_handlers_and_detects_its_own_death_and_stall():
    name = channel()
    seen = []
    block = threading.Event()

    def handler(message):
        if message.data[0] == 1:
            raise ValueError('a bad frame')
        if message.data[0] == 2:
            block.wait(1.0)         # a handler that hangs: the reader stalls
        if message.data[0] == 3:
            raise SystemExit        # not an Exception: the thread ends
        seen.append(message.data[0])

    transport = CanTransport('virtual', name, handler)
    transport.open()
    peer = can.Bus(interface='virtual', channel=name, ignore_config=True)
    try:
        for first in (0, 1, 1, 0):
            peer.send(can.Message(arbitration_id=0x10, data=[first]))
        assert wait_for(lambda: len(seen) == 2)
        assert transport.counters['handler_errors'] == 2 and transport.health() == ''
        peer.send(can.Message(arbitration_id=0x10, data=[2]))
        assert wait_for(lambda: 'stalled' in transport.health(), 2.0)
        block.set()
        assert wait_for(lambda: transport.health() == '')
        peer.send(can.Message(arbitration_id=0x10, data=[3]))
        assert wait_for(lambda: transport.health() == 'CAN reader thread died')
    finally:
        peer.shutdown()
        transport.close()


def test_remote_frames_are_counted_apart_from_the_data_frames_of_their_id():
    # a poll (RTR) seen on the bus, e.g. the drive's own on udp_multicast, is no feedback
    name = channel()
    seen = []
    transport = CanTransport('virtual', name, seen.append)
    transport.open()
    peer = can.Bus(interface='virtual', channel=name, ignore_config=True)
    try:
        peer.send(can.Message(arbitration_id=0x09, is_extended_id=False, is_remote_frame=True,
                              dlc=8))
        peer.send(can.Message(arbitration_id=0x09, is_extended_id=False, data=bytes(8)))
        assert wait_for(lambda: len(seen) == 2)
        assert transport.rx_counts == {0x09: 1} and transport.counters['rx_remote'] == 1
        assert transport.receive_buffer == 0    # the virtual bus has no socket to enlarge
    finally:
        peer.shutdown()
        transport.close()


def test_a_bus_that_cannot_be_opened_names_interface_and_channel():
    with pytest.raises(HardwareError, match="interface 'no_such_interface', channel 'x9'"):
        CanTransport('no_such_interface', 'x9', lambda m: None).open()
    drive = CanDrive(ROBOT, CanSettings(interface='socketcan', channel='ddmr_no_such_can'))
    with pytest.raises(HardwareError, match="'socketcan', channel 'ddmr_no_such_can'"):
        drive.open()
    drive.close()


# the drive against the emulator ----------------------------------------------------------------
def test_drive_arms_follows_set_points_and_reads_the_emulated_encoders(rig):
    r = rig()
    assert wait_for(r.armed, 2.0)
    r.run(4.0, 2.0, 1.0)
    # a loaded machine slows the emulator's physics thread behind the wall clock: drive on
    # until the model has settled at the set-points, so the torques are steady and the
    # Iq reading's lag of about one poll period does not meet the start transient
    end = time.monotonic() + 5.0
    while time.monotonic() < end:
        speeds = r.emulator.truth()['wheel_speeds']
        if abs(speeds[0] - 4.0) < 0.05 and abs(speeds[1] - 2.0) < 0.05:
            break
        r.run(4.0, 2.0, 0.1)
    r.run(4.0, 2.0, 0.2)
    states = r.drive.read()
    truth = r.emulator.truth()
    # encoder frames every 10 ms: the reading lags the model by at most ~1.5 periods at
    # <= 4.5 rad/s, plus float32 rounding of ~12 motor revolutions (1e-6 rev)
    for side in (0, 1):
        assert states.position[side] == pytest.approx(truth['wheel_angles'][side], abs=0.08)
        assert states.velocity[side] == pytest.approx(truth['wheel_speeds'][side], abs=0.2)
        # the torque estimate from Iq inverts the emulator's current exactly (same
        # formula); the lag between frames and the model bounds the difference
        assert states.effort[side] == pytest.approx(truth['wheel_torques'][side], abs=1.5)
    assert states.velocity[0] == pytest.approx(4.0, abs=0.3)
    assert states.velocity[1] == pytest.approx(2.0, abs=0.3)
    assert states.fault is None
    # Iq is not cyclic on a default ODrive: the drive polled it with RTR at the control
    # rate (100 Hz: ~100 requests in the 1 s drive; a busy machine skips some periods)
    assert all(m.polls['current'] > 40 for m in r.drive.motor_states())
    reports = {report.name: report for report in r.drive.diagnostic_reports()}
    assert reports['left motor'].value('axis_state') == 'CLOSED_LOOP_CONTROL'
    assert 'polling Iq' in reports['left motor'].message


def test_cyclic_iq_needs_no_polling(rig):
    r = rig(iq_rate=100.0)
    assert wait_for(r.armed, 2.0)
    before = [m.polls['current'] for m in r.drive.motor_states()]
    r.run(1.0, 1.0, 0.5)
    # polling at the control rate would be ~50 requests per motor; a late cyclic frame on a
    # busy machine may still cause one or two
    assert all(m.polls['current'] - b <= 3 for m, b in zip(r.drive.motor_states(), before))


def test_cyclic_iq_is_not_polled_during_and_after_a_feedback_gap(rig):
    # a silent controller answers no request; afterwards its cyclic Iq needs none either
    # (the requests of the gap used to hide the cyclic frames for about 3 s)
    r = rig(iq_rate=100.0)
    assert wait_for(r.armed, 2.0)
    r.run(1.0, 1.0, 0.2)

    def left():
        return r.drive.motor_states()[0]
    r.emulator.mute(0, 0.4)
    assert wait_for(lambda: r.drive.read().fault is not None, 1.0)
    before = left().polls['current']
    assert wait_for(lambda: time.monotonic() - left().received['encoder'] < 0.05, 1.0)
    r.run(0.0, 0.0, 0.6)
    assert left().polls['current'] - before <= 3


def test_a_bus_voltage_answer_does_not_restart_the_emulated_iq_filter():
    # the reported Iq is the mean current since the previous Iq report (a filtered
    # current); a bus voltage/current answer between two Iq reports used to restart that
    # mean, so the next Iq covered only its last part while the node held it over the
    # whole interval. The emulator's physics, un-threaded: 10 ticks of a start from rest
    # (the current changes tick by tick), a bus answer after 4 of them
    from ddmr_twin.drive.sim import SimDrive
    emulator = CanEmulator(ROBOT, iq_rate=100.0)
    sim = emulator._sim = SimDrive(ROBOT, threaded=False)
    sim.open()
    sim.set_wheel_velocities(2.0, 2.0)

    def advance(ticks):
        sim.advance(ticks)
        emulator._ticks += ticks

    advance(4)
    early = sim.read().current_impulse[0]
    for repeats, requested in (({'bus': 1}, set()), ({}, {(0, 'bus')})):
        assert emulator._mean_current(0, sim.read(), repeats, requested) == \
            pytest.approx(early / (4 * sim.dt), rel=1e-12)
    advance(6)
    states = sim.read()
    whole = states.current_impulse[0] / (10 * sim.dt)
    last = (states.current_impulse[0] - early) / (6 * sim.dt)
    assert abs(whole - last) > 0.5         # the two means differ: the check can fail
    assert emulator._mean_current(0, states, {'iq': 1}, set()) == pytest.approx(whole,
                                                                                rel=1e-12)
    sim.close()


def test_without_a_caller_no_set_point_goes_out_and_the_watchdog_acts(rig):
    # one writer: the service thread sends no set-points, so a node that stops (or dies)
    # leaves the controllers to their watchdog; the emulator's is off by default as on a
    # real ODrive, on here
    from ddmr_twin.drive.can.emulator_cli import _parser
    assert _parser().parse_args([]).watchdog_timeout == 0.0
    assert CanEmulator(ROBOT).watchdog_timeout == 0.0
    r = rig(watchdog_timeout=0.2)
    sniffer = can.Bus(interface='virtual', channel=r.channel, ignore_config=True)
    try:
        assert wait_for(r.armed, 2.0)
        r.run(1.0, 1.0, 0.3)
        while sniffer.recv(0.0) is not None:
            pass
        time.sleep(0.4)
        frames = []
        while (frame := sniffer.recv(0.0)) is not None:
            frames.append(frame)
    finally:
        sniffer.shutdown()
    assert not [f for f in frames if f.arbitration_id & 0x1F == odrive.SET_INPUT_VEL]
    assert [a['state'] for a in r.emulator.truth()['axes']] == ['IDLE', 'IDLE']
    assert wait_for(lambda: 'WATCHDOG_TIMER_EXPIRED' in (r.drive.read().fault or ''), 1.0)


def test_the_watchdog_setting_is_read_at_arming_when_its_endpoint_is_known(rig):
    # 0.6 Read_Endpoint of <axis>.config.enable_watchdog (can.odrive.watchdog_endpoint, the
    # id of the firmware's flat_endpoints.json): a WARN naming the motor when it is off
    for timeout, level, text in ((0.0, 'warn', 'the watchdog is off'),
                                 (5.0, 'info', 'watchdog enabled')):
        r = rig(CanSettings(feedback_timeout=0.25, odrive_watchdog_endpoint=321),
                watchdog_timeout=timeout)
        assert wait_for(r.armed, 2.0)
        notices = []
        assert wait_for(lambda: notices.extend(r.drive.take_notices()) or
                        sum(text in t for _, t in notices) == 2, 2.0), notices
        assert (level, next(t for _, t in notices if text in t)) in notices
        assert not any('cannot check' in t for _, t in notices)
        reads = [m for m in r.tx if m.arbitration_id & 0x1F == odrive.RX_SDO]
        assert len(reads) == 2 and struct.unpack('<BHB4x', bytes(reads[0].data)) == (0, 321, 0)
    # unknown endpoint (the default): it says it cannot check, once
    r = rig()
    assert wait_for(r.armed, 2.0)
    notices = []
    assert wait_for(lambda: notices.extend(r.drive.take_notices()) or
                    any('cannot check the ODrive watchdog' in t for _, t in notices), 1.0)


def test_feedback_timeout_zeroes_both_motors_and_latches_until_cleared(rig):
    r = rig()
    assert wait_for(r.armed, 2.0)
    r.run(3.0, 3.0, 0.3)
    r.emulator.mute(0, 0.4)
    assert wait_for(lambda: r.drive.read().fault is not None, 1.0)
    fault = r.drive.read().fault
    assert 'left motor (node 0): no encoder feedback' in fault
    r.tx.clear()
    r.run(3.0, 3.0, 0.6)                # the feedback returns: latched all the same
    velocities = [struct.unpack('<ff', bytes(m.data))[0] for m in r.tx
                  if m.arbitration_id & 0x1F == odrive.SET_INPUT_VEL]
    assert len(velocities) > 60 and all(v == 0.0 for v in velocities)
    assert 'latched' in r.drive.read().fault
    reports = {report.name: report for report in r.drive.diagnostic_reports()}
    assert reports['left motor'].level == DiagnosticLevel.ERROR
    assert reports['left motor'].value('faults') == '1'
    success, message = r.drive.clear_fault()
    assert success and 'cleared: left motor (node 0): no encoder feedback' in message
    assert 'Clear_Errors sent to node 0 and node 1' in message
    assert wait_for(lambda: r.drive.read().fault is None and r.armed(), 1.5)
    r.run(3.0, 3.0, 0.3)
    assert r.drive.read().velocity[0] > 1.0


def test_garbage_frames_are_dropped_and_counted(rig):
    r = rig()
    assert wait_for(r.armed, 2.0)
    r.run(2.0, 2.0, 0.2)
    assert r.emulator.inject_garbage() == 4
    assert wait_for(lambda: r.drive.counters['unexpected'] == 1 and
                    r.drive.counters['malformed'] == 2 and
                    r.drive.transport.counters['error_frames'] == 1, 1.0)
    assert r.drive.transport.counters['error_passive'] == 1
    r.run(2.0, 2.0, 0.1)
    states = r.drive.read()
    assert all(math.isfinite(v) for v in states.position + states.velocity + states.effort)
    assert states.fault is None and r.drive.transport.health() == ''
    report = r.drive.diagnostic_reports()[0]
    assert report.level == DiagnosticLevel.WARN and report.value('malformed') == '2'


def test_send_errors_are_counted_then_an_error_then_recovery(rig):
    r = rig()
    assert wait_for(r.armed, 2.0)
    # a peer on the bus whose receive queue holds one frame and is never read: every send
    # after the first fails (python-can's virtual bus raises CanOperationError)
    peer = can.Bus(interface='virtual', channel=r.channel, ignore_config=True, rx_queue_size=1)
    try:
        r.run(1.0, 1.0, 0.1)
        assert wait_for(lambda: r.drive.read().fault is not None, 1.0)
        assert 'CAN send failing' in r.drive.read().fault
        assert r.drive.transport.counters['send_errors'] >= 5
    finally:
        peer.shutdown()
    r.run(1.0, 1.0, 0.1)
    assert 'latched' in r.drive.read().fault
    assert r.drive.clear_fault()[0]
    assert wait_for(lambda: r.drive.read().fault is None, 1.0)


def test_controller_error_is_named_and_cleared_by_clear_fault(rig):
    r = rig()
    assert wait_for(r.armed, 2.0)
    r.emulator.inject_error(1)
    assert wait_for(lambda: r.drive.read().fault is not None, 1.0)
    assert 'right motor (node 1): IDLE, errors DRV_FAULT' in r.drive.read().fault
    # why it disarmed: Get_Error (0.6), read when the axis left closed loop
    assert wait_for(lambda: '(disarm reason: DRV_FAULT)' in r.drive.read().fault, 1.0)
    status = {report.name: dict(report.values) for report in r.drive.motor_status()}
    assert status['right motor']['disarm_reason'] == 'DRV_FAULT'
    assert status['right motor']['active_errors'] == 'DRV_FAULT'
    # the temperatures are polled (RTR, about once a second): the emulator's FET at 35 C,
    # no motor thermistor
    assert status['left motor']['fet_temperature'] == '35'
    assert status['left motor']['motor_temperature'] == 'nan'
    time.sleep(0.3)
    assert r.drive.read().fault is not None            # latched: no auto re-arm by default
    r.drive.clear_fault()
    assert wait_for(lambda: r.drive.read().fault is None and r.armed(), 2.0)


def test_axis_state_requests_are_refused_while_driving_and_hold_the_motor(rig):
    r = rig()
    sniffer = can.Bus(interface='virtual', channel=r.channel, ignore_config=True)
    try:
        assert wait_for(r.armed, 2.0)
        r.run(2.0, 2.0, 0.3)
        success, message = r.drive.request_axis_state(0, 'idle')
        assert not success and message.startswith('refused: the robot is driving')
        r.run(0.0, 0.0, 0.6)            # stopped
        while sniffer.recv(0.0) is not None:
            pass
        success, message = r.drive.request_axis_state(1, 'full_calibration')
        assert success, message
        assert wait_for(lambda: r.emulator.truth()['axes'][1]['state'] ==
                        'FULL_CALIBRATION_SEQUENCE', 1.0)
        r.run(2.0, 2.0, 0.5)            # commands: held at zero, no fault
        frames = []
        while (frame := sniffer.recv(0.0)) is not None:
            frames.append(frame)
        assert (1 << 5 | odrive.SET_AXIS_STATE, struct.pack('<I4x', 3)) in [
            (f.arbitration_id, bytes(f.data)) for f in frames]
        velocities = [struct.unpack_from('<f', bytes(f.data))[0] for f in frames
                      if f.arbitration_id & 0x1F == odrive.SET_INPUT_VEL]
        assert velocities and all(v == 0.0 for v in velocities)
        assert r.drive.read().fault is None
        report = {x.name: x for x in r.drive.diagnostic_reports()}['right motor']
        assert report.level == DiagnosticLevel.WARN and 'by ~/axis_state' in report.message
        assert r.drive.request_axis_state(1, 'closed_loop')[0]
        assert wait_for(r.armed, 2.0)
        assert r.drive.request_axis_state(1, 'reboot')[1].endswith(
            "unknown state 'reboot': expected idle, closed_loop, full_calibration")
    finally:
        sniffer.shutdown()


def test_auto_rearm(rig):
    r = rig(CanSettings(fault_recovery='auto', feedback_timeout=0.25))
    assert wait_for(r.armed, 2.0)
    r.emulator.inject_error(0)
    assert wait_for(lambda: r.drive.read().fault is not None, 1.0)
    assert wait_for(lambda: r.drive.read().fault is None and r.armed(), 3.0)
    assert r.drive.counters['rearms'] == 1


def test_stop_sends_zero_velocity_then_idle(rig):
    r = rig()
    assert wait_for(r.armed, 2.0)
    r.run(2.0, 2.0, 0.2)
    r.tx.clear()
    r.drive.stop()
    commands = [(m.arbitration_id >> 5, m.arbitration_id & 0x1F, bytes(m.data)) for m in r.tx]
    assert commands[-4:] == [
        (0, odrive.SET_INPUT_VEL, bytes(8)), (1, odrive.SET_INPUT_VEL, bytes(8)),
        (0, odrive.SET_AXIS_STATE, struct.pack('<I4x', odrive.IDLE)),
        (1, odrive.SET_AXIS_STATE, struct.pack('<I4x', odrive.IDLE))]
    assert wait_for(lambda: all(a['state'] == 'IDLE' for a in r.emulator.truth()['axes']))


def test_firmware_05_and_the_dbc_controller_drive_too(rig):
    for settings in (CanSettings(odrive_firmware='0.5', feedback_timeout=0.25), CanSettings(
            protocol='dbc', feedback_timeout=0.25,
            dbc=CanSettings().dbc.__class__(file='generic_motor_controller.dbc'))):
        r = rig(settings)
        assert wait_for(r.armed, 2.0)
        r.run(-3.0, 3.0, 0.6)
        states = r.drive.read()
        truth = r.emulator.truth()
        assert states.fault is None
        for side in (0, 1):
            assert states.position[side] == pytest.approx(truth['wheel_angles'][side],
                                                          abs=0.08)
        assert states.velocity[0] == pytest.approx(-3.0, abs=0.3)


def test_in_drive_emulator_runs_the_true_robot_file():
    drive = CanDrive(ROBOT, CanSettings(emulator=True, emulator_robot='archie_junior',
                                        feedback_timeout=0.25))
    drive.open()
    try:
        assert drive.interface == 'virtual'
        assert drive.emulator.robot.name == 'archie_junior' and drive.robot.name == 'nico_bot'
        drive.start()
        assert wait_for(drive.armed, 2.0)
    finally:
        drive.close()
    assert drive.emulator is None           # stopped with the drive


NETNS = os.environ.get('DDMR_TWIN_NETNS') == '1'


@pytest.mark.skipif(not NETNS, reason='udp_multicast only inside a private network namespace '
                    '(tools/in-private-netns): its frames would leave the machine')
def test_direct_udp_multicast_reads_deliver_what_python_can_recv_does():
    # the transport's own udp_multicast reader against python-can's recv on the same bus,
    # with the codec's filters: the same frames, flags, data and (kernel) receive times
    group = f'239.74.{os.getpid() % 250}.{os.getpid() // 250 % 250 + 1}'
    filters = [{'can_id': 0 << 5, 'can_mask': 0x7E0, 'extended': False}]
    received = {True: [], False: []}
    transports = {direct: CanTransport('udp_multicast', group, received[direct].append,
                                       filters, direct_reads=direct, fd=False)
                  for direct in (True, False)}
    for transport in transports.values():
        transport.open()
    assert transports[True].reader_kind == 'udp_multicast'
    assert transports[False].reader_kind == 'recv'
    peer = can.Bus(interface='udp_multicast', channel=group, ignore_config=True)
    frames = [
        can.Message(arbitration_id=0x09, is_extended_id=False, data=struct.pack('<ff', 1, 2)),
        can.Message(arbitration_id=0x29, is_extended_id=False, data=bytes(8)),  # node 1: out
        can.Message(arbitration_id=0x14, is_extended_id=False, is_remote_frame=True, dlc=8),
        can.Message(arbitration_id=0x01, is_extended_id=False, data=[]),
        can.Message(arbitration_id=0x09, is_extended_id=True, data=bytes(8)),   # 29 bit: out
        can.Message(arbitration_id=0x03, is_extended_id=False, is_fd=True,      # FD: dropped
                    data=bytes(12)),
        can.Message(arbitration_id=0x17, is_extended_id=False, data=bytes(range(8))),
    ]
    try:
        for frame in frames:
            peer.send(frame)
        # and a datagram that is not python-can's: a receive error on both paths
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            raw.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
            raw.sendto(b'\xc1 not msgpack', (group, 43113))
        peer.send(frames[0])
        assert wait_for(lambda: all(len(r) == 5 for r in received.values()), 5.0), received

        def fields(message):
            return (message.arbitration_id, message.is_extended_id, message.is_remote_frame,
                    message.is_error_frame, message.is_fd, message.dlc, bytes(message.data),
                    type(message.data))
        assert [fields(m) for m in received[True]] == [fields(m) for m in received[False]]
        assert [m.arbitration_id for m in received[True]] == [0x09, 0x14, 0x01, 0x17, 0x09]
        for direct, plain in zip(received[True], received[False]):
            assert isinstance(direct, can.Message)
            assert abs(direct.timestamp - plain.timestamp) < 0.05     # both the kernel's
            assert abs(direct.timestamp - time.time()) < 5.0
        for transport in transports.values():
            assert transport.counters['receive_errors'] == 1
            assert transport.rx_counts == {0x09: 2, 0x01: 1, 0x17: 1}
            assert transport.counters['rx_remote'] == 1
    finally:
        peer.shutdown()
        for transport in transports.values():
            transport.close()


def test_late_emulator_wake_up_sends_the_missed_cyclic_frames_up_to_a_limit():
    # a controller's timer keeps its rates: a wake-up 3.5 periods late sends 4 frames of each
    # cyclic kind; one after a long stall sends CATCH_UP_LIMIT and does not make up the rest
    from ddmr_twin.drive.can import emulator as emulator_module
    settings = CanSettings(interface='virtual', channel=channel())
    emulator = CanEmulator(ROBOT, 'virtual', settings.channel, settings, encoder_rate=1000.0,
                           iq_rate=1000.0)
    emulator.start()
    try:
        with emulator._lock:
            now = time.monotonic()
            due = {kind: math.inf for kind in emulator.rates}
            due['encoder'] = due['iq'] = now - 0.0035
            frames = emulator._feedback(now, due)
            per_id = collections.Counter(f.arbitration_id for f in frames)
            assert per_id == {0x09: 4, 0x14: 4, 0x29: 4, 0x34: 4}
            assert due['encoder'] == pytest.approx(now + 0.0005)
            due['encoder'] = now - 1.0
            due['iq'] = math.inf
            frames = emulator._feedback(now, due)
            limit = emulator_module.CATCH_UP_LIMIT
            assert collections.Counter(f.arbitration_id for f in frames) == {0x09: limit,
                                                                             0x29: limit}
            assert due['encoder'] > now
    finally:
        emulator.stop()
