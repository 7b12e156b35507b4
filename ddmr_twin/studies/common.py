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
Shared pieces of the design studies: dimensions, value ranges, the case runner, output.

The five key dimensions of Sec. 5.3 are addressed by their thesis symbols or their
configuration names (see :data:`DIMENSIONS`):

==========  ============================  ========================================
symbol      configuration key             meaning (thesis sign)
==========  ============================  ========================================
``d1``      ``body.com_x``                COM ahead of the drive axle [m]
``d3``      ``casters.wheel_base``        drive axle to caster king pins [m]
``d4``      ``casters.trail``             caster trail [m]
``L1``      ``body.com_y`` (= -L1)        COM to the *right* of the centre line [m]
``2L2``     ``drive_wheels.track_width``  drive-wheel track width [m]; 2 L3 unchanged
==========  ============================  ========================================
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
import functools
import json
import math
import os
from pathlib import Path
from typing import Callable, Iterable, Sequence

from ddmr_twin.config import RobotParameters
from ddmr_twin.errors import ConfigError
import numpy as np

Progress = Callable[[int, int], None]   # (done, total); the CLI draws it on a terminal

FIGURES = ('peak_drive_force', 'energy', 'peak_shear_force', 'peak_splay_force')
FIGURE_LABELS = {
    'peak_drive_force': ('peak drive force |F1,2|max', 'N'),
    'energy': ('energy (3.79)', 'J'),
    'peak_shear_force': ('peak shear force |F17|max', 'N'),
    'peak_splay_force': ('peak splay force |F18|max', 'N'),
}


@dataclass(frozen=True)
class Dimension:
    """One key dimension of Sec. 5.3: ``config value = sign * value``."""

    name: str           # as the user addresses it ('L1', 'body.com_y', ...)
    symbol: str         # thesis symbol of the same quantity ('L1')
    key: str            # dotted configuration key
    sign: float         # +1, or -1 for L1 (thesis: positive to the right)
    description: str

    def value_of(self, robot: RobotParameters) -> float:
        """Return the dimension of ``robot`` in this dimension's meaning [m]."""
        group, _, field = self.key.partition('.')
        return self.sign * getattr(getattr(robot, group), field) + 0.0

    def apply(self, robot: RobotParameters, value: float) -> RobotParameters:
        """Return a validated copy of ``robot`` with this dimension set to ``value`` [m]."""
        if not (isinstance(value, (int, float)) and math.isfinite(value)):
            raise ConfigError(f'{self.name} = {value!r}: must be a finite number')
        try:
            return robot.replace(**{self.key: float(self.sign * value),
                                    'model.allow_com_outside_support': True})
        except ConfigError as err:
            raise ConfigError(f'{self.name} = {value:g}: {err}') from None


_SYMBOLS = {
    'd1': ('body.com_x', 1.0, 'longitudinal position of the COM, ahead of the drive axle'),
    'd3': ('casters.wheel_base', 1.0, 'wheel base, drive axle to caster king pins'),
    'd4': ('casters.trail', 1.0, 'caster trail'),
    'L1': ('body.com_y', -1.0, 'lateral position of the COM, positive to the right'),
    '2L2': ('drive_wheels.track_width', 1.0,
            'drive-wheel track width (caster track width unchanged)'),
}
SYMBOLS = tuple(_SYMBOLS)
SYMBOL_UNITS = 'm'


def _build_dimensions() -> dict:
    dims = {}
    for symbol, (key, sign, text) in _SYMBOLS.items():
        dims[symbol] = Dimension(symbol, symbol, key, sign, text)
        config_text = text if sign > 0 else 'lateral position of the COM, positive to the left'
        for alias in (key, key.partition('.')[2]):
            dims[alias] = Dimension(alias, symbol, key, 1.0, config_text)
    return dims


DIMENSIONS = _build_dimensions()


def resolve_dimension(name: str) -> Dimension:
    """Return the :class:`Dimension` called ``name`` (thesis symbol or configuration name)."""
    try:
        return DIMENSIONS[name]
    except KeyError:
        raise ConfigError(
            f'unknown dimension {name!r}; expected one of {", ".join(DIMENSIONS)}') from None


def _range(start: float, stop: float, step: float) -> list:
    n = int(round((stop - start) / step)) + 1
    return [round(start + i * step, 10) for i in range(n)]


# Table 5.4 (Archie Junior) and Table 5.7 (Nico Bot), in the thesis symbols' meaning [m]
TABLE_RANGES = {
    'archie_junior': {
        'd1': _range(0.0, 2.0, 0.2),
        'd3': _range(2.0, 3.5, 0.15),
        'd4': [0.001] + _range(0.04, 0.6, 0.04),
        'L1': _range(0.0, 1.0, 0.1),
        '2L2': _range(0.4, 4.0, 0.3),
    },
    'nico_bot': {
        'd1': _range(0.0, 0.75, 0.075),
        'd3': _range(0.3, 0.9, 0.06),
        'd4': [0.001] + _range(0.03, 0.45, 0.03),
        'L1': _range(0.0, 0.4, 0.04),
        '2L2': _range(0.2, 1.64, 0.12),
    },
}
TABLE_OF_RANGES = {'archie_junior': 'Table 5.4', 'nico_bot': 'Table 5.7'}


def default_values(robot: RobotParameters, dimension: Dimension) -> list:
    """Return the thesis's value range of ``dimension`` for ``robot`` (Table 5.4 or 5.7)."""
    ranges = TABLE_RANGES.get(robot.name)
    if ranges is None:
        raise ConfigError(f'robot {robot.name!r}: the thesis gives value ranges only for '
                          f'{" and ".join(TABLE_RANGES)} (for another robot, run study '
                          'sensitivity with --values)')
    sign = dimension.sign * _SYMBOLS[dimension.symbol][1]   # config alias of L1: -1
    return [sign * v + 0.0 for v in ranges[dimension.symbol]]


def parse_values(text: str) -> list:
    """``'0.1,0.2,0.3'`` -> [0.1, 0.2, 0.3]; raises ConfigError naming a bad entry."""
    values = []
    for item in text.split(','):
        item = item.strip()
        try:
            value = float(item)
        except ValueError:
            raise ConfigError(f'--values: {item!r} is not a number '
                              '(expected a comma-separated list such as 0.1,0.2,0.3)') from None
        if not math.isfinite(value):
            raise ConfigError(f'--values: {item!r}: values must be finite')
        values.append(value)
    if not values:
        raise ConfigError('--values: expected at least one value')
    return values


def parse_int_list(text: str, option: str, allowed: Iterable[int]) -> list:
    """``'1,2,7'`` -> [1, 2, 7], each in ``allowed``; raises ConfigError otherwise."""
    allowed = list(allowed)
    out = []
    for item in text.split(','):
        try:
            value = int(item.strip())
        except ValueError:
            raise ConfigError(f'{option}: {item.strip()!r} is not an integer') from None
        if value not in allowed:
            raise ConfigError(f'{option}: {value} is not one of '
                              f'{", ".join(str(a) for a in allowed)}')
        if value not in out:
            out.append(value)
    return out


def com_outside_support(robot: RobotParameters) -> bool:
    """Tell whether G lies outside the wheel polygon (the configuration's own check)."""
    try:
        robot.replace(**{'model.allow_com_outside_support': False})
    except ConfigError:
        return True
    return False


def with_slope(robot: RobotParameters, slope: float) -> RobotParameters:
    """``robot`` on the primary slope theta_2p = ``slope`` [rad]."""
    return robot.replace(**{'terrain.slope_primary': float(slope)})


# --- the inverse-dynamics runner (Sec. 5.3: prescribed trajectories of Table 5.3) ----------

@functools.lru_cache(maxsize=8)
def _trajectory(number: int, dt: float):
    from ddmr_twin.model import study_trajectory
    return study_trajectory(number, dt)


def _summaries(number: int, ps: np.ndarray, dt: float) -> list:
    """Figures of merit of the parameter rows ``ps`` on Table 5.3 trajectory ``number``."""
    from ddmr_twin.model import inverse_summary_batch
    motion, _, heading = _trajectory(number, dt)
    return inverse_summary_batch(ps, motion, initial_headings=heading)


def warm_up() -> None:
    """Compile (or load from the numba cache) the inverse kernels in this process."""
    from ddmr_twin.model import inverse_summary_batch, pack, spin
    from ddmr_twin.config import load_robot
    inverse_summary_batch(pack(load_robot('archie_junior'))[None, :], spin(duration=0.01))


def default_workers() -> int:
    """Worker processes by default: the CPUs (:func:`ddmr_twin.parallel.default_workers`)."""
    from ddmr_twin.parallel import default_workers as cpus
    return cpus()


def run_trajectory_cases(cases: Sequence[tuple], dt: float = 1e-3, workers=1,
                         progress: Progress | None = None, chunk: int | None = None) -> list:
    """
    Run ``cases`` of (trajectory number, [robot variants]) with the inverse model.

    Each variant must already carry the trajectory's slope. Returns, per case, the list of
    :class:`~ddmr_twin.model.FiguresOfMerit`. ``workers`` is a
    :class:`ddmr_twin.parallel.Executor` (the command's: a local or remote Dask cluster) or
    a number of local processes (1: this process). One task is a block of at most ``chunk``
    variants through the batch kernel (default: about four blocks per worker thread, at
    most 8 variants); the kernels are deterministic, so the figures are bit for bit those of
    one process. Dask workers load the compiled kernels from the numba cache
    (``NUMBA_CACHE_DIR``) that the warm-up here fills.
    """
    from ddmr_twin.model import pack_many
    from ddmr_twin.parallel import Executor
    own = None
    executor = workers
    if not isinstance(executor, Executor):
        executor = own = Executor(workers=int(workers))
    total = sum(len(robots) for _, robots in cases)
    try:
        if chunk is None:
            slots = executor.slots() if executor.distributed else 1
            chunk = max(1, min(8, -(-total // (4 * slots))))
        tasks = []   # (case index, start, trajectory, parameter rows)
        for index, (number, robots) in enumerate(cases):
            for start in range(0, len(robots), chunk):
                tasks.append((index, start, number, pack_many(robots[start:start + chunk])))
        warm_up()
        if len(tasks) <= 1 and executor.scheduler is None:
            executor = Executor(workers=1)      # one block: no cluster to start for it
        blocks = executor.map(_summaries, [(number, ps, dt) for _, _, number, ps in tasks],
                              progress, sizes=[ps.shape[0] for _, _, _, ps in tasks])
    finally:
        if own is not None:
            own.close()
    results = [[None] * len(robots) for _, robots in cases]
    for (index, start, _, _), summaries in zip(tasks, blocks):
        results[index][start:start + len(summaries)] = summaries
    return results


# --- output ------------------------------------------------------------------------------

def output_dir(path: str | os.PathLike | None, study: str) -> Path:
    """``path`` or ``out/<study>/``, created."""
    out = Path(path) if path else Path('out') / study
    out.mkdir(parents=True, exist_ok=True)
    return out


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        value = float(value) + 0.0      # never -0.0
        return value if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def write_json(path: Path, data) -> Path:
    """Write ``data`` as JSON (numpy values converted, non-finite numbers as null)."""
    with open(path, 'w', encoding='utf-8') as stream:
        json.dump(_jsonable(data), stream, indent=1)
        stream.write('\n')
    return path


def write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence]) -> Path:
    """Write a CSV file with ``header`` and ``rows``."""
    with open(path, 'w', encoding='utf-8', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        for row in rows:
            writer.writerow([_fmt_csv(v) for v in row])
    return path


def _fmt_csv(value):
    if isinstance(value, (float, np.floating)):
        return repr(float(value) + 0.0)     # never -0.0
    return value


def format_table(header: Sequence[str], rows: Sequence[Sequence], title: str = '') -> str:
    """Format a plain-text table: numbers right-aligned with 5 significant digits."""
    def cell(v):
        if isinstance(v, (float, np.floating)):
            v = float(v) + 0.0          # never -0
            if not math.isfinite(v):
                return str(v)
            return f'{v:.5g}' if abs(v) < 1e6 else f'{v:.4e}'
        return str(v)

    text_rows = [[cell(v) for v in row] for row in rows]
    widths = [max([len(h)] + [len(r[i]) for r in text_rows]) for i, h in enumerate(header)]
    lines = [title] if title else []
    lines.append('  '.join(h.rjust(w) for h, w in zip(header, widths)))
    lines.append('  '.join('-' * w for w in widths))
    for row in text_rows:
        lines.append('  '.join(c.rjust(w) for c, w in zip(row, widths)))
    return '\n'.join(lines)
