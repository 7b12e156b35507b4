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
import sys
from typing import Sequence

from ddmr_twin.arguments import (ArgumentParser, number_list, output_directory,
                                 output_file, pop_debug, real, run_guarded)
from ddmr_twin.errors import DdmrError
from ddmr_twin.studies.experiment_commands import (run_case_study, run_caster_rig, run_chassis,
                                                   run_inertia, run_solidworks, run_stability)
from ddmr_twin.studies.sweep_commands import (run_compare_scale, run_sensitivity, run_sweep,
                                              run_table)

PROG = 'python -m ddmr_twin study'
PLOT_SUFFIXES = ('.png', '.pdf', '.svg')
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
    p = add('sensitivity', run_sensitivity, 'Sec. 5.3.1: sweep one dimension along one '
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

    p = add('sweep', run_sweep, 'Sec. 5.3.1: every dimension over its Table 5.4 / 5.7 range on '
            'every trajectory (the full study)', pool)
    p.add_argument('--robot', required=True, help='robot name in config/ or a YAML path')
    p.add_argument('--trajectories', metavar='1,2,...', type=trajectories, help='default: 1-7')
    p.add_argument('--dimensions', metavar='d1,d3,...', type=_dimension_list,
                   help='default: d1,d3,d4,L1,2L2')

    p = add('table', run_table, 'sensitivity summary: each dimension moved by +-step on each '
            'trajectory', pool)
    p.add_argument('--robot', required=True, help='robot name in config/ or a YAML path')
    p.add_argument('--trajectories', metavar='1,2,...', type=trajectories, help='default: 1-7')
    p.add_argument('--step', type=real('m', above=0.0, at_most=5.0), default=0.2,
                   help='change of each dimension [m], in metres, not relative (default 0.2)')

    p = add('compare-scale', run_compare_scale, 'Sec. 5.3.2: normalised peak-force ratios of a '
            'large and a small robot over the dimension ranges of Tables 5.4 and 5.7', pool)
    p.add_argument('--large', default='archie_junior')
    p.add_argument('--small', default='nico_bot')
    p.add_argument('--trajectory', type=int, choices=trajectory_choices, metavar='N',
                   help='use this trajectory for every dimension (default: where each '
                        'dimension matters most for the large robot)')

    p = add('stability', run_stability, 'Sec. 5.4: Tables 5.8 and 5.9, deviation against caster '
            'trail and lateral COM position')
    p.add_argument('--robot', default='archie_junior')

    p = add('chassis', run_chassis, 'Sec. 5.4: Table 5.10, worst-case splay/compression '
            'against caster trail')
    p.add_argument('--robot', default='archie_junior')
    p.add_argument('--duration', type=_run_duration(10.0), default=10.0,
                   help=f'acceleration run [s] (default 10, at most {MAX_RUN_DURATION:g})')

    p = add('inertia', run_inertia, 'Sec. 5.5: Tables 5.11/5.12, peak drive force against track '
            'width')
    p.add_argument('--robot', default='archie_junior')
    p.add_argument('--duration', type=_run_duration(106.0), default=106.0,
                   help='spin run [s] (default 106, as trajectories 6/7; at most '
                        f'{MAX_RUN_DURATION:g})')

    p = add('case-study', run_case_study, 'Sec. 5.6: Archie Junior on trajectories 6 and 7 with '
            'mu = 0.37 and 80 %% drivetrain efficiency', pool)
    p.add_argument('--robot', default='archie_junior')
    p.add_argument('--friction', type=real('', above=0.0, at_most=3.0), default=0.37,
                   help='tire friction coefficient mu, (0, 3] (default 0.37)')
    p.add_argument('--efficiency', type=real('', above=0.0, at_most=1.0,
                                             why='a fraction: 0.8 is 80 %'),
                   default=0.8, help='drivetrain efficiency, (0, 1] (default 0.8)')

    p = add('caster-rig', run_caster_rig, 'Sec. 4.1: caster rig, Table 4.1 configurations at the '
            'rig speeds')
    p.add_argument('--initial-angle', type=real('deg', at_least=-360.0, at_most=360.0),
                   default=175.0, help='theta5i [deg], -360 to 360 (default 175)')

    p = add('solidworks', run_solidworks, 'Sec. 4.2: Table 4.4 torque tests on the simplified '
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
