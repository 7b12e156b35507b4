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
The study commands that run many cases on the executor (``--workers``, ``--scheduler``).

``sensitivity`` (one dimension along one trajectory), ``sweep`` (the full Table 5.4 / 5.7
study), ``table`` (each dimension moved by +-step) and ``compare-scale`` (Sec. 5.3.2).
Each takes the parsed arguments of :func:`ddmr_twin.studies.cli.build_parser`, with the
executor in ``args.executor``, and returns the exit status.
"""

from __future__ import annotations

import json
from pathlib import Path
import time

from ddmr_twin.progress import Progress
from ddmr_twin.studies.command_output import percent, robot_named, safe_name, wrote


def run_sensitivity(args) -> int:
    from ddmr_twin.studies import common, plotting
    from ddmr_twin.studies.sensitivity import sweep
    out = common.output_dir(args.out, 'sensitivity')   # before any work
    robot = robot_named(args.robot)
    dim = common.resolve_dimension(args.dimension)
    values = [v for group in args.values for v in group] if args.values else None
    result = sweep(robot, args.trajectory, dim, values, workers=args.executor,
                   progress=Progress('sensitivity', args.quiet, 'cases'))
    stem = f'{robot.name}_t{args.trajectory}_{safe_name(dim.name)}'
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
    wrote(args, files)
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

def run_sweep(args) -> int:
    from ddmr_twin.model.trajectories import TRAJECTORIES
    from ddmr_twin.studies import common, plotting
    from ddmr_twin.studies.sensitivity import full_study
    out = common.output_dir(args.out, 'sweep')   # before any work
    robot = robot_named(args.robot)
    trajectories = args.trajectories or list(TRAJECTORIES)
    symbols = args.dimensions or list(common.SYMBOLS)
    start = time.monotonic()
    results = full_study(robot, trajectories, symbols, workers=args.executor,
                         progress=Progress('sweep', args.quiet, 'cases'))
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
            files.append(_plot_sweep(out / f'{robot.name}_{safe_name(symbol)}.png',
                                     [(f'trajectory {r.trajectory}', r) for r in rs],
                                     robot.name, common.resolve_dimension(symbol), plotting))
    print(f'{sum(len(r.points) for r in results.values())} cases in {wall:.1f} s')
    wrote(args, files)
    return 0


# --- table -------------------------------------------------------------------------------

def run_table(args) -> int:
    from ddmr_twin.model.trajectories import TRAJECTORIES
    from ddmr_twin.studies import common, plotting
    from ddmr_twin.studies.table import summary_table
    out = common.output_dir(args.out, 'table')   # before any work
    robot = robot_named(args.robot)
    trajectories = args.trajectories or list(TRAJECTORIES)
    table = summary_table(robot, trajectories, args.step, workers=args.executor,
                          progress=Progress('table', args.quiet, 'cases'))
    files = [common.write_json(out / f'{robot.name}.json', table.as_dict())]
    csv_rows = []
    for figure in common.FIGURES:
        header = ['dimension', 'change [m]'] + [f'T{n} [%]' for n in trajectories] + ['most']
        rows = []
        for row in table.rows:
            rows.append([f'{row.symbol} {row.reference:g}->{row.value:g}'
                         + (' *' if row.com_outside_support else ''),
                         f'{row.value - row.reference:+g}']
                        + [percent(row.change[figure][n]) for n in trajectories]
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
            cells.append(f'T{n} ({direction}{args.step:g} m: {percent(change)} %)')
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
    wrote(args, files)
    return 0


# --- compare-scale -----------------------------------------------------------------------

def run_compare_scale(args) -> int:
    from ddmr_twin.studies import common, plotting
    from ddmr_twin.studies.compare_scale import AXIS_LABELS, compare_scale
    out = common.output_dir(args.out, 'compare-scale')   # before any work
    large, small = robot_named(args.large), robot_named(args.small)
    result = compare_scale(large, small, args.trajectory, workers=args.executor,
                           progress=Progress('compare-scale', args.quiet, 'cases'))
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
    wrote(args, files)
    return 0


__all__ = ['run_compare_scale', 'run_sensitivity', 'run_sweep', 'run_table']
