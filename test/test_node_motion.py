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
The node in-process on real topics: odometry, forces, timeout, NaN, parameters, interface.

Robots: nico_bot (86 kg, quick to settle) for the motion checks, archie_junior at the
default 1 kHz physics for the timeout. Tolerances are stated where they are used.
"""

import math

from ddmr_twin.config import load_robot
from ddmr_twin.model import constant_motion, inverse_dynamics
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from node_harness import Harness, overrides, stamp_seconds, STARTUP_TIMEOUT, yaw_of
import numpy as np
import pytest

TOPICS = {
    'odom': Odometry, '~/ground_truth': Odometry,
    'ddmr_twin/ground_truth': Odometry,
    'ddmr_twin/wheel_left/wrench': WrenchStamped,
    'ddmr_twin/wheel_right/wrench': WrenchStamped,
    'ddmr_twin/drive_force_measured': Vector3Stamped,
    '/diagnostics': DiagnosticArray,
}
FAST = {'robot_preset': 'nico_bot', 'linear__x__max_acceleration': 2.0,
        'linear__x__max_deceleration': -2.0, 'angular__z__max_acceleration': 4.0}


@pytest.fixture
def harness(request):
    params = getattr(request, 'param', {})
    h = Harness(overrides(**{**FAST, **params}), topics=TOPICS)
    assert h.started, h.node.configure_error
    assert h.wait_for_subscriber()
    yield h
    h.close()


def _after(messages, t0):
    return [m for m in messages if stamp_seconds(m) >= t0]


def test_drive_straight_odometry_follows_the_line(harness):
    assert harness.drive_recorded(0.5, 0.0, 3.5)
    odom = harness.recorder.messages['odom']
    # settled: from 2 s after the robot began to move (not from the end of the run: on a
    # loaded machine the first command can arrive late, and the window would hold the
    # start's transient)
    t_moving = next(stamp_seconds(m) for m in odom if m.pose.pose.position.x > 0.0)
    steady = _after(odom, t_moving + 2.0)
    assert len(steady) > 20
    # nico_bot's wheels roll unequally (k1 0.096 / 0.172): the start turns it a little
    # (6 mrad), then the PI loops bring the wheel speeds together; the heading converges
    # with a time constant of about 0.4 s, so 2 s after the start it changes by less than
    # 0.07 mrad in the next 1.5 s
    yaws = [yaw_of(m.pose.pose.orientation) for m in steady]
    assert max(yaws) - min(yaws) < 1e-4
    assert max(abs(m.pose.pose.position.y) for m in odom) < 0.02
    # speed settled at the command: distance over the last second / time, within 1 %
    dx = steady[-1].pose.pose.position.x - steady[0].pose.pose.position.x
    dt = stamp_seconds(steady[-1]) - stamp_seconds(steady[0])
    assert dx / dt == pytest.approx(0.5, rel=0.01)
    # encoders and the true motion agree (no wheel slip in the model): 1 mm
    assert _odometry_gap(harness) < 1e-3


def _odometry_gap(harness):
    """Largest distance between odom and ground truth published at the same instant."""
    truth = {stamp_seconds(m): m for m in harness.recorder.messages['ddmr_twin/ground_truth']}
    gaps = [math.hypot(m.pose.pose.position.x - truth[t].pose.pose.position.x,
                       m.pose.pose.position.y - truth[t].pose.pose.position.y)
            for m in harness.recorder.messages['odom'] if (t := stamp_seconds(m)) in truth]
    assert len(gaps) > 10
    return max(gaps)


def test_drive_circle_odometry_lies_on_the_circle(harness):
    speed, yaw_rate = 0.4, 0.5
    radius = speed / yaw_rate
    assert harness.drive_recorded(speed, yaw_rate, 4.0)
    odom = harness.recorder.messages['odom']
    steady = _after(odom, stamp_seconds(odom[-1]) - 1.5)
    xy = np.array([[m.pose.pose.position.x, m.pose.pose.position.y] for m in steady])
    # least-squares circle: x^2 + y^2 = 2 a x + 2 b y + c
    design = np.column_stack([2 * xy[:, 0], 2 * xy[:, 1], np.ones(len(xy))])
    (a, b, c), *_ = np.linalg.lstsq(design, (xy ** 2).sum(axis=1), rcond=None)
    fitted = math.sqrt(c + a * a + b * b)
    # the steady wheel speeds give R = v / w to the PI loop's steady-state error (none: PI)
    assert fitted == pytest.approx(radius, rel=0.01)
    residual = np.hypot(xy[:, 0] - a, xy[:, 1] - b) - fitted
    assert np.max(np.abs(residual)) < 1e-3
    # heading is tangent to the circle: yaw - atan2 of the radius vector = pi/2
    for m in steady[::10]:
        x, y = m.pose.pose.position.x, m.pose.pose.position.y
        tangent = math.atan2(y - b, x - a) + math.pi / 2
        error = math.remainder(yaw_of(m.pose.pose.orientation) - tangent, 2 * math.pi)
        assert abs(error) < 0.01
    # exact arc integration of exact encoders: the gap is rounding, far below 1 mm
    assert _odometry_gap(harness) < 1e-3


@pytest.mark.parametrize('speed, yaw_rate', [(0.5, 0.0), (0.4, 0.5)])
def test_wheel_forces_match_the_inverse_model(harness, speed, yaw_rate):
    assert harness.drive_recorded(speed, yaw_rate, 4.0)
    robot = load_robot('nico_bot')
    reference = inverse_dynamics(robot, constant_motion(speed, yaw_rate, 20.0))
    expected = (float(reference.samples.F1[-1]), float(reference.samples.F2[-1]))
    scale = max(abs(expected[0]), abs(expected[1]), 1.0)
    last = harness.recorder.messages
    recent = slice(-10, None)
    model_left = np.mean([m.wrench.force.x for m in last['ddmr_twin/wheel_left/wrench'][recent]])
    model_right = np.mean([m.wrench.force.x
                           for m in last['ddmr_twin/wheel_right/wrench'][recent]])
    measured = last['ddmr_twin/drive_force_measured'][recent]
    measured_left = np.mean([m.vector.x for m in measured])
    measured_right = np.mean([m.vector.y for m in measured])
    # the node's inverse model on the encoder motion: the steady-state value of the same
    # motion; casters still settling on the circle give a few per cent
    tolerance = 0.03 * scale if yaw_rate == 0.0 else 0.1 * scale
    assert model_left == pytest.approx(expected[0], abs=tolerance)
    assert model_right == pytest.approx(expected[1], abs=tolerance)
    # the forward model's applied torques (the sim's "measurement") need the same forces
    assert measured_left == pytest.approx(expected[0], abs=tolerance)
    assert measured_right == pytest.approx(expected[1], abs=tolerance)


def test_cmd_vel_timeout_brakes_within_the_deceleration_limit():
    deceleration = 0.5
    h = Harness(overrides(robot_preset='archie_junior', physics_rate=1000.0,
                          linear__x__max_acceleration=1.0,
                          linear__x__max_deceleration=-deceleration, cmd_vel_timeout=0.3),
                topics=TOPICS)
    try:
        assert h.started, h.node.configure_error
        assert h.wait_for_subscriber()
        h.drive(0.4, 0.0, 1.5)
        truth = h.recorder.messages['ddmr_twin/ground_truth']
        speed_before = truth[-1].twist.twist.linear.x
        assert speed_before > 0.3
        h.recorder.clear()
        # no more commands: timeout 0.3 s, then 0.4 / 0.5 = 0.8 s of braking, + PI settling
        h.spin_for(0.3 + speed_before / deceleration + 0.7)
        truth = h.recorder.messages['ddmr_twin/ground_truth']
        speeds = np.array([m.twist.twist.linear.x for m in truth])
        times = np.array([stamp_seconds(m) for m in truth])
        assert abs(speeds[-1]) < 0.01
        # braking no harder than the limit (+20 % for the PI loop's lag and the filtering),
        # as the speed change over >= 0.25 s of wall-clock stamps: after a scheduling stall
        # the physics thread catches up, running model time faster for a moment
        later = np.searchsorted(times, times + 0.25)
        valid = later < len(times)
        rates = (speeds[later[valid]] - speeds[valid]) / (times[later[valid]] - times[valid])
        assert len(rates) > 20
        assert rates.min() > -1.2 * deceleration, \
            list(zip(np.round(times - times[0], 3), np.round(speeds, 4)))
        assert rates.min() < -0.5 * deceleration       # it does brake at about the limit
        assert h.node.gate.statistics.timeouts >= 1
    finally:
        h.close()


def _status(array, name):
    return next(s for s in array.status if s.name.endswith(': ' + name))


def test_nan_and_absurd_commands_do_not_move_the_robot(harness):
    harness.drive(math.nan, 0.0, 0.4)
    harness.drive(0.2, math.inf, 0.4)
    harness.drive(1e9, 0.0, 0.4)
    harness.spin_until(lambda: harness.recorder.last('/diagnostics') is not None, 3.0)
    harness.spin_for(1.1)
    odom = harness.recorder.last('odom')
    assert abs(odom.pose.pose.position.x) < 1e-6
    assert abs(odom.twist.twist.linear.x) < 1e-6
    stats = harness.node.gate.statistics
    assert stats.rejected_non_finite >= 10 and stats.rejected_absurd >= 5
    assert stats.accepted == 0
    reports = [_status(a, 'command input') for a in harness.recorder.messages['/diagnostics']]
    assert any(r.level == b'\x01' for r in reports)
    values = {kv.key: kv.value for kv in reports[-1].values}
    assert int(values['rejected_non_finite']) >= 10


def test_runtime_parameter_updates_take_effect_or_are_refused(harness):
    node = harness.node
    result = node.set_parameters([overrides(linear__x__max_velocity=0.2)[0]])[0]
    assert result.successful, result.reason
    assert harness.drive_recorded(0.5, 0.0, 2.0)
    odom = harness.recorder.last('odom')
    assert odom.twist.twist.linear.x == pytest.approx(0.2, rel=0.01)
    assert node.gate.statistics.clamped > 0
    refused = {
        'cmd_vel_timeout': -1.0, 'linear.x.max_velocity': -0.5,
        'linear.x.min_velocity': 0.5, 'diagnostics.traction_margin_warn': 2.0,
    }
    for name, value in refused.items():
        result = node.set_parameters([overrides(**{name.replace('.', '__'): value})[0]])[0]
        assert not result.successful
        assert name in result.reason or 'range' in result.reason, result.reason
        assert node.get_parameter(name).value != value
    read_only = node.set_parameters([overrides(physics_rate=100.0)[0]])[0]
    assert not read_only.successful and 'read-only' in read_only.reason
    # NaN disables a limit: the robot now follows 0.5 m/s
    assert node.set_parameters([overrides(linear__x__max_velocity=math.nan)[0]])[0].successful
    assert harness.drive_recorded(0.5, 0.0, 1.5)
    assert harness.recorder.last('odom').twist.twist.linear.x == pytest.approx(0.5, rel=0.01)


@pytest.mark.parametrize('harness', [{'enable_odom_tf': True}], indirect=True)
def test_tf_degrades_with_one_clear_warning(harness):
    assert harness.node.tf_broadcaster is None
    assert 'tf2_ros' in harness.node.tf_warning
    assert 'enable_odom_tf' in harness.node.tf_warning


def test_tf_disabled_by_parameter_gives_no_warning():
    h = Harness(overrides(**FAST, enable_odom_tf=False))
    try:
        assert h.started
        assert h.node.tf_warning == ''
    finally:
        h.close()


def test_reset_odometry_service(harness):
    from std_srvs.srv import Trigger
    harness.drive(0.5, 0.0, 1.0)
    assert harness.recorder.last('odom').pose.pose.position.x > 0.1
    client = harness.client.create_client(Trigger, 'ddmr_twin/reset_odometry')
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(Trigger.Request())
    assert harness.spin_until(future.done, 5.0)
    assert future.result().success
    harness.recorder.clear()
    harness.spin_for(0.2)
    assert abs(harness.recorder.last('odom').pose.pose.position.x) < 0.5 * 0.2 + 0.02


def test_hardware_mode_without_its_bus_fails_clearly():
    h = Harness(overrides(mode='hardware', can__interface='no_such_interface'))
    try:
        assert not h.started
        assert "cannot open the CAN bus: interface 'no_such_interface', channel 'can0'" in \
            str(h.node.configure_error)
    finally:
        h.close()


def test_startup_is_within_the_test_timeout():
    assert STARTUP_TIMEOUT >= 10.0
