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

"""ddmr_twin.arguments: one error line naming the option, typed values, the entry guard."""

import argparse

from ddmr_twin import arguments as a
from ddmr_twin.errors import ConfigError
from ddmr_twin.progress import Progress
import pytest


def parser():
    p = a.ArgumentParser(prog='prog')
    p.add_argument('--torques', type=a.pair('N m', at_least=-1e4, at_most=1e4))
    p.add_argument('--dt', type=a.real('s', above=0.0, at_most=0.1))
    p.add_argument('--count', type=a.positive_int)
    p.add_argument('--values', type=a.number_list('m', at_least=0.0, at_most=10.0))
    p.add_argument('--flag', action='store_true')
    return p


@pytest.mark.parametrize('argv, expected', [
    (['--torques', '-100,-100'], {'torques': (-100.0, -100.0)}),     # spaced, as users type
    (['--torques=-100,-100'], {'torques': (-100.0, -100.0)}),
    (['--torques', '-1e2, 5'], {'torques': (-100.0, 5.0)}),
    (['--dt', '1e-3'], {'dt': 1e-3}),
    (['--values', '0.1,0.2', '--count', '3'], {'values': [0.1, 0.2], 'count': 3}),
])
def test_values_parse(argv, expected):
    args = vars(parser().parse_args(argv))
    for key, value in expected.items():
        assert args[key] == value


def test_several_negative_values_of_one_option():
    p = a.ArgumentParser(prog='prog')
    p.add_argument('--values', nargs='+', action='extend', type=a.number_list('m'))
    p.add_argument('--torques', type=a.pair('N m'))
    args = p.parse_args(['--values', '-1e-3', '-2e-3,-4', '--torques', '-1,-2'])
    assert args.values == [[-1e-3], [-2e-3, -4.0]] and args.torques == (-1.0, -2.0)


def test_negative_zero_is_plain_zero():
    args = parser().parse_args(['--torques', '-0,-0.0'])
    assert str(args.torques) == '(0.0, 0.0)'


@pytest.mark.parametrize('argv, words', [
    (['--dt', '0'], ['--dt', '0 s', '> 0 s']),
    (['--dt', '-1e-3'], ['--dt', '> 0 s']),                 # a negative value, not an option
    (['--dt', 'nan'], ['--dt', 'finite']),
    (['--dt', '-inf'], ['--dt', 'finite']),
    (['--dt', 'abc'], ['--dt', 'not a number']),
    (['--dt', ''], ['--dt', 'not a number']),
    (['--dt'], ['--dt', 'expected one argument']),
    (['--torques', '1e5,0'], ['--torques', '<= 10000 N m']),
    (['--torques', '1'], ['--torques', 'LEFT,RIGHT']),
    (['--count', '0'], ['--count', '>= 1']),
    (['--count', '2.5'], ['--count', 'not an integer']),
    (['--values', '1,nan'], ['--values', 'finite']),
    (['--nope'], ['unrecognized arguments: --nope']),
])
def test_errors_are_one_line_naming_the_option(argv, words, capsys):
    with pytest.raises(SystemExit) as exit_:
        parser().parse_args(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 2 and lines[0].startswith('error: ') and 'Traceback' not in err
    assert lines[1] == 'prog --help lists the options'
    for word in words:
        assert word in lines[0]


def test_input_and_output_paths(tmp_path):
    existing = tmp_path / 'robot.yaml'
    existing.write_text('x: 1\n')
    assert a.input_file(str(existing)) == existing
    for bad in (str(tmp_path / 'missing.yaml'), str(tmp_path), ''):
        with pytest.raises(argparse.ArgumentTypeError):
            a.input_file(bad)
    png = a.output_file(('.png',))
    assert png(str(tmp_path / 'p.png')) == tmp_path / 'p.png'
    assert not (tmp_path / 'p.png').exists()                # checked, not left behind
    missing_dir = tmp_path / 'nonexistent' / 'dir'
    for bad, words in ((str(missing_dir / 'p.png'), 'does not exist'),
                       (str(tmp_path / 'x.txt'), 'ending in .png'),
                       ('/proc/p.png', 'cannot write')):
        with pytest.raises(argparse.ArgumentTypeError, match=words):
            png(bad)
    assert not missing_dir.parent.exists()                  # no folder created silently
    out = tmp_path / 'results' / 'run1'
    assert a.output_directory(str(out)) == out and out.is_dir()   # asked for: created
    with pytest.raises(argparse.ArgumentTypeError, match='is a file'):
        a.output_directory(str(existing))
    with pytest.raises(argparse.ArgumentTypeError, match='cannot create'):
        a.output_directory('/proc/nope')


def test_step_count_names_the_reason():
    assert a.step_count(1.0, 1e-3) == 1000
    with pytest.raises(ValueError, match='1e\\+09 steps'):
        a.step_count(1.0, 1e-9)


def raiser(error):
    def run(argv):
        raise error
    return run


@pytest.mark.parametrize('error, status, text', [
    (ConfigError('robot.yaml: robot.body: missing mass'), 2,
     'error: robot.yaml: robot.body: missing mass\n'),
    (FileNotFoundError(2, 'No such file or directory', 'x.yaml'), 2,
     'error: x.yaml: No such file or directory\n'),
    (KeyboardInterrupt(), 130, 'interrupted\n'),
    (BrokenPipeError(), 141, ''),
    (SystemExit(2), 2, ''),
])
def test_guard_turns_failures_into_one_line(error, status, text, capsys, monkeypatch):
    monkeypatch.setattr(a, '_silence_stdout', lambda: None)   # keep pytest's stdout
    assert a.run_guarded(raiser(error), []) == status
    assert capsys.readouterr().err == text


def test_guard_yaml_error_is_one_line(capsys):
    import yaml

    def parse(argv):
        yaml.safe_load('a: [1,\n  b: }')
    assert a.run_guarded(parse, []) == 2
    err = capsys.readouterr().err
    assert err.startswith('error: not valid YAML') and err.count('\n') == 1


def test_debug_flag_adds_the_traceback(capsys):
    assert a.pop_debug(['simulate', '--debug', '--ros-args', '--debug']) == \
        (['simulate', '--ros-args', '--debug'], True)
    assert a.run_guarded(raiser(ConfigError('bad')), [], debug=True) == 2
    err = capsys.readouterr().err
    assert 'Traceback' in err and err.endswith('error: bad\n')


class FakeTerminal:
    """stderr as a terminal: collects what is written."""

    def __init__(self):
        self.text = ''

    def isatty(self):
        return True

    def write(self, text):
        self.text += text

    def flush(self):
        pass


def test_progress_on_a_terminal_only_for_long_runs(monkeypatch):
    terminal = FakeTerminal()
    monkeypatch.setattr(a.sys, 'stderr', terminal)
    now = [0.0]
    progress = Progress('simulate')
    progress._clock = lambda: now[0]
    progress.start = 0.0
    progress(10, 100)                       # within the first second: quiet
    assert terminal.text == ''
    now[0] = 1.5
    progress(40, 100)
    assert terminal.text == '\rsimulate: 40/100 steps ( 40 %, 1.5 s)\x1b[K'
    now[0] = 1.6
    progress(50, 100)                       # at most 5 lines a second
    assert terminal.text.count('\r') == 1
    now[0] = 3.0
    progress(100, 100)
    assert terminal.text.endswith('100/100 steps (100 %, 3.0 s)\x1b[K\n')
    short = Progress('simulate')
    short(100, 100)                         # finished before the first line: nothing
    assert terminal.text.count('\n') == 1
    monkeypatch.setattr(terminal, 'isatty', lambda: False)
    piped = Progress('simulate')
    piped._clock = lambda: 5.0
    piped(1, 2)
    assert terminal.text.count('\r') == 2   # not a terminal: nothing new
