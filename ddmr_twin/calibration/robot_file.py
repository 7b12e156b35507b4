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
Write calibrated values into a robot YAML file's text, keeping everything else.

The robot files are ROS 2 ``--params-file`` documents in block style with a comment on
almost every line. Re-dumping the parsed YAML would lose the comments and the layout, so
the values are replaced in the text: each line ``key: value  # comment`` is located by its
key path (indentation gives the parents, e.g. ``/** > ros__parameters > robot > body >
yaw_inertia``), and only the value token changes. A key the file does not spell out (a
default) is inserted under its group with the group's indentation. Floats are written in
positional notation with a decimal point, so YAML and rclpy read them as doubles.
"""

from __future__ import annotations

from dataclasses import dataclass
import re
import threading

from ddmr_twin.errors import CalibrationError
import numpy as np

_LINE = re.compile(r'^(?P<indent>[ ]*)(?P<key>[^\s#:][^:#]*?|"[^"]*"|\'[^\']*\'):'
                   r'(?P<space>[ ]*)(?P<value>[^#]*?)(?P<tail>[ ]*(#.*)?)$')


def yaml_float(value: float) -> str:
    """Format a float so that YAML 1.1 and rclpy read a double (no bare integers)."""
    text = f'{float(value):.7g}'
    if 'e' in text or 'E' in text:
        text = np.format_float_positional(float(text), trim='-')
    if '.' not in text and 'inf' not in text and 'nan' not in text:
        text += '.0'
    return text


def _parse(lines: list) -> list:
    """(line index, indent, key path tuple, has inline value) of every mapping line."""
    stack: list = []        # (indent, key)
    out = []
    for i, line in enumerate(lines):
        stripped = line.strip()
        if not stripped or stripped.startswith('#') or stripped.startswith('-'):
            continue
        match = _LINE.match(line.rstrip('\n'))
        if match is None:
            continue
        indent = len(match.group('indent'))
        key = match.group('key').strip().strip('"\'')
        while stack and stack[-1][0] >= indent:
            stack.pop()
        path = tuple(k for _, k in stack) + (key,)
        out.append((i, indent, path, bool(match.group('value').strip())))
        stack.append((indent, key))
    return out


def _find(entries: list, dotted: str):
    """Return the entry whose path ends with ``robot.<dotted>``."""
    suffix = ('robot', *dotted.split('.'))
    hits = [e for e in entries if e[2][-len(suffix):] == suffix]
    return hits[0] if hits else None


def replace_values(text: str, values: dict) -> str:
    """
    Return ``text`` with ``robot.<key>`` set to each value of ``values`` (dotted keys).

    Raises CalibrationError when a key's group is not in block style in the file.
    """
    lines = text.splitlines(keepends=True)
    for dotted, value in values.items():
        entries = _parse(lines)
        entry = _find(entries, dotted)
        formatted = yaml_float(value)
        if entry is not None:
            index = entry[0]
            line = lines[index]
            ending = '\n' if line.endswith('\n') else ''
            match = _LINE.match(line.rstrip('\n'))
            if not entry[3]:
                raise CalibrationError(f'robot.{dotted}: has no inline value in the file')
            old = match.group('value')
            tail = match.group('tail')
            # keep the comment column where the old value was padded to it
            pad = max(1, len(old) + len(tail) - len(tail.lstrip(' ')) - len(formatted)) \
                if tail.strip() else 0
            lines[index] = (f'{match.group("indent")}{match.group("key")}:'
                            f'{match.group("space") or " "}{formatted}'
                            f'{" " * pad if tail.strip() else ""}{tail.lstrip(" ")}{ending}')
            continue
        group, _, name = dotted.rpartition('.')
        parent = _find(entries, group) if group else None
        if parent is None or parent[3]:
            raise CalibrationError(
                f'robot.{dotted}: cannot place it in the file (its group robot.{group} is '
                'missing or not written in block style)')
        children = [e for e in entries if e[2][:-1] == parent[2]]
        indent = children[0][1] if children else parent[1] + 2
        last = children[-1][0] if children else parent[0]
        # after the last line of the group (its last child and that child's own children)
        after = last
        for e in entries:
            if e[0] > last and e[2][:len(parent[2])] == parent[2] and len(e[2]) > len(parent[2]):
                after = e[0]
        lines.insert(after + 1, f'{" " * indent}{name}: {formatted}   # calibrated\n')
    return ''.join(lines)


def header_comment(lines: list) -> str:
    """Comment lines (``# ...``) to put at the top of a calibrated file."""
    return ''.join(f'# {line}\n' if line else '#\n' for line in lines)


def _format(value: float) -> str:
    import math
    return f'{value:.6g}' if math.isfinite(value) else '-'


def calibrated_text(robot_path, bags, result, command: str = 'calibrate') -> str:
    """
    Return the calibrated robot file: ``robot_path``'s text with the fitted values, a header.

    The header says when, by which command and method, from which bags, and each
    parameter's change with its 95 % interval (``result``: a CalibrationResult).
    """
    import datetime
    from pathlib import Path
    robot_path = Path(robot_path)
    text = robot_path.read_text(encoding='utf-8')
    stamp = datetime.datetime.now().isoformat(timespec='seconds')
    lines = [f'calibrated {stamp} by python -m ddmr_twin {command} --method {result.method}',
             f'from {", ".join(str(b) for b in bags)} ({result.samples} samples); '
             f'initial values: {robot_path.name}']
    for p in result.parameters:
        if p.identifiable:
            lines.append(f'  {p.key}: {_format(p.initial)} -> {_format(p.fitted)} '
                         f'(95 % [{_format(p.interval[0])}, {_format(p.interval[1])}])')
        else:
            lines.append(f'  {p.key}: not identified by these logs, unchanged ({p.note})')
    lines.append(f'RMS residual {result.rms_before:.4g} -> {result.rms_after:.4g} '
                 f'{result.unit}')
    scales = [p for p in result.parameters if p.key.startswith('torque_scale') and
              p.identifiable]
    if scales:
        lines.append('torque scales are not robot parameters: multiply the logged wheel '
                     'torque of that wheel by them')
    try:
        calibrated = replace_values(text, result.fitted_values())
    except CalibrationError as err:
        raise CalibrationError(f'{robot_path}: {err}') from err
    return header_comment(lines) + calibrated


@dataclass(frozen=True)
class WrittenFile:
    """A calibrated robot file written, and whether it reproduces the fit."""

    path: object                # Path
    rms: float                  # RMS residual of the written file on the fit's data
    reproduces_fit: bool        # equal to the reported RMS (0.1 %)
    verification: str           # one line saying so


def write_calibrated(out, robot_path, bags, result, datasets, options,
                     command: str = 'calibrate') -> WrittenFile:
    """
    Write the calibrated robot file ``out`` (:func:`calibrated_text`), checked first.

    The file must load back like any robot file and reproduce the RMS the report claims:
    it is loaded from a staging file next to ``out`` and its residuals on ``datasets``
    (those of the fit: here, or kept on the Dask workers, where it is evaluated) are
    computed before it replaces ``out``. A file that does not reproduce the fit is written
    all the same; :attr:`WrittenFile.verification` says so (the callers warn). The one
    writing path of ``calibrate --out`` and ``calibrate-fleet``.
    """
    import os
    from pathlib import Path
    from ddmr_twin.calibration.fit import residual_rms
    from ddmr_twin.config import load_robot
    out = Path(out)
    text = calibrated_text(robot_path, bags, result, command)
    staging = out.with_name(f'.{out.name}.{os.getpid()}.{threading.get_ident()}.tmp')
    staging.write_text(text, encoding='utf-8')
    try:
        written = load_robot(staging)
        rms = residual_rms(datasets, written, result.torque_scales, options)
    except BaseException:           # not loadable, not evaluable, or interrupted
        staging.unlink()
        raise
    reproduced = abs(rms - result.rms_after) <= 1e-3 * max(result.rms_after, 1e-9) + 1e-9
    verification = (f'the written file reproduces the RMS residual ({rms:.4g} '
                    f'{result.unit})') if reproduced else (
        f'the written file does NOT reproduce the fit: its RMS residual is {rms:.4g} '
        f'{result.unit} against the {result.rms_after:.4g} {result.unit} reported')
    os.replace(staging, out)
    return WrittenFile(out, rms, reproduced, verification)


__all__ = ['calibrated_text', 'header_comment', 'replace_values', 'write_calibrated',
           'WrittenFile', 'yaml_float']
