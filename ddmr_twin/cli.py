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
``python -m ddmr_twin <command>``: the offline entry point.

Commands (each imports only what it needs):

* ``simulate``  forward model from rest with constant wheel torques or forces
* ``trajectory`` a study trajectory of Table 5.3 through the inverse model
* ``robots``    list the robots shipped in config/
* ``study``     design studies of the thesis, Chapters 4-5 (``ddmr_twin.studies``)
* ``node``      the ROS 2 node (``ddmr_twin.twin_node``), arguments passed to rclpy
* ``demo``      the node in sim mode driven along the vineyard S-path (``ddmr_twin.demo``)
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
from typing import Sequence

from ddmr_twin.errors import DdmrError

# command -> (module, function, one-line help); the function takes the remaining argv
DELEGATED = {
    'study': ('ddmr_twin.studies.cli', 'main', 'design studies of thesis Chapters 4-5'),
    'node': ('ddmr_twin.twin_node', 'main', 'run the ROS 2 twin node (--ros-args ...)'),
    'demo': ('ddmr_twin.demo', 'main', 'sim node driven along the vineyard S-path'),
}


def _pair(text: str) -> tuple:
    try:
        left, right = (float(v) for v in text.split(','))
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r}: expected two numbers, LEFT,RIGHT') from None
    if not (math.isfinite(left) and math.isfinite(right)):
        raise argparse.ArgumentTypeError(f'{text!r}: values must be finite')
    return left, right


def _simulate_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='python -m ddmr_twin simulate',
        description='Run the forward model from rest with constant wheel torques or forces '
                    'and print the final state (pose of base_link in its start frame).')
    parser.add_argument('--robot', required=True,
                        help='robot name in config/ or path to a YAML file')
    drive = parser.add_mutually_exclusive_group(required=True)
    drive.add_argument('--wheel-torques', type=_pair, metavar='TL,TR',
                       help='constant wheel torques [N m], left,right')
    drive.add_argument('--wheel-forces', type=_pair, metavar='FL,FR',
                       help='constant drive forces F1,F2 [N] (torque / wheel radius)')
    parser.add_argument('--duration', type=float, required=True, help='simulated time [s]')
    parser.add_argument('--slope-deg', type=float, default=None,
                        help='primary slope theta_2p [deg] (default: the robot file)')
    parser.add_argument('--initial-heading-deg', type=float, default=0.0,
                        help='theta_1i [deg]: 0 = across the slope, downhill on the right; '
                             '90 = uphill')
    parser.add_argument('--caster-angles-deg', type=_pair, default=(0.0, 0.0),
                        metavar='C1,C2', help='initial caster angles theta_5,6 [deg]')
    parser.add_argument('--dt', type=float, default=1e-3, help='fixed step [s] (default 1 ms)')
    parser.add_argument('--method', default='rk4', choices=('rk4', 'heun', 'euler'))
    parser.add_argument('--json', action='store_true', help='print JSON')
    return parser


def simulate_command(argv: Sequence[str]) -> int:
    """``simulate``: the forward model from rest; prints the final state."""
    from ddmr_twin.config import load_robot
    from ddmr_twin.model import simulate

    parser = _simulate_parser()
    args = parser.parse_args(argv)
    if not (math.isfinite(args.duration) and args.duration >= 0.0):
        parser.error(f'--duration {args.duration}: must be finite and >= 0')
    robot = load_robot(args.robot)
    if args.slope_deg is not None:
        if not math.isfinite(args.slope_deg):
            parser.error('--slope-deg must be finite')
        robot = robot.replace(**{'terrain.slope_primary': math.radians(args.slope_deg)})
    if args.wheel_torques is not None:
        torques = args.wheel_torques
    else:
        torques = tuple(f * robot.drive_wheels.radius for f in args.wheel_forces)
    record = max(1, int(round(args.duration / args.dt)))
    result = simulate(robot, torques, args.duration, dt=args.dt, method=args.method,
                      initial_heading=math.radians(args.initial_heading_deg),
                      caster_angles=tuple(math.radians(a) for a in args.caster_angles_deg),
                      record_every=record)
    x, y, yaw = result.states.in_start_frame(-1)
    final = result.states.final()
    report = {'x': x, 'y': y, 'yaw': yaw, 'v': final.forward_speed, 'w': final.yaw_rate}
    if args.json:
        print(json.dumps({'final': report}))
    else:
        s = result.samples
        print(f'robot {robot.name}: {args.duration:g} s from rest, wheel torques '
              f'{torques[0]:g}, {torques[1]:g} N m, slope '
              f'{math.degrees(robot.terrain.slope_primary):g} deg, heading '
              f'{args.initial_heading_deg:g} deg')
        print(f'  final pose (start frame): x {x:.4f} m  y {y:.4f} m  yaw {yaw:.4f} rad')
        print(f'  forward speed {final.forward_speed:.4f} m/s  yaw rate {final.yaw_rate:.4f} '
              'rad/s')
        print(f'  casters theta5 {final.caster_angle_left:.4f} theta6 '
              f'{final.caster_angle_right:.4f} rad; drive energy {final.drive_energy:.1f} J')
        print('  loads N1..N4 ' + ' '.join(f'{v:.1f}' for v in s.normal_loads[-1]) + ' N')
    return 0


def trajectory_command(argv: Sequence[str]) -> int:
    """``trajectory``: a Table 5.3 trajectory through the inverse model; figures of merit."""
    from ddmr_twin.config import load_robot
    from ddmr_twin.model import inverse_dynamics, study_trajectory

    parser = argparse.ArgumentParser(
        prog='python -m ddmr_twin trajectory',
        description='Prescribe a study trajectory of Table 5.3 (1-5: the vineyard S-path on '
                    'level ground or a 5 deg slope, 6-7: turning on the spot) and print the '
                    'drive forces, energy and chassis loads it needs (inverse model).')
    parser.add_argument('--robot', default='archie_junior',
                        help='robot name in config/ or path to a YAML file')
    parser.add_argument('--trajectory', type=int, default=1, choices=range(1, 8),
                        metavar='N', help='Table 5.3 trajectory 1-7 (default 1)')
    parser.add_argument('--json', action='store_true', help='print JSON')
    args = parser.parse_args(argv)
    robot = load_robot(args.robot)
    motion, slope, heading = study_trajectory(args.trajectory)
    robot = robot.replace(**{'terrain.slope_primary': slope})
    result = inverse_dynamics(robot, motion, heading, record_every=100)
    fom = result.summary
    figures = {
        'robot': robot.name, 'trajectory': args.trajectory, 'duration': motion.duration,
        'peak_drive_force': fom.peak_drive_force, 'energy': fom.energy,
        'peak_shear_force': fom.peak_shear_force, 'peak_splay_force': fom.peak_splay_force,
        'min_traction_margin': fom.min_traction_margin,
    }
    if args.json:
        print(json.dumps(figures))
        return 0
    print(f'{robot.name} on trajectory {args.trajectory} of Table 5.3 '
          f'({motion.duration:g} s, slope {math.degrees(slope):g} deg, initial heading '
          f'{math.degrees(heading):g} deg), inverse model:')
    print(f'  peak drive force |F1|,|F2|  {fom.peak_drive_force:10.1f} N   '
          f'(left {fom.peak_drive_force_left:.1f}, right {fom.peak_drive_force_right:.1f})')
    print(f'  energy (3.79)               {fom.energy:10.1f} J')
    print(f'  peak chassis shear |F17|    {fom.peak_shear_force:10.1f} N')
    print(f'  peak chassis splay |F18|    {fom.peak_splay_force:10.1f} N   '
          f'(compression {fom.max_splay_force:.1f}, splay {fom.min_splay_force:.1f})')
    print(f'  minimum traction margin     {fom.min_traction_margin:10.3f}     '
          '(1 - |F| / (mu N); < 0: the drive wheels would slip)')
    print(f'  end pose  x {result.x[-1]:.3f} m  y {result.y[-1]:.3f} m  '
          f'heading {math.degrees(result.yaw[-1]):.1f} deg')
    return 0


def robots_command(argv: Sequence[str]) -> int:
    """``robots``: list the shipped robot files."""
    from ddmr_twin.config import available_robots, config_directory
    argparse.ArgumentParser(prog='python -m ddmr_twin robots').parse_args(argv)
    print(f'robots in {config_directory()}:')
    for name in available_robots():
        print(f'  {name}')
    return 0


LOCAL = {
    'simulate': (simulate_command, 'forward model from rest, constant wheel torques/forces'),
    'trajectory': (trajectory_command, 'figures of merit of a Table 5.3 trajectory'),
    'robots': (robots_command, 'list the robots shipped in config/'),
}


def _usage() -> str:
    lines = ['usage: python -m ddmr_twin <command> [options]', '', 'commands:']
    for name, (_, text) in LOCAL.items():
        lines.append(f'  {name:<9} {text}')
    for name, (_, _, text) in DELEGATED.items():
        lines.append(f'  {name:<9} {text}')
    lines.append('')
    lines.append('python -m ddmr_twin <command> --help shows the options of a command.')
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatch a command; errors of the package print one line and exit with status 2."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ('-h', '--help'):
        print(_usage())
        return 0 if argv else 2
    command, rest = argv[0], argv[1:]
    try:
        if command in LOCAL:
            return LOCAL[command][0](rest)
        if command in DELEGATED:
            module, function, _ = DELEGATED[command]
            return int(getattr(importlib.import_module(module), function)(rest) or 0)
    except DdmrError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    print(f'error: unknown command {command!r}\n\n{_usage()}', file=sys.stderr)
    return 2


if __name__ == '__main__':
    sys.exit(main())
