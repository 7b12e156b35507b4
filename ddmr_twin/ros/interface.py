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
The node's topics and services as one table; the node reference's tables are generated from it.

Force topics are filled from the model's channels by this table (field path, channel, sign),
so the code and the documented table cannot drift apart. Wrenches are stamped with the frame
of their point of application (a drive wheel's contact point, a caster's king pin: links of
the generated URDF, axes parallel to ``base_link``, REP-103: x forward, y left, z up); the
thesis measures lateral forces to the right and the caster king pin force backward, hence
the signs. Vector3Stamped topics are pairs of scalars, not vectors: their frame id is empty.

``python -m ddmr_twin.ros.interface`` prints the Markdown of the node tables;
``python -m ddmr_twin.ros.interface --write`` regenerates them in :data:`TABLE_FILE`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import sys

from ddmr_twin.model.channels import channel_index, CHANNELS
# DIFF_DRIVE_CONTROLLER: the table of diff_drive_controller parameters, shown here
from ddmr_twin.ros.diff_drive_controller import DIFF_DRIVE_CONTROLLER, \
    diff_drive_controller_table_markdown  # noqa: F401


@dataclass(frozen=True)
class Field:
    """One plottable field of a topic."""

    path: str                   # message path below the message, e.g. 'wrench.force.x'
    meaning: str
    unit: str
    symbol: str = ''
    channel: str = ''           # model channel it is copied from ('' : filled by the node)
    sign: float = 1.0           # published = sign * channel value


def channel_field(path: str, channel: str, sign: float = 1.0, note: str = '') -> Field:
    """Describe a field copied from a model channel, documented from ``CHANNELS``."""
    info = CHANNELS[channel_index(channel)]
    symbol = info.symbol if sign > 0 else f'-{info.symbol}'
    meaning = info.meaning if sign > 0 else f'{info.meaning}, negated'
    meaning += f' ({note})' if note else ''
    return Field(path, meaning, info.unit, symbol, channel, sign)


@dataclass(frozen=True)
class Topic:
    """A topic of the node: relative name, type, direction, fields."""

    name: str                   # relative ('odom') or private ('~/ground_truth')
    type: str  # noqa: A003 - 'nav_msgs/msg/Odometry', named like the ROS field
    direction: str              # 'pub' or 'sub'
    summary: str
    fields: tuple = ()
    sim_only: bool = False
    hardware_only: bool = False


def _wheel(side: str, index: int) -> Topic:
    n = index + 1
    return Topic(
        f'~/wheel_{side}/wrench', 'geometry_msgs/msg/WrenchStamped', 'pub',
        f'ground reaction on drive wheel W{n}, frame `{side}` contact point '
        f'(frames.wheel_{side}_contact, default wheel_{side}_contact)', (
            channel_field('wrench.force.x', f'drive_force_{side}', note='model, +forward'),
            channel_field('wrench.force.y', f'wheel_lateral_force_{side}', -1.0, '+left'),
            channel_field('wrench.force.z', f'normal_load_drive_{side}'),
            channel_field('wrench.torque.z', f'scrub_torque_drive_{side}'),
        ))


def _caster(side: str, index: int) -> Topic:
    n = index + 1
    return Topic(
        f'~/caster_{side}/wrench', 'geometry_msgs/msg/WrenchStamped', 'pub',
        f'king pin reaction of caster C{n} on the chassis, frame '
        f'frames.caster_{side}_king_pin (default caster_{side}_king_pin)', (
            channel_field('wrench.force.x', f'caster_longitudinal_force_{side}', -1.0,
                          '+forward'),
            channel_field('wrench.force.y', f'caster_lateral_force_{side}', -1.0, '+left'),
            channel_field('wrench.force.z', f'normal_load_caster_{side}'),
            channel_field('wrench.torque.z', f'scrub_torque_caster_{side}'),
        ))


VECTOR = 'geometry_msgs/msg/Vector3Stamped'     # scalar pairs: empty frame id
ODOMETRY = 'nav_msgs/msg/Odometry'

TOPICS = (
    Topic('cmd_vel', 'geometry_msgs/msg/TwistStamped', 'sub',
          'velocity command (geometry_msgs/msg/Twist with use_stamped_vel: false)', (
              Field('twist.linear.x', 'forward speed of base_link', 'm/s', 'v3'),
              Field('twist.angular.z', 'yaw rate', 'rad/s', 'theta1dot'),
          )),
    Topic('odom', ODOMETRY, 'pub', 'wheel odometry, odom -> base_link (REP-105)', (
        Field('pose.pose.position.x', 'x of base_link (point A) in odom', 'm'),
        Field('pose.pose.position.y', 'y of base_link in odom', 'm'),
        Field('pose.pose.orientation', 'yaw about z', 'quaternion', 'theta1 - theta1i'),
        Field('twist.twist.linear.x', 'forward speed from the encoders', 'm/s', 'v3'),
        Field('twist.twist.angular.z', 'yaw rate from the encoders', 'rad/s', 'theta1dot'),
    )),
    Topic('~/ground_truth', ODOMETRY, 'pub', 'true pose of the forward model in '
          'sim.world_frame_id (default world: the model plane, x across the primary slope, '
          'y up it), zero covariance, not reset with odometry (sim only)', (
              Field('pose.pose.position.x', 'true x in the world frame', 'm'),
              Field('pose.pose.position.y', 'true y in the world frame', 'm'),
              Field('pose.pose.orientation', 'true heading', 'quaternion', 'theta1'),
              Field('twist.twist.linear.x', 'true forward speed', 'm/s', 'v3'),
              Field('twist.twist.angular.z', 'true yaw rate', 'rad/s', 'theta1dot'),
          ), sim_only=True),
    Topic('joint_states', 'sensor_msgs/msg/JointState', 'pub',
          'left_wheel_names, right_wheel_names, caster_swivel_joint_names, '
          'caster_wheel_joint_names (the joints of the generated URDF)', (
              Field('position[0..1]', 'wheel angles (encoders)', 'rad', 'theta3, theta4'),
              Field('velocity[0..1]', 'wheel speeds', 'rad/s', 'theta3dot, theta4dot'),
              Field('effort[0..1]', 'wheel torques, means over the publish interval (sim: '
                    'the applied torques; hardware: the motor law on the measured Iq)', 'N m',
                    'F1 r1, F2 r1'),
              Field('position[2..3]', 'caster swivel angles (sim: true; hardware: inverse '
                    'model), velocity and effort NaN', 'rad', 'theta5, theta6'),
              Field('position[4..5]', 'caster wheel spin angles from the king pin speed '
                    '(effort NaN)', 'rad'),
          )),
    Topic('~/cmd_vel_out', 'geometry_msgs/msg/TwistStamped', 'pub', 'the limited command, '
          'at the control rate, when publish_limited_velocity is true', (
              Field('twist.linear.x', 'limited forward speed', 'm/s', 'v3'),
              Field('twist.angular.z', 'limited yaw rate', 'rad/s', 'theta1dot'),
          )),
    _wheel('left', 0), _wheel('right', 1), _caster('left', 0), _caster('right', 1),
    Topic('~/rolling_resistance', VECTOR, 'pub', 'rolling resistance of the drive wheels', (
        channel_field('vector.x', 'rolling_resistance_left'),
        channel_field('vector.y', 'rolling_resistance_right'),
    )),
    Topic('~/chassis', VECTOR, 'pub', 'chassis loads', (
        channel_field('vector.x', 'chassis_shear_force'),
        channel_field('vector.y', 'chassis_splay_force'),
    )),
    Topic('~/traction_margin', VECTOR, 'pub', 'traction margin of the drive wheels', (
        channel_field('vector.x', 'traction_margin_left'),
        channel_field('vector.y', 'traction_margin_right'),
        Field('vector.z', 'the smaller of the two', '1', 'min'),
    )),
    Topic('~/drive_force_measured', VECTOR, 'pub', 'drive forces from the measured wheel '
          'torques (sim: the applied torques), means over the publish interval', (
              Field('vector.x', 'left wheel torque / r1', 'N', 'F1 (measured)'),
              Field('vector.y', 'right wheel torque / r1', 'N', 'F2 (measured)'),
          )),
    Topic('~/motor_current', VECTOR, 'pub', 'motor currents, means over the publish '
          'interval (sim: the currents the motor law draws for the applied torques; '
          'hardware: the measured Iq); the calibration reads them', (
              Field('vector.x', 'left motor current, forward sense', 'A', 'I_L'),
              Field('vector.y', 'right motor current, forward sense', 'A', 'I_R'),
          )),
    Topic('~/motor_torque', VECTOR, 'pub', 'wheel torques of the motors over the same '
          'intervals as ~/motor_current (the effort of joint_states)', (
              Field('vector.x', 'left wheel torque, motor law of I_L', 'N m', 'tau3'),
              Field('vector.y', 'right wheel torque, motor law of I_R', 'N m', 'tau4'),
          )),
    Topic('~/drive_force_residual', VECTOR, 'pub', 'model residual: measured - inverse-model '
          'drive force, means over the publish interval (what /diagnostics judges); NaN near '
          'standstill, where it is not evaluated', (
              Field('vector.x', 'left: F1 (measured) - F1 (model)', 'N', 'F1 residual'),
              Field('vector.y', 'right: F2 (measured) - F2 (model)', 'N', 'F2 residual'),
          )),
    Topic('~/power', VECTOR, 'pub', 'power', (
        channel_field('vector.x', 'drive_power', note='model'),
        Field('vector.y', 'electrical power of both motors (motor model, k_t I omega + I^2 R)',
              'W', 'P_el'),
        Field('vector.z', 'mechanical wheel power, measured torque x wheel speed', 'W',
              'tau3 theta3dot + tau4 theta4dot'),
    )),
    Topic('~/energy', VECTOR, 'pub', 'energy since start (or odometry reset)', (
        Field('vector.x', 'mechanical wheel energy', 'J', 'integral of power.z'),
        Field('vector.y', 'electrical energy', 'J', 'integral of power.y'),
    )),
    Topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 'pub',
          'statuses <namespace/node>: traction, motors, chassis, model residual, command '
          'input, loop timing, drive (hardware: CAN bus, left motor, right motor); '
          'hardware_id <tf prefix><robot name>'),
    Topic('~/force_markers', 'visualization_msgs/msg/MarkerArray', 'pub', 'force arrows '
          'with the force topics (markers.enabled): namespaces wheel_left, wheel_right (id 0 '
          'drive force, 1 lateral force, 2 normal load, at the contact point), caster_left, '
          'caster_right (0 rolling, 1 lateral force, 2 normal load, at the caster wheel '
          'contact, in the king pin frame), summary (0: text); markers.newtons_per_metre N '
          'per m; colours: docs/MONITORING.md'),
    Topic('robot_description', 'std_msgs/msg/String', 'pub', 'URDF of the robot with the '
          "node's joint and frame names (transient local, published at configure)"),
    Topic('~/motor_status', 'diagnostic_msgs/msg/DiagnosticArray', 'pub', 'hardware mode, '
          '10 Hz: what each motor controller reports, one status per motor (`left motor`, '
          '`right motor`; level and message as on /diagnostics) with the key/values '
          '`axis_state`, `arming`, `iq_setpoint`, `iq_measured` [A], `torque_estimate` [N m, '
          'wheel torque from Iq], `bus_voltage` [V], `bus_current` [A], `fet_temperature`, '
          '`motor_temperature` [deg C, nan: not reported], `errors`, `active_errors`, '
          '`disarm_reason` (ODrive 0.6 Get_Error, read when an axis leaves closed loop), '
          '`encoder_age` [s]', hardware_only=True),
    Topic('/tf', 'tf2_msgs/msg/TFMessage', 'pub', 'odom -> base_link, when tf2_ros is '
          'importable and enable_odom_tf is true'),
    Topic('/clock', 'rosgraph_msgs/msg/Clock', 'pub', 'simulation time, with sim.publish_clock '
          '(at control_rate of simulated time)', sim_only=True),
)

SERVICES = (
    ('~/reset_odometry', 'std_srvs/srv/Trigger', 'odometry pose and energies back to zero'),
    ('~/log/start', 'std_srvs/srv/Trigger', 'start recording a new bag (log.* parameters)'),
    ('~/log/stop', 'std_srvs/srv/Trigger', 'finish the bag being recorded'),
    ('~/axis_state/{left,right}/{idle,closed_loop,full_calibration}', 'std_srvs/srv/Trigger',
     'hardware mode (ODrive): put one controller in IDLE, closed-loop velocity control or a '
     'full calibration; refused while the robot drives; after idle or full_calibration the '
     'node holds that motor (and so both) at zero until closed_loop'),
    ('~/estop', 'std_srvs/srv/Trigger', 'hardware mode: emergency stop, ODrive Estop to both '
     'axes (DBC: zero with Enable 0), latched until ~/clear_faults'),
    ('~/clear_faults', 'std_srvs/srv/Trigger', 'clear the drive faults; hardware: the latched '
     'faults, Clear_Errors and re-arm both motor controllers; success false (with why) while '
     'a cause is still present'),
)

DIAGNOSTICS = (
    ('traction', 'WARN: a traction margin below diagnostics.traction_margin_warn; ERROR: a '
     'drive force above mu N (margin < 0)'),
    ('motors', 'WARN: a wheel torque above the nominal torque; ERROR: saturated at the peak '
     'torque, or a drive fault'),
    ('chassis', 'WARN: |F17| or |F18| above diagnostics.chassis_shear_limit / _splay_limit'),
    ('model residual', 'WARN: |measured - inverse-model drive force| above '
     'diagnostics.residual_warn; both are means over each publish interval (no '
     'differentiation lag); not evaluated at standstill (static friction)'),
    ('command input', 'WARN: NaN/Inf or absurd cmd_vel rejected since the last report; '
     'counts of accepted, clamped, stale, timeouts'),
    ('loop timing', 'WARN: more than diagnostics.loop_late_fraction of the physics wake-ups '
     '(hardware: set-point ticks) of a window later than diagnostics.loop_lateness_limit, or '
     'the lateness p99 of the window above it; OK again after diagnostics.loop_clear_windows '
     'good windows; physics_rate (hardware: control_rate) [Hz], lateness and '
     'cmd_vel-to-set-point latency p50/p99 [s]'),
    ('drive', 'ERROR: drive fault (safe state: zero set-points)'),
    ('clock', 'WARN: ROS time stood still over the window (use_sim_time without /clock); '
     'source (system, /clock, sim), ROS time, real-time factor achieved and target'),
    ('foxglove', 'with foxglove.enabled: address, port in use, clients; ERROR: the server '
     'could not start (port taken, foxglove-sdk missing); the node runs on without it'),
    ('recording', 'ERROR: a bag could not be started or written (disk full, folder not '
     'writable: recording stopped) or messages were dropped because the writer fell behind'),
    ('CAN bus', 'hardware mode: frames/s per id, malformed/unexpected/dropped/echo counts, '
     'send errors, error frames, error-passive/bus-off, faults, recoveries, re-arms; WARN: bad '
     'frames or send errors since the last report; ERROR: reader dead or stalled, bus-off, '
     'sends failing, the auto-recovery limit (also when it ended within the report period)'),
    ('left motor, right motor', 'hardware mode: axis state, arming, decoded errors, bus '
     'voltage, Iq, polling, faults since start, last fault and its age, re-bases; WARN: '
     'waiting for the controller, arming, held for an unconfirmed status, recovering; ERROR: '
     'no feedback, controller errors, rebooted, not armed in time, latched faults, and any of '
     'them since the last report'),
)


def topic_table_markdown() -> str:
    """Return the topic table."""
    lines = ['| topic | type | field | meaning | unit | thesis symbol |',
             '|---|---|---|---|---|---|']
    for topic in TOPICS:
        kind = topic.type
        head = f'`{topic.name}` ({topic.direction})'
        if not topic.fields:
            lines.append(f'| {head} | `{kind}` | | {topic.summary} | | |')
        for i, field in enumerate(topic.fields):
            meaning = field.meaning if i else f'{topic.summary}: {field.meaning}'
            lines.append(f'| {head} | `{kind}` | `{field.path}` | {meaning} | {field.unit} '
                         f'| {field.symbol} |')
    return '\n'.join(lines)


def parameter_table_markdown() -> str:
    """Return the parameter table."""
    from ddmr_twin.ros.parameters import PARAMETERS
    lines = ['| parameter | default | unit | range | run-time | meaning |',
             '|---|---|---|---|---|---|']
    for spec in PARAMETERS:
        default = 'from robot' if spec.default is None else f'`{spec.default!r}`'
        span = spec.range_text()
        lines.append(f'| `{spec.name}` | {default} | {spec.unit} | {span} | '
                     f'{"no" if spec.read_only else "yes"} | {spec.description} |')
    return '\n'.join(lines)


def service_table_markdown() -> str:
    lines = ['| service | type | effect |', '|---|---|---|']
    lines += [f'| `{name}` | `{kind}` | {text} |' for name, kind, text in SERVICES]
    return '\n'.join(lines)


def diagnostics_table_markdown() -> str:
    lines = ['| status | levels |', '|---|---|']
    lines += [f'| `<node>: {name}` | {text} |' for name, text in DIAGNOSTICS]
    return '\n'.join(lines)


# the Markdown page that holds the generated tables (repository-relative; a test checks it)
TABLE_FILE = 'docs/NODE_REFERENCE.md'

GENERATED = {
    'topics': topic_table_markdown, 'parameters': parameter_table_markdown,
    'services': service_table_markdown, 'diagnostics': diagnostics_table_markdown,
    'diff_drive_controller': diff_drive_controller_table_markdown,
}


def render_document(template: str) -> str:
    """Replace the text between ``<!-- BEGIN name -->`` and ``<!-- END name -->`` markers."""
    for name, make in GENERATED.items():
        begin, end = f'<!-- BEGIN {name} -->', f'<!-- END {name} -->'
        head, sep, rest = template.partition(begin)
        if not sep:
            continue
        _, sep2, tail = rest.partition(end)
        if not sep2:
            raise ValueError(f'{begin} without {end}')
        template = f'{head}{begin}\n{make()}\n{end}{tail}'
    return template


def main(argv=None) -> int:
    """``python -m ddmr_twin.ros.interface [FILE] [--write]``: FILE with its tables regenerated."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ['--write']:
        argv = [str(Path(__file__).resolve().parents[2] / TABLE_FILE), *argv]
    if argv:
        with open(argv[0], encoding='utf-8') as stream:
            text = render_document(stream.read())
        if '--write' in argv[1:]:
            with open(argv[0], 'w', encoding='utf-8') as stream:
                stream.write(text)
            return 0
        print(text, end='')
        return 0
    for make in GENERATED.values():
        print(make() + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
