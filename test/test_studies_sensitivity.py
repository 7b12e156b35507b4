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
The physics the sensitivity study relies on (Sec. 5.3), on Archie Junior.

Each case is one inverse-dynamics run of a Table 5.3 trajectory (about 0.05 s compiled).
Monotonic trends are checked on the trajectories where the thesis finds the peak drive
force (6: on the spot, level) and on an S-path (1 level, 2 on the slope), with a minimum
overall change so that a flat response fails too.
"""

import math

from ddmr_twin.config import load_robot
from ddmr_twin.studies import common
from ddmr_twin.studies.sensitivity import full_study, sweep
from ddmr_twin.studies.table import summary_table
import pytest


@pytest.fixture(scope='module')
def archie():
    return load_robot('archie_junior')


def _peaks(robot, trajectory, dimension, values):
    return sweep(robot, trajectory, dimension, values).column('peak_drive_force')


def _strictly(values, sign):
    return all(sign * (b - a) > 0.0 for a, b in zip(values, values[1:]))


@pytest.mark.parametrize('trajectory', [6, 2])
def test_peak_drive_force_falls_as_trail_grows(archie, trajectory):
    peaks = _peaks(archie, trajectory, 'd4', [0.04, 0.2, 0.4, 0.6])
    assert _strictly(peaks, -1), peaks
    assert peaks[-1] < 0.8 * peaks[0]   # the 1/d4 of (3.46) is not a small effect


@pytest.mark.parametrize('trajectory', [6, 1])
def test_peak_drive_force_falls_as_track_width_grows(archie, trajectory):
    peaks = _peaks(archie, trajectory, '2L2', [1.0, 1.6, 2.2, 3.1])
    assert _strictly(peaks, -1), peaks
    assert peaks[-1] < 0.8 * peaks[0]   # the turning moment arm L2 of (3.37)


@pytest.mark.parametrize('trajectory', [6, 1])
def test_peak_drive_force_rises_as_com_moves_away_from_axle(archie, trajectory):
    peaks = _peaks(archie, trajectory, 'd1', [0.4, 1.0, 1.6, 2.0])
    assert _strictly(peaks, +1), peaks
    assert peaks[-1] > 1.2 * peaks[0]   # m d1 terms and the caster load of (3.64)


def test_lateral_com_offset_raises_peak_and_is_mirror_symmetric_on_level_s_path(archie):
    right = sweep(archie, 1, 'L1', [0.0, 0.3, 0.6])
    left = sweep(archie, 1, 'L1', [-0.3])
    peaks = right.column('peak_drive_force')
    assert _strictly(peaks, +1), peaks
    # the S-path turns left and right by pi: mirroring the COM swaps the turns
    assert left.points[0].peak_drive_force == pytest.approx(peaks[1], rel=1e-3)


def test_climbing_path_needs_more_energy(archie):
    # trajectory 4 (path 3) starts uphill: two of its three equal straights climb; trajectory
    # 5 (path 4) starts downhill, so two descend. Regeneration is counted (3.79).
    up = sweep(archie, 4, 'd1', [archie.body.com_x]).points[0]
    down = sweep(archie, 5, 'd1', [archie.body.com_x]).points[0]
    level = sweep(archie, 1, 'd1', [archie.body.com_x]).points[0]
    assert up.energy > level.energy > down.energy


def test_config_name_uses_config_sign(archie):
    by_symbol = sweep(archie, 2, 'L1', [0.3]).points[0]
    by_key = sweep(archie, 2, 'body.com_y', [-0.3]).points[0]
    assert by_key.peak_drive_force == by_symbol.peak_drive_force
    assert sweep(archie, 2, 'track_width', [2.0]).points[0] == \
        sweep(archie, 2, '2L2', [2.0]).points[0]


def test_track_width_leaves_caster_track_and_slope_is_set(archie):
    dim = common.resolve_dimension('2L2')
    robot = dim.apply(archie, 3.0)
    assert robot.drive_wheels.track_width == 3.0
    assert robot.casters.track_width == archie.casters.track_width
    from ddmr_twin.studies.sensitivity import variants
    v = variants(archie, 7, dim, [2.0])[0]
    assert v.terrain.slope_primary == pytest.approx(math.radians(5.0))
    assert variants(archie, 6, dim, [2.0])[0].terrain.slope_primary == 0.0


def test_table_5_4_ranges():
    r = common.TABLE_RANGES['archie_junior']
    assert r['d1'] == pytest.approx([0.2 * i for i in range(11)])
    assert r['d3'][0] == 2.0 and r['d3'][-1] == 3.5 and len(r['d3']) == 11
    assert r['d4'][:3] == [0.001, 0.04, 0.08] and r['d4'][-1] == 0.6 and len(r['d4']) == 16
    assert r['L1'][-1] == 1.0 and len(r['L1']) == 11
    assert r['2L2'][0] == 0.4 and r['2L2'][-1] == 4.0 and len(r['2L2']) == 13
    n = common.TABLE_RANGES['nico_bot']
    assert n['d4'][:3] == [0.001, 0.03, 0.06] and n['d4'][-1] == 0.45
    assert n['2L2'][-1] == 1.64 and n['d3'][-1] == 0.9


def test_extreme_com_values_are_run_and_flagged(archie):
    result = sweep(archie, 6, 'L1', [0.0, 1.0])
    assert [p.com_outside_support for p in result.points] == [False, True]
    assert all(math.isfinite(p.peak_drive_force) for p in result.points)


def test_process_pool_gives_the_serial_results(archie):
    values = {'d4': [0.04, 0.3], '2L2': [1.0, 2.5, 4.0]}
    serial = full_study(archie, (2, 6), ('d4', '2L2'), values=values, workers=1)
    pooled = full_study(archie, (2, 6), ('d4', '2L2'), values=values, workers=2, chunk=1)
    assert serial.keys() == pooled.keys()
    for key in serial:
        assert serial[key].points == pooled[key].points


def test_summary_table_references_and_directions(archie):
    table = summary_table(archie, (1, 6), step=0.2)
    rows = {(r.symbol, r.direction): r for r in table.rows}
    assert rows[('d3', '-')].reference == 3.5 and rows[('d3', '-')].value == 3.3
    assert ('d4', '-') not in rows      # 0.13 - 0.2 m is not a trail
    assert rows[('d1', '+')].value == pytest.approx(archie.body.com_x + 0.2)
    for n in (1, 6):
        assert rows[('d4', '+')].change['peak_drive_force'][n] < 0.0
        assert rows[('2L2', '+')].change['peak_drive_force'][n] < 0.0
        assert rows[('d1', '+')].change['peak_drive_force'][n] > 0.0
    n, direction, change = table.most_sensitive('d4', 'peak_drive_force')
    assert n in (1, 6) and direction == '+' and change < 0.0
