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
Command-line parsing of every ``python -m ddmr_twin`` command: one error line, exit 2.

:class:`ArgumentParser` is an :class:`argparse.ArgumentParser` whose errors print exactly one
``error: ...`` line naming the option, then one hint line (``... --help lists the
options``), and exit with status 2. It also accepts values that start with a minus sign
after a space (``--wheel-torques -100,-100``, ``--dt -1e-3``), which plain argparse takes
for an option.

The type functions check a value in the user's units and terms before any work starts::

    parser.add_argument('--dt', type=real('s', above=0.0, at_most=1.0))
    parser.add_argument('--slope-deg', type=real('deg', at_least=-45.0, at_most=45.0))
    parser.add_argument('--workers', type=integer(at_least=1, at_most=256))
    parser.add_argument('--wheel-torques', type=pair('N m', at_least=-1e4, at_most=1e4))
    parser.add_argument('--bag', type=input_file)
    parser.add_argument('--plot', type=output_file(('.png', '.pdf', '.svg')))
    parser.add_argument('--out', type=output_directory)

A type function raises :class:`argparse.ArgumentTypeError`; argparse prefixes its text with
``argument --OPTION:``, so every message names the option. Checks that need several options
(e.g. a step count from ``--duration`` and ``--dt``) call ``parser.error`` after parsing.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import re
import sys
from typing import Callable, Iterable, NoReturn, Sequence

# a value, not an option: -1, -.5, -1e-3, -100,-100, -inf, -nan
_NEGATIVE_VALUE = re.compile(r'^-(\d|\.\d|inf|nan)', re.IGNORECASE)
_NEGATIVE_NUMBER = re.compile(r'^-(\d|\.\d|inf$|nan$)', re.IGNORECASE)


class ArgumentParser(argparse.ArgumentParser):
    """argparse with one ``error:`` line (exit 2) and negative values after a space."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        # argparse takes '-1e-3' or '-100,-100' for an option unless it looks like a negative
        # number to it; this also covers several values of an nargs='+' option
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str) -> NoReturn:
        """Print ``error: MESSAGE`` and one hint line to stderr; exit with status 2."""
        text = ' '.join(str(message).split())
        sys.stderr.write(f'error: {text}\n{self.prog} --help lists the options\n')
        sys.exit(2)

    def parse_known_args(self, args: Sequence[str] | None = None, namespace=None):
        """Parse like argparse, after joining ``--option -value`` into ``--option=-value``."""
        if args is None:
            args = sys.argv[1:]
        return super().parse_known_args(self._join_negative_values(list(args)), namespace)

    def _join_negative_values(self, args: list) -> list:
        joined = []
        index = 0
        while index < len(args):
            token = args[index]
            action = self._option_string_actions.get(token) if isinstance(token, str) else None
            if (action is not None and action.nargs is None and index + 1 < len(args)
                    and isinstance(args[index + 1], str)
                    and _NEGATIVE_VALUE.match(args[index + 1])
                    and args[index + 1] not in self._option_string_actions):
                joined.append(f'{token}={args[index + 1]}')
                index += 2
                continue
            if token == '--':
                joined.extend(args[index:])
                break
            joined.append(token)
            index += 1
        return joined


def _number(text: str, unit: str) -> float:
    """``text`` as a finite float, or ArgumentTypeError in the user's terms."""
    try:
        value = float(str(text).strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'{text!r}: must be a finite number{_in(unit)}')
    return value


def _in(unit: str) -> str:
    return f' [{unit}]' if unit else ''


def _with_unit(value: float, unit: str) -> str:
    return f'{value:g} {unit}' if unit else f'{value:g}'


def _check_range(value: float, unit: str, above, at_least, below, at_most, why) -> None:
    reason = f' ({why})' if why else ''
    if above is not None and not value > above:
        raise argparse.ArgumentTypeError(
            f'{_with_unit(value, unit)}: must be > {_with_unit(above, unit)}{reason}')
    if at_least is not None and not value >= at_least:
        raise argparse.ArgumentTypeError(
            f'{_with_unit(value, unit)}: must be >= {_with_unit(at_least, unit)}{reason}')
    if below is not None and not value < below:
        raise argparse.ArgumentTypeError(
            f'{_with_unit(value, unit)}: must be < {_with_unit(below, unit)}{reason}')
    if at_most is not None and not value <= at_most:
        raise argparse.ArgumentTypeError(
            f'{_with_unit(value, unit)}: must be <= {_with_unit(at_most, unit)}{reason}')


def _named(function: Callable, name: str, **bounds) -> Callable:
    function.__name__ = name        # argparse says "invalid <name> value" on a ValueError
    function.numeric = True         # for the tests that feed bad numbers to every option
    function.bounds = {k: v for k, v in bounds.items() if v is not None}
    return function


def real(unit: str = '', *, above: float | None = None, at_least: float | None = None,
         below: float | None = None, at_most: float | None = None,
         why: str | None = None) -> Callable[[str], float]:
    """Type: a finite float in a range, in ``unit`` (the unit the user types, e.g. 'deg')."""
    def parse(text: str) -> float:
        value = _number(text, unit)
        _check_range(value, unit, above, at_least, below, at_most, why)
        return value + 0.0          # -0.0 -> 0.0
    return _named(parse, 'number', above=above, at_least=at_least, below=below,
                  at_most=at_most)


def integer(*, at_least: int | None = None, at_most: int | None = None,
            why: str | None = None) -> Callable[[str], int]:
    """Type: an integer in a range; ``at_least=1`` makes a positive count."""
    def parse(text: str) -> int:
        try:
            value = int(str(text).strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f'{text!r} is not an integer') from None
        _check_range(value, '', None, at_least, None, at_most, why)
        return value
    return _named(parse, 'integer', at_least=at_least, at_most=at_most)


positive_int = integer(at_least=1)


def pair(unit: str = '', *, at_least: float | None = None, at_most: float | None = None,
         why: str | None = None) -> Callable[[str], tuple]:
    """Type: ``LEFT,RIGHT``, two finite floats in ``unit`` (``-100,-100`` after a space too)."""
    def parse(text: str) -> tuple:
        parts = [p for p in re.split(r'[,\s]+', str(text).strip()) if p]
        if len(parts) != 2:
            raise argparse.ArgumentTypeError(f'{text!r}: expected two numbers, LEFT,RIGHT')
        values = tuple(_number(p, unit) for p in parts)
        for value in values:
            _check_range(value, unit, None, at_least, None, at_most, why)
        return tuple(v + 0.0 for v in values)
    return _named(parse, 'pair', at_least=at_least, at_most=at_most)


def number_list(unit: str = '', *, above: float | None = None, at_least: float | None = None,
                at_most: float | None = None, max_count: int = 10000,
                why: str | None = None) -> Callable[[str], list]:
    """Type: ``V1,V2,...``, finite floats in ``unit`` (at least one, at most ``max_count``)."""
    def parse(text: str) -> list:
        parts = [p for p in re.split(r'[,\s]+', str(text).strip()) if p]
        if not parts:
            raise argparse.ArgumentTypeError(f'{text!r}: expected numbers V1,V2,...')
        if len(parts) > max_count:
            raise argparse.ArgumentTypeError(f'{len(parts)} values: at most {max_count}')
        values = [_number(p, unit) for p in parts]
        for value in values:
            _check_range(value, unit, above, at_least, None, at_most, why)
        return [v + 0.0 for v in values]
    return _named(parse, 'list', above=above, at_least=at_least, at_most=at_most)


def input_file(text: str) -> Path:
    """Type: an existing, readable file."""
    path = Path(text).expanduser()
    if not str(text).strip():
        raise argparse.ArgumentTypeError('empty file name')
    if not path.exists():
        raise argparse.ArgumentTypeError(f'{text}: no such file')
    if path.is_dir():
        raise argparse.ArgumentTypeError(f'{text}: is a directory, expected a file')
    if not os.access(path, os.R_OK):
        raise argparse.ArgumentTypeError(f'{text}: not readable')
    return path


def _writable_directory(directory: Path, text: str) -> None:
    if not directory.is_dir():
        raise argparse.ArgumentTypeError(f'{text}: folder {directory} does not exist')
    if not os.access(directory, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f'{text}: folder {directory} is not writable')


def output_file(suffixes: Iterable[str] | None = None) -> Callable[[str], Path]:
    """
    Type: a file to write; its folder must exist (nothing is created), it must not be a folder.

    ``suffixes`` (e.g. ``('.png', '.pdf')``) restricts the extension.
    """
    allowed = tuple(s.lower() for s in suffixes) if suffixes else None

    def parse(text: str) -> Path:
        if not str(text).strip():
            raise argparse.ArgumentTypeError('empty file name')
        path = Path(text).expanduser()
        if allowed and path.suffix.lower() not in allowed:
            raise argparse.ArgumentTypeError(
                f'{text}: expected a file name ending in {", ".join(allowed)}')
        if path.is_dir():
            raise argparse.ArgumentTypeError(f'{text}: is a folder, expected a file name')
        _writable_directory(path.parent, text)
        if path.exists():
            if not os.access(path, os.W_OK):
                raise argparse.ArgumentTypeError(f'{text}: not writable')
            return path
        try:                        # the real test (os.access is True for root everywhere)
            with open(path, 'x'):
                pass
            path.unlink()
        except OSError as err:
            raise argparse.ArgumentTypeError(f'{text}: cannot write: {err.strerror}') from None
        return path
    parse.__name__ = 'file'
    return parse


_CREATED: list = []     # output folders this command made: removed again if it fails


def will_create(path: Path) -> None:
    """
    Note that this command is about to create folder ``path`` (and its missing parents).

    If the command then fails (:func:`run_guarded` returns non-zero), the outermost folder
    it created is removed again, with what the command wrote into it: a failed command
    leaves no empty or half-written output behind. Folders that existed are never touched.
    """
    path = Path(path).absolute()
    outermost = None
    for folder in (path, *path.parents):
        if folder.exists():
            break
        outermost = folder
    if outermost is not None:
        _CREATED.append(outermost)


def keep_created() -> None:
    """
    Keep the folders this command created, whatever its exit status.

    For a command whose non-zero status reports a partial result that it has written in
    full (``calibrate-fleet``: some robots failed, the others' files and the table stand).
    """
    _CREATED.clear()


def _remove_created() -> None:
    import shutil
    while _CREATED:
        shutil.rmtree(_CREATED.pop(), ignore_errors=True)


def output_directory(text: str) -> Path:
    """
    Type: a results folder; created (with missing parents) if needed, before any work starts.

    Creating it here is what the user asked for; a path naming an existing file, or a place
    where the folder cannot be created, is refused under the option's name.
    """
    if not str(text).strip():
        raise argparse.ArgumentTypeError('empty folder name')
    path = Path(text).expanduser()
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f'{text}: is a file, expected a folder')
    try:
        will_create(path)
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise argparse.ArgumentTypeError(
            f'{text}: cannot create the folder: {err.strerror}') from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f'{text}: folder is not writable')
    return path


def step_count(duration: float, dt: float, *, limit: int = 100_000_000) -> int:
    """
    Return the steps of ``duration`` at ``dt``; ValueError with the reason above ``limit``.

    The default limit, 1e8 steps, is a few minutes of compiled RK4 on one core.
    """
    steps = duration / dt
    if not math.isfinite(steps) or steps > limit:
        raise ValueError(f'{duration:g} s at {dt:g} s steps needs {steps:.3g} steps; at most '
                         f'{limit:.0e} (a few minutes of compute)')
    return max(1, int(round(steps)))


def _one_line(text: str) -> str:
    return ' '.join(str(text).split())


def _os_error_text(err: OSError) -> str:
    if err.filename is not None and err.strerror:
        return f'{err.filename}: {err.strerror}'
    return str(err) or type(err).__name__


def run_guarded(function: Callable[[list], int | None], argv: Sequence[str], *,
                debug: bool = False) -> int:
    """
    Run ``function(argv)`` and turn every expected failure into one line; the exit status.

    ``DdmrError`` (bad input, model errors), ``OSError`` (user paths), YAML parse errors:
    ``error: ...``, status 2 (1 for an OSError that is not about a path). ``KeyboardInterrupt``:
    ``interrupted``, status 130. ``BrokenPipeError`` (``... | head -1``): silent, status
    141 as a process killed by SIGPIPE. ``SystemExit`` from argparse: its status. With
    ``debug`` the traceback of an error is printed as well. Output folders the command
    created (:func:`will_create`) are removed again when it does not succeed.
    """
    _CREATED.clear()
    try:
        return _guarded(function, argv, debug)
    finally:
        _CREATED.clear()


def _guarded(function, argv, debug: bool) -> int:
    try:
        status = _run_guarded(function, argv, debug)
    except BaseException:
        _remove_created()
        raise
    if status not in (0, 141):          # 141: a closed pipe after a complete result
        _remove_created()
    return status


def _run_guarded(function, argv, debug: bool) -> int:
    from ddmr_twin.errors import DdmrError
    try:
        yaml_error = __import__('yaml').YAMLError
    except ImportError:             # pragma: no cover - yaml is a dependency
        yaml_error = DdmrError

    def fail(text: str, status: int) -> int:
        if debug:
            import traceback
            traceback.print_exc()
        sys.stderr.write(f'error: {_one_line(text)}\n')
        return status

    try:
        status = int(function(list(argv)) or 0)
        sys.stdout.flush()          # a closed pipe shows here, not at interpreter exit
        return status
    except SystemExit as exit_:
        code = exit_.code
        try:
            sys.stdout.flush()      # --help into a closed pipe
        except BrokenPipeError:
            _silence_stdout()
            return 141
        if code is None or isinstance(code, int):
            return int(code or 0)
        sys.stderr.write(f'error: {_one_line(code)}\n')
        return 2
    except BrokenPipeError:
        _silence_stdout()
        return 141
    except KeyboardInterrupt:
        if debug:
            import traceback
            traceback.print_exc()
        try:
            sys.stderr.write('interrupted\n')
        except OSError:
            pass
        return 130
    except DdmrError as err:
        return fail(str(err), 2)
    except yaml_error as err:
        return fail(f'not valid YAML: {err}', 2)
    except OSError as err:
        return fail(_os_error_text(err), 2 if err.filename is not None else 1)


def _silence_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null so the exit-time flush is quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


def pop_debug(argv: Sequence[str]) -> tuple:
    """Remove ``--debug`` (before any ``--`` or ``--ros-args``); returns (argv, debug)."""
    argv = list(argv)
    end = len(argv)
    for marker in ('--', '--ros-args'):
        if marker in argv:
            end = min(end, argv.index(marker))
    debug = '--debug' in argv[:end] or os.environ.get('DDMR_TWIN_DEBUG', '') not in ('', '0')
    kept = [a for i, a in enumerate(argv) if not (i < end and a == '--debug')]
    return kept, debug


__all__ = ['ArgumentParser', 'input_file', 'integer', 'number_list', 'output_directory',
           'output_file', 'pair', 'pop_debug', 'positive_int', 'real',
           'run_guarded', 'step_count']
