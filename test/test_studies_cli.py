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

"""The study commands: the exact sensitivity JSON, files and plots, and bad input."""

import json

from ddmr_twin import cli as top_cli
from ddmr_twin.studies.cli import main
import pytest

FIGURE_KEYS = ['value', 'peak_drive_force', 'energy', 'peak_shear_force', 'peak_splay_force']


def test_sensitivity_json_is_exact(tmp_path, capsys):
    rc = main(['sensitivity', '--robot', 'archie_junior', '--trajectory', '6', '--dimension',
               'd4', '--values', '0.1,0.3', '--json', '--no-plot', '--out', str(tmp_path)])
    out, err = capsys.readouterr()
    assert rc == 0
    assert err == ''                    # not a terminal: no progress
    assert out.endswith('\n') and out.count('\n') == 1
    doc = json.loads(out)
    assert list(doc) == ['robot', 'trajectory', 'dimension', 'results']
    assert doc['robot'] == 'archie_junior'
    assert doc['trajectory'] == 6 and isinstance(doc['trajectory'], int)
    assert doc['dimension'] == 'd4'
    assert [r['value'] for r in doc['results']] == [0.1, 0.3]
    for r in doc['results']:
        assert list(r) == FIGURE_KEYS
        assert all(isinstance(r[k], float) for k in FIGURE_KEYS)
    assert doc['results'][1]['peak_drive_force'] < doc['results'][0]['peak_drive_force']
    assert (tmp_path / 'archie_junior_t6_d4.json').exists()
    assert (tmp_path / 'archie_junior_t6_d4.csv').read_text().startswith('value,')


def test_sensitivity_default_range_table_and_plot(tmp_path, capsys):
    plot = tmp_path / 'fig.png'
    rc = top_cli.main(['study', 'sensitivity', '--robot', 'nico_bot', '--trajectory', '6',
                       '--dimension', '2L2', '--plot', str(plot), '--out', str(tmp_path)])
    out, _ = capsys.readouterr()
    assert rc == 0
    assert 'peak drive [N]' in out and '1.64' in out     # Table 5.7 range printed
    assert plot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    saved = json.loads((tmp_path / 'nico_bot_t6_2L2.json').read_text())
    assert len(saved['results']) == 13


@pytest.mark.parametrize('argv, message', [
    (['--dimension', 'd7'], "unknown dimension 'd7'"),
    (['--dimension', 'd4', '--values', '0.1,abc'], "'abc' is not a number"),
    (['--dimension', 'd4', '--values', '0.1,nan'], 'must be a finite number'),
    (['--dimension', 'd4', '--values', '-0.1'], 'robot.casters.trail = -0.1: allowed range'),
    (['--dimension', 'L1', '--values', '200'], '--values: 200 m: must be <= 100 m'),
    (['--dimension', '2L2', '--values', '0'], 'drive_wheels.track_width'),
])
def test_bad_sensitivity_input_is_a_clear_error(argv, message, capsys, tmp_path):
    rc = main(['sensitivity', '--robot', 'archie_junior', '--trajectory', '1',
               '--no-plot', '--out', str(tmp_path)] + argv)
    out, err = capsys.readouterr()
    assert rc == 2
    assert out == ''
    assert err.startswith('error: ') and message in err


@pytest.mark.parametrize('argv, message', [
    (['sensitivity', '--robot', 'archie_junior', '--trajectory', '9', '--dimension', 'd1'],
     'invalid choice'),
    (['sensitivity', '--robot', 'archie_junior', '--trajectory', '1'], '--dimension'),
    (['sensitivity', '--robot', 'no_such_robot', '--trajectory', '1', '--dimension', 'd1'],
     'no such robot'),
    (['sensitivity', '--robot', 'solidworks_test_vehicle', '--trajectory', '1',
      '--dimension', 'd1'], 'sensitivity with --values'),
    (['table', '--robot', 'archie_junior', '--trajectories', '1,8'], '8 is not one of'),
    (['table', '--robot', 'archie_junior', '--step', '-1'], '--step: -1 m: must be > 0 m'),
    (['no-such-study'], 'invalid choice'),
])
def test_bad_command_line_exits_2(argv, message, capsys, tmp_path):
    rc = main(argv + ['--out', str(tmp_path)])
    _, err = capsys.readouterr()
    assert rc == 2
    assert message in err


def test_top_level_cli_reports_study_errors(capsys):
    rc = top_cli.main(['study', 'sensitivity', '--robot', 'archie_junior', '--trajectory',
                       '1', '--dimension', 'wheelbase', '--no-plot'])
    _, err = capsys.readouterr()
    assert rc == 2 and 'unknown dimension' in err and 'casters.wheel_base' in err


@pytest.mark.parametrize('command', ['inertia', 'chassis', 'solidworks'])
def test_quick_commands_print_and_write(command, tmp_path, capsys):
    assert main([command, '--no-plot', '--out', str(tmp_path)]) == 0
    out, _ = capsys.readouterr()
    assert 'wrote' in out
    assert list(tmp_path.glob('*.json')) and list(tmp_path.glob('*.csv'))
