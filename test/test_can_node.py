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
The node in hardware mode, end to end through real topics and a real CAN bus.

* ODrive over ``udp_multicast`` against ``python -m ddmr_twin can-emulator`` in a separate
  process (only inside a private network namespace: ``tools/in-private-netns``), with the
  faults injected on the emulator's side of the bus and the frames watched by a sniffer.
* The DBC controller with ``can.emulator: true`` (a virtual bus inside the node).
* A bus that cannot be opened: one error line, exit status 2.
"""

import json
import math
import os
import struct
import subprocess
import sys
import threading
import time

import can
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
import pytest
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from node_harness import Harness, overrides, REPO, start_node_process, \
    subprocess_env, yaw_of  # noqa: I100

from ddmr_twin.drive.can import odrive  # noqa: I100
from ddmr_twin.ros.hardware import drive_summary

TOPICS = {'odom': Odometry, 'joint_states': JointState, '/diagnostics': DiagnosticArray}
NETNS = os.environ.get('DDMR_TWIN_NETNS') == '1'
# a multicast group of this test session (the private namespace isolates it anyway)
GROUP = f'239.74.{os.getpid() % 250}.{os.getpid() // 250 % 250 + 1}'
COMMON = {'mode': 'hardware', 'robot_preset': 'nico_bot', 'enable_odom_tf': False,
          'diagnostics_rate': 5.0, 'publish_rate': 50.0,
          # a loaded test machine can stall a process for 0.1 s: no spurious timeouts
          'can.feedback_timeout': 0.3, 'can.heartbeat_timeout': 0.5}


def statuses(harness) -> dict:
    message = harness.recorder.last('/diagnostics')
    if message is None:
        return {}
    return {status.name.split(': ', 1)[1]: status for status in message.status}


def wait_status(harness, name, predicate, timeout=3.0):
    def check():
        status = statuses(harness).get(name)
        return status is not None and predicate(status)
    assert harness.spin_until(check, timeout), (name, statuses(harness).get(name))
    return statuses(harness)[name]


def drain(bus, seconds: float = 1.0) -> list:
    """Return the frames queued on ``bus`` (read for at most ``seconds``: senders go on)."""
    frames = []
    end = time.monotonic() + seconds
    while time.monotonic() < end and (frame := bus.recv(0.0)) is not None:
        frames.append(frame)
    return frames


def drain_for(bus, seconds: float) -> list:
    """Return every frame received on ``bus`` for ``seconds``, stamped on the monotonic clock."""
    frames = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        frame = bus.recv(0.01)
        if frame is not None:
            frame.timestamp = time.monotonic()
            frames.append(frame)
    return frames


def pose_error(odom, truth) -> float:
    p = odom.pose.pose.position
    return math.hypot(p.x - truth['x'], p.y - truth['y'])


class Sniff:
    """A bus of the test's own reading every frame in a thread, until :meth:`stop`."""

    def __init__(self) -> None:
        self.bus = can.Bus(interface='udp_multicast', channel=GROUP, ignore_config=True)
        self.frames = []
        self.running = True
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        while self.running:
            frame = self.bus.recv(0.01)
            if frame is not None:
                self.frames.append(frame)

    def stop(self) -> list:
        self.running = False
        self.thread.join(1.0)
        self.bus.shutdown()
        return self.frames


class Emulator:
    """``python -m ddmr_twin can-emulator`` as a user starts it, driven through stdin."""

    def __init__(self, *args) -> None:
        self.process = subprocess.Popen(
            [sys.executable, '-m', 'ddmr_twin', 'can-emulator', *args], cwd=REPO,
            env=subprocess_env(), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True)
        line = self.process.stdout.readline()
        assert json.loads(line)['ready'], line

    def ask(self, command: str) -> dict:
        self.process.stdin.write(command + '\n')
        self.process.stdin.flush()
        return json.loads(self.process.stdout.readline())

    def tell(self, command: str) -> None:
        self.process.stdin.write(command + '\n')
        self.process.stdin.flush()

    def close(self) -> dict:
        self.tell('quit')
        out, err = self.process.communicate(timeout=10)
        assert self.process.returncode == 0, err
        return json.loads(out.strip().splitlines()[-1])['final']


@pytest.mark.skipif(not NETNS, reason='udp_multicast only in a private network namespace: '
                    'run under tools/in-private-netns')
def test_odrive_over_udp_multicast_against_the_emulator_process():
    emulator = Emulator('--robot', 'nico_bot', '--interface', 'udp_multicast',
                        '--channel', GROUP)
    sniffer = None
    arming = Sniff()                    # every frame from before the node starts
    h = Harness(overrides(**COMMON, can__interface='udp_multicast', can__channel=GROUP),
                topics=TOPICS)
    try:
        assert h.started, h.node.configure_error
        # the socket's receive buffer was enlarged (the kernel caps it at net.core.rmem_max,
        # then doubles it for its bookkeeping, so only "a socket answered" is portable)
        assert h.node.drive.transport.receive_buffer > 0
        assert h.wait_for_subscriber()
        # drive an arc through cmd_vel, stop, compare with the emulator's ground truth
        h.drive(0.5, 0.4, 1.5)          # up to speed (0.5 s at 1 m/s^2) and settled
        # cmd_vel streamed while the controllers armed: the set-points ramp from zero, at
        # most one control period of the acceleration limits per frame, and none is nonzero
        # before a closed-loop heartbeat
        drive = h.node.drive
        limit = drive.wheel_acceleration * drive.gear_ratio / (2 * math.pi) * drive.period
        for node in (0, 1):
            previous, closed_loop = 0.0, False
            for frame in arming.frames:
                if frame.arbitration_id == node << 5 | odrive.HEARTBEAT:
                    error, state = struct.unpack_from('<IB', bytes(frame.data))
                    closed_loop = error == 0 and state == odrive.CLOSED_LOOP_CONTROL
                elif frame.arbitration_id == node << 5 | odrive.SET_INPUT_VEL:
                    velocity = struct.unpack_from('<f', bytes(frame.data))[0]
                    assert velocity == 0.0 or closed_loop
                    assert abs(velocity) - abs(previous) <= limit * 1.001 + 1e-6
                    previous = velocity
            assert abs(previous) > 5.0          # and it got going (0.5 m/s: 14 rev/s)
        arming.stop()
        arming = None
        # one set-point writer: the control rate plus one frame per cmd_vel that arrived
        sniffer = can.Bus(interface='udp_multicast', channel=GROUP, ignore_config=True)
        frames = []
        reading = threading.Thread(target=lambda: frames.extend(drain_for(sniffer, 1.3)))
        reading.start()
        time.sleep(0.1)
        accepted = h.node.gate.statistics.accepted
        start = time.monotonic()
        h.drive(0.5, 0.4, 1.0)
        elapsed = time.monotonic() - start
        arrived = h.node.gate.statistics.accepted - accepted
        reading.join()
        sniffer.shutdown()
        sniffer = None
        frames = [f for f in frames if start <= f.timestamp <= start + elapsed]
        for node in (0, 1):
            count = sum(1 for f in frames if f.arbitration_id == node << 5 | odrive.SET_INPUT_VEL)
            expected = 100.0 * elapsed + arrived
            assert 0.85 * expected <= count <= 1.05 * expected + 2, (count, expected, arrived)
        first = len(h.recorder.messages.get('joint_states', []))
        applied = []                    # the emulator's wheel torques while cruising
        for _ in range(5):
            h.drive(0.5, 0.4, 0.1)
            applied.append(emulator.ask('truth')['wheel_torques'])
        h.spin_for(0.05)
        cruising = h.recorder.messages['joint_states'][first:]
        h.drive(0.0, 0.0, 1.0)          # brake to rest (limits: 1 m/s^2, 2 rad/s^2)
        truth = emulator.ask('truth')
        h.spin_for(0.1)
        odom = h.recorder.last('odom')
        assert truth['forward_speed'] == pytest.approx(0.0, abs=0.02)
        travelled = math.hypot(truth['x'], truth['y'])
        assert travelled > 0.4
        # encoder odometry (exact arcs) vs the model's pose: the model's wheels roll
        # without longitudinal slip, so what is left is the lateral creep of the wheels
        # (< 1 %) and float32 encoder rounding
        assert pose_error(odom, truth) < 0.02 * travelled + 0.005
        assert yaw_of(odom.pose.pose.orientation) == pytest.approx(truth['yaw'], abs=0.02)
        # measured wheel torque (Iq through tau = G eta k_t (I - I0 sgn w)) vs the
        # emulator's applied torque while cruising, both averaged over the same half second:
        # single samples carry the PI loops' torque ripple, which a loaded machine (late
        # emulator ticks) makes large enough to fail a 15 % comparison now and then
        assert len(cruising) > 10
        for side in (0, 1):
            measured = sum(m.effort[side] for m in cruising) / len(cruising)
            true = sum(torques[side] for torques in applied) / len(applied)
            assert measured == pytest.approx(true, rel=0.15, abs=0.5)
        status = statuses(h)
        assert status['left motor'].level == b'\x00', status['left motor'].message
        assert status['CAN bus'].level == b'\x00', status['CAN bus'].message
        # udp_multicast loops the node's own frames back: dropped, counted, not received
        values = {v.key: v.value for v in status['CAN bus'].values}
        assert int(values['rx_echo']) > 100
        assert f'0x{odrive.SET_INPUT_VEL:x}:' not in values['rx_by_id']

        # feedback timeout: the left controller falls silent; latched by default
        emulator.tell('mute left 0.6')
        drive = wait_status(h, 'drive', lambda s: s.level == b'\x02', 2.0)
        assert 'left motor (node 0): no encoder feedback' in drive.message
        sniffer = can.Bus(interface='udp_multicast', channel=GROUP, ignore_config=True)
        h.drive(0.4, 0.0, 0.3)          # commands keep coming: the drive keeps zero
        frames = drain(sniffer, 0.5)
        sniffer.shutdown()
        sniffer = None
        velocities = [struct.unpack('<ff', bytes(f.data))[0] for f in frames
                      if f.arbitration_id & 0x1F == odrive.SET_INPUT_VEL]
        assert velocities and all(v == 0.0 for v in velocities)
        h.drive(0.0, 0.0, 0.5)          # the feedback is back: still latched
        left = wait_status(h, 'left motor', lambda s: s.level == b'\x02', 1.0)
        assert 'latched until ~/clear_faults' in left.message
        client = h.client.create_client(Trigger, 'ddmr_twin/clear_faults')
        assert client.wait_for_service(timeout_sec=5.0)
        future = client.call_async(Trigger.Request())
        assert h.spin_until(future.done, 5.0) and future.result().success, future.result()
        assert 'cleared: left motor (node 0): no encoder feedback' in future.result().message
        wait_status(h, 'drive', lambda s: s.level == b'\x00', 3.0)
        h.drive(0.0, 0.0, 0.3)
        # odometry continued from the absolute encoder positions across the gap
        truth = emulator.ask('truth')
        h.spin_for(0.1)
        assert pose_error(h.recorder.last('odom'), truth) < 0.02 * travelled + 0.01

        # malformed, unknown and error frames: dropped, counted, no NaN
        emulator.ask('garbage')
        bus = wait_status(h, 'CAN bus', lambda s: s.level == b'\x01', 2.0)
        values = {v.key: v.value for v in bus.values}
        assert values['malformed'] == '2' and values['unexpected'] == '1'
        assert values['error_frames'] == '1'
        position = h.recorder.last('odom').pose.pose.position
        assert math.isfinite(position.x) and math.isfinite(position.y)

        # a controller error: ERROR with its name until ~/clear_faults re-arms
        emulator.tell('error right')
        # (a loaded machine can stall the emulator into a feedback fault as well: latched
        # faults are all listed)
        wait_status(h, 'right motor', lambda s: s.level == b'\x02' and 'DRV_FAULT' in
                    s.message, 2.0)
        future = client.call_async(Trigger.Request())
        assert h.spin_until(future.done, 5.0) and future.result().success
        wait_status(h, 'drive', lambda s: s.level == b'\x00', 3.0)
    finally:
        if arming is not None:
            arming.stop()
        if sniffer is not None:
            sniffer.shutdown()
        sniffer = can.Bus(interface='udp_multicast', channel=GROUP, ignore_config=True)
        h.close()
        # shutdown: zero velocity, then IDLE, before the bus closed
        final = emulator.close()
        frames = [(f.arbitration_id >> 5, f.arbitration_id & 0x1F, bytes(f.data))
                  for f in drain(sniffer, 2.0)]
        sniffer.shutdown()
    tail = [f for f in frames if f[1] in (odrive.SET_INPUT_VEL, odrive.SET_AXIS_STATE)][-4:]
    assert tail == [(0, odrive.SET_INPUT_VEL, bytes(8)), (1, odrive.SET_INPUT_VEL, bytes(8)),
                    (0, odrive.SET_AXIS_STATE, struct.pack('<I4x', odrive.IDLE)),
                    (1, odrive.SET_AXIS_STATE, struct.pack('<I4x', odrive.IDLE))]
    assert [axis['state'] for axis in final['axes']] == ['IDLE', 'IDLE']


def test_dbc_controller_with_the_in_node_emulator(capfd):
    # the counter's wrap and the DBC path are under test here, not the timeouts: loose ones
    # keep a starved test machine from latching a feedback fault
    settings = {**COMMON, 'can.feedback_timeout': 1.0, 'can.heartbeat_timeout': 1.5}
    h = Harness(overrides(**settings, can__emulator=True, can__protocol='dbc',
                          can__dbc__file='generic_motor_controller.dbc'),
                topics={**TOPICS, 'ddmr_twin/motor_status': DiagnosticArray})
    try:
        assert h.started, h.node.configure_error
        assert h.wait_for_subscriber()
        # the 16-bit counter holds 16 motor revolutions and the emulator's encoder starts
        # at 12.25: more than 20 revolutions wrapped it at least twice (0.6 m/s is 17 motor
        # rev/s, about 2.5 s once armed and ramped up), and odometry must not notice.
        # Driven until the emulator's wheel has turned that far, not for a fixed wall time:
        # arming and the ramp take longer on a loaded machine.
        emulator = h.node.drive.emulator

        def motor_revolutions() -> float:
            return abs(emulator.truth()['wheel_angles'][0]) * 30.0 / (2 * math.pi)
        assert h.drive_until(0.6, 0.0, lambda: motor_revolutions() > 21.0, 15.0), \
            (motor_revolutions(), {name: (status.level, status.message, {
                v.key: v.value for v in status.values}) for name, status in statuses(h).items()})
        h.drive(0.0, 0.0, 0.8)
        truth = emulator.truth()
        assert h.wait_recorded()        # at rest: odometry of now is that of the truth
        odom = h.recorder.last('odom')
        assert abs(truth['wheel_angles'][0]) * 30.0 / (2 * math.pi) > 20
        travelled = math.hypot(truth['x'], truth['y'])
        assert pose_error(odom, truth) < 0.02 * travelled + 0.005
        status = statuses(h)
        assert status['CAN bus'].level == b'\x00'
        assert status['left motor'].level == b'\x00', status['left motor'].message
        # the controllers' own figures at 10 Hz (the emulator's 48 V bus)
        motors = h.recorder.messages['ddmr_twin/motor_status']
        assert len(motors) > 15
        last = {s.name.split(': ', 1)[1]: {v.key: v.value for v in s.values}
                for s in motors[-1].status}
        assert set(last) == {'left motor', 'right motor'}
        assert last['left motor']['bus_voltage'] == '48' and \
            last['left motor']['arming'] == 'armed'
        # hardware mode times its set-point loop, not a physics loop (start-up line too)
        loop = {v.key: v.value for v in status['loop timing'].values}
        assert loop['control_rate'] == '100' and 'physics_rate' not in loop
        summary = drive_summary(h.node.settings)
        assert summary == ('control 100 Hz, DBC generic_motor_controller.dbc on the in-node '
                           'emulator (virtual bus)')
        # the start-up line as the user sees it on the console (not /rosout: see
        # test_node_time's twist-type test)
        started = [line for line in capfd.readouterr().err.splitlines()
                   if '[ddmr_twin]' in line and 'hardware mode, robot nico_bot' in line]
        assert len(started) == 1 and f': {summary}, publishing 50 Hz' in started[0], started
    finally:
        h.close()


def test_a_bus_that_cannot_be_opened_stops_the_node_with_one_error():
    process = start_node_process('-p', 'mode:=hardware', '-p', 'robot_preset:=nico_bot',
                                 '-p', 'can.interface:=no_such_interface',
                                 '-p', 'can.channel:=can7')
    out, err = process.communicate(timeout=60)
    assert process.returncode == 2
    errors = [line for line in err.splitlines() if line.startswith('error:')]
    assert errors == ["error: cannot open the CAN bus: interface 'no_such_interface', "
                      "channel 'can7': NotImplementedError: CAN interface "
                      "'no_such_interface' not supported"]
