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

"""One ParameterSpec per parameter: its check, and the table and help drawn from it."""

import math

from ddmr_twin.drive.can.settings import CAN_PARAMETERS, CanSettings, DbcMapping
from ddmr_twin.errors import ConfigError
from ddmr_twin.parameter_spec import ParameterSpec
from ddmr_twin.ros.entry import usage
from ddmr_twin.ros.interface import parameter_table_markdown
from ddmr_twin.ros.parameters import PARAMETER_INDEX, PARAMETERS
import pytest


def test_every_parameter_is_one_spec_and_its_default_passes_its_check():
    assert all(isinstance(spec, ParameterSpec) for spec in PARAMETERS)
    assert all(any(spec is entry for entry in PARAMETERS) for spec in CAN_PARAMETERS)
    assert len(PARAMETER_INDEX) == len(PARAMETERS)      # no name twice
    for spec in PARAMETERS:
        if spec.default is not None:
            checked = spec.check(spec.default)
            assert checked == spec.default or (math.isnan(checked) and
                                               math.isnan(spec.default)), spec.name


@pytest.mark.parametrize('spec, value, message', [
    (ParameterSpec('rate', 1.0, '', 'Hz', 1.0, 10.0), 20.0, r'rate = 20.0: allowed range '
     r'is \[1, 10\] Hz'),
    (ParameterSpec('rate', 1.0, '', 'Hz', 1.0, 10.0), math.inf, 'allowed range'),
    (ParameterSpec('rate', 1.0, ''), 'fast', "rate = 'fast': expected a number"),
    (ParameterSpec('count', 3, '', '', 1, 100), 0, r'count = 0: expected an integer in '
     r'\[1, 100\]'),
    (ParameterSpec('count', 3, '', '', 1, 100), 2.5, 'expected an integer'),
    (ParameterSpec('count', 3, '', '', 1, 100), True, 'expected an integer'),
    (ParameterSpec('mode', 'a', '', choices=('a', 'b', 'c')), 'd',
     "mode = 'd': expected 'a', 'b' or 'c'"),
    (ParameterSpec('sign', 1, '', choices=(1, -1)), 0, 'sign = 0: expected 1 or -1'),
    (ParameterSpec('flag', True, ''), 1, 'flag = 1: expected true or false'),
    (ParameterSpec('name', '', ''), 3, 'name = 3: expected a string'),
    (ParameterSpec('limit', math.nan, '', nan_disables=True, sign=-1), 1.0,
     r'allowed range is \(-inf, 0\] or NaN'),
])
def test_check_names_the_parameter_and_what_is_allowed(spec, value, message):
    with pytest.raises(ConfigError, match=message):
        spec.check(value)


def test_check_converts_numbers_and_integral_floats():
    assert ParameterSpec('rate', 1.0, '').check(2) == 2.0
    assert isinstance(ParameterSpec('rate', 1.0, '').check(2), float)
    assert ParameterSpec('count', 3, '', '', 1, 100).check(4.0) == 4
    assert math.isnan(ParameterSpec('slope', None, '', 'rad', -1.0, 1.0).check(math.nan))
    assert math.isnan(ParameterSpec('limit', 1.0, '', nan_disables=True).check(math.nan))


def test_choices_reach_the_table_the_help_and_the_can_settings():
    table = parameter_table_markdown()
    assert "| `mode` | `'sim'` |  | 'sim' or 'hardware' |" in table
    assert '| `can.dbc.counter_bits` | `16` |  | [0, 64] |' in table
    assert "  log.compression = 'zstd', one of 'zstd', 'lz4', 'none': chunk" in usage('node')
    with pytest.raises(ConfigError, match="can.protocol = 'canopen': expected 'odrive' or"):
        CanSettings(protocol='canopen')
    with pytest.raises(ConfigError, match=r'can.dbc.counter_bits = 65: expected an integer '
                       r'in \[0, 64\]'):
        DbcMapping(counter_bits=65)
