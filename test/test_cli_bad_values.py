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
Every numeric option of every command refuses bad values: exit 2, one line, no traceback.

The commands and their options are discovered from the parsers themselves (a command added
to ``cli.LOCAL`` or ``cli.DELEGATED`` is covered without touching this file): each command
is started with a marker argument and the first parser that parses it is captured, then
its sub-commands are walked. An option is numeric when its type is ``int``, ``float`` or
one of the typed values of :mod:`ddmr_twin.arguments`; those declare their bounds, from
which the out-of-range values are made.
"""

import argparse

from ddmr_twin import arguments, cli
import pytest

MARKER = '--discover-the-parser-of-this-command'
NO_PARSER = {'node': 'rclpy arguments: test_cli_node.py checks them and the parameters'}
# appended to every case: if a bad value were accepted, parsing still fails (and nothing
# runs), but with an error that does not name the option, so the case fails
UNKNOWN = '--no-such-option-at-the-end'


class _Captured(BaseException):
    """Raised with the parser of a command as it parses MARKER."""

    def __init__(self, parser):
        super().__init__()
        self.parser = parser


def _parser_of(command):
    original = argparse.ArgumentParser.parse_known_args

    def capture(self, args=None, namespace=None):
        if args is not None and MARKER in list(args):
            raise _Captured(self)
        return original(self, args, namespace)
    argparse.ArgumentParser.parse_known_args = capture
    try:
        cli.main([command, MARKER])
    except _Captured as captured:
        return captured.parser
    finally:
        argparse.ArgumentParser.parse_known_args = original
    return None


def _leaves(parser, path):
    subparsers = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subparsers:
        yield path, parser
        return
    for name, sub in subparsers[0].choices.items():
        yield from _leaves(sub, path + [name])


def _numeric(action) -> bool:
    return action.option_strings and (action.type in (int, float)
                                      or getattr(action.type, 'numeric', False))


def _bad_values(action) -> list:
    kind = getattr(action.type, '__name__', '')
    bounds = getattr(action.type, 'bounds', {})
    if kind == 'pair':
        values = ['nan,0', '0,inf', '-inf,0', '1e30,0', '0,-1e30', 'abc,1', '', '1']
    elif kind == 'list':
        values = ['nan', '0,inf', '1e30', '-1e30', 'abc', '']
    elif kind == 'integer' or action.type is int:
        values = ['nan', 'inf', '1e30', str(10 ** 30), str(-10 ** 30), '2.5', 'abc', '']
    else:
        values = ['nan', 'inf', '-inf', '1e30', '-1e30', 'abc', '']
    low = [bounds['above'], bounds['above'] - 1] if 'above' in bounds else \
        [bounds['at_least'] - 1] if 'at_least' in bounds else []
    for value in low:          # 0 and negative values where the option refuses them
        text = f'{value:.17g}' if kind != 'integer' else str(int(value))
        values.append(f'{text},{text}' if kind == 'pair' else text)
    return values


def _cases():
    cases = []
    for command in list(cli.LOCAL) + list(cli.DELEGATED):
        if command in NO_PARSER:
            continue
        parser = _parser_of(command)
        assert parser is not None, f'{command}: no argparse parser found'
        for path, leaf in _leaves(parser, [command]):
            for action in leaf._actions:
                if _numeric(action):
                    for value in _bad_values(action):
                        cases.append((path, action.option_strings[-1], value))
    return cases


CASES = _cases()


def test_every_command_uses_the_shared_parser():
    for command in list(cli.LOCAL) + list(cli.DELEGATED):
        if command not in NO_PARSER:
            for path, leaf in _leaves(_parser_of(command), [command]):
                assert isinstance(leaf, arguments.ArgumentParser), ' '.join(path)


def test_the_table_covers_the_commands():
    commands = {tuple(path) for path, _, _ in CASES}
    for expected in (('simulate',), ('demo',), ('study', 'chassis'), ('study', 'table'),
                     ('study', 'caster-rig'), ('study', 'case-study'), ('trajectory',)):
        assert expected in commands


@pytest.mark.parametrize('path, option, value', CASES,
                         ids=[f'{" ".join(p)} {o} {v!r}' for p, o, v in CASES])
def test_bad_value_is_one_error_line_naming_the_option(path, option, value, capsys):
    status = cli.main(path + [option, value, UNKNOWN])
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert status == 2, err
    assert 'Traceback' not in err and out == ''
    errors = [line for line in lines if line.startswith('error: ')]
    assert len(errors) == 1 and len(lines) <= 2, err
    # "error: argument --dt: ..." (argparse names the option, with its aliases)
    named = errors[0].split(': ')[1]
    assert named.startswith('argument ') and option in named[9:].split('/'), err
