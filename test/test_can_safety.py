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
Hardware-mode safety judged by the frames on the bus.

A CanDrive (node ids 3 and 5, the right motor mirrored) on python-can's virtual bus against
the minimal ODrive stand-in of ``odrive_standin`` (slow arming, a reboot with a position
reset and a late heartbeat, recurring faults), or the project's emulator for the DBC
controller; a control loop at 100 Hz calls ``set_wheel_velocities`` as the node does. A
sniffer, a bus of its own, decodes every frame: the pass conditions are on those frames.
"""

import math
import struct
import time

from ddmr_twin.control.diagnostics import DiagnosticLevel
from ddmr_twin.control.periodic import PeriodicThread
from ddmr_twin.drive.can import arming, odrive
from ddmr_twin.drive.can.settings import CanSettings, DbcMapping
from ddmr_twin.drive.hardware import CanDrive
import pytest

from can_fixtures import channel, rigs, ROBOT, wait_for  # noqa: I100 - the test tree's
from odrive_standin import Sniffer, StandIn  # noqa: I100 - shared set-up and stand-in

NODES = (3, 5)
RATE = 100.0
ACCELERATION = (1.0, 0.0)       # linear.x, angular.z max_acceleration of the node
VELOCITY = (1.0, 1.0)           # linear.x, angular.z max_velocity
WHEEL_ACCELERATION = ACCELERATION[0] / ROBOT.drive_wheels.radius    # [rad/s^2]
#: [rev/s] the largest step between two set-point frames: one control period at the limit
MAX_STEP = WHEEL_ACCELERATION * ROBOT.motor.gear_ratio / (2 * math.pi) / RATE
LEARNING = 0.03                 # [s] see assert_no_setpoint_without_closed_loop


class Robot:
    """The drive, the stand-in (or none yet), the sniffer and a 100 Hz control loop."""

    def __init__(self, standin: bool = True, **settings) -> None:
        self.channel = channel('test_can_safety')
        options = {'interface': 'virtual', 'channel': self.channel, 'node_ids': NODES,
                   'feedback_timeout': 0.1, 'heartbeat_timeout': 0.3}
        options.update(settings)
        self.settings = CanSettings(**options)
        self.sniffer = Sniffer(self.channel)
        self.standin = None
        self.emulator = None
        self.drive = CanDrive(ROBOT, self.settings, control_rate=RATE,
                              acceleration_limits=ACCELERATION, velocity_limits=VELOCITY)
        self.target = (0.0, 0.0)    # [rad/s] the wheel set-points the loop hands on
        self.drive.open()
        if standin:
            self.start_standin()
        self.drive.start()
        self.loop = PeriodicThread('test_control', RATE, self._tick)

    def start_standin(self, **options) -> None:
        self.standin = StandIn(self.channel, NODES, **options)

    def _tick(self) -> None:
        self.drive.set_wheel_velocities(*self.target)

    def drive_at(self, speed: float) -> None:
        """Command ``speed`` [m/s] straight ahead (both wheels)."""
        wheel = speed / ROBOT.drive_wheels.radius
        self.target = (wheel, wheel)

    def armed(self) -> bool:
        return self.drive.armed() and self.drive.read().fault is None

    def report(self, name: str):
        return {r.name: r for r in self.drive.diagnostic_reports()}[name]

    def close(self) -> None:
        self.loop.stop()
        self.drive.close()
        if self.standin is not None:
            self.standin.close()
        if self.emulator is not None:
            self.emulator.stop()
        self.sniffer.close()


@pytest.fixture
def robot():
    yield from rigs(Robot)


def assert_ramped(setpoints: list, measured: float | None = 0.0) -> None:
    """
    No speed-up between two set-point frames beyond one control period at the limit.

    (A drop to zero, the safe state of a fault, is a step on purpose.) ``measured``: the
    wheel speed before the first frame (None: the first frame's).
    """
    previous = setpoints[0][1] if measured is None else measured
    steps = [0.0]
    for _, velocity in setpoints:
        steps.append(abs(velocity) - abs(previous) if velocity * previous >= 0.0
                     else abs(velocity - previous))
        previous = velocity
    assert max(steps) <= MAX_STEP * 1.001 + 1e-6, (max(steps), MAX_STEP)


def assert_no_setpoint_without_closed_loop(sniffer, node: int, start: int = 0,
                                           heartbeat_timeout: float = 0.3) -> None:
    """
    Every nonzero set-point follows a fresh heartbeat that said closed loop, no errors.

    The heartbeats the drive may have acted on are the last one sent ``LEARNING`` before
    the set-point and those sent since: the drive cannot know a heartbeat its reader has not
    taken yet (up to 4 ms of coalescing and a loaded machine's scheduling). Fresh: sent at
    most the heartbeat timeout before, plus 0.1 s (the drive times it from its receipt).
    """
    for t, velocity, heartbeats in sniffer.setpoints_with_heartbeat(node, start, LEARNING):
        if velocity == 0.0:
            continue
        assert any((error, state) == (0, odrive.CLOSED_LOOP_CONTROL) and
                   age <= heartbeat_timeout + 0.1 for error, state, age in heartbeats), \
            (t, velocity, heartbeats)


def test_slow_arming_ramps_from_zero_and_waits_for_closed_loop(robot):
    # the controllers take 0.6 s to enter closed loop while 0.3 m/s streams from the start
    r = robot(standin=False)
    r.drive_at(0.3)
    time.sleep(0.2)
    # nothing heard yet: not a fault, motors held (WARN), armed when they appear
    assert r.drive.read().fault is None
    assert r.report('left motor').level == DiagnosticLevel.WARN
    assert 'waiting for the controller' in r.report('left motor').message
    assert all(v == 0.0 for _, v in r.sniffer.setpoints(3))
    r.start_standin(arming_delay=0.6)
    assert wait_for(r.armed, 3.0)
    time.sleep(0.5)
    target = 0.3 / ROBOT.drive_wheels.radius * ROBOT.motor.gear_ratio / (2 * math.pi)
    for node, direction in zip(NODES, (1, -1)):
        setpoints = r.sniffer.setpoints(node)
        assert_ramped(setpoints)
        assert_no_setpoint_without_closed_loop(r.sniffer, node)
        assert setpoints[-1][1] == pytest.approx(direction * target, rel=1e-5)
        # the arming frames went out once the controller was heard, then every 0.5 s
        requests = [t for t, n, data in r.sniffer.commands(odrive.SET_AXIS_STATE)
                    if n == node and struct.unpack_from('<I', data)[0] == 8]
        assert 1 <= len(requests) <= 3
        # Set_Limits with each request: 1.25 times the top wheel speed (v + b/2 w) / r at
        # the motor, and the current of the peak torque, T_peak / k_t + I0
        limits = [struct.unpack('<ff', data) for t, n, data in
                  r.sniffer.commands(odrive.SET_LIMITS) if n == node]
        assert len(limits) == len(requests)
        motor = ROBOT.motor
        speed = 1.25 * (1.0 + ROBOT.drive_wheels.half_track) / ROBOT.drive_wheels.radius * \
            motor.gear_ratio / (2 * math.pi)
        no_load = motor.no_load_current_left if node == 3 else motor.no_load_current_right
        assert limits[0] == pytest.approx((speed, motor.peak_torque / motor.torque_constant +
                                           no_load), rel=1e-6)
    notices = r.drive.take_notices()
    assert ('info', 'left motor (node 3): controller heard (IDLE): arming it') in notices
    assert any(level == 'warn' and 'cannot check the ODrive watchdog' in text
               for level, text in notices)


def test_reboot_with_a_late_heartbeat_holds_zero_rebases_and_reports(robot):
    r = robot()
    assert wait_for(r.armed, 2.0)
    r.drive_at(0.2)
    time.sleep(0.5)
    before = r.drive.read()
    mark = r.sniffer.mark()
    samples = []
    r.standin.reboot(0, silence=0.25, heartbeat_delay=0.09)
    end = time.monotonic() + 0.8
    while time.monotonic() < end:
        samples.append(r.drive.read())
        time.sleep(0.005)
    # no nonzero set-point to either axis after the reboot (latched), none without a
    # fresh closed-loop heartbeat at all
    for node in NODES:
        assert_no_setpoint_without_closed_loop(r.sniffer, node, mark)
    late = [v for t, v in r.sniffer.setpoints(3, mark) if t > r.sniffer.frames[mark][0] + 0.2]
    assert len(late) > 30 and all(v == 0.0 for v in late)
    # odometry continues: no wheel-angle step beyond what the encoder velocity explains
    speed = max(abs(v) for v in before.velocity)
    angles = [before.position[0]] + [s.position[0] for s in samples]
    steps = [abs(b - a) for a, b in zip(angles, angles[1:])]
    assert max(steps) <= speed * 0.35 + 0.01, max(steps)   # the 0.25 s gap at most
    assert r.drive.motor_states()[0].rebases == 1
    report = r.report('left motor')
    assert report.level == DiagnosticLevel.ERROR and 'rebooted' in report.message
    assert 'left motor (node 3)' in report.message
    # cleared: re-armed, and the ramp starts again from the measured speed (zero)
    mark = r.sniffer.mark()
    success, message = r.drive.clear_fault()
    assert success, message
    assert wait_for(r.armed, 2.0)
    time.sleep(0.3)
    for node in NODES:
        assert_ramped(r.sniffer.setpoints(node, mark))
        assert_no_setpoint_without_closed_loop(r.sniffer, node, mark)


def test_auto_reboot_without_a_position_step_is_seen_by_its_heartbeat(robot, monkeypatch):
    # an absolute encoder: the position does not jump; the heartbeat after the silence says
    # IDLE: reported as a reboot, re-armed by the automatic policy, ramped again
    monkeypatch.setattr(arming, 'REARM_DELAY', 0.15)
    r = robot(fault_recovery='auto')
    assert wait_for(r.armed, 2.0)
    r.drive_at(0.2)
    time.sleep(0.4)
    mark = r.sniffer.mark()
    r.standin.reboot(1, silence=0.2, heartbeat_delay=0.09, reset_position=False)
    assert wait_for(lambda: 'rebooted' in (r.drive.read().fault or ''), 1.5)
    assert 'right motor (node 5) rebooted (or was disarmed): IDLE after a feedback gap' in \
        r.drive.read().fault
    assert wait_for(r.armed, 2.0)
    time.sleep(0.3)
    assert r.drive.motor_states()[1].rebases == 0
    for node in NODES:
        assert_no_setpoint_without_closed_loop(r.sniffer, node, mark)
        assert_ramped(r.sniffer.setpoints(node, mark), measured=None)
    assert r.sniffer.setpoints(5)[-1][1] != 0.0        # driving again
    # both faults of this window (the gap, the reboot) show, though both ended
    report = r.report('right motor')
    assert report.level == DiagnosticLevel.ERROR and 'since the last report' in report.message
    assert report.value('faults') == '2' and 'rebooted' in report.value('last_fault')
    assert r.report('right motor').level < DiagnosticLevel.ERROR   # a new window


def test_auto_recovery_is_limited_then_latches(robot, monkeypatch):
    monkeypatch.setattr(arming, 'REARM_DELAY', 0.15)
    r = robot(fault_recovery='auto', auto_recovery_limit=3)
    assert wait_for(r.armed, 2.0)
    r.drive_at(0.1)
    mark = r.sniffer.mark()
    for fault in range(4):
        time.sleep(0.15)
        r.standin.fault(1)
        assert wait_for(lambda: r.drive.read().fault is not None, 1.0)
        if fault < 3:
            assert wait_for(r.armed, 2.0), r.drive.read().fault
    time.sleep(0.6)                 # more than REARM_DELAY: no fourth re-arm
    fault = r.drive.read().fault
    assert fault is not None and '3 recoveries in 60 s reached' in fault
    clears = [n for _, n, _ in r.sniffer.commands(odrive.CLEAR_ERRORS, mark)]
    assert clears == [5, 5, 5]
    assert r.drive.counters['rearms'] == 3
    for node in NODES:
        assert_no_setpoint_without_closed_loop(r.sniffer, node, mark)
        # every release after a hold ramps again
        assert_ramped(r.sniffer.setpoints(node, mark), measured=None)
    report = r.report('right motor')
    assert report.level == DiagnosticLevel.ERROR and report.value('faults') == '4'


def test_latched_feedback_loss_holds_zero_after_the_feedback_returns(robot):
    r = robot()
    assert wait_for(r.armed, 2.0)
    r.drive_at(0.2)
    time.sleep(0.3)
    r.standin.mute(0, 0.3)
    assert wait_for(lambda: r.drive.read().fault is not None, 1.0)
    mark = r.sniffer.mark()
    time.sleep(0.8)                 # the feedback is back for 0.5 s: still latched
    for node in NODES:
        assert all(v == 0.0 for _, v in r.sniffer.setpoints(node, mark))
    assert 'latched' in r.drive.read().fault
    # the short fault shows in this report window, with its count
    report = r.report('left motor')
    assert report.level == DiagnosticLevel.ERROR and report.value('faults') == '1'
    assert 'no encoder feedback' in report.value('last_fault')


def test_one_writer_frames_per_second(robot):
    # the only Set_Input_Vel writer is the caller at the control rate, plus one frame per
    # on-arrival call: at 100 Hz and 20 cmd_vel/s, 120 frames per axis and second
    r = robot()
    assert wait_for(r.armed, 2.0)
    r.drive_at(0.1)
    time.sleep(0.3)
    for arrivals in (0, 20):
        mark = r.sniffer.mark()
        start = time.monotonic()
        while time.monotonic() - start < 1.0:
            if arrivals:
                r.drive.set_wheel_velocities(*r.target)
            time.sleep(1.0 / arrivals if arrivals else 0.05)
        elapsed = time.monotonic() - start
        for node in NODES:
            count = len(r.sniffer.setpoints(node, mark)) / elapsed
            assert (RATE + arrivals) * 0.85 <= count <= (RATE + arrivals) * 1.05, \
                (arrivals, count)
        if not arrivals:
            times = [t for t, _ in r.sniffer.setpoints(3, mark)]
            gaps = [b - a for a, b in zip(times, times[1:])]
            # two writers sent pairs under 1 ms apart
            assert sorted(gaps)[len(gaps) // 20] > 0.003, sorted(gaps)[:5]


def test_dbc_fault_latches_with_enable_zero_and_an_honest_clear(robot):
    from ddmr_twin.drive.can.codec import HostCodec  # noqa: F401 - the codec interface
    from ddmr_twin.drive.can.dbc import DbcCodec
    from ddmr_twin.drive.can.emulator import CanEmulator
    mapping = DbcMapping(file='generic_motor_controller.dbc')
    r = robot(standin=False, protocol='dbc', dbc=mapping, node_ids=(0, 1))
    r.emulator = CanEmulator(ROBOT, 'virtual', r.channel, r.settings)
    r.emulator.start()
    assert wait_for(r.armed, 2.0)
    r.drive_at(0.2)
    time.sleep(0.3)
    codec = DbcCodec(mapping)

    def commands(start):
        return [codec.device_decode_command(m) for _, m in r.sniffer.frames[start:]
                if codec.device_decode_command(m) is not None]
    r.emulator.inject_error(0, 2)
    assert wait_for(lambda: r.drive.read().fault is not None, 1.0)
    time.sleep(0.05)
    mark = r.sniffer.mark()
    time.sleep(0.2)
    assert commands(mark) and all(not enabled and v == 0.0 for _, v, enabled in
                                  commands(mark))
    success, message = r.drive.clear_fault()
    assert not success and 'the controller reports left motor' in message
    assert 'cleared locally' in message
    r.emulator.inject_error(0, 0)           # the controller's fault code returns to 0
    time.sleep(0.3)
    mark = r.sniffer.mark()
    time.sleep(0.2)
    assert all(not enabled for _, _, enabled in commands(mark))    # latched all the same
    assert 'latched' in r.drive.read().fault
    success, message = r.drive.clear_fault()
    assert success, message
    assert wait_for(r.armed, 2.0)
    mark = r.sniffer.mark()
    time.sleep(0.2)
    # enabled again (the last command frame; the last few frames of a loaded machine's bus
    # may all be feedback)
    assert commands(mark)[-1][2]


def test_estop_sends_estop_to_both_axes_and_latches(robot):
    r = robot()
    assert wait_for(r.armed, 2.0)
    r.drive_at(0.2)
    time.sleep(0.3)
    mark = r.sniffer.mark()
    success, message = r.drive.estop()
    assert success and message == 'Estop sent to node 3 and node 5; latched until ~/clear_faults'
    time.sleep(0.4)
    assert sorted(n for _, n, _ in r.sniffer.commands(odrive.ESTOP, mark)) == [3, 5]
    estop_time = r.sniffer.commands(odrive.ESTOP, mark)[0][0]
    for node in NODES:
        assert all(v == 0.0 for t, v in r.sniffer.setpoints(node, mark) if t >= estop_time)
    assert 'emergency stop (~/estop)' in r.drive.read().fault
    assert r.report('left motor').level == DiagnosticLevel.ERROR
    success, message = r.drive.clear_fault()
    assert success, message
    assert wait_for(r.armed, 2.0)
