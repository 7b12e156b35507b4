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
Message assembly of the node as plain functions: frames, Odometry, JointState, wrenches.

The node calls these and publishes; they know the message types, never the node. Frame
names follow diff_drive_controller (Jazzy): with ``tf_frame_prefix_enable`` the odom and
base frames get ``tf_frame_prefix`` or, when that is empty, the node's namespace, without
a leading and with a trailing ``/`` (``/robot1`` -> ``robot1/odom``). The frames of the
points where forces act (wheel contact points, caster king pins, see the generated URDF)
get the same prefix; the world frame of the ground truth is shared by every robot and is
not prefixed.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from builtin_interfaces.msg import Time as TimeMsg
from ddmr_twin.model.channels import channel_index
from ddmr_twin.ros.interface import TOPICS
from geometry_msgs.msg import TransformStamped, TwistStamped, Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

MESSAGE_TYPES = {
    'geometry_msgs/msg/WrenchStamped': WrenchStamped,
    'geometry_msgs/msg/Vector3Stamped': Vector3Stamped,
    'geometry_msgs/msg/TwistStamped': TwistStamped,
    'nav_msgs/msg/Odometry': Odometry,
    'sensor_msgs/msg/JointState': JointState,
}


def frame_prefix(namespace: str, enable: bool = True, prefix: str = '') -> str:
    """
    Return diff_drive_controller's TF prefix: '' when disabled or in the root namespace.

    ``prefix`` (``tf_frame_prefix``) wins over ``namespace``; the result has no leading
    and one trailing ``/``.
    """
    if not enable:
        return ''
    text = prefix if prefix else namespace
    text = text.strip('/')
    return f'{text}/' if text else ''


@dataclass(frozen=True)
class FrameNames:
    """Every frame id the node writes (already prefixed)."""

    odom: str
    base: str
    world: str
    wheel_contacts: tuple       # (left, right): drive wheel contact points W1, W2
    caster_king_pins: tuple     # (left, right): caster king pins C1, C2

    @classmethod
    def from_settings(cls, settings, prefix: str) -> 'FrameNames':
        frames = settings.names.frames
        return cls(prefix + settings.odom_frame_id, prefix + settings.base_frame_id,
                   settings.names.world_frame_id,
                   (prefix + frames.wheel_left_contact, prefix + frames.wheel_right_contact),
                   (prefix + frames.caster_left_king_pin,
                    prefix + frames.caster_right_king_pin))

    def of_topic(self, topic_name: str) -> str:
        """Frame id of a force topic: its point of application; '' for scalar pairs."""
        points = {'~/wheel_left/wrench': self.wheel_contacts[0],
                  '~/wheel_right/wrench': self.wheel_contacts[1],
                  '~/caster_left/wrench': self.caster_king_pins[0],
                  '~/caster_right/wrench': self.caster_king_pins[1]}
        return points.get(topic_name, '')


def stamp_from_ns(nanoseconds: int) -> TimeMsg:
    """builtin_interfaces/Time of a time in nanoseconds."""
    return TimeMsg(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def set_yaw(orientation, yaw: float) -> None:
    """Write the quaternion of a rotation by ``yaw`` [rad] about z."""
    orientation.x = 0.0
    orientation.y = 0.0
    orientation.z = math.sin(0.5 * yaw)
    orientation.w = math.cos(0.5 * yaw)


def odometry_template(frame_id: str, child_frame_id: str, pose_covariance_diagonal=(),
                      twist_covariance_diagonal=()) -> Odometry:
    """Return an Odometry with frames and diagonal covariances (6 values each; none: 0)."""
    odom = Odometry()
    odom.header.frame_id = frame_id
    odom.child_frame_id = child_frame_id
    for i, value in enumerate(pose_covariance_diagonal):
        odom.pose.covariance[7 * i] = float(value)
    for i, value in enumerate(twist_covariance_diagonal):
        odom.twist.covariance[7 * i] = float(value)
    return odom


def fill_odometry(odom: Odometry, stamp, x: float, y: float, yaw: float, linear: float,
                  angular: float) -> Odometry:
    """Pose (x, y [m], yaw [rad]) and twist (v3 [m/s], theta_1 dot [rad/s]) in place."""
    odom.header.stamp = stamp
    odom.pose.pose.position.x = float(x)
    odom.pose.pose.position.y = float(y)
    set_yaw(odom.pose.pose.orientation, float(yaw))
    odom.twist.twist.linear.x = float(linear)
    odom.twist.twist.angular.z = float(angular)
    return odom


def odometry_transform(stamp, frame_id: str, child_frame_id: str, x: float, y: float,
                       yaw: float) -> TransformStamped:
    """Return the TF odom -> base_link of a pose."""
    transform = TransformStamped()
    transform.header.stamp = stamp
    transform.header.frame_id = frame_id
    transform.child_frame_id = child_frame_id
    transform.transform.translation.x = float(x)
    transform.transform.translation.y = float(y)
    set_yaw(transform.transform.rotation, float(yaw))
    return transform


@dataclass(frozen=True)
class JointNames:
    """joint_states names: drive wheels, caster swivels, caster wheels (left, right)."""

    wheels: tuple = ('wheel_left_joint', 'wheel_right_joint')
    caster_swivels: tuple = ('caster_left_swivel_joint', 'caster_right_swivel_joint')
    caster_wheels: tuple = ('caster_left_wheel_joint', 'caster_right_wheel_joint')

    @property
    def all(self) -> list:  # noqa: A003 - the list in joint_states order
        return [*self.wheels, *self.caster_swivels, *self.caster_wheels]


def joint_state_template(names: JointNames) -> JointState:
    message = JointState()
    message.name = names.all
    return message


def fill_joint_state(message: JointState, stamp, wheel_angles, wheel_speeds, wheel_torques,
                     caster_swivel_angles, caster_wheel_angles,
                     caster_wheel_speeds) -> JointState:
    """
    Positions [rad], velocities [rad/s], efforts [N m] in JointNames order.

    Drive wheels: theta_3, theta_4, their speeds and torques. Caster swivels: theta_5,
    theta_6 (velocity and effort NaN: not measured). Caster wheels: spin angle and speed
    (effort NaN).
    """
    nan = math.nan
    message.header.stamp = stamp
    message.position = [*map(float, wheel_angles), *map(float, caster_swivel_angles),
                        *map(float, caster_wheel_angles)]
    message.velocity = [*map(float, wheel_speeds), nan, nan, *map(float, caster_wheel_speeds)]
    message.effort = [*map(float, wheel_torques), nan, nan, nan, nan]
    return message


def twist_stamped(stamp, frame_id: str, linear: float, angular: float) -> TwistStamped:
    """``~/cmd_vel_out``: the limited command, as diff_drive_controller publishes it."""
    message = TwistStamped()
    message.header.stamp = stamp
    message.header.frame_id = frame_id
    message.twist.linear.x = float(linear)
    message.twist.angular.z = float(angular)
    return message


class ForceMessages:
    """
    The force and scalar-pair topics, each one message re-filled every publish tick.

    Fields that the topic table (:data:`ddmr_twin.ros.interface.TOPICS`) maps to a model
    channel are copied from a model sample by :meth:`fill_from_channels`; wrenches carry
    the frame of their point of application, Vector3Stamped pairs an empty frame id.
    """

    def __init__(self, names, frames: FrameNames) -> None:
        self.messages: dict = {}
        self._setters = []
        for topic in TOPICS:
            if topic.name not in names:
                continue
            message = MESSAGE_TYPES[topic.type]()
            message.header.frame_id = frames.of_topic(topic.name)
            self.messages[topic.name] = message
            for field in topic.fields:
                if field.channel:
                    *parents, attribute = field.path.split('.')
                    target = message
                    for parent in parents:
                        target = getattr(target, parent)
                    self._setters.append((target, attribute, channel_index(field.channel),
                                          field.sign))

    def fill_from_channels(self, values, stamp) -> None:
        """Copy the channel fields of a model sample (array of channels) and stamp all."""
        for target, attribute, index, sign in self._setters:
            setattr(target, attribute, sign * float(values[index]))
        for message in self.messages.values():
            message.header.stamp = stamp


class TwinMessages:
    """
    The messages of the publish tick, created once and re-filled from each estimate.

    ``names`` are the topics the node publishes (its publishers); the force and
    scalar-pair topics among them are :class:`ForceMessages`.
    """

    NOT_FORCES = ('odom', '~/ground_truth', 'joint_states', '/diagnostics', '~/cmd_vel_out',
                  '~/motor_status')

    def __init__(self, names, frames: FrameNames, joint_names: JointNames,
                 pose_covariance, twist_covariance) -> None:
        self.forces = ForceMessages([n for n in names if n not in self.NOT_FORCES], frames)
        self.messages = {'odom': odometry_template(frames.odom, frames.base, pose_covariance,
                                                   twist_covariance)}
        if '~/ground_truth' in names:
            # the truth: in the shared world frame, exact (zero covariance)
            self.messages['~/ground_truth'] = odometry_template(frames.world, frames.base)
        self.messages['joint_states'] = joint_state_template(joint_names)
        self.messages.update(self.forces.messages)

    def fill(self, states, estimate, stamp) -> dict:
        """Fill every message from ``estimate`` of the reading ``states``; return them."""
        tracked = estimate.tracked
        self.forces.fill_from_channels(tracked.values, stamp)
        messages = self.messages
        pose = estimate.pose
        fill_odometry(messages['odom'], stamp, pose.x, pose.y, pose.yaw, pose.linear,
                      pose.angular)
        truth = states.ground_truth
        if truth is not None and '~/ground_truth' in messages:
            # the model's plane frame is the world frame: odometry resets do not touch it
            fill_odometry(messages['~/ground_truth'], stamp, truth.x, truth.y, truth.yaw,
                          truth.forward_speed, truth.yaw_rate)
        torque, current = estimate.torque, estimate.current
        fill_joint_state(messages['joint_states'], stamp, states.position, states.velocity,
                         torque, estimate.caster_angles, estimate.caster_spins,
                         estimate.caster_spin_speeds)
        margin = messages['~/traction_margin']
        margin.vector.z = min(margin.vector.x, margin.vector.y)
        force = messages['~/drive_force_measured']
        force.vector.x, force.vector.y = tracked.measured_force
        motor_current = messages['~/motor_current']
        motor_current.vector.x, motor_current.vector.y = current
        motor_torque = messages['~/motor_torque']
        motor_torque.vector.x, motor_torque.vector.y = torque
        residual = messages.get('~/drive_force_residual')
        if residual is not None:
            residual.vector.x, residual.vector.y = tracked.residual or (math.nan, math.nan)
        power = messages['~/power']
        power.vector.y, power.vector.z = estimate.electrical_power, estimate.mechanical_power
        energy = messages['~/energy']
        energy.vector.x, energy.vector.y = estimate.energy
        return messages
