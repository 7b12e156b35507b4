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
``python -m ddmr_twin demo``: the twin node in sim mode driven along the vineyard S-path.

The node (:class:`~ddmr_twin.twin_node.TwinNode`) and a small driver node share one
process and one executor; the driver publishes real ``geometry_msgs/TwistStamped`` on
``cmd_vel`` at 50 Hz with the S-path's (v3, theta_1 dot) of Sec. 5.2
(:func:`ddmr_twin.model.s_path`) and listens to ``odom`` and the force topics. The physics
runs on the wall clock, so the path takes its full 160 s unless ``--duration`` cuts it.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from typing import Sequence

from ddmr_twin.arguments import ArgumentParser, integer, real

COMMAND_RATE = 50.0     # [Hz]
MAX_DURATION = 160.0    # [s] the S-path of Sec. 5.2
SATURATED = 0.995       # a drive force this close to the motors' limit is saturated
SPEED_TOLERANCE = 0.2   # a speed 20 % below the command is "not following"


def _parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog='python -m ddmr_twin demo',
        description='Run the twin node in sim mode and drive it along the vineyard S-path '
                    '(real time; the full path takes 160 s).')
    parser.add_argument('--robot', default='archie_junior',
                        help='robot of config/ or a YAML path (default: archie_junior)')
    parser.add_argument('--duration', default=None,
                        type=real('s', above=0.0, at_most=MAX_DURATION),
                        help='stop after this many seconds [s] (default: the whole path, '
                             f'{MAX_DURATION:g} s)')
    parser.add_argument('--slope-deg', default=0.0,
                        type=real('deg', at_least=-45.0, at_most=45.0,
                                  why='the model holds up to 45 deg'),
                        help='primary slope theta_2p of the plane [deg], -45 to 45 (default 0)')
    parser.add_argument('--heading-deg', default=0.0,
                        type=real('deg', at_least=-360.0, at_most=360.0),
                        help='initial heading theta_1i on the plane [deg] (default 0)')
    parser.add_argument('--foxglove', action='store_true',
                        help='serve the node to the Foxglove app (WebSocket on this machine, '
                             'see --foxglove-port); prints the URL to open')
    parser.add_argument('--foxglove-port', default=8765,
                        type=integer(at_least=0, at_most=65535),
                        help='port of the Foxglove server (default 8765; 0: a free port)')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; returns the exit status (2 on bad input, 130 on Ctrl-C)."""
    args = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

    from geometry_msgs.msg import TwistStamped, Vector3Stamped, WrenchStamped
    from nav_msgs.msg import Odometry
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from ddmr_twin.config import load_robot
    from ddmr_twin.model import s_path
    from ddmr_twin.twin_node import TwinNode

    robot = load_robot(args.robot)          # fails early and clearly on a bad name
    path = s_path(dt=1.0 / COMMAND_RATE)
    duration = path.duration if args.duration is None else min(args.duration, path.duration)
    context = rclpy.Context()
    # no rclpy signal handlers: Ctrl-C raises KeyboardInterrupt here, and the twin's threads
    # stop (destroy_node) before the context is shut down
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    parameters = [Parameter('robot_preset', value=args.robot),
                  Parameter('sim.slope_primary', value=math.radians(args.slope_deg)),
                  Parameter('sim.initial_heading', value=math.radians(args.heading_deg)),
                  Parameter('enable_odom_tf', value=False),
                  # the S-path ramps at 0.1 m/s^2 and 0.01 rad/s^2: leave it room
                  Parameter('linear.x.max_acceleration', value=0.5),
                  Parameter('angular.z.max_acceleration', value=0.5)]
    if args.foxglove:
        parameters += [Parameter('foxglove.enabled', value=True),
                       Parameter('foxglove.port', value=args.foxglove_port)]
    twin = TwinNode(context=context, parameter_overrides=parameters)
    driver = rclpy.create_node('ddmr_twin_demo_driver', context=context)
    executor = SingleThreadedExecutor(context=context)
    state = {'odom': None, 'peak_force': 0.0, 'min_margin': math.inf, 'margin': math.nan,
             'force': (0.0, 0.0), 'energy': 0.0, 'max_force': max_drive_force(robot),
             'force_samples': 0, 'saturated': 0, 'margin_samples': 0, 'slipping': 0,
             'command': 0.0, 'shortfall': (0.0, 0.0, 0.0)}

    def on_odom(message):
        state['odom'] = message
        commanded, actual = state['command'], message.twist.twist.linear.x
        if abs(commanded) > 0.05 and abs(commanded) - abs(actual) > state['shortfall'][0]:
            state['shortfall'] = (abs(commanded) - abs(actual), commanded, actual)

    def on_wheel(side):
        def store(message):
            force = abs(message.wrench.force.x)
            state['peak_force'] = max(state['peak_force'], force)
            state['force_samples'] += 1
            if force >= SATURATED * state['max_force']:
                state['saturated'] += 1
            forces = list(state['force'])
            forces[side] = message.wrench.force.x
            state['force'] = tuple(forces)
        return store

    def on_margin(message):
        state['margin'] = message.vector.z
        state['min_margin'] = min(state['min_margin'], message.vector.z)
        state['margin_samples'] += 1
        if message.vector.z < 0.0:
            state['slipping'] += 1

    def on_energy(message):
        state['energy'] = message.vector.y

    status = 0
    try:
        print(f'starting the twin ({robot.name}, sim mode; compiling the model on first use)',
              flush=True)
        if not twin.startup():
            print(f'error: {twin.configure_error}', file=sys.stderr)
            return 2
        executor.add_node(twin)
        executor.add_node(driver)
        if args.foxglove:
            _print_foxglove(twin)
        publisher = driver.create_publisher(TwistStamped, 'cmd_vel', 10)
        driver.create_subscription(Odometry, 'odom', on_odom, 10)
        driver.create_subscription(WrenchStamped, 'ddmr_twin/wheel_left/wrench', on_wheel(0),
                                   10)
        driver.create_subscription(WrenchStamped, 'ddmr_twin/wheel_right/wrench',
                                   on_wheel(1), 10)
        driver.create_subscription(Vector3Stamped, 'ddmr_twin/traction_margin', on_margin, 10)
        driver.create_subscription(Vector3Stamped, 'ddmr_twin/energy', on_energy, 10)
        tty = sys.stdout.isatty()
        print(f'driving the vineyard S-path for {duration:.0f} s (real time)', flush=True)
        start = time.monotonic()
        next_print = start

        def send():
            elapsed = time.monotonic() - start
            index = min(int(round(2 * elapsed * COMMAND_RATE)), path.speed.size - 1)
            message = TwistStamped()
            message.header.stamp = driver.get_clock().now().to_msg()
            message.twist.linear.x = float(path.speed[index])
            state['command'] = message.twist.linear.x
            message.twist.angular.z = float(path.yaw_rate[index])
            publisher.publish(message)

        driver.create_timer(1.0 / COMMAND_RATE, send)
        while time.monotonic() - start < duration:
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if now >= next_print and state['odom'] is not None:
                next_print += 1.0
                line = _summary_line(now - start, state)
                print(('\r' + line + '\x1b[K') if tty else line, end='' if tty else '\n',
                      flush=True)
        if tty:
            print()
        _final_summary(time.monotonic() - start, state, twin)
    except (KeyboardInterrupt, ExternalShutdownException):
        print('\ninterrupted', file=sys.stderr)
        status = 130
    finally:
        executor.shutdown(timeout_sec=1.0)
        driver.destroy_node()
        twin.destroy_node()
        rclpy.try_shutdown(context=context)
    return status


def _print_foxglove(twin) -> None:
    stream = twin.foxglove.stream
    if stream is None:
        print(f'warning: no Foxglove server: {twin.foxglove.error}', file=sys.stderr)
        return
    url = stream.url.replace('ws://127.0.0.1:', 'ws://localhost:')
    print(f'Foxglove: open the Foxglove app, Open connection, Foxglove WebSocket, {url}; '
          'then Layouts, Import from file: config/foxglove_layout.json', flush=True)


def _pose(odom) -> tuple:
    """(x, y [m], yaw [deg]) rounded for printing: 3, 3 and 1 decimals, never -0.0."""
    q = odom.pose.pose.orientation
    return (_nz(odom.pose.pose.position.x, 3), _nz(odom.pose.pose.position.y, 3),
            _nz(math.degrees(2 * math.atan2(q.z, q.w)), 1))


def _nz(value: float, digits: int) -> float:
    """``value`` rounded to ``digits`` decimals, with -0.0 made 0.0 (for printing)."""
    return round(value, digits) + 0.0


def _summary_line(elapsed: float, state: dict) -> str:
    x, y, yaw = _pose(state['odom'])
    return (f't {elapsed:6.1f} s  pose x {x:7.3f} m y {y:7.3f} m yaw {yaw:7.1f}'
            f' deg  v {_nz(state["odom"].twist.twist.linear.x, 3):5.3f} m/s  drive force '
            f'{_nz(state["force"][0], 1):7.1f} / {_nz(state["force"][1], 1):7.1f} N (peak '
            f'{state["peak_force"]:.1f})  traction margin {_nz(state["margin"], 3):.3f}')


def _final_summary(elapsed: float, state: dict, twin) -> None:
    if state['odom'] is None:
        print('no odometry received')
        return
    x, y, yaw = _pose(state['odom'])
    stats = twin.gate.statistics
    print(f'done after {elapsed:.1f} s: final pose x {x:.3f} m, y {y:.3f} m, yaw '
          f'{yaw:.1f} deg')
    print(f'  peak drive force {state["peak_force"]:.1f} N, smallest traction margin '
          f'{_nz(state["min_margin"], 3):.3f}, electrical energy {state["energy"]:.0f} J')
    print(f'  cmd_vel: {stats.accepted} accepted, {stats.rejected} rejected, '
          f'{stats.clamped} clamped')
    for line in verdict(state):
        print(f'  {line}')


def max_drive_force(robot) -> float:
    """Largest drive force |F1|, |F2| the motors give [N]: peak wheel torque / r1."""
    return robot.motor.wheel_peak_torque / robot.drive_wheels.radius


def verdict(state: dict) -> list:
    """In words: did the motors saturate, did the wheels slip, did the speed keep up."""
    lines = []
    if state['saturated']:
        share = 100.0 * state['saturated'] / max(1, state['force_samples'])
        lines.append(f'the motors SATURATED: drive force at their limit of '
                     f'{state["max_force"]:.0f} N in {share:.0f} % of the samples')
    if state['slipping']:
        share = 100.0 * state['slipping'] / max(1, state['margin_samples'])
        lines.append(f'the drive wheels SLIPPED: drive force above mu N (traction margin '
                     f'< 0) in {share:.0f} % of the samples')
    gap, commanded, actual = state['shortfall']
    if gap > SPEED_TOLERANCE * abs(commanded):
        lines.append(f'the robot could not follow the path: speed {_f(actual, 3)} m/s '
                     f'against {_f(commanded, 3)} m/s commanded')
    if not lines:
        lines.append('the motors stayed below their limit, the wheels did not slip and the '
                     'speed followed the command')
    return lines


def _f(value: float, digits: int) -> str:
    return f'{_nz(value, digits):.{digits}f}'


if __name__ == '__main__':
    sys.exit(main())
