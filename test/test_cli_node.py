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

"""The node's entry point: help, bad files, Ctrl-C."""

import os
import signal
import subprocess
import sys
import time

from node_harness import REPO, STARTUP_TIMEOUT, subprocess_env  # noqa: I100

from ddmr_twin import twin_node  # noqa: I100
from ddmr_twin.ros import entry
import pytest


def node(*args, **popen):
    return subprocess.Popen([sys.executable, '-m', 'ddmr_twin', 'node', *args], cwd=REPO,
                            env=subprocess_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **popen)


def one_error_line(err: str, *words) -> None:
    lines = [line for line in err.splitlines() if line.strip()]
    assert 'Traceback' not in err and 'RCLError' not in err, err
    assert len([line for line in lines if line.startswith('error: ')]) == 1, err
    assert len(lines) <= 2, err               # the error and at most one hint line
    for word in words:
        assert word in lines[0], err


def test_node_help_prints_the_options_and_exits_0(capsys):
    # `node --help` started the node
    assert twin_node.main(['--help']) == 0
    out = capsys.readouterr().out
    assert out.startswith('usage: python -m ddmr_twin node')
    for name in ('--params-file', 'physics_rate', 'cmd_vel_timeout', 'robot_preset'):
        assert name in out


@pytest.mark.parametrize('content, words', [
    (None, ['--params-file', 'nosuch.yaml', 'no such file']),
    ('/**:\n  ros__parameters:\n    a: [1,\n  b: }\n', ['not valid YAML', 'line 4']),
    ('- just\n- a list\n', ['expected a mapping']),
    ('/**:\n  physics_rate: 500\n', ['expected a ros__parameters mapping']),
])
def test_missing_or_broken_params_file_is_one_line(tmp_path, capsys, content, words):
    # `node --ros-args --params-file nosuch.yaml` / broken YAML: RCLError, exit 1
    path = tmp_path / 'nosuch.yaml'
    if content is not None:
        path.write_text(content)
    assert twin_node.main(['--ros-args', '--params-file', str(path)]) == 2
    one_error_line(capsys.readouterr().err, *words)


@pytest.mark.parametrize('args, words', [
    (['--ros-args', '-p'], ['-p', 'NAME:=VALUE']),
    (['--ros-args', '-p', 'physics_rate:=[1,'], ['physics_rate', 'not valid YAML']),
    (['--verbose'], ["'--verbose'", '--ros-args']),
])
def test_bad_ros_arguments_are_one_line(capsys, args, words):
    assert twin_node.main(args) == 2
    one_error_line(capsys.readouterr().err, *words)


def test_integer_overrides_become_floats():
    from rclpy.parameter import Parameter
    from ddmr_twin.ros.parameters import PARAMETERS
    overrides = {'physics_rate': Parameter('physics_rate', value=500),
                 'cmd_vel_timeout': Parameter('cmd_vel_timeout', value=1),
                 'use_stamped_vel': Parameter('use_stamped_vel', value=True),
                 'robot_preset': Parameter('robot_preset', value='nico_bot')}
    entry.coerce_overrides(overrides, PARAMETERS)
    assert overrides['physics_rate'].value == 500.0
    assert overrides['physics_rate'].type_ == Parameter.Type.DOUBLE
    assert overrides['cmd_vel_timeout'].type_ == Parameter.Type.DOUBLE
    assert overrides['use_stamped_vel'].value is True           # bools are not numbers
    assert overrides['robot_preset'].value == 'nico_bot'


def test_compile_notice_when_startup_is_slow(monkeypatch, capfd):
    # a cold start printed nothing for ~18 s while numba compiled
    monkeypatch.setattr(entry, 'COMPILE_NOTICE_DELAY', 0.05)

    def slow_factory():
        time.sleep(0.5)
        raise KeyboardInterrupt     # as a Ctrl-C during the start
    assert entry.run_node(slow_factory, ['twin_node']) == 0
    err = capfd.readouterr().err
    assert 'still configuring after 2 s' in err and 'Traceback' not in err


@pytest.mark.parametrize('args, words', [
    (['-p', 'physics_rate:=abc'], ['physics_rate', "'abc'", 'expected a number']),
    (['-p', 'physics_rate:=5e9'], ['physics_rate', 'allowed range is [10, 10000] Hz']),
])
def test_bad_parameter_values_are_one_line_in_user_terms(args, words):
    # rclpy's raw "InvalidParameterTypeException ..." text, printed twice
    process = node('--ros-args', *args)
    _, err = process.communicate(timeout=STARTUP_TIMEOUT)
    assert process.returncode == 2, err
    one_error_line(err, *words)


def _burn() -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-c', 'while True: pass'])


def test_ctrl_c_under_load_stops_cleanly_every_time(tmp_path):
    # Ctrl-C sometimes printed "RCLError: Failed to publish: publisher's context is
    # invalid" from the publish thread (3 of 10 runs with both cores busy). Both cores are
    # made busy for the shutdown (not the start, which would only be slower). Integers for
    # float parameters on the command line and in a parameter file.
    params = tmp_path / 'ints.yaml'
    params.write_text('/**:\n  ros__parameters:\n    cmd_vel_timeout: 1\n    '
                      'publish_rate: 200\n')
    for _ in range(2):      # the old main() failed 6 of 8 such runs (200 Hz, both cores busy)
        process = node('--ros-args', '--params-file', str(params), '-p', 'physics_rate:=500')
        lines = []
        end = time.monotonic() + STARTUP_TIMEOUT
        while time.monotonic() < end:
            line = process.stderr.readline()
            if not line:
                break
            lines.append(line)
            if 'sim mode' in line:
                break
        assert any('physics 500 Hz, publishing 200 Hz' in line for line in lines), lines
        load = [_burn() for _ in range(os.cpu_count() or 2)]
        try:
            time.sleep(0.2)         # the burners run; the publish thread is busy at 200 Hz
            process.send_signal(signal.SIGINT)
            _, rest = process.communicate(timeout=30)
        finally:
            for burner in load:
                burner.kill()
                burner.wait()
        err = ''.join(lines) + rest
        assert process.returncode == 0, err
        assert 'Traceback' not in err and 'RCLError' not in err and 'context' not in err
        tf_lines = [line for line in err.splitlines() if 'tf2_ros' in line]
        assert len(tf_lines) == 1 and '[INFO]' in tf_lines[0], err


def test_integers_for_float_parameters_in_a_node():
    # `-p physics_rate:=500`, `cmd_vel_timeout: 1`: "expecting type DOUBLE"; and
    # `ros2 param set ... cmd_vel_timeout 2` at run time
    from node_harness import Harness, overrides
    from rclpy.parameter import Parameter
    harness = Harness(overrides(physics_rate=500, cmd_vel_timeout=1), start=False)
    try:
        node = harness.node
        assert node.declaration_error is None
        assert node.get_parameter('physics_rate').value == 500.0
        assert node.get_parameter('cmd_vel_timeout').type_ == Parameter.Type.DOUBLE
        result, = node.set_parameters([Parameter('cmd_vel_timeout', value=2)])
        assert result.successful, result.reason
        assert node.get_parameter('cmd_vel_timeout').value == 2.0
        result, = node.set_parameters([Parameter('cmd_vel_timeout', value='soon')])
        assert not result.successful                # other types are still refused
    finally:
        harness.close()


def test_a_package_error_outside_the_lifecycle_is_one_line(capfd):
    from ddmr_twin.errors import ConfigError

    def failing_factory():
        raise ConfigError('robot.yaml: robot.body: missing robot.body.mass')
    assert entry.run_node(failing_factory, ['twin_node']) == 2
    err = capfd.readouterr().err
    assert err == 'error: robot.yaml: robot.body: missing robot.body.mass\n'
