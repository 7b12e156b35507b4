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
Time-keeping blocks without ROS: limiter steps, command age, the model's clock, twist check.

Closed forms: a jerk-limited ramp from rest over n equal steps reaches j dt^2 n (n + 1) / 2
(control_toolbox's RateLimiter, Jazzy); everything else is exact integer-nanosecond logic.
"""

from collections import namedtuple
import math

from ddmr_twin.control import AxisLimits, CommandGate, DiagnosticLevel, SpeedLimiter
from ddmr_twin.control.clock import clock_report, ModelPacer, RateMeter
from ddmr_twin.ros.cmd_vel import TwistTypeWatch
import pytest

MS = 1_000_000
S = 1_000_000_000


def test_limiter_step_of_zero_length_holds_the_output():
    limiter = SpeedLimiter(AxisLimits(max_acceleration=0.1, max_jerk=1.0))
    first = limiter.step(0.3, 0.01)
    memory = (limiter.previous, limiter.before_previous)
    for _ in range(100):        # a clock that stands still: no jump to the target
        assert limiter.step(0.3, 0.0) == first
    assert (limiter.previous, limiter.before_previous) == memory
    assert limiter.step(0.3, 0.01) > first           # and it goes on from there
    limiter.limits = AxisLimits(max_velocity=1e-4)
    assert limiter.step(0.3, 0.0) == 1e-4           # a lowered velocity limit still holds


def test_jerk_limited_ramp_matches_the_closed_form():
    jerk, dt, steps = 0.5, 0.01, 150
    limiter = SpeedLimiter(AxisLimits(max_jerk=jerk))
    for _ in range(steps):
        value = limiter.step(10.0, dt)
    assert value == pytest.approx(jerk * dt * dt * steps * (steps + 1) / 2, rel=1e-9)
    # the acceleration shrinking (target reached) is not jerk limited (control_toolbox #240)
    assert limiter.step(value, dt) == pytest.approx(value)


def test_jerk_limit_survives_one_long_step():
    # a control thread stalled for 100 ms in a 10 ms ramp: the acceleration estimate of the
    # next steps is the ramp's, not the long step's increment (see the limiter's module)
    jerk = 0.5
    limiter = SpeedLimiter(AxisLimits(max_jerk=jerk))
    steps = [0.01] * 50 + [0.1] + [0.01] * 90
    for dt in steps:
        value = limiter.step(10.0, dt)
    t = sum(steps)
    # the closed form j t^2 / 2 plus the discretisation's j t dt / 2 (one 0.1 s step: 5 %)
    assert value == pytest.approx(0.5 * jerk * t * t, rel=0.05)


def _ramp(command_rate: float, duration: float = 2.0, control_rate: float = 100.0) -> list:
    """Gate outputs at control_rate while commands arrive at command_rate (same clock)."""
    gate = CommandGate(AxisLimits(max_jerk=0.5, max_acceleration=1.0), AxisLimits(), 0.5)
    control_period, command_period = S // int(control_rate), int(S / command_rate)
    outputs, next_command = [], 0
    for now in range(0, int(duration * S) + 1, MS):      # 1 ms resolution of events
        if now >= next_command:
            gate.submit(5.0, 0.0, now, now)
            next_command += command_period
        if now % control_period == 0:
            outputs.append(gate.update(now).linear)
    return outputs


def test_limiter_output_does_not_depend_on_the_command_rate():
    slow, fast = _ramp(10.0), _ramp(200.0)
    assert slow == fast
    steps = len(slow) - 1       # the first update has dt = 0
    assert slow[-1] == pytest.approx(0.5 * 0.01 ** 2 * steps * (steps + 1) / 2, rel=1e-9)


def _ramp_with_previews(command_rate: float, duration: float = 2.0) -> tuple:
    """As _ramp, with a preview after each command: (tick outputs, previews)."""
    gate = CommandGate(AxisLimits(max_jerk=0.5, max_acceleration=1.0), AxisLimits(), 0.5)
    period = 10 * MS
    outputs, previews, next_command = [], [], 3 * MS        # commands between the ticks
    for now in range(0, int(duration * S) + 1, MS):
        if now >= next_command:
            gate.submit(5.0, 0.0, now, now)
            preview = gate.preview(period * 1e-9)
            previews.append((now, None if preview is None else preview.linear))
            next_command += int(S / command_rate)
        if now % period == 0:
            outputs.append(gate.update(now).linear)
    return outputs, previews


def test_preview_is_the_next_step_and_does_not_step_the_limiter():
    # apply_cmd_vel_on_arrival: the previews leave the limiter's fixed-period steps as they
    # were (the ramps of _ramp), whatever the command rate, and each preview is exactly the
    # output of the tick that follows it (same target, same memory, dt = one period)
    for rate in (10.0, 200.0):
        outputs, previews = _ramp_with_previews(rate)
        assert outputs == _ramp(10.0)
        for now, value in previews:
            if value is None:
                continue
            following = outputs[now // (10 * MS) + 1]
            assert value == following
        # only commands before the first step of dt > 0 (the tick at 10 ms) have none
        assert [now for now, v in previews if v is None] == [now for now, _ in previews
                                                             if now < 10 * MS]


def test_no_preview_while_the_clock_stands_still_or_before_a_step():
    gate = CommandGate(AxisLimits(max_acceleration=1.0), AxisLimits(), 0.5)
    gate.submit(1.0, 0.0, 0, 0)
    assert gate.preview(0.01) is None           # no step yet: no time base
    gate.update(0)
    gate.update(10 * MS)                         # a real step: previews from here
    gate.submit(1.0, 0.0, 10 * MS, 10 * MS)
    preview = gate.preview(0.01)
    assert preview.linear == pytest.approx(0.02) and preview.source_stamp_ns == 10 * MS
    gate.update(10 * MS)                         # use_sim_time, /clock paused: dt = 0
    gate.submit(1.0, 0.0, 10 * MS, 10 * MS)
    assert gate.preview(0.01) is None           # a stopped clock must not move the command
    gate.reset()
    gate.submit(1.0, 0.0, 20 * MS, 20 * MS)
    assert gate.preview(0.01) is None


def _gate(timeout=0.3):
    return CommandGate(AxisLimits(), AxisLimits(), timeout)


def test_command_age_counts_from_the_stamp():
    gate = _gate()
    assert gate.submit(0.2, 0.0, now_ns=1000 * MS, stamp_ns=750 * MS) == 'accepted'
    assert not gate.update(1000 * MS).timed_out
    assert gate.update(1049 * MS).linear == 0.2
    command = gate.update(1051 * MS)     # 0.301 s after the stamp, 0.051 s after receipt
    assert command.timed_out and command.linear == 0.0
    assert gate.statistics.timeouts == 1


def test_unstamped_and_future_stamped_commands_count_from_receipt():
    gate = _gate()
    gate.submit(0.2, 0.0, now_ns=1000 * MS)                      # Twist or zero stamp
    assert not gate.update(1299 * MS).timed_out
    assert gate.update(1301 * MS).timed_out
    gate.submit(0.2, 0.0, now_ns=2000 * MS, stamp_ns=9000 * MS)  # clock offset: the future
    assert not gate.update(2299 * MS).timed_out
    assert gate.update(2301 * MS).timed_out


def test_timeout_zero_disables_it():
    gate = _gate(0.0)
    gate.update(1 * S)                      # the first step (dt = 0) only starts the clock
    gate.submit(0.2, 0.0, now_ns=1 * S, stamp_ns=1 * S)
    for now in range(2 * S, 1000 * S, S // 2):
        command = gate.update(now)
    assert command.linear == 0.2 and not command.timed_out


def test_clock_jumping_back_drops_the_command():
    gate = _gate()
    gate.update(10 * S)
    gate.submit(0.2, 0.0, now_ns=10 * S, stamp_ns=10 * S)
    assert gate.update(10 * S + 10 * MS).linear == 0.2
    assert gate.update(5 * S).timed_out         # dt = 0 here: the output holds once
    assert gate.update(5 * S + 10 * MS).linear == 0.0
    assert gate.statistics.clock_jumps_back == 1


def test_steady_clock_times_out_when_ros_time_stalls():
    # hardware with use_sim_time and a /clock that stopped: ROS time stands at 10 s
    gate = _gate()
    gate.submit(0.2, 0.0, now_ns=10 * S, stamp_ns=10 * S, steady_ns=0)
    command = gate.update(10 * S, steady_ns=299 * MS)
    assert not command.timed_out and command.linear == 0.0     # dt = 0: held at rest
    assert gate.update(10 * S, steady_ns=301 * MS).timed_out


def test_reset_and_ignore():
    gate = _gate()
    gate.submit(0.2, 0.0, now_ns=S, stamp_ns=S)
    gate.update(S + 10 * MS)
    gate.reset()
    assert gate.update(S + 20 * MS).linear == 0.0
    gate.ignore()
    assert gate.statistics.ignored_inactive == 1


class FakeClock:
    """A clock set by hand [ns]."""

    def __init__(self, now=0):
        self.now = now

    def __call__(self):
        return self.now


def test_pacer_follows_the_clock_and_waits_without_one():
    clock = FakeClock(0)
    pacer = ModelPacer(MS, clock)
    pacer.start(0)
    assert pacer.due(0) == 0                # use_sim_time without /clock: nothing moves
    clock.now = 100 * S                     # the first /clock: anchored there, no burst
    assert pacer.due(0) == 0
    clock.now += 5 * MS
    ticks = pacer.due(0)
    assert ticks == 5
    pacer.advanced(ticks)
    assert pacer.stamp_ns() == clock.now    # stamps are the clock's time
    assert pacer.due(0) == 0                # a paused clock: the model waits
    clock.now -= 2 * S                      # the clock jumps back: re-anchored
    assert pacer.due(0) == 0 and pacer.skips == 1
    assert pacer.stamp_ns() == clock.now


def test_pacer_as_the_clock_runs_at_the_real_time_factor():
    pacer = ModelPacer(MS, FakeClock(0), real_time_factor=5.0)
    pacer.start(steady_ns=0, start_ns=0)
    total = 0
    for steady in range(2 * MS, 200 * MS, 2 * MS):
        ticks = pacer.due(steady)
        pacer.advanced(ticks)
        total += ticks
    assert total == 5 * 198                 # 198 ms of steady time, 5x
    assert pacer.now_ns() == total * MS
    # the CPU falls behind by more than the lag limit: no burst, the factor drops
    assert pacer.due(10 * S) == pacer.max_burst and pacer.skips == 1


def test_rate_meter():
    meter = RateMeter()
    assert math.isnan(meter.sample(0, 0))
    assert meter.sample(5 * S, 1 * S) == pytest.approx(5.0)


Info = namedtuple('Info', 'node_name node_namespace topic_type')


def test_twist_type_warning_once_naming_both_types_and_the_parameter():
    watch = TwistTypeWatch('/cmd_vel', use_stamped_vel=True)
    publishers = [Info('teleop', '/', 'geometry_msgs/msg/Twist'),
                  Info('nav', '/', 'geometry_msgs/msg/TwistStamped')]
    warnings = watch.check(publishers)
    assert len(warnings) == 1
    for text in ('geometry_msgs/msg/Twist,', 'geometry_msgs/msg/TwistStamped', '/teleop',
                 'use_stamped_vel: false'):
        assert text in warnings[0], warnings[0]
    assert watch.check(publishers) == []
    assert TwistTypeWatch('/cmd_vel', False).check(publishers[1:])[0].count(
        'use_stamped_vel: true') == 1


def test_best_effort_publisher_warning_once_per_node():
    Reliability = namedtuple('Reliability', 'name')
    Qos = namedtuple('Qos', 'reliability')
    Publisher = namedtuple('Publisher', 'node_name node_namespace topic_type qos_profile')
    stamped = 'geometry_msgs/msg/TwistStamped'
    publishers = [Publisher('joy', '/', stamped, Qos(Reliability('BEST_EFFORT'))),
                  Publisher('nav', '/', stamped, Qos(Reliability('RELIABLE'))),
                  Publisher('_NODE_NAME_UNKNOWN_', '/', stamped, Qos(Reliability('BEST_EFFORT')))]
    watch = TwistTypeWatch('/cmd_vel', use_stamped_vel=True)
    (warning,) = watch.check(publishers)
    assert '/joy' in warning and 'best-effort' in warning and '/nav' not in warning
    assert watch.check(publishers) == []


def test_clock_report():
    assert clock_report('/clock', 0, 0.0, 1.0, True, 0).level == DiagnosticLevel.WARN
    report = clock_report('sim', 5 * S, 4.8, 5.0, False, 0)
    assert report.level == DiagnosticLevel.OK and '4.8x' in report.message
    assert clock_report('system', 5 * S, 1.0, 1.0, True, 0).level == DiagnosticLevel.OK


def test_a_clock_jump_forward_is_a_step_of_zero_length():
    # use_sim_time: ROS time 0 until the first /clock, then the simulator's 50 s
    gate = CommandGate(AxisLimits(max_acceleration=0.2), AxisLimits(), 0.5)
    gate.update(0)
    gate.submit(0.3, 0.0, now_ns=50 * S)
    assert gate.update(50 * S).linear == 0.0
    assert gate.update(50 * S + 10 ** 7).linear == pytest.approx(0.2 * 0.01)


def test_twist_type_warning_waits_for_the_publishers_name():
    watch = TwistTypeWatch('/cmd_vel', use_stamped_vel=True)
    unnamed = [Info('_NODE_NAME_UNKNOWN_', '_NODE_NAMESPACE_UNKNOWN_', 'geometry_msgs/msg/Twist')]
    assert watch.check(unnamed) == []                   # discovery: the name comes later
    assert '/teleop' in watch.check([Info('teleop', '/', 'geometry_msgs/msg/Twist')])[0]
    late = TwistTypeWatch('/cmd_vel', use_stamped_vel=True)
    warnings = [late.check(unnamed) for _ in range(4)]
    assert warnings[:3] == [[], [], []] and 'node name unknown' in warnings[3][0]
