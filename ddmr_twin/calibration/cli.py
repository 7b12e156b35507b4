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
``python -m ddmr_twin replay`` and ``python -m ddmr_twin calibrate``.

``replay IN [--robot NAME|FILE] [--out OUT.mcap]`` recomputes the node's hardware-mode
estimates from a logged drive and prints the residual summary; ``calibrate IN [IN ...]
--robot NAME|FILE --fit KEY[,KEY...] --out calibrated.yaml`` fits robot parameters to one
or more logs and writes the robot file with the fitted values replaced (README, "Replay and
calibration").
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import sys
import time
from typing import Sequence

from ddmr_twin.arguments import ArgumentParser, number_list, output_file, real
from ddmr_twin.errors import ConfigError


def _path_exists(text: str) -> Path:
    path = Path(text).expanduser()
    if not path.exists():
        import argparse
        raise argparse.ArgumentTypeError(f'{text}: no such bag (a rosbag2 directory or a '
                                         '.mcap file)')
    return path


def _joints(text: str) -> tuple:
    import argparse
    parts = [p.strip() for p in text.split(',')]
    if len(parts) != 2 or not all(parts):
        raise argparse.ArgumentTypeError(f'{text!r}: expected two joint names, LEFT,RIGHT')
    return tuple(parts)


def _add_input_options(parser: ArgumentParser) -> None:
    from ddmr_twin.calibration.bag import DEFAULT_JOINTS
    parser.add_argument('--joints', type=_joints, default=DEFAULT_JOINTS, metavar='LEFT,RIGHT',
                        help='JointState names of the drive wheels (default '
                             f'{",".join(DEFAULT_JOINTS)})')
    parser.add_argument('--topic', default=None,
                        help='JointState topic (default /joint_states, or the only '
                             '*joint_states topic of the bag)')


def _add_parallel_options(parser: ArgumentParser) -> None:
    """--workers, --scheduler, --dashboard (:mod:`ddmr_twin.parallel`), with the bag rule."""
    from ddmr_twin.parallel import add_arguments
    add_arguments(parser, "the bags (or the forward method's windows): each reads its "
                          'share once and shares every model evaluation',
                  '; one bag: this process')
    parser.epilog = ((parser.epilog or '') + ' On a Dask cluster (--scheduler) the workers read '
                     'the bags: the paths must be readable by them, at the same absolute '
                     'path (a shared file system).').strip()


def _robot_source(text: str) -> tuple:
    """(RobotParameters, path of its YAML file) for a robot name or file."""
    from ddmr_twin.config import config_directory, load_robot
    robot = load_robot(text)
    path = Path(text)
    if not path.suffix and not path.exists():
        path = config_directory() / f'{text}.yaml'
    return robot, path


class _Progress:
    """One self-overwriting status line on a terminal's stderr; silent otherwise."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled and sys.stderr.isatty()
        self._last = 0.0

    def show(self, text: str, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if force or now - self._last > 0.1:
            self._last = now
            sys.stderr.write(f'\r\033[K{text}')
            sys.stderr.flush()

    def done(self) -> None:
        if self.enabled:
            sys.stderr.write('\r\033[K')
            sys.stderr.flush()


# --- replay ---------------------------------------------------------------------------

def replay_main(argv: Sequence[str]) -> int:
    """``replay``: the node's estimates recomputed from a bag; summary, optional new bag."""
    from ddmr_twin.calibration.bag import read_drive_log
    from ddmr_twin.calibration.replay import replay, replay_messages

    parser = ArgumentParser(
        prog='python -m ddmr_twin replay',
        description='Recompute the hardware-mode estimates of the node (odometry, measured '
                    'and model drive forces, residuals, loads, chassis forces) from the '
                    'wheel states of a bag, with the given robot parameters; print the '
                    'residual summary and optionally write them to a new bag.')
    parser.add_argument('bag', type=_path_exists, metavar='IN',
                        help='rosbag2 directory or .mcap file')
    parser.add_argument('--robot', default=None,
                        help='robot name in config/ or a robot YAML file (default: the robot '
                             'a ddmr_twin node recorded the bag with)')
    parser.add_argument('--out', default=None, metavar='OUT[.mcap]',
                        help='write the recomputed topics to this bag (a rosbag2 directory; '
                             'a trailing .mcap is dropped from its name)')
    parser.add_argument('--heading-deg', type=real('deg', at_least=-360.0, at_most=360.0),
                        default=0.0, help='initial heading theta_1i on the slope [deg]')
    parser.add_argument('--slope-deg', type=real('deg', at_least=-45.0, at_most=45.0),
                        default=None, help='primary slope theta_2p [deg] (default: robot file)')
    parser.add_argument('--json', action='store_true', help='print one JSON line')
    _add_input_options(parser)
    args = parser.parse_args(argv)
    out_dir = None
    if args.out is not None:
        out = Path(args.out).expanduser()
        if out.suffix == '.mcap':
            out = out.with_suffix('')
        if out.exists():
            parser.error(f'argument --out: {args.out}: exists already')
        if not out.parent.is_dir():
            parser.error(f'argument --out: {out.parent}: no such folder')
        out_dir = out
    log = read_drive_log(args.bag, args.joints, args.topic)
    if args.robot is None:
        from ddmr_twin.calibration.bag import recording_robot
        robot = recording_robot(log)
        if robot is None:
            parser.error('argument --robot: required (the bag does not record its robot)')
    else:
        robot, _ = _robot_source(args.robot)
    if args.slope_deg is not None:
        robot = robot.replace(**{'terrain.slope_primary': math.radians(args.slope_deg)})
    for warning in log.warnings:
        print(f'warning: {warning}', file=sys.stderr)
    result = replay(log, robot, math.radians(args.heading_deg))
    summary = result.summary()
    if out_dir is not None:
        from ddmr_twin.recording import BagWriter
        namespace = log.topic.rsplit('/joint_states', 1)[0] if log.topic.endswith(
            '/joint_states') else ''
        writer = BagWriter(out_dir.parent, out_dir.name, metadata={
            'robot_name': robot.name, 'source': str(args.bag), 'tool': 'ddmr_twin replay'})
        try:
            for topic, type_name, message, stamp in replay_messages(result, namespace):
                writer.write(topic, type_name, message, stamp)
        finally:
            writer.close()
        summary['out'] = str(out_dir)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f'replay of {args.bag} with {robot.name}: {summary["samples"]} samples, '
          f'{summary["duration"]:.1f} s')
    rms, mean = summary['residual_rms'], summary['residual_mean']
    print('  drive force residual (measured - model), while moving:')
    print(f'    left  RMS {rms[0]:8.2f} N   mean {mean[0]:+8.2f} N')
    print(f'    right RMS {rms[1]:8.2f} N   mean {mean[1]:+8.2f} N')
    peak, measured = summary['peak_model_force'], summary['peak_measured_force']
    print(f'  peak drive force, model    {peak[0]:8.1f} / {peak[1]:8.1f} N (left / right)')
    print(f'  peak drive force, measured {measured[0]:8.1f} / {measured[1]:8.1f} N')
    print(f'  smallest traction margin   {summary["min_traction_margin"]:8.3f}')
    if out_dir is not None:
        print(f'wrote {out_dir}')
    return 0


# --- calibrate ------------------------------------------------------------------------

def _per_bag(values, count: int, option: str, parser) -> list:
    if values is None:
        return [None] * count
    if len(values) == 1:
        return list(values) * count
    if len(values) != count:
        parser.error(f'argument {option}: {len(values)} values for {count} bags (give one, '
                     'or one per bag)')
    return list(values)


def load_datasets(paths, joints, topic, robot, options, slopes, headings, executor,
                  progress: _Progress, recorded_with=None):
    """
    Read and prepare every bag: here (a list of datasets), or on the Dask workers.

    With a distributed ``executor`` and work to share (several bags, or the forward method)
    the bags are read and kept on the workers
    (:class:`~ddmr_twin.calibration.remote.RemoteData`); otherwise here.
    """
    from ddmr_twin.calibration.remote import BagJob, load, read_and_prepare
    jobs = [BagJob(str(Path(p).resolve()) if executor is not None and executor.distributed
                   else str(p), joints, topic, robot, options, s, h, recorded_with)
            for p, s, h in zip(paths, slopes, headings)]
    if executor is not None and executor.distributed and \
            (len(jobs) > 1 or options.method == 'forward' or executor.scheduler):
        where = executor.scheduler or f'{executor.workers} local processes'
        progress.show(f'reading {len(jobs)} bags on the Dask workers ({where})', force=True)
        return load(executor, jobs, options.method)
    out = []
    for i, job in enumerate(jobs):
        progress.show(f'reading bag {i + 1}/{len(jobs)}: {job.path}', force=True)
        out.append(read_and_prepare(job))
    return out


def _format(value: float) -> str:
    if not math.isfinite(value):
        return '-'
    return f'{value:.6g}'


def calibrate_main(argv: Sequence[str]) -> int:
    """``calibrate``: fit robot parameters to logs; write the calibrated robot file."""
    from ddmr_twin.calibration.fit import calibrate, FitOptions, fit_parameters, METHODS
    from ddmr_twin.calibration.robot_file import calibrated_text

    parser = ArgumentParser(
        prog='python -m ddmr_twin calibrate',
        description='Fit robot parameters to logged drives (inverse: model vs measured drive '
                    'forces; forward: simulated vs measured wheel speeds over short '
                    'windows) and write the robot file with the fitted values replaced.')
    parser.add_argument('bags', type=_path_exists, nargs='+', metavar='IN',
                        help='rosbag2 directories or .mcap files (one fit over all)')
    parser.add_argument('--robot', required=True,
                        help='robot name in config/ or a robot YAML file: the initial values')
    parser.add_argument('--fit', required=True, metavar='KEY[,KEY...]',
                        help='robot-file keys under robot, dotted (drive_wheels.'
                             'rolling_resistance_left, body.yaw_inertia, ...), and '
                             'torque_scale_left/right')
    parser.add_argument('--method', choices=METHODS, default='inverse',
                        help='inverse (default) or forward')
    parser.add_argument('--out', type=output_file(('.yaml', '.yml')), required=True,
                        help='calibrated robot file to write')
    parser.add_argument('--report', type=output_file(('.png', '.pdf', '.svg')), default=None,
                        help='plot of measured vs model drive forces and the residuals')
    parser.add_argument('--json', action='store_true', help='print one JSON line')
    parser.add_argument('--slope-deg', type=number_list('deg', at_least=-45.0, at_most=45.0),
                        default=None, metavar='DEG[,DEG...]',
                        help='primary slope theta_2p per bag (one for all, or one per bag; '
                             'default: the robot file)')
    parser.add_argument('--heading-deg', type=number_list('deg', at_least=-360.0,
                                                          at_most=360.0),
                        default=None, metavar='DEG[,DEG...]',
                        help='initial heading theta_1i per bag [deg] (default 0)')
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
    parser.add_argument('--quiet', action='store_true', help='no progress line')
    _add_input_options(parser)
    _add_parallel_options(parser)
    args = parser.parse_args(argv)
    if args.workers is None and len(args.bags) == 1:
        args.workers = 1        # one bag: starting a cluster costs more than it saves
    robot, robot_path = _robot_source(args.robot)
    recorded_with = _robot_source(args.recorded_with)[0] if args.recorded_with else None
    keys = [k for k in args.fit.split(',') if k.strip()]
    try:
        fit_parameters(robot, keys)             # unknown keys fail before any bag is read
    except ConfigError as err:
        parser.error(f'argument --fit: {err}')
    slopes = [None if s is None else math.radians(s)
              for s in _per_bag(args.slope_deg, len(args.bags), '--slope-deg', parser)]
    headings = [0.0 if h is None else math.radians(h)
                for h in _per_bag(args.heading_deg, len(args.bags), '--heading-deg', parser)]
    options = FitOptions(method=args.method, smoothing_window=args.smoothing,
                         torque_source=args.torque_from, window=args.window)
    progress = _Progress(not args.quiet and not args.json)
    start = time.monotonic()
    from ddmr_twin.parallel import from_arguments
    with from_arguments(args, quiet=args.quiet) as executor:
        try:
            datasets = load_datasets(args.bags, args.joints, args.topic, robot, options,
                                     slopes, headings, executor, progress, recorded_with)
            read_time = time.monotonic() - start
            result = calibrate(datasets, robot, keys, options, progress=lambda n: progress.show(
                f'fitting: {n} model evaluations'))
        finally:
            progress.done()
        if not isinstance(datasets, list):
            summaries = datasets.summaries
            datasets = datasets.datasets() if args.report is not None else summaries
    elapsed = time.monotonic() - start
    calibrated = calibrated_text(robot_path, args.bags, result)
    args.out.write_text(calibrated, encoding='utf-8')
    from ddmr_twin.config import load_robot
    load_robot(args.out)                    # the file must load back like any robot file
    if args.report is not None:
        from ddmr_twin.calibration.report import draw_report
        draw_report(args.report, datasets, robot, result)
    for warning in result.warnings:
        print(f'warning: {warning}', file=sys.stderr)
    if args.json:
        out = result.as_dict()
        out.update({'robot': robot.name, 'out': str(args.out), 'seconds': elapsed,
                    'read_seconds': read_time,
                    'report': str(args.report) if args.report else None})
        print(json.dumps(out))
        return 0
    duration = sum(getattr(d, 'duration', None) or float(d.time[-1]) for d in datasets)
    print(f'calibrated {robot.name} from {len(datasets)} bag(s) ({duration:.1f} s, '
          f'{result.samples} samples used), method {result.method}: {result.evaluations} '
          f'model evaluations, {elapsed:.1f} s')
    width = max(len('parameter'), *(len(p.key) for p in result.parameters))
    print(f'  {"parameter":<{width}}  {"initial":>11}  {"fitted":>11}  95 % interval')
    for p in result.parameters:
        interval = f'[{_format(p.interval[0])}, {_format(p.interval[1])}]' \
            if math.isfinite(p.interval[0]) else 'no effect on these logs'
        if not p.identifiable:
            interval += ': not identifiable, unchanged'
        print(f'  {p.key:<{width}}  {_format(p.initial):>11}  {_format(p.fitted):>11}  '
              f'{interval}')
    unit = result.unit
    what = 'drive force' if result.method == 'inverse' else 'wheel speed'
    b, a = result.rms_before_per_wheel, result.rms_after_per_wheel
    print(f'  RMS residual ({what}, {unit}): before {result.rms_before:.4g} (left {b[0]:.4g}, '
          f'right {b[1]:.4g}), after {result.rms_after:.4g} (left {a[0]:.4g}, right '
          f'{a[1]:.4g})')
    print(f'wrote {args.out}' + (f' and {args.report}' if args.report else ''))
    return 0


__all__ = ['calibrate_main', 'load_datasets', 'replay_main']
