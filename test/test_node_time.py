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
The node's clock on real topics: use_sim_time with and without /clock, the twin as the clock.

One clock (sim time both ways, limits at dt = 0), a limiter period that does not depend on
the cmd_vel rate, one WARN for a Twist publisher on a TwistStamped cmd_vel, and the command's
age counted from its stamp. The /clock here is published by the test, so sim time is
under its control; robot nico_bot (86 kg, quick to settle).
"""

import math
import time

from ddmr_twin.config import load_robot
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from node_harness import Harness, overrides, RosSession, stamp_seconds
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

S = 1_000_000_000
TOPICS = {'odom': Odometry, '/diagnostics': DiagnosticArray, '/clock': Clock}
JERK = 0.5              # [m/s^3] linear.x.max_jerk of the rate test
BASE = {'robot_preset': 'nico_bot', 'diagnostics_rate': 10.0, 'publish_rate': 50.0}


def _set_use_sim_time(h, value: bool) -> bool:
    """``ros2 param set /ddmr_twin use_sim_time <value>``: the parameter service."""
    client = h.client.create_client(SetParameters, '/ddmr_twin/set_parameters')
    assert client.wait_for_service(timeout_sec=5.0)
    request = SetParameters.Request(
        parameters=[Parameter('use_sim_time', value=value).to_parameter_msg()])
    future = client.call_async(request)
    assert h.spin_until(future.done, 5.0)
    h.client.destroy_client(client)
    return future.result().results[0].successful


def _clock_status(array):
    return next(s for s in array.status if s.name.endswith(': clock'))


def _values(status):
    return {kv.key: kv.value for kv in status.values}


class SimClock:
    """The test's /clock: advanced by hand or at a factor of the steady clock."""

    def __init__(self, harness, start_ns: int) -> None:
        self.harness = harness
        self.publisher = harness.client.create_publisher(Clock, '/clock', 10)
        self.now_ns = start_ns

    def publish(self) -> None:
        message = Clock()
        message.clock.sec, message.clock.nanosec = divmod(self.now_ns, S)
        self.publisher.publish(message)

    def run(self, seconds: float, factor: float = 2.0, command=None, rate: float = 20.0,
            period: float = 0.01):
        """
        Advance by ``seconds`` of sim time at ``factor``, sending ``command`` at ``rate``.

        The clock steps by ``period * factor`` of sim time, published every ``period`` of
        wall time; in between, the executor takes everything that arrives (the node's /clock,
        the recorder). On a loaded machine a step takes longer in wall time: sim time then
        runs slower than ``factor``, but never jumps.
        """
        h = self.harness
        end_ns = self.now_ns + int(seconds * S)
        step_ns = int(period * factor * S)
        next_command = 0.0
        while self.now_ns < end_ns:
            step_start = time.monotonic()
            self.now_ns = min(end_ns, self.now_ns + step_ns)
            self.publish()
            if command is not None and step_start >= next_command:
                h.send(*command, stamp_ns=self.now_ns)
                next_command = step_start + 1.0 / rate
            h.spin_for(step_start + period - time.monotonic())

    def settle(self, predicate, timeout: float = 5.0, period: float = 0.05) -> bool:
        """Spin with the clock standing still (published every ``period``) until ``predicate``."""
        h = self.harness
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.publish()
            h.spin_for(min(period, end - time.monotonic()))
        return predicate()


def test_use_sim_time_the_node_follows_clock_or_stands_still():
    h = Harness(overrides(**BASE, use_sim_time=True, linear__x__max_acceleration=0.2,
                          cmd_vel_timeout=0.3), topics=TOPICS)
    try:
        assert h.started, h.node.configure_error
        assert h.wait_for_subscriber()
        node, recorder = h.node, h.recorder
        # no /clock: ROS time is 0, nothing moves, commands do not drive on, and
        # /diagnostics (on the steady clock) says why
        for _ in range(10):
            h.send(0.3, 0.0, stamp_ns=0)
            h.spin_for(0.03)
        assert h.spin_until(lambda: len(recorder.messages.get('/diagnostics', [])) >= 2, 3.0)
        status = _clock_status(recorder.last('/diagnostics'))
        assert status.level == b'\x01' and '/clock' in status.message
        odom = recorder.messages['odom']
        assert all(stamp_seconds(m) == 0.0 for m in odom)       # the ROS clock, not wall
        assert all(m.pose.pose.position.x == 0.0 and m.twist.twist.linear.x == 0.0
                   for m in odom)
        # /clock from 50 s at 2x real time: the robot drives within the acceleration limit
        clock = SimClock(h, 50 * S)
        recorder.clear()
        clock.run(1.0, command=(0.3, 0.0))
        speed = recorder.last('odom').twist.twist.linear.x
        # 0.2 m/s^2 for at most 1 s (<= 0.2 m/s; the PI loop lags behind the set-point);
        # moving at all shows the model follows /clock
        assert 0.02 < speed <= 0.2 + 0.01, speed
        # stamped with ROS time: 0 until the node heard the first /clock, then on /clock
        stamps = [stamp_seconds(m) for m in recorder.messages['odom']]
        assert all(t == 0.0 or 50.0 <= t <= clock.now_ns / S + 1e-9 for t in stamps)
        assert stamps[-1] > 50.5
        diagnostics = recorder.last('/diagnostics')
        assert 50.0 < stamp_seconds(diagnostics) <= clock.now_ns / S + 1e-9
        # commands stop: after cmd_vel_timeout of sim time the robot brakes to rest
        timeouts = node.gate.statistics.timeouts
        clock.run(1.0)
        # on a loaded machine the node can still be working through the last /clock
        # messages: with the clock standing at the end of that second, it comes to rest
        # within it (0.3 s timeout, then about 0.2 s of braking at 1 m/s^2)
        assert clock.settle(lambda: abs(recorder.last('odom').twist.twist.linear.x) < 0.02)
        assert stamp_seconds(recorder.last('odom')) <= clock.now_ns / S + 1e-9
        assert node.gate.statistics.timeouts == timeouts + 1
        # the age counts from the stamp: stamped 0.25 s ago with a 0.3 s timeout,
        # the command expires 0.05 s after it arrives (counted from receipt: 0.3 s)
        accepted = node.gate.statistics.accepted
        h.send(0.3, 0.0, stamp_ns=clock.now_ns - 250_000_000)
        assert clock.settle(lambda: node.gate.statistics.accepted == accepted + 1)
        assert clock.settle(lambda: not node.gate.timed_out)
        clock.now_ns += 100_000_000
        assert clock.settle(lambda: node.gate.timed_out, 2.0)
        # use_sim_time can be switched at run time, both ways
        assert _set_use_sim_time(h, False)
        recorder.clear()
        assert h.spin_until(lambda: recorder.last('odom') is not None and abs(
            stamp_seconds(recorder.last('odom')) - time.time()) < 1.0, 3.0)
        assert _set_use_sim_time(h, True)
        recorder.clear()
        assert clock.settle(lambda: recorder.last('odom') is not None and abs(
            stamp_seconds(recorder.last('odom')) - clock.now_ns / S) < 0.1, 3.0)
    finally:
        h.close()


def test_twin_publishes_clock_faster_than_real_time():
    factor = 4.0
    h = Harness(overrides(**BASE, **{'sim__publish_clock': True,
                                     'sim__real_time_factor': factor}), topics=TOPICS)
    try:
        assert h.started, h.node.configure_error
        node, recorder = h.node, h.recorder
        assert node.get_parameter('use_sim_time').value is True
        assert h.wait_for_subscriber()
        start_wall, start_sim = time.monotonic(), node.now_ns() / S
        end = start_wall + 1.5
        while time.monotonic() < end:
            h.send(0.5, 0.0, stamp_ns=node.now_ns())      # stamped with the sim clock
            h.spin_for(0.02)
        wall, sim_now = time.monotonic() - start_wall, node.now_ns() / S
        achieved = (sim_now - start_sim) / wall
        status = _clock_status(recorder.last('/diagnostics'))
        print(f'real-time factor: target {factor}, achieved {achieved:.2f} over {wall:.2f} s, '
              f'/diagnostics {_values(status)["real_time_factor"]}')
        # "as far as the CPU allows": on the shared 2-core machine at least 2x; and the sim
        # clock never runs faster than asked (5 % for the window edges)
        assert 2.0 < achieved <= factor * 1.05
        assert float(_values(status)['real_time_factor']) > 2.0
        assert _values(status)['source'] == 'sim'
        # /clock as received: increasing, within the sim clock's run
        clocks = [m.clock.sec + 1e-9 * m.clock.nanosec for m in recorder.messages['/clock']]
        assert clocks == sorted(clocks) and len(clocks) > 50
        assert clocks[-1] <= sim_now
        # the physics runs in sim time: odom speed over sim-time stamps is the command
        odom = [m for m in recorder.messages['odom'] if stamp_seconds(m) >= sim_now - 1.0]
        dx = odom[-1].pose.pose.position.x - odom[0].pose.pose.position.x
        dt = stamp_seconds(odom[-1]) - stamp_seconds(odom[0])
        assert dx / dt == pytest.approx(0.5, rel=0.02)
        assert stamp_seconds(odom[-1]) <= sim_now
        # the twin is the clock: use_sim_time cannot be switched off under it
        assert not _set_use_sim_time(h, False)
        assert node.get_parameter('use_sim_time').value is True
    finally:
        h.close()


def _value_at(messages, t):
    """linear.x of the TwistStamped ``messages`` interpolated at stamp ``t``."""
    for before, after in zip(messages, messages[1:]):
        t0, t1 = stamp_seconds(before), stamp_seconds(after)
        if t0 <= t <= t1:
            v0, v1 = before.twist.linear.x, after.twist.linear.x
            return v0 + (v1 - v0) * (t - t0) / (t1 - t0)
    raise AssertionError(f'no limited command around {t}')


def _jerk_limited_run(rate: float) -> tuple:
    h = Harness(overrides(**BASE, linear__x__max_jerk=JERK, linear__x__max_acceleration=2.0,
                          publish_limited_velocity=True),
                topics={'ddmr_twin/cmd_vel_out': TwistStamped, 'odom': Odometry})
    try:
        assert h.started, h.node.configure_error
        assert h.wait_for_subscriber()
        # at rest first: the last step at rest is the ramp's origin
        h.spin_until(lambda: h.recorder.last('ddmr_twin/cmd_vel_out') is not None, 5.0)
        h.drive(1.0, 0.0, 1.7, rate=rate)
        limited = h.recorder.messages['ddmr_twin/cmd_vel_out']
        first = next(i for i, m in enumerate(limited) if m.twist.linear.x > 0.0)
        start = stamp_seconds(limited[first - 1])      # the ramp's last step at rest
        odom = h.recorder.last('odom').twist.twist.linear.x
        return _value_at(limited, start + 1.5), odom
    finally:
        h.close()


def test_jerk_limit_does_not_depend_on_the_cmd_vel_rate():
    # each message ran an extra limiter step (0.224 vs 0.275 m/s at 2 s); now the
    # limiter steps at control_rate only. n steps of dt from rest reach j dt^2 n (n + 1) / 2
    # (control_toolbox's RateLimiter), so t = n dt after the last step at rest the limited
    # command (~/cmd_vel_out) is j t (t + dt) / 2 = 0.566 m/s at 1.5 s in both runs. Steps
    # of unequal length (a late control thread) add j dt_k^2 / 2 each; 1.5 % covers them
    (slow, slow_odom), (fast, fast_odom) = _jerk_limited_run(10.0), _jerk_limited_run(200.0)
    t, dt = 1.5, 0.01
    expected = 0.5 * JERK * t * (t + dt)
    assert slow == pytest.approx(expected, rel=0.015)
    assert fast == pytest.approx(expected, rel=0.015)
    # and the robot follows (the PI loop lags the ramp by about a tenth of a second)
    assert 0.3 < slow_odom < 1.0 and 0.3 < fast_odom < 1.0


class _ForeignPublisher:
    """
    A TwinNode in the harness and a publisher node in a DDS participant of its own.

    One participant cannot hold both twist types on one topic, and the node's log is read
    as the user sees it (the console; /rosout depends on rclpy's process-wide logging
    state, which earlier in-process rclpy.init calls of a test session may change).
    """

    def __init__(self, capfd, node_name: str) -> None:
        self.capfd = capfd
        self.h = Harness(overrides(**BASE))
        self.session = RosSession(node_name)
        self.other = self.session.client
        self.log = []

    def warnings(self, marker: str) -> list:
        """Return the node's log lines that contain ``marker`` (all of the test so far)."""
        self.log.append(self.capfd.readouterr().err)
        return [line for line in ''.join(self.log).splitlines()
                if '[ddmr_twin]' in line and marker in line]

    def close(self) -> None:
        self.session.close()
        self.h.close()


def test_best_effort_cmd_vel_publisher_gives_one_warning_and_reliable_ones_work(capfd):
    # the cmd_vel subscription has no QoS event handlers (they woke the executor on every
    # message): the graph check names a best-effort publisher instead, once
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    rig = _ForeignPublisher(capfd, 'lossy_teleop')
    h = rig.h
    try:
        assert h.started, h.node.configure_error
        lossy = rig.other.create_publisher(TwistStamped, 'cmd_vel', QoSProfile(
            depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        lossy.publish(TwistStamped())
        assert h.spin_until(lambda: rig.warnings('best-effort'), 20.0)
        h.spin_for(0.5)         # more checks at diagnostics_rate: no repetition
        (warning,) = rig.warnings('best-effort')
        assert warning.startswith('[WARN]') and '/lossy_teleop' in warning
        assert h.node.gate.statistics.accepted == 0          # DDS did not match it
        # a reliable publisher (the harness's) reaches the node's own input thread
        assert h.wait_for_subscriber()
        h.drive(0.1, 0.0, 0.5)
        assert h.node.gate.statistics.accepted > 0
        assert h.node._subscription.taken == h.node.gate.statistics.accepted
    finally:
        rig.close()


def test_twist_publisher_on_twist_stamped_cmd_vel_gives_one_warning(capfd):
    # teleop_twist_keyboard's default, Twist, on the node's TwistStamped cmd_vel
    rig = _ForeignPublisher(capfd, 'teleop_twist_keyboard')
    h = rig.h
    try:
        assert h.started, h.node.configure_error
        teleop = rig.other.create_publisher(Twist, 'cmd_vel', 10)
        for _ in range(3):
            teleop.publish(Twist())
        marker = 'geometry_msgs/msg/Twist,'
        # discovery of another participant may take a few of its announcement periods
        assert h.spin_until(lambda: rig.warnings(marker), 20.0)
        h.spin_for(0.5)         # five more checks at diagnostics_rate: no repetition
        (warning,) = rig.warnings(marker)
        assert warning.startswith('[WARN]')
        assert 'geometry_msgs/msg/TwistStamped' in warning
        assert 'use_stamped_vel: false' in warning
        assert '/teleop_twist_keyboard' in warning
        assert h.node.gate.statistics.accepted == 0
    finally:
        rig.close()


def _first_setpoint_sender(apply_on_arrival: bool) -> tuple:
    """Thread that sent the first Set_Input_Vel frame of a new command, and that frame."""
    import struct
    import threading
    h = Harness(overrides(**BASE, mode='hardware', can__emulator=True, enable_odom_tf=False,
                          apply_cmd_vel_on_arrival=apply_on_arrival))
    sent = []
    try:
        assert h.started, h.node.configure_error
        drive = h.node.drive
        drive.add_frame_tap(lambda direction, frame: direction == 'tx' and
                            frame.arbitration_id == 0x0D and sent.append(
                                (threading.current_thread().name,
                                 struct.unpack_from('<f', frame.data)[0])))
        assert h.wait_for_subscriber()
        assert h.spin_until(drive.armed, 10.0)
        h.spin_for(0.2)                  # the control thread has stepped (dt > 0)
        sent.clear()
        h.send(0.05, 0.0)
        assert h.spin_until(lambda: any(v > 0.0 for _, v in sent), 5.0)
        return next((name, v) for name, v in sent if v > 0.0)
    finally:
        h.close()


def test_a_new_command_goes_to_the_motors_from_the_cmd_vel_thread_or_on_the_next_tick():
    # apply_cmd_vel_on_arrival (default): the command's first set-point is sent when it
    # arrives, by the cmd_vel thread (CommandGate.preview: the next step of exactly one
    # period, 0.5 m/s^2 x 10 ms = 5 mm/s at the wheel, G / (2 pi r) at the motor); false:
    # diff_drive_controller's behaviour, the command thread's next tick sends it
    robot = load_robot('nico_bot')
    first_step = 0.5 * 0.01 * robot.motor.gear_ratio / (2 * math.pi * robot.drive_wheels.radius)
    thread, value = _first_setpoint_sender(True)
    assert thread == 'ddmr_twin_cmd_vel'
    assert value == pytest.approx(first_step, rel=1e-5)     # float32 frames
    thread, value = _first_setpoint_sender(False)
    assert thread == 'ddmr_twin_command'
    # a tick's step lasts the time since the last tick (a late thread: more than 10 ms)
    assert 0.5 * first_step < value < 3.0 * first_step
