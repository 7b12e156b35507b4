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
``python -m ddmr_twin calibrate``: fit robot parameters to logged drives.

``calibrate IN [IN ...] --robot NAME|FILE --fit KEY[,KEY...] --out calibrated.yaml`` fits
robot parameters to one or more logs and writes the robot file with the fitted values
replaced (README, "Replay and calibration"). Its options are shared with
``calibrate-fleet`` (:mod:`ddmr_twin.calibration.options`); the fit is
:func:`ddmr_twin.calibration.fit.calibrate`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import sys
import time
from typing import Sequence

from ddmr_twin.arguments import ArgumentParser, output_file
from ddmr_twin.calibration.options import add_fit_options, fit_setup, path_exists
from ddmr_twin.errors import CalibrationError
from ddmr_twin.progress import Progress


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
                  progress: Progress, recorded_with=None, skip_bad: bool = False,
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


def was_skipped(bag, skipped: list) -> bool:
    """Tell whether ``bag`` is one of the ``skipped`` lines of :func:`load_datasets`."""
    names = {f'{bag}: skipped', f'{Path(bag).resolve()}: skipped'}
    return any(line.startswith(name) for line in skipped for name in names)


def _format(value: float) -> str:
    if not math.isfinite(value):
        return '-'
    return f'{value:.6g}'


def calibrate_main(argv: Sequence[str]) -> int:
    """``calibrate``: fit robot parameters to logs; write the calibrated robot file."""
    from ddmr_twin.calibration.fit import calibrate

    parser = ArgumentParser(
        prog='python -m ddmr_twin calibrate',
        description='Fit robot parameters to logged drives (inverse: model vs measured drive '
                    'forces; forward: simulated vs measured wheel speeds over short '
                    'windows) and write the robot file with the fitted values replaced.')
    parser.add_argument('bags', type=path_exists, nargs='+', metavar='IN',
                        help='rosbag2 directories or .mcap files (one fit over all)')
    parser.add_argument('--out', type=output_file(('.yaml', '.yml')), required=True,
                        help='calibrated robot file to write')
    parser.add_argument('--report', type=output_file(('.png', '.pdf', '.svg')), default=None,
                        help='plot of measured vs model drive forces and the residuals')
    parser.add_argument('--json', action='store_true', help='print one JSON line')
    add_fit_options(parser, per_bag=True, initial='the initial values',
                    skip_bad='the first bad bag is an error')
    args = parser.parse_args(argv)
    if args.workers is None and len(args.bags) == 1:
        args.workers = 1        # one bag: starting a cluster costs more than it saves
    robot, robot_path, recorded_with, keys, options = fit_setup(parser, args)
    slopes = [None if s is None else math.radians(s)
              for s in _per_bag(args.slope_deg, len(args.bags), '--slope-deg', parser)]
    headings = [None if h is None else math.radians(h)
                for h in _per_bag(args.heading_deg, len(args.bags), '--heading-deg', parser)]
    progress = Progress(quiet=args.quiet, batch=True, delay=0.0)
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
            progress.close()
        used = [b for b in args.bags if not was_skipped(b, skipped)]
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


__all__ = ['calibrate_main', 'load_datasets', 'was_skipped']
