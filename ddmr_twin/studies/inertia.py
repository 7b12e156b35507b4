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
Chassis inertia, Sec. 5.5: peak drive force against track width, Tables 5.11 and 5.12.

Each row sets 2L2, 2L3, d1, I_G and M_G of Archie Junior (its other dimensions unchanged)
and the vehicle turns anticlockwise on the spot on level ground, the yaw rate ramped at
0.01 rad/s^2. The thesis does not say for how long; the run is the spin of trajectories 6/7
(ramp to 0.061 rad/s, then held, :data:`DURATION` = 106 s), so the casters swing round and
settle as on those trajectories.

Table 5.12 as printed repeats the 1.65 m row and lacks 2.65 m; its d1 column is Table
5.11's. :data:`TABLE_5_12` uses Table 5.11's ten track widths and d1 values with the
constant 2L3, I_G and M_G of Table 5.12, so both tests share one grid.
"""

from __future__ import annotations

from dataclasses import dataclass

from ddmr_twin.config import RobotParameters

# (2L2 [m], 2L3 [m], d1 [m], I_G [kg m^2], M_G [kg])
TABLE_5_11 = (
    (1.05, 1.05, 0.71, 738.75, 936.97),
    (1.25, 1.25, 0.71, 826.48, 947.77),
    (1.45, 1.45, 0.72, 933.16, 958.57),
    (1.65, 1.65, 0.72, 1059.0, 969.37),
    (1.85, 1.85, 0.72, 1204.23, 980.17),
    (2.05, 2.05, 0.72, 1369.06, 990.97),
    (2.25, 2.25, 0.72, 1553.71, 1001.77),
    (2.45, 2.45, 0.72, 1758.38, 1012.57),
    (2.65, 2.65, 0.72, 1983.31, 1023.37),
    (2.85, 2.85, 0.73, 2229.4, 1034.51),
)
TABLE_5_12 = tuple((w, 1.05, d1, 738.75, 936.97) for w, _, d1, _, _ in TABLE_5_11)
TABLES = {'5.11': TABLE_5_11, '5.12': TABLE_5_12}
LABELS = {'5.11': 'test 1: chassis widened with the track (Table 5.11)',
          '5.12': 'test 2: chassis unchanged (Table 5.12)'}
DURATION = 106.0        # [s]


@dataclass(frozen=True)
class InertiaRun:
    """One table: its rows and the peak drive force of each."""

    table: str
    rows: tuple
    peak_drive_force: list      # [N]
    energy: list                # [J]

    def as_dict(self) -> dict:
        return {'table': self.table, 'label': LABELS[self.table],
                'rows': [dict(zip(('track_width', 'caster_track_width', 'com_x', 'yaw_inertia',
                                   'mass', 'peak_drive_force', 'energy'), (*r, f, e)))
                         for r, f, e in zip(self.rows, self.peak_drive_force, self.energy)]}


def variant(robot: RobotParameters, row: tuple) -> RobotParameters:
    """``robot`` with one table row: 2L2, 2L3, d1, I_G, M_G; level ground."""
    track, caster_track, d1, inertia, mass = row
    return robot.replace(**{
        'drive_wheels.track_width': track, 'casters.track_width': caster_track,
        'body.com_x': d1, 'body.com_y': 0.0, 'body.yaw_inertia': inertia, 'body.mass': mass,
        'terrain.slope_primary': 0.0, 'terrain.slope_secondary': 0.0})


def run_table(robot: RobotParameters, table: str, duration: float = DURATION,
              dt: float = 1e-3) -> InertiaRun:
    """Peak drive force of each row of Table ``table`` ('5.11' or '5.12')."""
    from ddmr_twin.model import inverse_summary_batch, spin
    rows = TABLES[table]
    summaries = inverse_summary_batch([variant(robot, r) for r in rows],
                                      spin(dt=dt, duration=duration))
    return InertiaRun(table, rows, [s.peak_drive_force for s in summaries],
                      [s.energy for s in summaries])
