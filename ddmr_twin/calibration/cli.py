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

from ddmr_twin.arguments import ArgumentParser, integer, number_list, output_file, real
from ddmr_twin.errors import CalibrationError, ConfigError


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
    """
    Progress on stderr: one self-overwriting line on a terminal, else a line every few s.

    A batch job's log (stderr not a terminal) gets a plain line every ``PERIOD`` seconds
    with the total and an estimate of the remaining time, so a long run shows it is alive.
    """

    PERIOD = 5.0                # [s] between lines on a non-terminal stderr

    def __init__(self, enabled: bool, stream=None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.terminal = enabled and self.stream.isatty()
        self._last = 0.0
        self._last_line = time.monotonic()
        self._started = time.monotonic()
        self._phase = None

    def step(self, phase: str, done: int, total: int, what: str = '') -> None:
        """Report ``done`` of ``total`` (at most) in ``phase``; estimate the rest."""
        now = time.monotonic()
        if phase != self._phase:
            self._phase, self._phase_start = phase, now
        elapsed = now - self._phase_start
        remaining = ''
        if done > 0 and total > done:
            remaining = f', about {elapsed / done * (total - done):.0f} s left at most' \
                if phase == 'fitting' else f', about {elapsed / done * (total - done):.0f} s left'
        self.show(f'{phase}: {done}/{total}{" " + what if what else ""} '
                  f'({elapsed:.0f} s{remaining})')

    def show(self, text: str, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if self.terminal:
            if force or now - self._last > 0.1:
                self._last = now
                self.stream.write(f'\r\033[K{text}')
                self.stream.flush()
        elif now - self._last_line >= self.PERIOD:
            self._last_line = now
            self.stream.write(f'progress: {text}\n')
            self.stream.flush()

    def done(self) -> None:
        if self.terminal:
            self.stream.write('\r\033[K')
            self.stream.flush()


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
                        default=None, help='initial heading theta_1i on the slope [deg] '
                                           '(default: what a ddmr_twin recording says, else 0)')
    parser.add_argument('--slope-deg', type=real('deg', at_least=-45.0, at_most=45.0),
                        default=None, help='primary slope theta_2p [deg] (default: what a '
                                           'ddmr_twin recording says, else the robot file)')
    parser.add_argument('--json', action='store_true', help='print one JSON line')
    parser.add_argument('--foxglove', action='store_true',
                        help='stream the recomputed topics, force arrows and TF to the Foxglove '
                             'app (WebSocket on 127.0.0.1) at the pace of the bag, starting when '
                             'a client subscribes; the timeline follows the bag')
    parser.add_argument('--rate', type=real('', above=0.0, at_most=1000.0), default=1.0,
                        help='with --foxglove: times real time (default 1)')
    parser.add_argument('--foxglove-port', type=integer(at_least=0, at_most=65535),
                        default=8765,
                        help='with --foxglove: port (default 8765; 0: a free port)')
    _add_input_options(parser)
    args = parser.parse_args(argv)
    if not args.foxglove and (args.rate != 1.0 or args.foxglove_port != 8765):
        parser.error('argument --rate/--foxglove-port: only with --foxglove')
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
    from ddmr_twin.calibration.fit import resolve_terrain
    primary, secondary, heading, terrain = resolve_terrain(
        log, robot, None if args.slope_deg is None else math.radians(args.slope_deg), None,
        None if args.heading_deg is None else math.radians(args.heading_deg))
    changes = {key: value for key, value in (('terrain.slope_primary', primary),
                                             ('terrain.slope_secondary', secondary))
               if value is not None}
    if changes:
        robot = robot.replace(**changes)
    for warning in log.warnings:
        print(f'warning: {warning}', file=sys.stderr)
    result = replay(log, robot, heading)
    summary = result.summary()
    summary['terrain'] = terrain
    if out_dir is not None:
        from ddmr_twin.arguments import will_create
        from ddmr_twin.recording import BagWriter
        will_create(out_dir)            # removed again if the command fails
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
    if args.foxglove:
        from ddmr_twin.calibration.live import stream_replay
        namespace = log.topic.rsplit('/joint_states', 1)[0] if log.topic.endswith(
            '/joint_states') else ''
        try:
            rows = stream_replay(result, namespace, port=args.foxglove_port, rate=args.rate,
                                 on_ready=lambda text: print(text, flush=True))
        except KeyboardInterrupt:
            print('interrupted', file=sys.stderr)
            return 130
        except (ImportError, RuntimeError) as err:
            print(f'error: Foxglove server: {err}', file=sys.stderr)
            return 2
        print(f'streamed {rows} rows to Foxglove', flush=True)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f'replay of {args.bag} with {robot.name}: {summary["samples"]} samples, '
          f'{summary["duration"]:.1f} s; {terrain}')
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
                  progress: _Progress, recorded_with=None, skip_bad: bool = False,
                  skipped: list | None = None):
    """
    Read and prepare every bag: here (a list of datasets), or on the Dask workers.

    With a distributed ``executor`` and work to share (several bags, or the forward method)
    the bags are read and kept on the workers
    (:class:`~ddmr_twin.calibration.remote.RemoteData`); otherwise here. ``skip_bad``: a
    bag that cannot be read or prepared (here or on its worker) is left out with its reason
    added to ``skipped``; without it the first bad bag stops the run (the default: strict).
    """
    from ddmr_twin.calibration.remote import BagJob, load, read_and_prepare
    from ddmr_twin.errors import LogError
    jobs = [BagJob(str(Path(p).resolve()) if executor is not None and executor.distributed
                   else str(p), joints, topic, robot, options, s, h, recorded_with)
            for p, s, h in zip(paths, slopes, headings)]
    if executor is not None and executor.distributed and \
            (len(jobs) > 1 or options.method == 'forward' or executor.scheduler):
        where = executor.scheduler or f'{executor.workers} local processes'
        progress.show(f'reading {len(jobs)} bags on the Dask workers ({where})', force=True)
        data = load(executor, jobs, options.method, skip_bad,
                    lambda done, total, path: progress.step('reading bags', done, total, path))
        if skipped is not None:
            skipped.extend(f'{path}: skipped (--skip-bad): {why}'
                           for path, why in data.skipped)
        return data
    out = []
    for i, job in enumerate(jobs):
        progress.step('reading bags', i, len(jobs), job.path)
        try:
            out.append(read_and_prepare(job))
        except (LogError, CalibrationError) as err:
            if not skip_bad:
                raise
            if skipped is not None:
                skipped.append(f'{job.path}: skipped (--skip-bad): {err}')
    return out


def _skipped(bag, skipped: list) -> bool:
    """Tell whether ``bag`` is one of the ``skipped`` lines of :func:`load_datasets`."""
    names = {f'{bag}: skipped', f'{Path(bag).resolve()}: skipped'}
    return any(line.startswith(name) for line in skipped for name in names)


def _format(value: float) -> str:
    if not math.isfinite(value):
        return '-'
    return f'{value:.6g}'


def calibrate_main(argv: Sequence[str]) -> int:
    """``calibrate``: fit robot parameters to logs; write the calibrated robot file."""
    from ddmr_twin.calibration.fit import calibrate, FitOptions, fit_parameters, METHODS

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
                             'default: what a ddmr_twin recording says, else the robot file)')
    parser.add_argument('--heading-deg', type=number_list('deg', at_least=-360.0,
                                                          at_most=360.0),
                        default=None, metavar='DEG[,DEG...]',
                        help='initial heading theta_1i per bag [deg] (default: what a '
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
                             '(default: the first bad bag is an error)')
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
    headings = [None if h is None else math.radians(h)
                for h in _per_bag(args.heading_deg, len(args.bags), '--heading-deg', parser)]
    options = FitOptions(method=args.method, smoothing_window=args.smoothing,
                         torque_source=args.torque_from, window=args.window)
    progress = _Progress(not args.quiet)
    start = time.monotonic()
    skipped: list = []
    # at most: two passes of least squares, each with its Jacobian, per round of leaving out
    # what is not identified (usually one round, and far fewer evaluations)
    most = 2 * (options.max_evaluations + 2 * (len(keys) + 1))
    from ddmr_twin.calibration.robot_file import write_calibrated
    from ddmr_twin.parallel import from_arguments
    with from_arguments(args, quiet=args.quiet) as executor:
        try:
            datasets = load_datasets(args.bags, args.joints, args.topic, robot, options,
                                     slopes, headings, executor, progress, recorded_with,
                                     args.skip_bad, skipped)
            for line in skipped:
                print(f'warning: {line}', file=sys.stderr)
            summaries = datasets if isinstance(datasets, list) else datasets.summaries
            if not summaries:
                raise CalibrationError(f'none of the {len(args.bags)} bags could be used')
            read_time = time.monotonic() - start
            result = calibrate(datasets, robot, keys, options,
                               progress=lambda n: progress.step('fitting', n, max(n, most),
                                                                'model evaluations'))
        finally:
            progress.done()
        used = [b for b in args.bags if not _skipped(b, skipped)]
        # the written file is replayed on the fit's data (on the workers, where they are)
        written = write_calibrated(args.out, robot_path, used, result, datasets, options)
        if not isinstance(datasets, list) and args.report is not None:
            datasets = datasets.datasets()          # the report plots them here
    elapsed = time.monotonic() - start
    if not isinstance(datasets, list):
        datasets = summaries
    written_rms, reproduced, verification = written.rms, written.reproduces_fit, \
        written.verification
    if args.report is not None:
        from ddmr_twin.calibration.report import draw_report
        draw_report(args.report, datasets, robot, result)
    for warning in result.warnings:
        print(f'warning: {warning}', file=sys.stderr)
    if not reproduced:
        print(f'warning: {verification}', file=sys.stderr)
    if args.json:
        out = result.as_dict()
        out.update({'written_rms': written_rms, 'written_reproduces_fit': reproduced})
        out.update({'robot': robot.name, 'out': str(args.out), 'seconds': elapsed,
                    'terrain': [d.terrain_source for d in datasets], 'skipped': skipped,
                    'read_seconds': read_time,
                    'report': str(args.report) if args.report else None})
        print(json.dumps(out))
        return 0
    duration = sum(getattr(d, 'duration', None) or float(d.time[-1]) for d in datasets)
    print(f'calibrated {robot.name} from {len(datasets)} bag(s) ({duration:.1f} s, '
          f'{result.samples} samples used), method {result.method}: {result.evaluations} '
          f'model evaluations, {elapsed:.1f} s')
    for dataset in datasets:
        print(f'  {dataset.source}: {dataset.terrain_source}')
    width = max(len('parameter'), *(len(p.key) for p in result.parameters))
    print(f'  {"parameter":<{width}}  {"initial":>11}  {"fitted":>11}  95 % interval')
    for p in result.parameters:
        interval = f'[{_format(p.interval[0])}, {_format(p.interval[1])}]'
        if not p.identifiable:
            interval = 'not identified, unchanged' if p.note.startswith('not identified') \
                else 'no effect on these logs, unchanged'
        print(f'  {p.key:<{width}}  {_format(p.initial):>11}  '
              f'{_format(p.fitted) if p.identifiable else "-":>11}  {interval}')
    unit = result.unit
    what = 'drive force' if result.method == 'inverse' else 'wheel speed'
    b, a = result.rms_before_per_wheel, result.rms_after_per_wheel
    print(f'  RMS residual ({what}, {unit}): before {result.rms_before:.4g} (left {b[0]:.4g}, '
          f'right {b[1]:.4g}), after {result.rms_after:.4g} (left {a[0]:.4g}, right '
          f'{a[1]:.4g})')
    print(f'wrote {args.out}' + (f' and {args.report}' if args.report else '') +
          f'; {verification}')
    return 0


__all__ = ['calibrate_main', 'load_datasets', 'replay_main']
