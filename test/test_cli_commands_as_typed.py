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
The commands as users type them: bad values refused in the user's terms, output they can read.

In process: ``cli.main(argv)`` is what ``python -m ddmr_twin ARGV`` runs, behind the same
guard.

The node's entry point (help, bad files, Ctrl-C) is in test_cli_node.py; Ctrl-C and a
closed pipe during long runs in test_cli_long_runs.py; the table of bad values for every
option in test_cli_bad_values.py.
"""

import json
from pathlib import Path

from ddmr_twin import cli, demo
import pytest

REPO = Path(__file__).resolve().parents[1]


def run(capsys, *argv):
    status = cli.main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def refused(capsys, *argv, words=()):
    status, out, err = run(capsys, *argv)
    lines = err.splitlines()
    assert status == 2, err
    assert 'Traceback' not in err and out == ''
    assert len(lines) <= 2 and lines[0].startswith('error: '), err
    for word in words:
        assert word in lines[0], err
    return lines[0]


SIMULATE = ['simulate', '--robot', 'nico_bot', '--wheel-torques', '10,10']


@pytest.mark.parametrize('dt', ['0', 'nan'])
def test_simulate_refuses_a_zero_or_nan_step(capsys, dt):
    refused(capsys, *SIMULATE, '--duration', '1', '--dt', dt, words=['argument --dt'])


@pytest.mark.parametrize('extra, words', [
    (['--duration', '1e30'], ['--duration', '1e+30 s', '<= 1e+06 s']),
    (['--duration', '1e6'], ['--duration/--dt', '1e+09 steps']),
    (['--dt', '1e-9', '--duration', '1'], ['--duration/--dt', '1e+09 steps']),
])
def test_absurd_step_counts_are_refused_with_the_reason(capsys, extra, words):
    refused(capsys, *SIMULATE, *extra, words=words)


def test_chassis_study_refuses_a_run_too_long_for_memory(capsys, tmp_path):
    refused(capsys, 'study', 'chassis', '--duration', '1e9', '--out', str(tmp_path),
            words=['--duration', 'held in memory'])


@pytest.mark.parametrize('angle', ['nan', '1e9'])
def test_caster_rig_refuses_a_nan_or_huge_initial_angle(capsys, angle, tmp_path):
    refused(capsys, 'study', 'caster-rig', '--initial-angle', angle, '--out', str(tmp_path),
            words=['--initial-angle', 'deg'])


SENSITIVITY = ['study', 'sensitivity', '--robot', 'nico_bot', '--trajectory', '6',
               '--dimension', 'd4', '--values', '0.1']


def test_output_paths_are_checked_before_any_work(capsys, tmp_path):
    refused(capsys, *SENSITIVITY, '--out', '/proc/nope', words=['--out', 'cannot create'])
    existing = tmp_path / 'a_file'
    existing.write_text('')
    refused(capsys, *SENSITIVITY, '--out', str(existing), words=['--out', 'is a file'])
    out = tmp_path / 'out'
    refused(capsys, *SENSITIVITY, '--out', str(out), '--plot', str(tmp_path / 'x.txt'),
            words=['--plot', '.png'])
    assert not any(out.glob('*'))               # nothing written before the refusal
    missing = tmp_path / 'nonexistent' / 'dir'
    refused(capsys, *SENSITIVITY, '--out', str(out), '--plot', str(missing / 'p.png'),
            words=['--plot', 'does not exist'])
    assert not missing.parent.exists()          # no folder created silently
    assert not any(out.glob('*'))


@pytest.mark.parametrize('duration', ['-1', '0'])
def test_demo_refuses_a_duration_that_is_not_positive(capsys, duration):
    refused(capsys, 'demo', '--duration', duration, words=['--duration', '> 0 s'])


def test_spaced_negative_pair_is_what_users_type(capsys):
    spaced = run(capsys, 'simulate', '--robot', 'nico_bot', '--wheel-torques', '-100,-100',
                 '--duration', '0.5', '--json')
    joined = run(capsys, 'simulate', '--robot', 'nico_bot', '--wheel-torques=-100,-100',
                 '--duration', '0.5', '--json')
    assert spaced[0] == 0 and spaced == joined
    assert json.loads(spaced[1])['final']['v'] < 0.0         # backwards, as asked


@pytest.mark.parametrize('argv, words', [
    (SIMULATE + ['--duration', '1', '--slope-deg', '60'],
     ['--slope-deg', '60 deg', '<= 45 deg']),
    (['study', 'case-study', '--efficiency', '2'], ['--efficiency', '<= 1', 'fraction']),
    (SIMULATE + ['--duration', '1', '--initial-heading-deg', 'nan'],
     ['--initial-heading-deg', 'finite']),
])
def test_errors_in_the_users_terms(capsys, argv, words):
    line = refused(capsys, *argv, words=words)
    assert 'robot.' not in line and 'diverged' not in line and 'rad' not in line


def test_no_suggestion_of_an_option_that_does_not_exist(capsys, tmp_path):
    # compare-scale has no --values; the message names the command that has it
    line = refused(capsys, 'study', 'compare-scale', '--large', 'solidworks_test_vehicle',
                   '--no-plot', '--out', str(tmp_path))
    assert 'sensitivity with --values' in line


def _robot_file(tmp_path, edit):
    text = (REPO / 'config' / 'nico_bot.yaml').read_text()
    path = tmp_path / 'robot.yaml'
    path.write_text(edit(text))
    return path


def test_robot_file_errors_name_the_file_and_keys(capsys, tmp_path):
    import re
    missing = _robot_file(tmp_path, lambda t: re.sub(r'\n +(mass|yaw_inertia):[^\n]*', '', t))
    line = refused(capsys, *SIMULATE, '--duration', '1', '--robot', str(missing))
    assert str(missing) in line
    assert 'robot.body.mass' in line and 'robot.body.yaw_inertia' in line
    assert '__init__' not in line
    bad = _robot_file(tmp_path, lambda t: re.sub(r'(\n +mass:)[^\n]*', r'\1 -5.0', t))
    line = refused(capsys, *SIMULATE, '--duration', '1', '--robot', str(bad))
    assert str(bad) in line and 'robot.body.mass = -5.0' in line


def test_printed_figures_have_no_negative_zero(capsys):
    status, out, err = run(capsys, 'trajectory', '--trajectory', '1')
    assert status == 0, err
    assert '-0.0 ' not in out and not out.rstrip().endswith('-0.0') and ' -0.0' not in out
    status, out, _ = run(capsys, *SIMULATE[:4], '0,0', '--duration', '0.5')
    assert status == 0 and '-0.0' not in out


def test_sensitivity_json_keys_match_the_file(capsys, tmp_path):
    # and `--values 0.1 0.3` (spaces) printed the parent parser's usage
    status, out, err = run(capsys, 'study', 'sensitivity', '--robot', 'archie_junior',
                           '--trajectory', '6', '--dimension', 'd4', '--values', '0.1', '0.3',
                           '--json', '--no-plot', '--workers', '1', '--out', str(tmp_path))
    assert status == 0, err
    printed = json.loads(out)
    written = json.loads(next(tmp_path.glob('*.json')).read_text())
    assert 'results' in printed and 'results' in written and 'points' not in written
    assert [r['value'] for r in written['results']] == [0.1, 0.3]
    assert [r['value'] for r in printed['results']] == [0.1, 0.3]


def test_demo_summary_says_saturation_and_slip_in_words():
    # the state the demo keeps, as Archie Junior's S-path leaves it (drive force pinned at
    # the motors' 2021 N, traction margin below 0, 0.088 m/s against 0.13 m/s)
    state = {'max_force': 2021.0, 'force_samples': 100, 'saturated': 4, 'margin_samples': 100,
             'slipping': 7, 'shortfall': (0.042, 0.13, 0.088)}
    text = '\n'.join(demo.verdict(state))
    assert 'SATURATED' in text and '2021 N' in text and '4 %' in text
    assert 'SLIPPED' in text and '7 %' in text
    assert '0.088 m/s against 0.130 m/s commanded' in text
    calm = dict(state, saturated=0, slipping=0, shortfall=(0.001, 0.13, 0.129))
    assert demo.verdict(calm) == ['the motors stayed below their limit, the wheels did not '
                                  'slip and the speed followed the command']
