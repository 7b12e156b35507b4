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
One node parameter's specification: type, default, unit, range, choices, read-only.

Every parameter of the node is a :class:`ParameterSpec`: the node's table
(:data:`ddmr_twin.ros.parameters.PARAMETERS`) and the ``can.*`` parameters of hardware mode
(:data:`ddmr_twin.drive.can.settings.CAN_PARAMETERS`). One spec drives

* the validation (:meth:`ParameterSpec.check`: the type of the default, the closed range
  ``[low, high]``, the choices; a ConfigError that names the parameter),
* the rclpy declaration (descriptor with its range and read-only flag, in ``ros``),
* ``node --help`` (:meth:`ParameterSpec.bounds_text`) and the README's parameter table
  (:meth:`ParameterSpec.range_text`).

Plain data, below ``ros`` and ``drive``: it imports neither rclpy nor python-can.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

from ddmr_twin.errors import ConfigError


def alternatives(choices) -> str:
    """Return ``'a', 'b' or 'c'`` (reprs) for a message or a table."""
    texts = [repr(choice) for choice in choices]
    return texts[0] if len(texts) == 1 else f'{", ".join(texts[:-1])} or {texts[-1]}'


@dataclass(frozen=True)
class ParameterSpec:
    """
    One parameter; its type is the default's (None: a number taken from the robot).

    ``low``/``high``: the closed range of a number or an integer. ``nan_disables``: a
    number that NaN switches off, with ``sign`` 1 (>= 0), -1 (<= 0) or 0 (either sign)
    instead of a range. ``choices``: the values allowed. ``any_type``: a number or a string
    (declared with dynamic typing; the settings convert it).
    """

    name: str
    default: Any
    description: str
    unit: str = ''
    low: float | None = None
    high: float | None = None
    read_only: bool = False
    choices: tuple = ()
    nan_disables: bool = False
    sign: int = 1
    any_type: bool = False

    @property
    def kind(self) -> str:
        """Return 'bool', 'integer', 'number', 'string' or 'list'."""
        default = self.default
        if default is None or isinstance(default, float):
            return 'number'
        if isinstance(default, bool):
            return 'bool'
        if isinstance(default, int):
            return 'integer'
        if isinstance(default, str):
            return 'string'
        return 'list'

    def check(self, value):
        """
        Return ``value`` checked; raise ConfigError naming the parameter.

        An integer given for a number becomes a float, an integral float given for an
        integer an int. Lists are checked by their settings (covariances, joint names,
        topics).
        """
        name, kind = self.name, self.kind
        if kind == 'bool':
            if not isinstance(value, bool):
                raise ConfigError(f'{name} = {value!r}: expected true or false')
        elif kind == 'string':
            if not isinstance(value, str):
                raise ConfigError(f'{name} = {value!r}: expected a string')
        elif kind == 'integer':
            value = self._integer(value)
        elif kind == 'number':
            value = self._number(value)
        if self.choices and value not in self.choices:
            raise ConfigError(f'{name} = {value!r}: expected {alternatives(self.choices)}')
        return value

    def _integer(self, value) -> int:
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        low, high = self.low, self.high
        if isinstance(value, bool) or not isinstance(value, int) or (
                low is not None and not low <= value <= high):
            span = f' in [{low}, {high}]' if low is not None else ''
            raise ConfigError(f'{self.name} = {value!r}: expected an integer{span}')
        return value

    def _number(self, value) -> float:
        name = self.name
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f'{name} = {value!r}: expected a number')
        value = float(value)
        if self.default is None and math.isnan(value):
            return value            # NaN: taken from the robot
        if self.nan_disables:
            if math.isnan(value):
                return value
            if self.sign > 0 and not 0.0 <= value < math.inf:
                raise ConfigError(f'{name} = {value!r}: allowed range is [0, inf) or NaN (off)')
            if self.sign < 0 and not -math.inf < value <= 0.0:
                raise ConfigError(f'{name} = {value!r}: allowed range is (-inf, 0] or NaN '
                                  '(off)')
            if not math.isfinite(value):
                raise ConfigError(f'{name} = {value!r}: must be finite or NaN (off)')
            return value
        if self.low is not None and not (math.isfinite(value) and
                                         self.low <= value <= self.high):
            raise ConfigError(f'{name} = {value!r}: allowed range is [{self.low:g}, '
                              f'{self.high:g}] {self.unit}'.rstrip())
        if not math.isfinite(value):
            raise ConfigError(f'{name} = {value!r}: expected a finite number')
        return value

    def range_text(self) -> str:
        """Return the allowed values for the parameter table ('' when any of its type)."""
        if self.nan_disables:
            return {1: '>= 0 or NaN (off)', -1: '<= 0 or NaN (off)',
                    0: 'any sign or NaN (off)'}[self.sign]
        if self.low is not None:
            return f'[{self.low:g}, {self.high:g}]'
        if self.choices:
            return alternatives(self.choices)
        return ''

    def bounds_text(self) -> str:
        """Return ``node --help``'s bounds: ', LOW to HIGH' or ', one of A, B' ('' none)."""
        if self.low is not None:
            return f', {self.low:g} to {self.high:g}'
        if self.choices:
            return f', one of {", ".join(repr(choice) for choice in self.choices)}'
        return ''


__all__ = ['alternatives', 'ParameterSpec']
