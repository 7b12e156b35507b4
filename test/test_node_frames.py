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
Namespaces, frames and diff_drive_controller files through real topics and services.

Two namespaced robots at once (frames, joint names, hardware_id, status names, ground truth
after an odometry reset, the residual on a gentle turn) and a Jazzy diff_drive_controller
parameter file, unchanged.
"""

import math
from pathlib import Path
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped, Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from node_harness import overrides, RosSession, STARTUP_TIMEOUT
import pytest
from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

REPO = Path(__file__).resolve().parents[1]
WRENCH_FRAMES = {'wheel_left': 'wheel_left_contact', 'wheel_right': 'wheel_right_contact',
                 'caster_left': 'caster_left_king_pin', 'caster_right': 'caster_right_king_pin'}
PAIRS = ('rolling_resistance', 'chassis', 'traction_margin', 'drive_force_measured', 'power',
         'energy')


class Rig(RosSession):
    """TwinNodes and a client node in one executor of their own context."""

    def __init__(self, nodes: list, args: list | None = None) -> None:
        from ddmr_twin.twin_node import TwinNode
        super().__init__('test_frames', args=args)
        for kwargs in nodes:
            self.add_node(TwinNode(context=self.context, **kwargs))


def _statuses(rig, prefix):
    """Return the latest status of each area whose name starts with ``prefix``."""
    found = {}
    for array in rig.messages.get('/diagnostics', []):
        for status in array.status:
            if status.name.startswith(prefix):
                found[status.name[len(prefix):]] = status
    return found


def _windows(rig, name):
    """Return how many diagnostics windows reported the status ``name``."""
    return sum(any(status.name == name for status in array.status)
               for array in rig.messages.get('/diagnostics', []))


def test_two_namespaced_robots_have_their_own_frames_joints_and_diagnostics():
    parameters = overrides(robot_preset='nico_bot', diagnostics__residual_warn=20.0,
                           linear__x__max_acceleration=1.0, angular__z__max_acceleration=2.0)
    rig = Rig([{'namespace': '/robot1', 'parameter_overrides': parameters},
               {'namespace': '/robot2', 'parameter_overrides': parameters}])
    try:
        for robot in ('robot1', 'robot2'):
            rig.subscribe(f'/{robot}/odom', Odometry)
            rig.subscribe(f'/{robot}/ddmr_twin/ground_truth', Odometry)
            rig.subscribe(f'/{robot}/joint_states', JointState)
            for name in WRENCH_FRAMES:
                rig.subscribe(f'/{robot}/ddmr_twin/{name}/wrench', WrenchStamped)
            for name in PAIRS:
                rig.subscribe(f'/{robot}/ddmr_twin/{name}', Vector3Stamped)
        rig.subscribe('/diagnostics', DiagnosticArray)
        assert all(node.startup() for node in rig.nodes)
        command = rig.client.create_publisher(TwistStamped, '/robot1/cmd_vel', 10)
        assert rig.spin_until(lambda: command.get_subscription_count() > 0, 10.0)
        # robot1 drives a gentle turn, robot2 stands
        end = time.monotonic() + 2.5
        while time.monotonic() < end:
            message = TwistStamped()
            message.header.stamp = rig.client.get_clock().now().to_msg()
            message.twist.linear.x, message.twist.angular.z = 0.4, 0.3
            command.publish(message)
            rig.spin_until(lambda: False, 0.05)
        assert rig.spin_until(lambda: len(rig.messages.get('/diagnostics', [])) >= 4, 5.0)
        for robot, moved in (('robot1', True), ('robot2', False)):
            odom = rig.last(f'/{robot}/odom')
            assert (odom.header.frame_id, odom.child_frame_id) == (f'{robot}/odom',
                                                                   f'{robot}/base_link')
            assert (odom.pose.pose.position.x > 0.3) == moved
            truth = rig.last(f'/{robot}/ddmr_twin/ground_truth')
            assert (truth.header.frame_id, truth.child_frame_id) == ('world',
                                                                     f'{robot}/base_link')
            assert not any(truth.pose.covariance) and not any(truth.twist.covariance)
            assert odom.pose.covariance[0] == 0.001       # the odom default, unchanged
            for name, frame in WRENCH_FRAMES.items():
                wrench = rig.last(f'/{robot}/ddmr_twin/{name}/wrench')
                assert wrench.header.frame_id == f'{robot}/{frame}'
            for name in PAIRS:
                assert rig.last(f'/{robot}/ddmr_twin/{name}').header.frame_id == ''
            joints = rig.last(f'/{robot}/joint_states')
            assert list(joints.name) == [
                'wheel_left_joint', 'wheel_right_joint', 'caster_left_swivel_joint',
                'caster_right_swivel_joint', 'caster_left_wheel_joint',
                'caster_right_wheel_joint']
            assert len(joints.position) == len(joints.velocity) == len(joints.effort) == 6
            statuses = _statuses(rig, f'{robot}/ddmr_twin: ')
            assert {'traction', 'motors', 'model residual', 'loop timing'} <= set(statuses)
            assert all(s.hardware_id == f'{robot}/nico_bot' for s in statuses.values())
            # the residual is the tracker's accuracy in sim: far below the 20 N WARN
            residual = statuses['model residual']
            assert residual.level == b'\x00', residual.message
            assert float({v.key: v.value for v in residual.values}['peak_residual_left']) < 10.0
            if not moved:   # an idle sim is OK everywhere (loop timing: see below)
                levels = {n: st.level for n, st in statuses.items() if n != 'loop timing'}
                assert set(levels.values()) == {b'\x00'}, levels
            # loop timing follows its own figures (hysteresis: one late tick is no WARN)
            loop = {v.key: v.value for v in statuses['loop timing'].values}
            windows = _windows(rig, f'{robot}/ddmr_twin: loop timing')
            assert windows >= 1
            if statuses['loop timing'].level != b'\x00':   # this window's, or an earlier
                assert float(loop['late_fraction']) > 0.01 or float(loop['lateness_p99']) > \
                    0.002 or windows > 1, loop
        moving = rig.last('/robot1/joint_states')
        assert abs(moving.position[2]) > 0.01          # the casters swivelled into the turn
        assert moving.velocity[4] > 0.0 and moving.position[4] > 1.0   # and rolled forward
        # ~/reset_odometry: odom starts again at zero, the ground truth does not move
        client = rig.client.create_client(Trigger, '/robot1/ddmr_twin/reset_odometry')
        assert client.wait_for_service(timeout_sec=5.0)
        future = client.call_async(Trigger.Request())
        assert rig.spin_until(future.done, 5.0) and future.result().success
        before = rig.last('/robot1/ddmr_twin/ground_truth').pose.pose.position
        reset_ns = rig.client.get_clock().now().nanoseconds

        def after_reset(topic):     # messages already queued before the reset do not count
            return [m for m in rig.messages.get(topic, [])
                    if m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec > reset_ns]
        assert rig.spin_until(lambda: len(after_reset('/robot1/odom')) > 3 and
                              after_reset('/robot1/ddmr_twin/ground_truth'), 5.0)
        after = after_reset('/robot1/ddmr_twin/ground_truth')[-1].pose.pose.position
        odom = after_reset('/robot1/odom')[-1].pose.pose.position
        assert math.hypot(odom.x, odom.y) < 0.05      # braking after the reset: centimetres
        assert math.hypot(after.x, after.y) >= math.hypot(before.x, before.y) - 1e-9
        assert math.hypot(after.x, after.y) > 0.3
    finally:
        rig.close()


def test_a_jazzy_diff_drive_controller_file_works_unchanged(tmp_path):
    extra = tmp_path / 'extra.yaml'
    extra.write_text('/**:\n  ros__parameters:\n    not_a_parameter: 1\n'
                     '    linear.x.has_velocity_limits: false\n')
    args = ['--ros-args', '--params-file', str(REPO / 'test' / 'config' / 'ddc_test_robot.yaml'),
            '--params-file', str(REPO / 'test' / 'config' / 'diff_drive_controller_jazzy.yaml'),
            '--params-file', str(extra)]
    rig = Rig([{'node_name': 'test_diff_drive_controller'}], args=args)
    node = rig.nodes[0]
    try:
        rosout = QoSProfile(depth=1000, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        rig.subscribe('/rosout', Log, rosout)
        name = '/test_diff_drive_controller'
        rig.subscribe('/joint_states', JointState)
        rig.subscribe('/odom', Odometry)
        rig.subscribe(f'{name}/cmd_vel_out', TwistStamped)
        assert node.startup(), node.configure_error
        assert node.unknown_parameters == ['not_a_parameter']
        command = rig.client.create_publisher(TwistStamped, '/cmd_vel', 10)
        assert rig.spin_until(lambda: command.get_subscription_count() > 0, STARTUP_TIMEOUT)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            message = TwistStamped()
            message.header.stamp = rig.client.get_clock().now().to_msg()
            message.twist.linear.x = 0.2
            command.publish(message)
            rig.spin_until(lambda: False, 0.05)
        assert rig.spin_until(lambda: len(rig.messages.get('/odom', [])) > 10, 5.0)
        joints = rig.last('/joint_states')
        assert list(joints.name[:2]) == ['left_wheels', 'right_wheels']
        # every limit of the file is .nan: ~/cmd_vel_out is the command itself
        assert rig.last(f'{name}/cmd_vel_out').twist.linear.x == 0.2
        # open_loop: true, odometry integrates the command: exactly 0.2 m/s
        odom = rig.messages['/odom']
        # (the mean of the file's rolling window of 10 readings: rounding only)
        assert odom[-1].twist.twist.linear.x == pytest.approx(0.2, abs=1e-12)
        assert odom[-1].pose.covariance[0] == 0.0       # the file's covariance
        logs = [m.msg for m in rig.messages.get('/rosout', []) if m.name == name[1:]]
        unknown = [text for text in logs if 'is not used by this node' in text]
        assert unknown == ['parameter not_a_parameter is not used by this node (ignored)']
        assert any('has_velocity_limits is deprecated' in text for text in logs)
    finally:
        rig.close()


def test_a_diff_drive_controller_file_of_another_robot_is_refused():
    args = ['--ros-args', '--params-file',
            str(REPO / 'test' / 'config' / 'diff_drive_controller_jazzy.yaml')]
    rig = Rig([{'node_name': 'test_diff_drive_controller',
                'parameter_overrides': overrides(robot_preset='nico_bot')}], args=args)
    try:
        assert not rig.nodes[0].startup()
        assert 'wheel_separation = 0.4 m disagrees with robot.drive_wheels.track_width ' \
            '= 0.836 m' in str(rig.nodes[0].configure_error)
    finally:
        rig.close()
