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
The command-line options that ``calibrate``, ``calibrate-fleet`` and ``replay`` share.

Written once here: the inputs (``--joints``, ``--topic``), the executor (``--workers``,
``--scheduler``, ``--dashboard``), the robot and what to fit, the fit's numerical options
and the terrain. ``calibrate`` takes the slope and heading per bag (one value for all, or
one per bag); ``calibrate-fleet`` one value for every bag of every robot.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ddmr_twin.arguments import ArgumentParser, number_list, real
from ddmr_twin.errors import ConfigError

SLOPE_RANGE = (-45.0, 45.0)         # [deg] theta_2p
HEADING_RANGE = (-360.0, 360.0)     # [deg] theta_1i


def path_exists(text: str) -> Path:
    """Type: an existing bag (a rosbag2 directory or a ``.mcap`` file)."""
    path = Path(text).expanduser()
    if not path.exists():
        raise argparse.ArgumentTypeError(f'{text}: no such bag (a rosbag2 directory or a '
                                         '.mcap file)')
    return path


def joint_pair(text: str) -> tuple:
    """Type: ``LEFT,RIGHT`` joint names."""
    parts = [p.strip() for p in text.split(',')]
    if len(parts) != 2 or not all(parts):
        raise argparse.ArgumentTypeError(f'{text!r}: expected two joint names, LEFT,RIGHT')
    return tuple(parts)


def add_input_options(parser: ArgumentParser) -> None:
    """``--joints`` and ``--topic``: which JointState messages of a bag are read."""
    from ddmr_twin.calibration.bag import DEFAULT_JOINTS
    parser.add_argument('--joints', type=joint_pair, default=DEFAULT_JOINTS,
                        metavar='LEFT,RIGHT', help='JointState names of the drive wheels '
                                                   f'(default {",".join(DEFAULT_JOINTS)})')
    parser.add_argument('--topic', default=None,
                        help='JointState topic (default /joint_states, or the only '
                             '*joint_states topic of the bag)')


def add_parallel_options(parser: ArgumentParser) -> None:
    """--workers, --scheduler, --dashboard (:mod:`ddmr_twin.parallel`), with the bag rule."""
    from ddmr_twin.parallel import add_arguments
    add_arguments(parser, "the bags (or the forward method's windows): each reads its "
                          'share once and shares every model evaluation',
                  '; one bag: this process')
    parser.epilog = ((parser.epilog or '') + ' On a Dask cluster (--scheduler) the workers read '
                     'the bags: the paths must be readable by them, at the same absolute '
                     'path (a shared file system).').strip()


def add_fit_options(parser: ArgumentParser, *, per_bag: bool, initial: str,
                    skip_bad: str) -> None:
    """
    Add the options of a fit: robot, keys, method, terrain, torque source, numerics, progress.

    ``per_bag``: ``--slope-deg`` / ``--heading-deg`` take a value per bag (``calibrate``),
    else one value for every bag. ``initial`` and ``skip_bad`` end the help of ``--robot``
    and ``--skip-bad``. Also adds :func:`add_input_options` and :func:`add_parallel_options`.
    """
    from ddmr_twin.calibration.fit import METHODS
    parser.add_argument('--robot', required=True,
                        help=f'robot name in config/ or a robot YAML file: {initial}')
    parser.add_argument('--fit', required=True, metavar='KEY[,KEY...]',
                        help='robot-file keys under robot, dotted (drive_wheels.'
                             'rolling_resistance_left, body.yaw_inertia, ...), and '
                             'torque_scale_left/right')
    parser.add_argument('--method', choices=METHODS, default='inverse',
                        help='inverse (default) or forward')
    each = 'per bag (one for all, or one per bag; ' if per_bag else 'of every bag ('
    if per_bag:
        slope = number_list('deg', at_least=SLOPE_RANGE[0], at_most=SLOPE_RANGE[1])
        heading = number_list('deg', at_least=HEADING_RANGE[0], at_most=HEADING_RANGE[1])
        metavar = 'DEG[,DEG...]'
    else:
        slope = real('deg', at_least=SLOPE_RANGE[0], at_most=SLOPE_RANGE[1])
        heading = real('deg', at_least=HEADING_RANGE[0], at_most=HEADING_RANGE[1])
        metavar = 'DEG'
    parser.add_argument('--slope-deg', type=slope, default=None, metavar=metavar,
                        help=f'primary slope theta_2p [deg] {each}default: what a ddmr_twin '
                             'recording says, else the robot file)')
    parser.add_argument('--heading-deg', type=heading, default=None, metavar=metavar,
                        help=f'initial heading theta_1i [deg] {each}default: what a '
                             'ddmr_twin recording says, else 0)')
    parser.add_argument('--torque-from', choices=('auto', 'effort', 'current'),
                        default='auto', help='measured torque: JointState effort or rebuilt '
                                             'from motor current (auto: current if logged)')
    parser.add_argument('--recorded-with', default=None, metavar='NAME|FILE',
                        help='robot file the recording node ran with: its motor section '
                             'turned current into the logged effort (default: the robot the '
                             'bag records, else --robot); '
                             'used to recover currents from effort with --torque-from current')
    parser.add_argument('--smoothing', type=real('s', above=0.0, at_most=10.0), default=0.3,
                        help='Savitzky-Golay window [s] (default 0.3)')
    parser.add_argument('--window', type=real('s', above=0.0, at_most=60.0), default=2.0,
                        help='forward method: shooting window [s] (default 2)')
    parser.add_argument('--quiet', action='store_true',
                        help='no progress (a line that overwrites itself on a terminal, else '
                             'a line every 5 s on stderr)')
    parser.add_argument('--skip-bad', action='store_true',
                        help='leave out a bag that cannot be read or used, with a warning '
                             f'(default: {skip_bad})')
    add_input_options(parser)
    add_parallel_options(parser)


def robot_source(text: str) -> tuple:
    """(RobotParameters, path of its YAML file) for a robot name or file."""
    from ddmr_twin.config import config_directory, load_robot
    robot = load_robot(text)
    path = Path(text)
    if not path.suffix and not path.exists():
        path = config_directory() / f'{text}.yaml'
    return robot, path


def fit_setup(parser: ArgumentParser, args) -> tuple:
    """
    (robot, robot file, recording robot, keys, FitOptions) from parsed fit options.

    Unknown keys are a usage error (exit 2) before any bag is read.
    """
    from ddmr_twin.calibration.fit import FitOptions, fit_parameters
    robot, robot_path = robot_source(args.robot)
    recorded_with = robot_source(args.recorded_with)[0] if args.recorded_with else None
    keys = [k for k in args.fit.split(',') if k.strip()]
    try:
        fit_parameters(robot, keys)
    except ConfigError as err:
        parser.error(f'argument --fit: {err}')
    options = FitOptions(method=args.method, smoothing_window=args.smoothing,
                         torque_source=args.torque_from, window=args.window)
    return robot, robot_path, recorded_with, keys, options


def radians_or_none(degrees):
    """``degrees`` in radians, None kept (an option left at its default)."""
    return None if degrees is None else math.radians(degrees)


__all__ = ['add_fit_options', 'add_input_options', 'add_parallel_options', 'fit_setup',
           'joint_pair', 'path_exists', 'radians_or_none', 'robot_source']
