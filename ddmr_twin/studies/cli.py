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
``python -m ddmr_twin study <command>``: the design studies of thesis Chapters 4-5.

Every command prints a plain-text table, writes machine-readable results to ``--out DIR``
(default ``out/<command>/``, JSON and CSV) and draws PNG plots there (``--no-plot`` skips
them). Long runs show progress on stderr when it is a terminal, unless ``--quiet``.
Errors (unknown dimension, bad values, ...) print one ``error:`` line and exit with 2.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import re
import sys
import time
from typing import Sequence

from ddmr_twin.arguments import (ArgumentParser, number_list, output_directory,
                                 output_file, pop_debug, real, run_guarded)
from ddmr_twin.errors import DdmrError

PROG = 'python -m ddmr_twin study'
PLOT_SUFFIXES = ('.png', '.pdf', '.svg')


class _Progress:
    """``label: done/total`` on one stderr line, only on a terminal and without --quiet."""

    def __init__(self, label: str, quiet: bool) -> None:
        self.label = label
        self.enabled = not quiet and sys.stderr.isatty()
        self.start = time.monotonic()

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        elapsed = time.monotonic() - self.start
        sys.stderr.write(f'\r{self.label}: {done}/{total} cases '
                         f'({100.0 * done / total:3.0f} %, {elapsed:.1f} s)')
        if done >= total:
            sys.stderr.write('\n')
        sys.stderr.flush()


def _safe(text: str) -> str:
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', text)


def _robot(name: str):
    from ddmr_twin.config import load_robot
    return load_robot(name)


def _say(args, text: str = '') -> None:
    """Print to stdout unless the command prints JSON there."""
    if not getattr(args, 'json', False):
        print(text)


def _wrote(args, paths) -> None:
    for path in paths:
        if path is not None:
            _say(args, f'wrote {path}')


def _pct(x: float) -> str:
    return 'nan' if not math.isfinite(x) else f'{round(100.0 * x, 1) + 0.0:+.1f}'


# --- sensitivity ---------------------------------------------------------------------------

def _sensitivity(args) -> int:
    from ddmr_twin.studies import common, plotting
    from ddmr_twin.studies.sensitivity import sweep
    out = common.output_dir(args.out, 'sensitivity')   # before any work
    robot = _robot(args.robot)
    dim = common.resolve_dimension(args.dimension)
    values = [v for group in args.values for v in group] if args.values else None
    result = sweep(robot, args.trajectory, dim, values, workers=args.executor,
                   progress=_Progress('sensitivity', args.quiet))
    stem = f'{robot.name}_t{args.trajectory}_{_safe(dim.name)}'
    files = [common.write_json(out / f'{stem}.json', result.as_dict()),
             common.write_csv(out / f'{stem}.csv',
                              ['value'] + list(common.FIGURES) + ['com_outside_support'],
                              ([p.value] + [getattr(p, f) for f in common.FIGURES]
                               + [p.com_outside_support] for p in result.points))]
    if not args.no_plot or args.plot:
        files.append(_plot_sweep(Path(args.plot) if args.plot else out / f'{stem}.png',
                                 [(f'trajectory {args.trajectory}', result)], robot.name,
                                 dim, plotting))
    if args.json:
        print(json.dumps(result.as_json()))
        return 0
    unit = 'm'
    rows = [[p.value, p.peak_drive_force, p.energy, p.peak_shear_force, p.peak_splay_force,
             '*' if p.com_outside_support else ''] for p in result.points]
    print(common.format_table(
        [f'{dim.name} [{unit}]', 'peak drive [N]', 'energy [J]', 'peak shear [N]',
         'peak splay [N]', 'outside'], rows,
        f'{robot.name}, trajectory {args.trajectory} (Table 5.3), {dim.name}: '
        f'{dim.description} (default {result.default:g} m)'))
    if any(p.com_outside_support for p in result.points):
        print('* the COM lies outside the wheel polygon at this value (run anyway, '
              'as in Table 5.4)')
    _wrote(args, files)
    return 0


def _plot_sweep(path, labelled_results, robot_name, dim, plotting):
    from ddmr_twin.studies.common import FIGURE_LABELS, FIGURES
    panels = []
    for figure in FIGURES:
        name, unit = FIGURE_LABELS[figure]
        panels.append({'ylabel': f'{name} [{unit}]',
                       'series': [(label, r.column('value'), r.column(figure))
                                  for label, r in labelled_results]})
    return plotting.panels(path, f'{robot_name}: sensitivity to {dim.name} ({dim.description})',
                           f'{dim.name} [m]', panels)


# --- sweep (the full Table 5.4 / 5.7 study) ------------------------------------------------

def _sweep(args) -> int:
    from ddmr_twin.model.trajectories import TRAJECTORIES
    from ddmr_twin.studies import common, plotting
    from ddmr_twin.studies.sensitivity import full_study
    out = common.output_dir(args.out, 'sweep')   # before any work
    robot = _robot(args.robot)
    trajectories = args.trajectories or list(TRAJECTORIES)
    symbols = args.dimensions or list(common.SYMBOLS)
    start = time.monotonic()
    results = full_study(robot, trajectories, symbols, workers=args.executor,
                         progress=_Progress('sweep', args.quiet))
    wall = time.monotonic() - start
    files = [common.write_json(out / f'{robot.name}.json', {
        'robot': robot.name, 'wall_time_s': wall,
        'results': [r.as_dict() for r in results.values()]})]
    files.append(common.write_csv(
        out / f'{robot.name}.csv',
        ['trajectory', 'dimension', 'value'] + list(common.FIGURES) + ['com_outside_support'],
        ([n, s, p.value] + [getattr(p, f) for f in common.FIGURES] + [p.com_outside_support]
         for (n, s), r in results.items() for p in r.points)))
    for symbol in symbols:
        rs = [r for (n, s), r in results.items() if s == symbol]
        rows = [[v] + [r.points[i].peak_drive_force for r in rs]
                for i, v in enumerate(rs[0].column('value'))]
        print(common.format_table([f'{symbol} [m]'] + [f'T{r.trajectory}' for r in rs], rows,
                                  f'{robot.name}: peak drive force [N] against {symbol}'))
        print()
        if not args.no_plot:
            files.append(_plot_sweep(out / f'{robot.name}_{_safe(symbol)}.png',
                                     [(f'trajectory {r.trajectory}', r) for r in rs],
                                     robot.name, common.resolve_dimension(symbol), plotting))
    print(f'{sum(len(r.points) for r in results.values())} cases in {wall:.1f} s')
    _wrote(args, files)
    return 0


# --- table -------------------------------------------------------------------------------

def _table(args) -> int:
    from ddmr_twin.model.trajectories import TRAJECTORIES
    from ddmr_twin.studies import common, plotting
    from ddmr_twin.studies.table import summary_table
    out = common.output_dir(args.out, 'table')   # before any work
    robot = _robot(args.robot)
    trajectories = args.trajectories or list(TRAJECTORIES)
    table = summary_table(robot, trajectories, args.step, workers=args.executor,
                          progress=_Progress('table', args.quiet))
    files = [common.write_json(out / f'{robot.name}.json', table.as_dict())]
    csv_rows = []
    for figure in common.FIGURES:
        header = ['dimension', 'change [m]'] + [f'T{n} [%]' for n in trajectories] + ['most']
        rows = []
        for row in table.rows:
            rows.append([f'{row.symbol} {row.reference:g}->{row.value:g}'
                         + (' *' if row.com_outside_support else ''),
                         f'{row.value - row.reference:+g}']
                        + [_pct(row.change[figure][n]) for n in trajectories]
                        + [f'T{row.most_sensitive(figure)}'])
            csv_rows.append([figure, row.symbol, row.reference, row.value]
                            + [row.change[figure][n] for n in trajectories])
        name, unit = common.FIGURE_LABELS[figure]
        print(common.format_table(header, rows, f'{robot.name}: relative change of {name}'))
        print()
    header = ['dimension'] + [common.FIGURE_LABELS[f][0] for f in common.FIGURES]
    rows = []
    for symbol in dict.fromkeys(r.symbol for r in table.rows):
        cells = [symbol]
        for figure in common.FIGURES:
            n, direction, change = table.most_sensitive(symbol, figure)
            cells.append(f'T{n} ({direction}{args.step:g} m: {_pct(change)} %)')
        rows.append(cells)
    print(common.format_table(header, rows, 'trajectory where each dimension matters most'))
    if any(r.com_outside_support for r in table.rows):
        print('* COM outside the wheel polygon at the changed value')
    files.append(common.write_csv(out / f'{robot.name}.csv',
                                  ['figure', 'dimension', 'reference', 'value']
                                  + [f'T{n}' for n in trajectories], csv_rows))
    if not args.no_plot:
        panels = []
        for figure in common.FIGURES:
            series = [(f'{r.symbol} {r.direction}', trajectories,
                       [100.0 * r.change[figure][n] for n in trajectories]) for r in table.rows]
            panels.append({'ylabel': f'change of {common.FIGURE_LABELS[figure][0]} [%]',
                           'series': series})
        files.append(plotting.panels(out / f'{robot.name}.png',
                                     f'{robot.name}: sensitivity to +-{args.step:g} m',
                                     'trajectory (Table 5.3) [-]', panels))
    _wrote(args, files)
    return 0


# --- compare-scale -----------------------------------------------------------------------

def _compare_scale(args) -> int:
    from ddmr_twin.studies import common, plotting
    from ddmr_twin.studies.compare_scale import AXIS_LABELS, compare_scale
    out = common.output_dir(args.out, 'compare-scale')   # before any work
    large, small = _robot(args.large), _robot(args.small)
    result = compare_scale(large, small, args.trajectory, workers=args.executor,
                           progress=_Progress('compare-scale', args.quiet))
    data = {'large': large.name, 'small': small.name, 'trajectory': result['trajectory'],
            'influence': result['influence'], 'curves': {}}
    csv_rows = []
    panels = []
    for symbol, (big, little) in result['curves'].items():
        data['curves'][symbol] = {c.robot: {'values': c.values, 'normalised': c.normalised,
                                            'peak_drive_force': c.peak_drive_force,
                                            'ratio': c.ratio} for c in (big, little)}
        rows = []
        for i in range(max(len(big.values), len(little.values))):
            row = []
            for c in (big, little):
                row += [c.normalised[i], c.ratio[i]] if i < len(c.values) else ['', '']
            rows.append(row)
            csv_rows.append([symbol, result['trajectory'][symbol], i] + row)
        print(common.format_table(
            [f'{large.name} {AXIS_LABELS[symbol]}', '|F|max / |F|max,i',
             f'{small.name} {AXIS_LABELS[symbol]}', '|F|max / |F|max,i'], rows,
            f'{symbol} on trajectory {result["trajectory"][symbol]}'))
        print()
        panels.append({'ylabel': '|F1,2max| / |F1,2max|i [-]',
                       'xlabel': f'{AXIS_LABELS[symbol]} [-]',
                       'title': f'{symbol}, trajectory {result["trajectory"][symbol]}',
                       'series': [(c.robot, c.normalised, c.ratio) for c in (big, little)],
                       'legend': True})
    files = [common.write_json(out / 'compare_scale.json', data),
             common.write_csv(out / 'compare_scale.csv',
                              ['dimension', 'trajectory', 'index', f'{large.name}_normalised',
                               f'{large.name}_ratio', f'{small.name}_normalised',
                               f'{small.name}_ratio'], csv_rows)]
    if not args.no_plot:
        files.append(plotting.panels(out / 'compare_scale.png',
                                     f'normalised peak drive force: {large.name} vs '
                                     f'{small.name}', '', panels, ncols=3))
    _wrote(args, files)
    return 0


# --- stability ---------------------------------------------------------------------------

def _stability(args) -> int:
    from ddmr_twin.studies import common, plotting, stability
    out = common.output_dir(args.out, 'stability')   # before any work
    robot = _robot(args.robot)
    files, data = [], {'robot': robot.name}
    ref = stability.reference_distance(robot)
    data['reference_distance_L1_0'] = ref
    for name, tests in (('5.8', stability.TABLE_5_8), ('5.9', stability.TABLE_5_9)):
        runs = [stability.run_test(robot, t) for t in tests]
        data[f'table_{name}'] = [r.as_dict() for r in runs]
        symbol = tests[0].symbol
        header, rows = [f'{symbol} [m] (test 1, 4 / 2, 3)' if symbol == 'L1' else
                        f'{symbol} [m]'], []
        for r in runs:
            header += [f'T{r.test.number} max|x1| [m]', f'T{r.test.number} max|dth1| [deg]']
        for i in range(len(runs[0].test.values)):
            row = [runs[0].test.values[i]]
            for r in runs:
                row += [r.max_lateral_deviation[i], math.degrees(r.max_heading_deviation[i])]
            rows.append(row)
        print(common.format_table(header, rows, f'Table {name}: {robot.name}, '
                                  + '; '.join(f'test {t.number}: F1=F2={t.drive_force:g} N, '
                                              f'theta5,6i={t.caster_angle_deg:g}, '
                                              f'theta1i={t.heading_deg:g} deg'
                                              for t in tests)))
        if symbol == 'L1':
            outside = sorted({abs(v) for r in runs for v, o in
                              zip(r.test.values, r.com_outside_support) if o})
            if outside:
                print(f'COM outside the wheel polygon for |L1| >= {min(outside):g} m '
                      '(run anyway)')
            print(f'reference run, L1 = 0: {ref:.2f} m in 14.14 s (thesis: 10 m)')
        print()
        csv_rows = [[r.test.number, v, r.max_lateral_deviation[i], r.max_heading_deviation[i],
                     r.final_x1[i], r.final_y1[i]]
                    for r in runs for i, v in enumerate(r.test.values)]
        files.append(common.write_csv(out / f'table_{name}.csv',
                                      ['test', symbol, 'max_abs_x1_m', 'max_abs_dtheta1_rad',
                                       'final_x1_m', 'final_y1_m'], csv_rows))
        if not args.no_plot:
            deviation_panels = [
                {'ylabel': 'max |x1| [m]',
                 'series': [(f'test {r.test.number}: {r.test.label}', r.test.values,
                             r.max_lateral_deviation) for r in runs]},
                {'ylabel': 'max |theta1 - theta1i| [deg]',
                 'series': [(f'test {r.test.number}: {r.test.label}', r.test.values,
                             [math.degrees(v) for v in r.max_heading_deviation])
                            for r in runs]}]
            files.append(plotting.panels(out / f'table_{name}_deviation.png',
                                         f'Table {name}: maximum deviation ({robot.name})',
                                         f'{symbol} [m]', deviation_panels))
            sample_panels = []
            for r in runs:
                picks = sorted({0, len(r.test.values) // 2, len(r.test.values) - 1})
                sample_panels.append({
                    'ylabel': 'y1 [m]', 'xlabel': 'x1 [m]',
                    'title': f'test {r.test.number}: {r.test.label}', 'legend': True,
                    'series': [(f'{symbol} = {r.test.values[i]:g} m', r.x1[i], r.y1[i])
                               for i in picks]})
            files.append(plotting.panels(out / f'table_{name}_trajectories.png',
                                         f'Table {name}: sample trajectories ({robot.name})',
                                         'x1 [m]', sample_panels, markers=False))
    files.insert(0, common.write_json(out / 'stability.json', data))
    _wrote(args, files)
    return 0


# --- chassis -----------------------------------------------------------------------------

def _chassis(args) -> int:
    from ddmr_twin.studies import chassis, common, plotting
    out = common.output_dir(args.out, 'chassis')   # before any work
    robot = _robot(args.robot)
    runs = [chassis.run_test(robot, t, duration=args.duration) for t in chassis.TESTS]
    rows = [[d4] + sum(([r.max_splay_force[i], r.min_splay_force[i]] for r in runs), [])
            for i, d4 in enumerate(runs[0].trails)]
    header = ['d4 [m]']
    for r in runs:
        header += [f'T{r.test} {r.label} max F18 [N]', f'T{r.test} min F18 [N]']
    print(common.format_table(header, rows, f'Table 5.10: {robot.name}, accelerating at '
                              f'{chassis.ACCELERATION:g} m/s^2 for {args.duration:g} s; '
                              '+ compresses, - splays'))
    files = [common.write_json(out / 'chassis.json', {
        'robot': robot.name, 'acceleration': chassis.ACCELERATION, 'duration': args.duration,
        'tests': [r.as_dict() for r in runs]}),
        common.write_csv(out / 'chassis.csv', ['d4_m'] + [
            f'test{r.test}_{k}' for r in runs for k in ('max_F18_N', 'min_F18_N')], rows)]
    if not args.no_plot:
        series_panels = []
        for r in runs:
            picks = (0.001, 0.06, 0.3)
            series = []
            for d4 in picks:
                t, f18 = chassis.splay_series(robot, r.test, d4, args.duration)
                series.append((f'd4 = {d4:g} m', t, f18))
            series_panels.append({'ylabel': 'F18 [N]', 'xlabel': 'time [s]',
                                  'title': f'test {r.test}: casters {r.label}',
                                  'series': series})
        trail_panels = [
            {'ylabel': 'max F18 (compression) [N]',
             'series': [(f'test {r.test}: {r.label}', r.trails, r.max_splay_force)
                        for r in runs]},
            {'ylabel': 'min F18 (splay) [N]',
             'series': [(f'test {r.test}: {r.label}', r.trails, r.min_splay_force)
                        for r in runs]}]
        files.append(plotting.panels(out / 'chassis.png', f'Table 5.10: chassis loading '
                                     f'({robot.name})', 'd4 [m]',
                                     trail_panels + series_panels))
    _wrote(args, files)
    return 0


# --- inertia -----------------------------------------------------------------------------

def _inertia(args) -> int:
    from ddmr_twin.studies import common, inertia, plotting
    out = common.output_dir(args.out, 'inertia')   # before any work
    robot = _robot(args.robot)
    runs = [inertia.run_table(robot, t, duration=args.duration) for t in inertia.TABLES]
    for r in runs:
        rows = [list(row) + [f] for row, f in zip(r.rows, r.peak_drive_force)]
        print(common.format_table(['2L2 [m]', '2L3 [m]', 'd1 [m]', 'I_G [kg m^2]', 'M_G [kg]',
                                   'peak drive [N]'], rows,
                                  f'Table {r.table}: {inertia.LABELS[r.table]}'))
        print()
    print("Table 5.12 as printed repeats 2L2 = 1.65 m and lacks 2.65 m: Table 5.11's grid "
          'is used')
    files = [common.write_json(out / 'inertia.json', {
        'robot': robot.name, 'duration': args.duration, 'tables': [r.as_dict() for r in runs]}),
        common.write_csv(out / 'inertia.csv', ['table', 'track_width', 'caster_track_width',
                                               'com_x', 'yaw_inertia', 'mass',
                                               'peak_drive_force'],
                         ([r.table] + list(row) + [f] for r in runs
                          for row, f in zip(r.rows, r.peak_drive_force)))]
    if not args.no_plot:
        panel = {'ylabel': 'peak drive force |F1,2|max [N]', 'legend': True,
                 'series': [(inertia.LABELS[r.table], [row[0] for row in r.rows],
                             r.peak_drive_force) for r in runs]}
        files.append(plotting.panels(out / 'inertia.png', f'chassis inertia ({robot.name}, '
                                     'on the spot, 0.01 rad/s^2)', '2L2 [m]', [panel],
                                     ncols=1))
    _wrote(args, files)
    return 0


# --- case-study --------------------------------------------------------------------------

def _case_study(args) -> int:
    from ddmr_twin.studies import case_study, common, plotting
    out = common.output_dir(args.out, 'case-study')   # before any work
    robot = case_study.case_robot(_robot(args.robot), args.friction, args.efficiency)
    runs = [case_study.run_trajectory(robot, n) for n in case_study.TRAJECTORIES]
    nominal, maximum = case_study.motor_forces(robot)
    print(f'{robot.name}: mu = {args.friction:g}, drivetrain efficiency {args.efficiency:g}; '
          f'motor force at the wheel: nominal {nominal:.0f} N, maximum {maximum:.0f} N')
    rows = []
    for r in runs:
        s = r.summary()
        rows.append([r.trajectory, r.peak_drive_force, r.min_traction_margin,
                     'yes' if r.slips else 'no',
                     '-' if s['first_slip_time'] is None else f'{s["first_slip_time"]:.2f}',
                     'yes' if r.over_maximum else 'no', 'yes' if r.over_nominal else 'no',
                     'PASS' if r.passes else 'FAIL'])
    print(common.format_table(['trajectory', 'peak drive [N]', 'min traction margin',
                               'slips', 'first slip [s]', '> max force', '> nominal',
                               'result'], rows))
    data = {'robot': robot.name, 'friction': args.friction, 'efficiency': args.efficiency,
            'nominal_force': nominal, 'maximum_force': maximum,
            'trajectories': [r.summary() for r in runs]}
    files = []
    if not all(r.passes for r in runs):
        fixes = case_study.find_fixes(robot, workers=args.executor,
                                      progress=_Progress('case-study fixes', args.quiet))
        data['fixes'] = fixes
        print()
        print('dimension changes (one at a time, Table 5.4 ranges) with which trajectories '
              '6 and 7 both pass:')
        fix_rows = []
        for symbol, rows_ in fixes.items():
            best = min(rows_, key=lambda x: x['peak_drive_force'])
            fix_rows.append([symbol, case_study.describe_fix(rows_), best['value'],
                             best['peak_drive_force'],
                             max(x['min_traction_margin'] for x in rows_)])
        print(common.format_table(['dimension', 'passing values [m]', 'lowest-force value [m]',
                                   'its peak drive [N]', 'best traction margin'], fix_rows))
        files.append(common.write_csv(out / 'fixes.csv', ['dimension', 'value', 'passes',
                                                          'peak_drive_force',
                                                          'min_traction_margin'],
                                      ([s, x['value'], x['passes'], x['peak_drive_force'],
                                        x['min_traction_margin']]
                                       for s, rows_ in fixes.items() for x in rows_)))
    files.insert(0, common.write_json(out / 'case_study.json', data))
    for r in runs:
        files.append(common.write_csv(
            out / f'trajectory_{r.trajectory}.csv',
            ['time_s', 'F1_N', 'F2_N', 'traction_left_N', 'traction_right_N'],
            ([t, f[0], f[1], tr[0], tr[1]]
             for t, f, tr in zip(r.time, r.drive_force, r.traction_force))))
    if not args.no_plot:
        panels = []
        for r in runs:
            for side, name in ((0, 'left W1 (F1)'), (1, 'right W2 (F2)')):
                panels.append({
                    'ylabel': 'force [N]', 'title': f'trajectory {r.trajectory}, {name}',
                    'series': [('|drive force|', r.time, abs(r.drive_force[:, side])),
                               ('traction force mu N', r.time, r.traction_force[:, side])],
                    'hlines': [('motor nominal', nominal), ('motor max', maximum)],
                    'legend': True})
        files.append(plotting.panels(out / 'case_study.png', f'{robot.name} case study '
                                     f'(mu = {args.friction:g}, eta = {args.efficiency:g})',
                                     'time [s]', panels, markers=False))
    _wrote(args, files)
    return 0


# --- caster-rig --------------------------------------------------------------------------

def _caster_rig(args) -> int:
    from ddmr_twin.model import RIG_CONFIGURATIONS, RIG_SPEEDS
    from ddmr_twin.studies import caster_rig, common, plotting
    out = common.output_dir(args.out, 'caster-rig')   # before any work
    series_config = caster_rig.TIME_SERIES_CONFIGURATION
    keep = {(series_config, v) for v in RIG_SPEEDS}
    peaks, kept = caster_rig.run_all(initial_deg=args.initial_angle, keep=keep)
    rows = [[p.configuration, p.load, p.trail, p.speed, p.peak_longitudinal_force,
             p.peak_lateral_force, p.duration] for p in peaks]
    header = ['config', 'N_c [N]', 'd4 [m]', 'v [m/s]', 'peak |F9| [N]', 'peak |F11| [N]',
              'run [s]']
    print(common.format_table(header, rows, f'Table 4.1 configurations, theta5i = '
                              f'{args.initial_angle:g} deg'))
    series = {f'{c}@{v}': {'time': r.time[::100], 'caster_angle': r.caster_angle[::100],
                           'longitudinal_force': r.longitudinal_force[::100],
                           'lateral_force': r.lateral_force[::100]}
              for (c, v), r in kept.items()}
    files = [
        common.write_json(out / 'caster_rig.json', {
            'initial_angle_deg': args.initial_angle, 'peaks': [p.__dict__ for p in peaks],
            'time_series': series}),
        common.write_csv(out / 'caster_rig.csv', ['configuration', 'load_N', 'trail_m',
                                                  'speed_m_s', 'peak_longitudinal_N',
                                                  'peak_lateral_N', 'duration_s'], rows)]
    if not args.no_plot:
        v0 = RIG_SPEEDS[0]
        trails = sorted({t for _, t in RIG_CONFIGURATIONS.values()})
        heaviest = max(n for n, _ in RIG_CONFIGURATIONS.values())

        def by_trail(attr):
            return [(f'd4 = {t:g} m', [p.load for p in peaks if p.trail == t and p.speed == v0],
                     [getattr(p, attr) for p in peaks if p.trail == t and p.speed == v0])
                    for t in trails]

        def vs_trail(attr):
            return [(f'v = {v:g} m/s', [p.trail for p in peaks
                                        if p.load == heaviest and p.speed == v],
                     [getattr(p, attr) for p in peaks if p.load == heaviest and p.speed == v])
                    for v in RIG_SPEEDS]

        peak_panels = [
            {'ylabel': 'peak longitudinal force |F9| [N]',
             'series': by_trail('peak_longitudinal_force')},
            {'ylabel': 'peak lateral force |F11| [N]', 'series': by_trail('peak_lateral_force')},
            {'ylabel': 'peak longitudinal force |F9| [N]', 'xlabel': 'caster trail d4 [m]',
             'series': vs_trail('peak_longitudinal_force')},
            {'ylabel': 'peak lateral force |F11| [N]', 'xlabel': 'caster trail d4 [m]',
             'series': vs_trail('peak_lateral_force')}]
        files.append(plotting.panels(out / 'peaks.png', f'caster rig peak forces (v = {v0:g} '
                                     f'm/s against load; {heaviest:g} N against trail)',
                                     'caster load N_c [N]', peak_panels))
        load, trail = RIG_CONFIGURATIONS[series_config]
        ts = [kept[(series_config, v)] for v in RIG_SPEEDS]
        slow = ts[0]
        slow_deg = [math.degrees(a) for a in slow.caster_angle]
        time_panels = [
            {'ylabel': 'caster angle theta5 [deg]', 'legend': True,
             'series': [(f'v = {r.speed:g} m/s', r.time, [math.degrees(a) for a in
                                                          r.caster_angle]) for r in ts]},
            {'ylabel': 'lateral force F11 [N]', 'series': [(f'v = {slow.speed:g} m/s',
                                                            slow.time, slow.lateral_force)]},
            {'ylabel': 'lateral force F11 [N]', 'xlabel': 'caster angle theta5 [deg]',
             'series': [('', slow_deg, slow.lateral_force)]},
            {'ylabel': 'longitudinal force F9 [N]', 'xlabel': 'caster angle theta5 [deg]',
             'series': [('', slow_deg, slow.longitudinal_force)]}]
        files.append(plotting.panels(out / 'time_series.png', f'caster rig, configuration '
                                     f'{series_config} ({load:g} N, d4 = {trail:g} m)',
                                     'time [s]', time_panels, markers=False))
    _wrote(args, files)
    return 0


# --- solidworks --------------------------------------------------------------------------

def _solidworks(args) -> int:
    from ddmr_twin.studies import common, plotting, solidworks
    out = common.output_dir(args.out, 'solidworks')   # before any work
    robot = _robot(args.robot)
    runs = [solidworks.run_test(robot, n, duration=args.duration) for n in solidworks.TABLE_4_4]
    finals = [r.final() for r in runs]
    rows = [[f['test'], f['tau_1'], f['tau_2'], f['theta_1i'], f['theta_2_deg'], f['x1'],
             f['y1'], math.degrees(f['heading_change']), f['forward_speed'], f['yaw_rate']]
            for f in finals]
    print(common.format_table(['test', 'tau1 [N m]', 'tau2 [N m]', 'theta1i [rad]',
                               'theta2 [deg]', 'x1 [m]', 'y1 [m]', 'dtheta1 [deg]',
                               'v3 [m/s]', 'yaw rate [rad/s]'], rows,
                              f'Table 4.4 on {robot.name}, state after {args.duration:g} s '
                              '(x1 to the right of the initial travel, downhill)'))
    paths = {r.test: {'time': r.time, 'x1': r.x1, 'y1': r.y1,
                      'heading_change': r.heading_change} for r in runs}
    files = [
        common.write_json(out / 'solidworks.json', {
            'robot': robot.name, 'duration': args.duration, 'final': finals, 'paths': paths}),
        common.write_csv(out / 'solidworks.csv', list(finals[0]), [f.values() for f in finals])]
    if not args.no_plot:
        panels = [{'ylabel': 'y1 [m]', 'equal': True,
                   'title': f'test {r.test}: tau = {r.torques[0]:g}, {r.torques[1]:g} N m, '
                            f'theta2 = {r.slope_deg:g} deg',
                   'series': [('', r.x1, r.y1)]} for r in runs]
        files.append(plotting.panels(out / 'solidworks.png', f'Table 4.4 paths ({robot.name}, '
                                     f'{args.duration:g} s)', 'x1 [m]', panels, ncols=4,
                                     markers=False))
    _wrote(args, files)
    return 0


# --- parser ------------------------------------------------------------------------------

MAX_RUN_DURATION = 1000.0       # [s] of a study's run: the motion is held in memory


def _int_list(option: str, allowed):
    """Type: ``1,2,7``, each in ``allowed``."""
    def parse(text: str) -> list:
        from ddmr_twin.studies.common import parse_int_list
        try:
            return parse_int_list(text, option, allowed)
        except DdmrError as err:
            raise argparse.ArgumentTypeError(str(err).partition(': ')[2]) from None
    parse.__name__ = 'list'
    parse.numeric = True
    parse.bounds = {'at_least': min(allowed), 'at_most': max(allowed)}
    return parse


def _dimension(text: str) -> str:
    from ddmr_twin.studies.common import resolve_dimension
    try:
        return resolve_dimension(text).name
    except DdmrError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _dimension_list(text: str) -> list:
    names = [_dimension(t.strip()) for t in text.split(',') if t.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f'{text!r}: expected dimensions such as d1,d4')
    return list(dict.fromkeys(names))


def _run_duration(default: float):
    return real('s', above=0.0, at_most=MAX_RUN_DURATION,
                why='the whole run is held in memory; the thesis runs last at most 160 s')


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``python -m ddmr_twin study``."""
    from ddmr_twin.model.trajectories import TRAJECTORIES
    from ddmr_twin.studies.common import DIMENSIONS
    common = ArgumentParser(add_help=False)
    common.add_argument('--out', metavar='DIR', type=output_directory,
                        help='results folder, created if needed (default out/<command>/)')
    common.add_argument('--quiet', action='store_true', help='no progress on stderr')
    common.add_argument('--no-plot', action='store_true', help='do not draw the PNG plots')
    pool = ArgumentParser(add_help=False)
    from ddmr_twin.parallel import add_arguments
    add_arguments(pool, 'the inverse-dynamics runs (blocks of variants)')
    parser = ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0].strip())
    sub = parser.add_subparsers(dest='command', metavar='command')
    sub.required = True

    def add(name, func, help_, *parents):
        p = sub.add_parser(name, help=help_, description=help_, parents=[common, *parents])
        p.set_defaults(func=func)
        return p

    trajectory_choices = range(1, 8)
    trajectories = _int_list('--trajectories', TRAJECTORIES)
    p = add('sensitivity', _sensitivity, 'Sec. 5.3.1: sweep one dimension along one '
            'trajectory of Table 5.3', pool)
    p.add_argument('--robot', required=True, help='robot name in config/ or a YAML path')
    p.add_argument('--trajectory', type=int, required=True, choices=trajectory_choices,
                   metavar='N', help='Table 5.3 trajectory, 1-7')
    p.add_argument('--dimension', required=True, metavar='DIM', type=_dimension,
                   help=f'one of {", ".join(DIMENSIONS)} (thesis symbols: L1 positive to the '
                        'right; 2L2 with the caster track unchanged)')
    p.add_argument('--values', metavar='V', nargs='+', action='extend',
                   type=number_list('m', at_least=-100.0, at_most=100.0, max_count=1000),
                   help='values [m], as 0.1,0.2,0.3 or 0.1 0.2 0.3 (default: Table 5.4 for '
                        'archie_junior, 5.7 for nico_bot)')
    p.add_argument('--json', action='store_true', help='print only the JSON document')
    p.add_argument('--plot', metavar='FILE.png', type=output_file(PLOT_SUFFIXES),
                   help='plot file (default in --out); its folder must exist')

    p = add('sweep', _sweep, 'Sec. 5.3.1: every dimension over its Table 5.4 / 5.7 range on '
            'every trajectory (the full study)', pool)
    p.add_argument('--robot', required=True, help='robot name in config/ or a YAML path')
    p.add_argument('--trajectories', metavar='1,2,...', type=trajectories, help='default: 1-7')
    p.add_argument('--dimensions', metavar='d1,d3,...', type=_dimension_list,
                   help='default: d1,d3,d4,L1,2L2')

    p = add('table', _table, 'sensitivity summary: each dimension moved by +-step on each '
            'trajectory', pool)
    p.add_argument('--robot', required=True, help='robot name in config/ or a YAML path')
    p.add_argument('--trajectories', metavar='1,2,...', type=trajectories, help='default: 1-7')
    p.add_argument('--step', type=real('m', above=0.0, at_most=5.0), default=0.2,
                   help='change of each dimension [m], in metres, not relative (default 0.2)')

    p = add('compare-scale', _compare_scale, 'Sec. 5.3.2: normalised peak-force ratios of a '
            'large and a small robot over the dimension ranges of Tables 5.4 and 5.7', pool)
    p.add_argument('--large', default='archie_junior')
    p.add_argument('--small', default='nico_bot')
    p.add_argument('--trajectory', type=int, choices=trajectory_choices, metavar='N',
                   help='use this trajectory for every dimension (default: where each '
                        'dimension matters most for the large robot)')

    p = add('stability', _stability, 'Sec. 5.4: Tables 5.8 and 5.9, deviation against caster '
            'trail and lateral COM position')
    p.add_argument('--robot', default='archie_junior')

    p = add('chassis', _chassis, 'Sec. 5.4: Table 5.10, worst-case splay/compression '
            'against caster trail')
    p.add_argument('--robot', default='archie_junior')
    p.add_argument('--duration', type=_run_duration(10.0), default=10.0,
                   help=f'acceleration run [s] (default 10, at most {MAX_RUN_DURATION:g})')

    p = add('inertia', _inertia, 'Sec. 5.5: Tables 5.11/5.12, peak drive force against track '
            'width')
    p.add_argument('--robot', default='archie_junior')
    p.add_argument('--duration', type=_run_duration(106.0), default=106.0,
                   help='spin run [s] (default 106, as trajectories 6/7; at most '
                        f'{MAX_RUN_DURATION:g})')

    p = add('case-study', _case_study, 'Sec. 5.6: Archie Junior on trajectories 6 and 7 with '
            'mu = 0.37 and 80 %% drivetrain efficiency', pool)
    p.add_argument('--robot', default='archie_junior')
    p.add_argument('--friction', type=real('', above=0.0, at_most=3.0), default=0.37,
                   help='tire friction coefficient mu, (0, 3] (default 0.37)')
    p.add_argument('--efficiency', type=real('', above=0.0, at_most=1.0,
                                             why='a fraction: 0.8 is 80 %'),
                   default=0.8, help='drivetrain efficiency, (0, 1] (default 0.8)')

    p = add('caster-rig', _caster_rig, 'Sec. 4.1: caster rig, Table 4.1 configurations at the '
            'rig speeds')
    p.add_argument('--initial-angle', type=real('deg', at_least=-360.0, at_most=360.0),
                   default=175.0, help='theta5i [deg], -360 to 360 (default 175)')

    p = add('solidworks', _solidworks, 'Sec. 4.2: Table 4.4 torque tests on the simplified '
            'vehicle')
    p.add_argument('--robot', default='solidworks_test_vehicle')
    p.add_argument('--duration', type=_run_duration(10.0), default=10.0,
                   help=f'run [s] (default 10, at most {MAX_RUN_DURATION:g})')
    return parser


def _run(argv: list) -> int:
    args = build_parser().parse_args(argv)
    if not hasattr(args, 'workers'):
        return args.func(args)
    from ddmr_twin.parallel import from_arguments
    with from_arguments(args, quiet=args.quiet) as executor:
        args.executor = executor
        return args.func(args)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one study command; returns the exit status (2 on bad input, 130 on Ctrl-C)."""
    argv, debug = pop_debug(sys.argv[1:] if argv is None else argv)
    return run_guarded(_run, argv, debug=debug)


if __name__ == '__main__':
    sys.exit(main())
