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

"""Pure control blocks: limiter, command gate, PI, odometry, diagnostics (no ROS)."""

import math
import subprocess
import sys

from ddmr_twin.config import load_robot
from ddmr_twin.control import AxisLimits, CommandGate, DiagnosticLevel, DiagnosticsWindow, \
    DiagnosticThresholds, Histogram, SpeedLimiter, WheelOdometry
from ddmr_twin.control.diagnostics import command_report
from ddmr_twin.control.wheel_controller import PIController, wheel_controller_gains
from ddmr_twin.drive import create_drive
from ddmr_twin.errors import ConfigError
import numpy as np
import pytest

NAN = math.nan
MS = 1_000_000


def test_control_and_sim_drive_do_not_import_ros_or_can():
    # in a fresh interpreter: other tests of this session may have imported rclpy
    code = ('import sys, ddmr_twin.control, ddmr_twin.drive.sim; '
            'bad = [m for m in sys.modules if m.split(".")[0] in ("rclpy", "can")]; '
            'print(bad); sys.exit(1 if bad else 0)')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.parametrize('limits, target, expected', [
    (AxisLimits(max_velocity=1.0), 5.0, 1.0),
    (AxisLimits(max_velocity=1.0), -5.0, -1.0),
    (AxisLimits(max_velocity=1.0, min_velocity=-0.2), -5.0, -0.2),
    (AxisLimits(max_velocity=NAN), 5.0, 5.0),                     # NaN: no limit
    (AxisLimits(max_acceleration=2.0), 5.0, 0.2),                 # 2 m/s^2 x 0.1 s
    (AxisLimits(max_acceleration=2.0), -5.0, -0.2),               # the same in reverse
])
def test_limiter_single_step(limits, target, expected):
    assert SpeedLimiter(limits).step(target, 0.1) == pytest.approx(expected)


def test_limiter_deceleration_and_jerk():
    limiter = SpeedLimiter(AxisLimits(max_acceleration=10.0, max_deceleration=1.0))
    limiter.reset(1.0)
    assert limiter.step(0.0, 0.1) == pytest.approx(0.9)         # slowing down: 1 m/s^2
    jerk = SpeedLimiter(AxisLimits(max_jerk=1.0))
    assert jerk.step(1.0, 0.1) == pytest.approx(1.0 * 0.01)   # from rest: j dt^2 (control_toolbox)


def test_axis_limits_validation_names_the_parameter():
    with pytest.raises(ConfigError, match='linear.x.max_velocity'):
        AxisLimits(max_velocity=-1.0).validated('linear.x')
    with pytest.raises(ConfigError, match='min_velocity'):
        AxisLimits(min_velocity=0.5).validated('linear.x')


def test_gate_rejects_counts_times_out_and_drops_stale():
    gate = CommandGate(AxisLimits(max_velocity=1.0), AxisLimits(), timeout=0.5,
                       absurd_linear=10.0)
    assert gate.submit(NAN, 0.0, 0) == 'non_finite'
    assert gate.submit(0.0, math.inf, 0) == 'non_finite'
    assert gate.submit(100.0, 0.0, 0) == 'absurd'
    assert gate.update(10 * MS).linear == 0.0
    assert gate.submit(0.5, 0.0, now_ns=1000 * MS, stamp_ns=100 * MS) == 'stale'
    assert gate.submit(2.0, 0.0, now_ns=1000 * MS, stamp_ns=990 * MS) == 'clamped'
    command = gate.update(1010 * MS)
    assert command.linear == 1.0 and not command.timed_out
    assert command.source_stamp_ns == 990 * MS
    command = gate.update(1600 * MS)                              # 0.6 s > timeout
    assert command.timed_out and command.linear == 0.0
    stats = gate.statistics
    assert (stats.rejected_non_finite, stats.rejected_absurd, stats.stale_dropped,
            stats.clamped, stats.timeouts) == (2, 1, 1, 1, 1)
    report = command_report(stats, 0, gate.timed_out, 0.5)
    assert report.level == DiagnosticLevel.WARN
    assert command_report(stats, stats.rejected, True, 0.5).level == DiagnosticLevel.OK


def test_pi_controller_anti_windup():
    robot = load_robot('nico_bot')
    gains = wheel_controller_gains(robot, 10.0)
    controller = PIController(gains, torque_limit=1.0)
    for _ in range(10000):                  # a blocked wheel: error stays, output saturated
        torque = controller.update(10.0, 0.0, 1e-3)
    assert torque == 1.0
    assert abs(gains.integral * controller.integral) <= 1.0 + 1e-9
    # the error reverses: the output follows at once instead of unwinding a huge integral
    assert controller.update(0.0, 10.0, 1e-3) < 0.0


def test_pi_holds_the_set_point_in_the_sim_drive():
    drive = create_drive('sim', load_robot('nico_bot'), threaded=False)
    drive.open()
    drive.set_wheel_velocities(2.0, 2.0)
    drive.advance(3000)
    states = drive.read()
    assert states.velocity == pytest.approx((2.0, 2.0), rel=1e-3)
    assert states.ground_truth is not None
    drive.close()


def test_backends_by_name_and_their_errors():
    from ddmr_twin.drive.can.settings import CanSettings
    from ddmr_twin.errors import HardwareError
    drive = create_drive('hardware', load_robot('nico_bot'),
                         can=CanSettings(interface='no_such_interface', channel='c1'))
    assert type(drive).__name__ == 'CanDrive' and hasattr(drive, 'add_frame_tap')
    with pytest.raises(HardwareError, match="interface 'no_such_interface', channel 'c1'"):
        drive.open()
    with pytest.raises(ConfigError, match='mode'):
        create_drive('warp', load_robot('nico_bot'))


@pytest.mark.parametrize('left, right', [(1.0, 1.0), (0.5, 1.5), (-1.0, 1.0), (2.0, 0.1)])
def test_odometry_exact_arc(left, right):
    radius, separation = 0.2, 0.8
    odometry = WheelOdometry(radius, separation)
    odometry.update(0.0, 0.0, 0.0, 0.0)
    steps, dt = 100, 0.05
    for i in range(1, steps + 1):
        odometry.update(left * i * dt, right * i * dt, left, right)
    v = radius * (left + right) / 2
    w = radius * (right - left) / separation
    t = steps * dt
    if abs(w) < 1e-12:
        x, y = v * t, 0.0
    else:
        x, y = v / w * math.sin(w * t), v / w * (1 - math.cos(w * t))
    pose = odometry.pose
    assert pose.x == pytest.approx(x, abs=1e-9)
    assert pose.y == pytest.approx(y, abs=1e-9)
    assert math.remainder(pose.yaw - w * t, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_diagnostics_levels():
    thresholds = DiagnosticThresholds(traction_margin_warn=0.2, chassis_shear_limit=100.0)
    window = DiagnosticsWindow()
    window.add((0.5, 0.1), (10.0, 20.0), (1.0, 2.0), (0.0, 0.0), (False, True), 150.0, 0.0)
    assert window.traction(thresholds).level == DiagnosticLevel.WARN
    assert window.chassis(thresholds).level == DiagnosticLevel.WARN
    assert window.motors(10.0, 20.0, 0, None).level == DiagnosticLevel.WARN
    assert window.motors(10.0, 20.0, 3, None).level == DiagnosticLevel.ERROR
    window.add((-0.1, 0.5), (10.0, 20.0), (1.0, 2.0), (0.0, 0.0), (False, False), 0.0, 0.0)
    assert window.traction(thresholds).level == DiagnosticLevel.ERROR
    assert DiagnosticsWindow().traction(thresholds).level == DiagnosticLevel.STALE


def test_histogram_percentiles():
    histogram = Histogram(1e-5, 1e-2)
    for i in range(100):
        histogram.add(i * 1e-5)
    assert histogram.percentile(0.5) == pytest.approx(5e-4, abs=2e-5)
    assert histogram.percentile(0.99) == pytest.approx(1e-3, abs=2e-5)


def test_periodic_thread_names_itself_for_the_os_reports_lateness_and_survives_errors():
    import sys
    import threading
    import time
    from ddmr_twin.control.periodic import PeriodicThread
    period = 0.01
    calls, ends, lateness, errors = [], [], [], []
    started = threading.Event()

    def tick():
        calls.append(time.monotonic())      # the test's own clock reading at each wake-up
        try:
            started.set()
            if len(calls) == 3:
                raise RuntimeError('one bad tick')
            if len(calls) == 5:
                time.sleep(0.05)    # five periods late: the missed ones are skipped
        finally:
            ends.append(time.monotonic())
    thread = PeriodicThread('ddmr_twin_test', 1.0 / period, tick,
                            on_error=lambda n, e: errors.append((n, str(e))),
                            on_lateness=lateness.append)
    switch = sys.getswitchinterval()
    try:
        assert started.wait(2.0)
        deadline = time.monotonic() + 3.0
        while len(calls) < 10 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert len(calls) >= 10
        # hold the GIL for 60 ms, handing it over only every 30 ms: a wake-up in that time
        # runs about 30 ms after its deadline, which the thread must report as lateness
        hogged_from = len(calls)
        sys.setswitchinterval(0.03)
        end = time.monotonic() + 0.06
        while time.monotonic() < end:
            pass
        sys.setswitchinterval(switch)
        deadline = time.monotonic() + 3.0
        while len(calls) < hogged_from + 5 and time.monotonic() < deadline:
            time.sleep(0.01)
        if sys.platform.startswith('linux'):
            with open(f'/proc/self/task/{thread.native_id}/comm') as stream:
                assert stream.read().strip() == 'ddmr_twin_test'
    finally:
        sys.setswitchinterval(switch)
        thread.stop()
    assert errors == [('ddmr_twin_test', 'one bad tick')]
    count = min(len(calls), len(ends), len(lateness))
    assert count >= hogged_from + 5
    late = max(range(hogged_from, hogged_from + 3), key=lambda i: lateness[i])
    assert lateness[late] > 0.015                               # the held GIL was seen
    # each reported lateness, measured against the schedule, agrees with the test's clock:
    # the deadline it implies (wake-up - lateness) is one period after the one before, or,
    # after a tick that overran its period, one period after that tick ended. A thread
    # preempted between its reading and the test's shows as one stray pair on a loaded
    # machine; a lateness measured against anything but the schedule fails them all.
    tolerance = 0.002
    deadlines = [calls[i] - lateness[i] for i in range(count)]
    agree = {}
    for i in range(1, count):
        on_schedule = deadlines[i - 1] + period
        if ends[i - 1] < on_schedule - tolerance:
            agree[i] = abs(deadlines[i] - on_schedule) < tolerance
        elif ends[i - 1] > on_schedule + tolerance:
            agree[i] = 0.0 <= deadlines[i] - (ends[i - 1] + period) < tolerance
    assert agree[late] and sum(agree.values()) >= 0.8 * len(agree), (agree, lateness)
    # after the 50 ms tick: no burst of catch-up calls (the next one is a period later)
    assert calls[5] - calls[4] >= 0.05
    assert calls[6] - calls[5] > 0.005


@pytest.mark.parametrize('period', [0.01, 0.0])
def test_feed_forward_of_a_set_point_step_is_spread_over_the_control_period(period):
    """
    A 0.5 m/s^2 ramp commanded in 10 ms steps: a steady torque, not one tick's spike.

    Without the spreading (``setpoint_period = 0``) the tick after each step carried the
    whole step's feed-forward (about 274 N of drive force on Nico Bot against 43 N in the
    nine ticks after it); with it every tick carries a tenth.
    """
    from ddmr_twin.drive.sim import SimDrive
    robot = load_robot('nico_bot')
    r1 = robot.drive_wheels.radius
    drive = SimDrive(robot, threaded=False, setpoint_period=period)
    drive.open()
    forces = []
    for step in range(80):
        speed = 0.5 * 0.01 * step / r1          # the node's limiter: 0.5 m/s^2 at 100 Hz
        drive.set_wheel_velocities(speed, speed)
        for _ in range(10):
            drive.advance(1)
            forces.append(drive.read().effort[0] / r1)
    drive.close()
    settled = np.array(forces[400:]).reshape(-1, 10)       # the last 40 control periods
    mean = settled.mean()
    # the inertial force of half the robot and one wheel, and rolling resistance on top
    inertial = 0.5 * (0.5 * robot.body.mass + robot.drive_wheels.inertia / r1 ** 2)
    assert mean > inertial
    spread = (settled.max(axis=1) - settled.min(axis=1)).mean()
    if period > 0.0:
        assert spread < 0.1 * mean, (spread, mean)
    else:
        assert settled[:, 0].mean() > 3.0 * settled[:, 5:].mean(), settled[0]
