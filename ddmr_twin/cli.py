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
* ``can-emulator`` a simulated robot answering on a CAN bus (``ddmr_twin.drive.can.emulator_cli``)
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
from typing import Sequence

from ddmr_twin.arguments import ArgumentParser, pair, pop_debug, real, run_guarded, step_count
from ddmr_twin.progress import Progress

# command -> (module, function, one-line help); the function takes the remaining argv
DELEGATED = {
    'study': ('ddmr_twin.studies.cli', 'main', 'design studies of thesis Chapters 4-5'),
    'node': ('ddmr_twin.twin_node', 'main', 'run the ROS 2 twin node (--ros-args ...)'),
    'demo': ('ddmr_twin.demo', 'main', 'sim node driven along the vineyard S-path'),
    'log': ('ddmr_twin.recording.cli', 'main', 'MCAP bags: log info PATH, log recover IN OUT'),
    'can-emulator': ('ddmr_twin.drive.can.emulator_cli', 'main', 'a simulated robot on a CAN bus'),
    'replay': ('ddmr_twin.ros.replay_command', 'replay_main',
               'recompute the node estimates from a bag'),
    'calibrate': ('ddmr_twin.calibration.cli', 'calibrate_main',
                  'fit robot parameters to logged drives'),
    'calibrate-fleet': ('ddmr_twin.calibration.fleet', 'fleet_main',
                        'calibrate every robot of a fleet, on a Dask cluster'),
    'urdf': ('ddmr_twin.cli', 'urdf_main', 'URDF of a robot file'),
    'compile': ('ddmr_twin.precompile', 'main', 'fill the compile cache (an install step)'),
}
# commands that say so on one line when numba compiles (the node logs it itself)
NO_COMPILE_NOTICE = ('node', 'demo', 'compile')


# sane bounds of the options, with the reason the user sees when one is exceeded
MAX_WHEEL_TORQUE = 1.0e5        # [N m] beyond any wheel motor of a field robot
MAX_WHEEL_FORCE = 1.0e6         # [N]
MAX_DURATION = 1.0e6            # [s] about 11 days simulated
MAX_STEPS = 100_000_000         # a few minutes of compiled RK4 on one core


def urdf_main(argv) -> int:
    """``python -m ddmr_twin urdf --robot NAME [-o FILE]``: write the URDF (default stdout)."""
    from ddmr_twin.arguments import output_file
    from ddmr_twin.config import load_robot
    from ddmr_twin.ros.robot_description import urdf_from_robot
    parser = ArgumentParser(
        prog='python -m ddmr_twin urdf',
        description='Write a URDF generated from a robot file (chassis, drive wheels, caster '
                    'swivel and wheel joints, contact and king pin frames, inertias) for '
                    'robot_state_publisher.')
    parser.add_argument('--robot', required=True, help='robot of config/ (name or YAML path)')
    parser.add_argument('-o', '--output', type=output_file(('.urdf', '.xml')),
                        help='output file (default: stdout)')
    args = parser.parse_args(list(argv))
    text = urdf_from_robot(load_robot(args.robot))
    if args.output is None:
        print(text, end='')
    else:
        args.output.write_text(text, encoding='utf-8')
    return 0


def _simulate_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog='python -m ddmr_twin simulate',
        description='Run the forward model from rest with constant wheel torques or forces '
                    'and print the final state (pose of base_link in its start frame).')
    parser.add_argument('--robot', required=True,
                        help='robot name in config/ or path to a YAML file')
    drive = parser.add_mutually_exclusive_group(required=True)
    drive.add_argument('--wheel-torques', metavar='TL,TR',
                       type=pair('N m', at_least=-MAX_WHEEL_TORQUE, at_most=MAX_WHEEL_TORQUE),
                       help='constant wheel torques [N m], left,right (e.g. -100,-100)')
    drive.add_argument('--wheel-forces', metavar='FL,FR',
                       type=pair('N', at_least=-MAX_WHEEL_FORCE, at_most=MAX_WHEEL_FORCE),
                       help='constant drive forces F1,F2 [N] (torque / wheel radius)')
    parser.add_argument('--duration', required=True,
                        type=real('s', above=0.0, at_most=MAX_DURATION),
                        help='simulated time [s]')
    parser.add_argument('--slope-deg', default=None,
                        type=real('deg', at_least=-45.0, at_most=45.0,
                                  why='the model holds up to 45 deg'),
                        help='primary slope theta_2p [deg], -45 to 45 (default: the robot file)')
    parser.add_argument('--initial-heading-deg', default=0.0,
                        type=real('deg', at_least=-360.0, at_most=360.0),
                        help='theta_1i [deg]: 0 = across the slope, downhill on the right; '
                             '90 = uphill')
    parser.add_argument('--caster-angles-deg', default=(0.0, 0.0), metavar='C1,C2',
                        type=pair('deg', at_least=-360.0, at_most=360.0),
                        help='initial caster angles theta_5,6 [deg]')
    parser.add_argument('--dt', default=1e-3, type=real('s', above=0.0, at_most=0.1),
                        help='fixed step [s] (default 1 ms, at most 0.1 s)')
    parser.add_argument('--method', default='rk4', choices=('rk4', 'heun', 'euler'))
    parser.add_argument('--json', action='store_true', help='print JSON')
    return parser


def simulate_command(argv: Sequence[str]) -> int:
    """``simulate``: the forward model from rest; prints the final state."""
    from ddmr_twin.config import load_robot
    from ddmr_twin.model import simulate

    parser = _simulate_parser()
    args = parser.parse_args(argv)
    try:
        steps = step_count(args.duration, args.dt, limit=MAX_STEPS)
    except ValueError as err:
        parser.error(f'argument --duration/--dt: {err}')
    robot = load_robot(args.robot)
    if args.slope_deg is not None:
        robot = robot.replace(**{'terrain.slope_primary': math.radians(args.slope_deg)})
    if args.wheel_torques is not None:
        torques = args.wheel_torques
    else:
        torques = tuple(f * robot.drive_wheels.radius for f in args.wheel_forces)
    result = simulate(robot, torques, args.duration, dt=args.dt, method=args.method,
                      initial_heading=math.radians(args.initial_heading_deg),
                      caster_angles=tuple(math.radians(a) for a in args.caster_angles_deg),
                      record_every=steps, progress=Progress('simulate'))
    x, y, yaw = (v + 0.0 for v in result.states.in_start_frame(-1))
    final = result.states.final()
    report = {'x': x, 'y': y, 'yaw': yaw, 'v': final.forward_speed + 0.0,
              'w': final.yaw_rate + 0.0}
    if args.json:
        print(json.dumps({'final': report}))
    else:
        s = result.samples
        print(f'robot {robot.name}: {args.duration:g} s from rest, wheel torques '
              f'{_g(torques[0])}, {_g(torques[1])} N m, slope '
              f'{_g(math.degrees(robot.terrain.slope_primary))} deg, heading '
              f'{_g(args.initial_heading_deg)} deg')
        print(f'  final pose (start frame): x {_f(x, 4)} m  y {_f(y, 4)} m  yaw {_f(yaw, 4)} '
              'rad')
        print(f'  forward speed {_f(final.forward_speed, 4)} m/s  yaw rate '
              f'{_f(final.yaw_rate, 4)} rad/s')
        print(f'  casters theta5 {_f(final.caster_angle_left, 4)} theta6 '
              f'{_f(final.caster_angle_right, 4)} rad; drive energy '
              f'{_f(final.drive_energy, 1)} J')
        print('  loads N1..N4 ' + ' '.join(_f(v, 1) for v in s.normal_loads[-1]) + ' N')
    return 0


def _f(value: float, digits: int) -> str:
    """``value`` with ``digits`` decimals, never ``-0.0``."""
    text = f'{value:.{digits}f}'
    return text[1:] if text.startswith('-') and float(text) == 0.0 else text


def _g(value: float) -> str:
    return f'{value + 0.0:g}'


def trajectory_command(argv: Sequence[str]) -> int:
    """``trajectory``: a Table 5.3 trajectory through the inverse model; figures of merit."""
    from ddmr_twin.config import load_robot
    from ddmr_twin.model import inverse_dynamics, study_trajectory

    parser = ArgumentParser(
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
    print(f'  end pose  x {_f(result.x[-1], 3)} m  y {_f(result.y[-1], 3)} m  '
          f'heading {_f(math.degrees(result.yaw[-1]), 1)} deg')
    return 0


def robots_command(argv: Sequence[str]) -> int:
    """``robots``: list the shipped robot files."""
    from ddmr_twin.config import available_robots, config_directory
    ArgumentParser(prog='python -m ddmr_twin robots',
                   description='List the robots shipped in config/.').parse_args(argv)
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


def _dispatch(argv: list) -> int:
    if not argv or argv[0] in ('-h', '--help'):
        print(_usage())
        return 0 if argv else 2
    command, rest = argv[0], argv[1:]
    if command in (LOCAL.keys() | DELEGATED.keys()) and command not in NO_COMPILE_NOTICE:
        from ddmr_twin.model._jit import compile_notice
        from ddmr_twin.precompile import NOTICE
        with compile_notice(f'{command}: {NOTICE}'):
            return _run(command, rest)
    return _run(command, rest)


def _run(command: str, rest: list) -> int:
    if command in LOCAL:
        return LOCAL[command][0](rest)
    if command in DELEGATED:
        module, function, _ = DELEGATED[command]
        return int(getattr(importlib.import_module(module), function)(rest) or 0)
    print(f'error: unknown command {command!r}\n'
          f'python -m ddmr_twin --help lists the commands', file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """
    Dispatch a command behind the guard of :func:`ddmr_twin.arguments.run_guarded`.

    Bad input prints one ``error:`` line and returns 2, Ctrl-C returns 130, a closed pipe
    is quiet; ``--debug`` (anywhere before ``--ros-args``) adds the traceback.
    """
    argv, debug = pop_debug(sys.argv[1:] if argv is None else argv)
    return run_guarded(_dispatch, argv, debug=debug)


if __name__ == '__main__':
    sys.exit(main())
