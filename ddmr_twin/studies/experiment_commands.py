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
The study commands of single experiments: stability, chassis, inertia, case study, rigs.

``stability`` (Tables 5.8/5.9), ``chassis`` (Table 5.10), ``inertia`` (Tables 5.11/5.12),
``case-study`` (Sec. 5.6), ``caster-rig`` (Sec. 4.1) and ``solidworks`` (Table 4.4). Each
takes the parsed arguments of :func:`ddmr_twin.studies.cli.build_parser` and returns the
exit status.
"""

from __future__ import annotations

import math

from ddmr_twin.progress import Progress
from ddmr_twin.studies.command_output import robot_named, wrote


def run_stability(args) -> int:
    from ddmr_twin.studies import common, plotting, stability
    out = common.output_dir(args.out, 'stability')   # before any work
    robot = robot_named(args.robot)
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
    wrote(args, files)
    return 0


# --- chassis -----------------------------------------------------------------------------

def run_chassis(args) -> int:
    from ddmr_twin.studies import chassis, common, plotting
    out = common.output_dir(args.out, 'chassis')   # before any work
    robot = robot_named(args.robot)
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
    wrote(args, files)
    return 0


# --- inertia -----------------------------------------------------------------------------

def run_inertia(args) -> int:
    from ddmr_twin.studies import common, inertia, plotting
    out = common.output_dir(args.out, 'inertia')   # before any work
    robot = robot_named(args.robot)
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
    wrote(args, files)
    return 0


# --- case-study --------------------------------------------------------------------------

def run_case_study(args) -> int:
    from ddmr_twin.studies import case_study, common, plotting
    out = common.output_dir(args.out, 'case-study')   # before any work
    robot = case_study.case_robot(robot_named(args.robot), args.friction, args.efficiency)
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
                                      progress=Progress('case-study fixes', args.quiet, 'cases'))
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
    wrote(args, files)
    return 0


# --- caster-rig --------------------------------------------------------------------------

def run_caster_rig(args) -> int:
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
    wrote(args, files)
    return 0


# --- solidworks --------------------------------------------------------------------------

def run_solidworks(args) -> int:
    from ddmr_twin.studies import common, plotting, solidworks
    out = common.output_dir(args.out, 'solidworks')   # before any work
    robot = robot_named(args.robot)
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
    wrote(args, files)
    return 0


__all__ = ['run_caster_rig', 'run_case_study', 'run_chassis', 'run_inertia',
           'run_solidworks', 'run_stability']
