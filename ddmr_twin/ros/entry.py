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
The node's entry point: arguments checked before rclpy sees them, one error line, clean stop.

:func:`run_node` is what ``python -m ddmr_twin node`` and ``ros2 run ddmr_twin twin_node``
run. Before ``rclpy.init``:

* ``--help`` prints the usage and the parameter table, exit 0;
* ``--params-file FILE`` must exist and be valid YAML, ``-p`` needs ``NAME:=VALUE``
  (rcl would print its own log line and a long RCLError traceback): one ``error:`` line,
  exit 2.

rclpy is initialised without its signal handlers: Ctrl-C and SIGTERM raise
KeyboardInterrupt in the main thread, which only waits; the executor spins in a thread of
its own and wakes only for work (a ``spin_once`` every 0.1 s rebuilt the wait set over all
of the node's entities ten times a second, about 1 % of a core at idle). The node is then
destroyed (its threads stopped, the drive put in a safe state) *before* the context is
shut down, so no thread ever publishes on an invalid context. A stop by signal exits 0, as
ROS nodes do.

:func:`coerce_overrides` lets integers stand for float parameters (``-p physics_rate:=500``,
``cmd_vel_timeout: 1`` in a YAML file), as the robot section already does.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
from typing import Callable, Iterable

from ddmr_twin.control.periodic import name_os_thread

COMPILE_NOTICE_DELAY = 2.0      # [s] without a started node: say what takes so long

_KINDS = {float: 'a number', int: 'an integer', bool: 'true or false', str: 'a string',
          list: 'a list'}


class UsageError(Exception):
    """A node argument that rcl would reject with a traceback."""


def usage(prog: str) -> str:
    """Return the node's usage and parameter table."""
    from ddmr_twin.ros.parameters import PARAMETERS
    lines = [f'usage: {prog} [--ros-args [-p NAME:=VALUE] [--params-file FILE] '
             '[-r FROM:=TO] ...]',
             '',
             'The ddmr_twin ROS 2 node: the twin of a differential-drive robot with casters '
             '(sim mode: the forward model; hardware: the real robot). Stop it with Ctrl-C.',
             '',
             'examples:',
             f'  {prog} --ros-args --params-file config/archie_junior.yaml',
             f'  {prog} --ros-args -p robot_preset:=nico_bot -p physics_rate:=500',
             '',
             'parameters (name, default, unit: description):']
    for spec in PARAMETERS:
        default = 'from the robot' if spec.default is None else repr(spec.default)
        unit = f' [{spec.unit}]' if spec.unit else ''
        lines.append(f'  {spec.name} = {default}{unit}{spec.bounds_text()}: '
                     f'{spec.description}')
    lines.append('  robot.* : the robot model, as the robot section of config/*.yaml')
    return '\n'.join(lines)


def check_arguments(args: list) -> None:
    """
    Raise UsageError for what rcl would turn into a traceback; ``args`` without argv[0].

    Checks ``--params-file`` (exists, is a file, parses as YAML, is a mapping) and that
    ``-p``/``--param``, ``-r``/``--remap`` have a ``NAME:=VALUE`` argument. Arguments before
    ``--ros-args`` other than ``-h``/``--help`` are refused (the node takes no others).
    """
    ros = False
    index = 0
    while index < len(args):
        token = args[index]
        if token == '--ros-args':
            ros = True
        elif token == '--':
            ros = False
        elif not ros:
            raise UsageError(f'unrecognized argument {token!r} (node settings go after '
                             '--ros-args: -p NAME:=VALUE or --params-file FILE)')
        elif token in ('-p', '--param', '-r', '--remap'):
            value = args[index + 1] if index + 1 < len(args) else None
            if value is None or ':=' not in value or value.startswith(':='):
                raise UsageError(f'--ros-args {token}: expected NAME:=VALUE after it')
            if token in ('-p', '--param'):
                _check_parameter_value(value)
            index += 1
        elif token == '--params-file':
            if index + 1 >= len(args):
                raise UsageError('--ros-args --params-file: expected a file name after it')
            check_params_file(args[index + 1])
            index += 1
        index += 1


def _check_parameter_value(assignment: str) -> None:
    import yaml
    name, _, value = assignment.partition(':=')
    try:
        yaml.safe_load(value)
    except yaml.YAMLError as err:
        problem = getattr(err, 'problem', None) or err
        raise UsageError(f'--ros-args -p {name}:={value}: the value is not valid YAML '
                         f'({" ".join(str(problem).split())})') from None


def check_params_file(path: str) -> None:
    """Raise UsageError unless ``path`` is a readable YAML file holding a mapping."""
    import yaml
    prefix = f'--params-file {path}'
    if not os.path.exists(path):
        raise UsageError(f'{prefix}: no such file')
    if os.path.isdir(path):
        raise UsageError(f'{prefix}: is a folder, expected a YAML file')
    try:
        with open(path, encoding='utf-8') as stream:
            document = yaml.safe_load(stream)
    except OSError as err:
        raise UsageError(f'{prefix}: cannot read: {err.strerror}') from None
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' line {mark.line + 1} column {mark.column + 1}' if mark is not None else ''
        problem = getattr(err, 'problem', None) or err
        raise UsageError(f'{prefix}:{where}: not valid YAML: '
                         f'{" ".join(str(problem).split())}') from None
    if not isinstance(document, dict):
        raise UsageError(f'{prefix}: expected a mapping such as /**: ros__parameters: ..., '
                         f'got {type(document).__name__}')
    for node, section in document.items():
        _check_section(prefix, str(node), section)


def _check_section(prefix: str, where: str, section) -> None:
    # rcl's layout: node: ros__parameters: {...}, with namespaces as enclosing mappings
    if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
        return
    if isinstance(section, dict) and section and 'ros__parameters' not in section:
        for name, inner in section.items():
            _check_section(prefix, f'{where}/{name}', inner)
        return
    raise UsageError(f'{prefix}: {where}: expected a ros__parameters mapping')


def coerce_overrides(overrides: dict, specs: Iterable) -> None:
    """
    Integers (and integer lists) given for float parameters become floats, in place.

    ``overrides`` is rclpy's ``Node._parameter_overrides`` (name -> Parameter), before the
    parameters are declared; ``specs`` the :class:`ParameterSpec` list.
    """
    from rclpy.parameter import Parameter
    for spec in specs:
        parameter = overrides.get(spec.name)
        if parameter is None:
            continue
        value = parameter.value
        floating = spec.default is None or isinstance(spec.default, float)
        if floating and isinstance(value, int) and not isinstance(value, bool):
            overrides[spec.name] = Parameter(spec.name, Parameter.Type.DOUBLE, float(value))
        elif isinstance(spec.default, (list, tuple)) and spec.default \
                and all(isinstance(v, float) for v in spec.default) \
                and parameter.type_ == Parameter.Type.INTEGER_ARRAY:
            overrides[spec.name] = Parameter(spec.name, Parameter.Type.DOUBLE_ARRAY,
                                             [float(v) for v in value])


def integers_as_floats(parameters: list) -> list:
    """
    Pre-set-parameters callback: ``ros2 param set /ddmr_twin cmd_vel_timeout 1`` works.

    The same coercion as :func:`coerce_overrides`, for parameters set at run time.
    """
    from ddmr_twin.ros.parameters import PARAMETERS
    by_name = {p.name: p for p in parameters}
    coerce_overrides(by_name, PARAMETERS)
    return [by_name[p.name] for p in parameters]


def declaration_message(name: str, value, default, error: Exception, spec=None) -> str:
    """Describe a failed ``declare_parameter`` in the user's terms: name, value, expected."""
    kind = type(error).__name__
    unit = f' {spec.unit}' if spec is not None and spec.unit else ''
    if 'Type' in kind:
        expected = _KINDS.get(type(default), type(default).__name__)
        if isinstance(default, float) and math.isnan(default):
            expected = 'a number'
        return f'{name} = {value!r}: expected {expected}'
    if 'Value' in kind and spec is not None and spec.low is not None:
        return f'{name} = {value!r}: allowed range is [{spec.low:g}, {spec.high:g}]{unit}'
    return f'{name} = {value!r}: {" ".join(str(error).split())}'


_tf_reported = False


def tf_unavailable_message(error: ImportError, odom_frame: str, base_frame: str) -> str:
    """Return what to say when TF cannot be published (``enable_odom_tf``, no tf2_ros)."""
    if _tf_missing(error):
        return (f'tf2_ros is not installed: TF {odom_frame} -> {base_frame} is not published '
                '(odom is). Install ros-jazzy-tf2-ros for TF, or set enable_odom_tf: false.')
    return (f'tf2_ros is not importable ({error}): TF {odom_frame} -> {base_frame} is not '
            'published; odom is. Set enable_odom_tf: false to silence this.')


def report_tf_unavailable(logger, error: ImportError, message: str) -> None:
    """
    Log ``message``: once per process at INFO when tf2_ros is simply not installed.

    A tf2_ros that is installed but fails to import is a WARN every time.
    """
    global _tf_reported
    if not _tf_missing(error):
        logger.warning(message)
    elif not _tf_reported:
        _tf_reported = True
        logger.info(message)


def _tf_missing(error: ImportError) -> bool:
    return isinstance(error, ModuleNotFoundError) and (error.name or '').split('.')[0] in (
        'tf2_ros', 'tf2_msgs', 'tf2_py')


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _spin_until_done(executor, shutdown_exception: type) -> None:
    """
    Spin ``executor`` in a thread until the context ends; wait here, where signals arrive.

    An exception of a callback ends the spin and is raised here, as a spin in this thread
    would raise it; a context shut down from a callback (the lifecycle ``shutdown``
    transition) ends it quietly.
    """
    done = threading.Event()
    failure = []

    def spin() -> None:
        name_os_thread('ddmr_twin_exec')
        try:
            executor.spin()
        except shutdown_exception:
            pass
        except BaseException as err:  # noqa: B902 - handed to the waiting thread
            failure.append(err)
        finally:
            done.set()

    thread = threading.Thread(target=spin, name='ddmr_twin_executor', daemon=True)
    thread.start()
    try:
        while not done.wait(1.0):       # a signal interrupts the wait at once
            pass
    finally:
        executor.shutdown(timeout_sec=1.0)      # wakes and ends the spin
        thread.join(timeout=2.0)
    if failure:
        raise failure[0]


def run_node(factory: Callable, args: list, prog: str = 'python -m ddmr_twin node') -> int:
    """
    Run the node made by ``factory()`` until Ctrl-C/SIGTERM; ``args`` is argv with argv[0].

    Returns 0 after a stop by signal, 2 on bad arguments or parameters (one ``error:``
    line).
    """
    if any(a in ('-h', '--help') for a in _before_ros_args(args[1:])):
        print(usage(prog))
        return 0
    try:
        check_arguments(args[1:])
    except UsageError as err:
        sys.stderr.write(f'error: {err}\n{prog} --help lists the options and parameters\n')
        return 2
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from ddmr_twin.errors import DdmrError
    from rclpy.signals import SignalHandlerOptions
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:  # noqa: B902 - rclpy raises RCLError (not exported) here
        text = ' '.join(str(err).split())
        sys.stderr.write(f'error: the ROS arguments were refused: {text}\n')
        return 2
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for number in (signal.SIGINT, signal.SIGTERM):
            previous[number] = signal.signal(number, _raise_interrupt)
    node = None
    executor = None
    status = 0
    notice = threading.Timer(COMPILE_NOTICE_DELAY, _compile_notice)
    notice.daemon = True
    try:
        notice.start()
        node = factory()
        node.log_failures = False           # the error line below says it once
        started = node.startup()
        notice.cancel()
        if not started:
            reason = node.configure_error or 'the node did not configure and activate (an ' \
                'internal error: run with --debug or see the log)'
            sys.stderr.write(f'error: {reason}\n')
            status = 2
        else:
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            _spin_until_done(executor, ExternalShutdownException)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except DdmrError as err:            # raised outside the lifecycle callbacks
        sys.stderr.write(f'error: {" ".join(str(err).split())}\n')
        status = 2
    finally:
        notice.cancel()
        for number in previous:              # a second Ctrl-C must not cut the clean-up
            signal.signal(number, signal.SIG_IGN)
        try:
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            if node is not None:
                node.destroy_node()         # threads stopped, drive safe: context still valid
        finally:
            rclpy.try_shutdown()
            for number, handler in previous.items():
                signal.signal(number, handler)
    return status


def _before_ros_args(args: list) -> list:
    return args[:args.index('--ros-args')] if '--ros-args' in args else list(args)


def _compile_notice() -> None:
    from rclpy.logging import get_logger
    get_logger('ddmr_twin').info(
        'starting: still configuring after 2 s (loading the compiled model from the numba '
        'cache on a busy machine; a cold cache is compiled in the background)')


__all__ = ['check_arguments', 'check_params_file', 'coerce_overrides', 'declaration_message',
           'integers_as_floats', 'report_tf_unavailable', 'run_node', 'tf_unavailable_message',
           'usage', 'UsageError']
