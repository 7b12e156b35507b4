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
``python -m ddmr_twin calibrate-fleet``: one calibration per robot of a fleet's bags.

Each input is a bag (a rosbag2 directory, or one ``.mcap`` file) or a folder searched for
bags. The bags are grouped per robot: by the robot name the ddmr_twin node records in the
bag's ``ddmr_twin`` metadata record (``--group-by robot``), or by the bag's parent folder
(``--group-by folder``, e.g. the JointState-only bags of other drivers stored as
``fleet/<robot>/*.mcap``); by default each bag by its recorded name where it has one, by
its folder otherwise. Every robot's fit is :func:`~ddmr_twin.calibration.fit.calibrate`,
the fits run at the same time on the Dask executor (each one's bags spread over all the
workers), and a fit that fails does not stop the others. Written to ``--out-dir DIR``:

* ``DIR/<robot>.yaml``: the calibrated robot file, as ``calibrate --out`` writes it;
* ``DIR/fleet.csv``: one row per robot and parameter (robot, status, bags, seconds of data,
  parameter, initial, fitted, 95 % interval low/high, identifiable, RMS residual
  before/after, unit, reason); a failed robot has one row with the reason;
* ``DIR/fleet.png``: each fitted parameter per robot with its 95 % interval.

The exit status is the number of robots whose fit failed (0: all fitted; at most 100).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import math
from pathlib import Path
import re
import sys
import time
from typing import Sequence

from ddmr_twin.errors import CalibrationError, DdmrError

GROUPINGS = ('auto', 'robot', 'folder')
MAX_STATUS = 100


# --- finding and grouping the bags ------------------------------------------------------

def _is_bag_directory(path: Path) -> bool:
    return (path / 'metadata.yaml').is_file()


def find_bags(inputs: Sequence[Path]) -> list:
    """
    Return the bags of ``inputs``: bags as given, folders searched (each bag once).

    A folder with ``metadata.yaml`` is one rosbag2 bag; in any other folder every ``.mcap``
    file is a bag of its own, and the subfolders are searched.
    """
    out: list = []

    def search(folder: Path) -> None:
        if _is_bag_directory(folder):
            out.append(folder)
            return
        for entry in sorted(folder.iterdir()):
            if entry.is_dir():
                search(entry)
            elif entry.suffix == '.mcap' and entry.is_file():
                out.append(entry)

    for path in inputs:
        path = Path(path)
        if path.is_dir():
            search(path)
        elif path.is_file():
            out.append(path)
        else:
            raise CalibrationError(f'{path}: no such bag or folder')
    return list(dict.fromkeys(p.resolve() for p in out))


def recorded_robot_name(bag: Path) -> str | None:
    """Return the ``robot_name`` of the bag's ``ddmr_twin`` metadata record, or None."""
    from mcap.reader import make_reader
    from ddmr_twin.calibration.bag import bag_files
    try:
        files = bag_files(bag)
    except DdmrError:
        return None
    for file in files[:1]:
        try:
            with open(file, 'rb') as stream:
                for record in make_reader(stream).iter_metadata():
                    if record.name == 'ddmr_twin':
                        name = record.metadata.get('robot_name')
                        return str(name) if name else None
        except Exception:  # noqa: B902 - mcap raises many types on damaged files
            return None
    return None


def group_bags(bags: Sequence[Path], group_by: str = 'auto') -> dict:
    """{robot: [bags]} by recorded robot name or parent folder (module docstring)."""
    groups: dict = {}
    for bag in bags:
        name = recorded_robot_name(bag) if group_by in ('auto', 'robot') else None
        if name is None:
            if group_by == 'robot':
                raise CalibrationError(f'{bag}: --group-by robot, but the bag records no robot '
                                       'name (a ddmr_twin metadata record); use --group-by '
                                       'folder')
            name = bag.parent.name if bag.is_file() or _is_bag_directory(bag) else bag.name
        groups.setdefault(name, []).append(bag)
    return dict(sorted(groups.items()))


def safe_name(robot: str) -> str:
    """Turn a robot name into a file name (``DIR/<robot>.yaml``)."""
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', robot).strip('.') or 'robot'


# --- the fits -------------------------------------------------------------------------------

@dataclass
class RobotFit:
    """The outcome of one robot's calibration."""

    robot: str
    bags: list                      # the bags fitted (--skip-bad: without those left out)
    seconds: float = math.nan
    result: object = None          # CalibrationResult, None when the fit failed
    error: str = ''
    out: Path | None = None
    written: object = None          # robot_file.WrittenFile: the file and its check
    skipped: list = field(default_factory=list)     # --skip-bad: bags left out, why

    @property
    def failed(self) -> bool:
        """Tell whether the fit failed: an error, or a parameter the bags do not identify."""
        return self.result is None or not all(p.identifiable for p in self.result.parameters)

    def reason(self) -> str:
        if self.result is None:
            return self.error
        weak = [f'{p.key}: {p.note or "not identifiable"}' for p in self.result.parameters
                if not p.identifiable]
        return '; '.join(weak)


def fit_robot(name: str, bags: list, executor, robot, keys, options, read,
              write=None) -> RobotFit:
    """
    Read ``bags`` (``read``: CLI options of the bags) and calibrate; errors are kept.

    ``write``: ``(out_dir, robot_path)``: the calibrated robot file is written there while
    the bags are still prepared (here or on the workers), through the one writing path of
    ``calibrate --out`` (:func:`~ddmr_twin.calibration.robot_file.write_calibrated`: its
    header and the check that the written file reproduces the fit).
    """
    from ddmr_twin.calibration.cli import load_datasets, was_skipped
    from ddmr_twin.progress import Progress
    from ddmr_twin.calibration.fit import calibrate
    from ddmr_twin.calibration.robot_file import write_calibrated
    from ddmr_twin.parallel import ParallelError
    fit = RobotFit(name, list(bags))
    data = None
    try:
        data = load_datasets(bags, read['joints'], read['topic'], robot, options,
                             [read['slope']] * len(bags), [read['heading']] * len(bags),
                             executor, Progress(quiet=True), read['recorded_with'],
                             read.get('skip_bad', False), fit.skipped)
        summaries = data if isinstance(data, list) else data.summaries
        fit.bags = [b for b in fit.bags if not was_skipped(b, fit.skipped)]   # the bags used
        if not summaries:
            raise CalibrationError(f'none of the {len(bags)} bags could be used')
        fit.seconds = sum(getattr(d, 'duration', None) or float(d.time[-1])
                          for d in summaries)
        fit.result = calibrate(data, robot, keys, options)
        if write is not None:
            out_dir, robot_path = write
            fit.written = write_calibrated(out_dir / f'{safe_name(name)}.yaml', robot_path,
                                           fit.bags, fit.result, data, options,
                                           'calibrate-fleet')
            fit.out = fit.written.path
    except ParallelError:
        raise                       # the cluster, not this robot's data: stop the fleet
    except DdmrError as err:
        fit.error = ' '.join(str(err).split())
    finally:
        if data is not None and not isinstance(data, list):
            data.close()
    return fit


def calibrate_fleet(groups: dict, executor, robot, keys, options, read,
                    progress=None, write=None) -> list:
    """
    Fit every robot of ``groups`` ({name: [bags]}); a list of :class:`RobotFit`.

    On a distributed executor the fits run at the same time (a thread each here, their
    model evaluations on the workers); with ``--workers 1`` one after the other.
    ``write``: ``(out_dir, robot_path)`` to write each robot's file (:func:`fit_robot`).
    """
    names = list(groups)
    fits: dict = {}
    done = 0
    if progress:
        progress(0, len(names))
    if not executor.distributed or len(names) == 1:
        for name in names:
            fits[name] = fit_robot(name, groups[name], executor, robot, keys, options, read,
                                   write)
            done += 1
            if progress:
                progress(done, len(names))
        return [fits[n] for n in names]
    from concurrent.futures import as_completed, ThreadPoolExecutor
    executor.client                 # connect (or start the local cluster) before the threads
    pool = ThreadPoolExecutor(max_workers=min(len(names), 32),
                              thread_name_prefix='ddmr_twin-fleet')
    futures = {pool.submit(fit_robot, name, groups[name], executor, robot, keys, options,
                           read, write): name for name in names}
    try:
        for future in as_completed(futures):
            fits[futures[future]] = future.result()
            done += 1
            if progress:
                progress(done, len(names))
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        executor.cancel()
        raise
    pool.shutdown()
    return [fits[n] for n in names]


# --- output ---------------------------------------------------------------------------------

CSV_HEADER = ('robot', 'status', 'bags', 'seconds', 'parameter', 'initial', 'fitted',
              'ci95_low', 'ci95_high', 'identifiable', 'rms_before', 'rms_after', 'unit',
              'reason')


def csv_rows(fits: Sequence[RobotFit]) -> list:
    """Rows of ``fleet.csv`` (see :data:`CSV_HEADER`)."""
    rows = []
    for fit in fits:
        status = 'failed' if fit.failed else 'fitted'
        if fit.result is None:
            rows.append([fit.robot, status, len(fit.bags), fit.seconds, '', '', '', '', '',
                         '', '', '', '', fit.error])
            continue
        r = fit.result
        for p in r.parameters:
            rows.append([fit.robot, status, len(fit.bags), fit.seconds, p.key, p.initial,
                         p.fitted, p.interval[0], p.interval[1], p.identifiable,
                         r.rms_before, r.rms_after, r.unit, p.note])
    return rows


def write_csv(path: Path, fits: Sequence[RobotFit]) -> Path:
    """Write ``fleet.csv``: floats in full precision, missing values empty."""
    import csv
    with open(path, 'w', encoding='utf-8', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(CSV_HEADER)
        for row in csv_rows(fits):
            writer.writerow(['' if isinstance(v, float) and not math.isfinite(v)
                             else repr(float(v) + 0.0) if isinstance(v, float) else v
                             for v in row])
    return path


def draw(path: Path, fits: Sequence[RobotFit], title: str) -> Path:
    """``fleet.png``: per fitted parameter, each robot's value with its 95 % interval."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot
    keys = list(dict.fromkeys(p.key for f in fits if f.result is not None
                              for p in f.result.parameters))
    robots = [f.robot for f in fits]
    count = max(1, len(keys))
    figure, axes = pyplot.subplots(count, 1, figsize=(max(6.0, 0.5 * len(robots) + 3.0),
                                                      2.6 * count + 0.8), squeeze=False)
    for axis, key in zip(axes[:, 0], keys or ['(no robot fitted)']):
        initial = None
        for x, fit in enumerate(fits):
            rows = [p for p in fit.result.parameters if p.key == key] if fit.result else []
            if not rows:
                axis.annotate('failed', (x, 0.5), xycoords=('data', 'axes fraction'),
                              ha='center', color='tab:red', fontsize=8, rotation=90)
                continue
            p = rows[0]
            initial = p.initial
            if p.identifiable and math.isfinite(p.interval[0]):
                axis.errorbar([x], [p.fitted], yerr=[[p.fitted - p.interval[0]],
                                                     [p.interval[1] - p.fitted]],
                              fmt='o', color='tab:blue', capsize=4)
            else:       # not identified: left at its initial value
                axis.plot([x], [p.initial], 'x', color='tab:red')
        if initial is not None:
            axis.axhline(initial, color='0.5', linestyle='--', linewidth=1.0,
                         label='initial (robot file)')
            axis.legend(loc='best', fontsize=8)
        axis.set_ylabel(key, fontsize=9)
        axis.set_xticks(range(len(robots)))
        axis.set_xticklabels(robots, rotation=30, ha='right', fontsize=8)
        axis.set_xlim(-0.5, len(robots) - 0.5)
        axis.grid(True, alpha=0.3)
    axes[0, 0].set_title(title, fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    pyplot.close(figure)
    return path


# --- the command ----------------------------------------------------------------------------

def _input_path(text: str) -> Path:
    path = Path(text).expanduser()
    if not path.exists():
        raise argparse.ArgumentTypeError(f'{text}: no such bag or folder')
    return path


def build_parser():
    """Build the parser of ``python -m ddmr_twin calibrate-fleet``."""
    from ddmr_twin.arguments import ArgumentParser, output_directory
    from ddmr_twin.calibration.options import add_fit_options
    parser = ArgumentParser(
        prog='python -m ddmr_twin calibrate-fleet',
        description='Calibrate every robot of a fleet from its bags (grouped by the robot '
                    'name recorded in the bags, or by folder), all robots at the same time '
                    'on a Dask cluster; write DIR/<robot>.yaml, DIR/fleet.csv and '
                    'DIR/fleet.png. Exit status: the number of robots whose fit failed.')
    parser.add_argument('inputs', type=_input_path, nargs='+', metavar='IN',
                        help='bags (rosbag2 directories or .mcap files) or folders searched '
                             'for them')
    parser.add_argument('--out-dir', type=output_directory, required=True, metavar='DIR',
                        help='folder of the calibrated robot files, fleet.csv and fleet.png')
    parser.add_argument('--group-by', choices=GROUPINGS, default='auto',
                        help='robot: the robot name the ddmr_twin node records in the bag; '
                             "folder: the bag's parent folder; auto (default): the recorded "
                             'name where a bag has one, else the folder')
    parser.add_argument('--no-plot', action='store_true', help='do not draw fleet.png')
    add_fit_options(parser, per_bag=False, initial='the initial values of every robot',
                    skip_bad="a bad bag fails its robot's fit")
    return parser


def fleet_main(argv: Sequence[str]) -> int:
    """``calibrate-fleet``: see the module docstring; the exit status counts failures."""
    from ddmr_twin.arguments import keep_created
    from ddmr_twin.calibration.options import fit_setup, radians_or_none
    from ddmr_twin.parallel import from_arguments
    from ddmr_twin.progress import Progress
    parser = build_parser()
    args = parser.parse_args(argv)
    robot, robot_path, recorded_with, keys, options = fit_setup(parser, args)
    bags = find_bags(args.inputs)
    if not bags:
        parser.error('argument IN: no bags found (rosbag2 directories or .mcap files)')
    groups = group_bags(bags, args.group_by)
    read = {'joints': args.joints, 'topic': args.topic, 'recorded_with': recorded_with,
            'slope': radians_or_none(args.slope_deg),
            'heading': radians_or_none(args.heading_deg),
            'skip_bad': args.skip_bad}
    start = time.monotonic()
    with from_arguments(args, quiet=args.quiet) as executor:
        fits = calibrate_fleet(groups, executor, robot, keys, options, read,
                               Progress('calibrate-fleet', args.quiet, 'robots', batch=True),
                               (args.out_dir, robot_path))
    elapsed = time.monotonic() - start
    out = args.out_dir
    for fit in fits:
        for line in fit.skipped:
            print(f'warning: {fit.robot}: {line}', file=sys.stderr)
        if fit.written is not None and not fit.written.reproduces_fit:
            print(f'warning: {fit.out}: {fit.written.verification}', file=sys.stderr)
    files = [write_csv(out / 'fleet.csv', fits)]
    if not args.no_plot:
        files.append(draw(out / 'fleet.png', fits, f'{len(fits)} robots calibrated from '
                          f'{robot_path.name} ({args.method}), 95 % intervals'))
    failed = [f for f in fits if f.failed]
    print(f'calibrated {len(fits) - len(failed)} of {len(fits)} robots from {len(bags)} bags '
          f'({sum(f.seconds for f in fits if math.isfinite(f.seconds)):.0f} s of data), '
          f'method {args.method}, {elapsed:.1f} s')
    width = max(len(f.robot) for f in fits)
    for fit in fits:
        if fit.result is None:
            print(f'  {fit.robot:<{width}}  FAILED: {fit.error}')
            continue
        values = ', '.join(f'{p.key} ' + (f'{p.fitted:.6g}' if p.identifiable else
                                          f'{p.initial:.6g} (not identified, unchanged)')
                           for p in fit.result.parameters)
        flag = '  FAILED: ' + fit.reason() if fit.failed else ''
        print(f'  {fit.robot:<{width}}  {len(fit.bags)} bags, RMS {fit.result.rms_before:.4g}'
              f' -> {fit.result.rms_after:.4g} {fit.result.unit}: {values}{flag}')
    for path in [f.out for f in fits if f.out is not None] + files:
        print(f'wrote {path}')
    keep_created()      # a failed robot is reported by the status; what was written stands
    if failed:
        print(f'error: {len(failed)} of {len(fits)} robots failed: '
              + ', '.join(f.robot for f in failed), file=sys.stderr)
    return min(len(failed), MAX_STATUS)


__all__ = ['calibrate_fleet', 'find_bags', 'fleet_main', 'group_bags', 'recorded_robot_name',
           'RobotFit']
