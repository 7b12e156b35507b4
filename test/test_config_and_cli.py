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

"""Robot configuration, the ``simulate`` command and the layering of the model."""

import json
import math
import os
from pathlib import Path
import subprocess
import sys

from ddmr_twin.config import available_robots, load_robot, robot_from_mapping, \
    robot_to_mapping
from ddmr_twin.errors import ConfigError
from ddmr_twin.model import channels, kernels
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args, env=None):
    return subprocess.run([sys.executable, '-m', 'ddmr_twin', *args], capture_output=True,
                          text=True, cwd=ROOT, env=env or os.environ.copy(), timeout=300)


def test_shipped_robots_load():
    assert set(available_robots()) >= {'archie_junior', 'nico_bot', 'solidworks_test_vehicle'}
    archie = load_robot('archie_junior')
    assert archie.body.mass == 1042.0 and archie.casters.trail == 0.13      # Tables 5.1/5.2
    assert archie.drive_wheels.half_track == pytest.approx(0.941)
    nico = load_robot('nico_bot')
    assert nico.drive_wheels.rolling_resistance_left == 0.096               # Sec. 4.3.1.1
    assert nico.drive_wheels.rolling_resistance_right == 0.172
    solidworks = load_robot('solidworks_test_vehicle')
    assert not solidworks.casters.enabled and solidworks.body.com_y == -0.395   # Table 4.3


@pytest.mark.parametrize('name', ['archie_junior', 'nico_bot', 'solidworks_test_vehicle'])
def test_robot_files_are_ros_params_files(name):
    # rclpy's own parser reads the file as a --params-file would be read
    from rclpy.parameter import parameter_dict_from_yaml_file
    params = parameter_dict_from_yaml_file(str(ROOT / 'config' / f'{name}.yaml'),
                                           use_wildcard=True)
    # every value has the ROS type of its field (a float written as 1 would be an integer
    # parameter and clash with the node's declaration)
    from rcl_interfaces.msg import ParameterType
    expected = {'float': ParameterType.PARAMETER_DOUBLE, 'bool': ParameterType.PARAMETER_BOOL,
                'int': ParameterType.PARAMETER_INTEGER, 'str': ParameterType.PARAMETER_STRING}
    robot_fields = robot_field_types()
    robot_keys = [key for key in params if key.startswith('robot.')]
    assert set(robot_keys) <= set(robot_fields) and len(robot_keys) >= 30
    for key in robot_keys:
        assert params[key].value.type == expected[robot_fields[key]], key
    assert params['robot.body.mass'].value.double_value > 0.0


def robot_field_types():
    """Dotted robot parameter name -> type name of its dataclass field."""
    import dataclasses
    from ddmr_twin import config
    types = {'robot.name': 'str'}
    for group, cls in config._GROUPS.items():
        for f in dataclasses.fields(cls):
            types[f'robot.{group}.{f.name}'] = f.type
    return types


def test_round_trip_through_mapping():
    robot = load_robot('nico_bot')
    assert robot_from_mapping(robot_to_mapping(robot)) == robot


@pytest.mark.parametrize('key, value, words', [
    ('body.mass', -1.0, ['robot.body.mass', '-1.0', '(0.0, 100000.0]']),
    ('casters.trail', 0.0, ['robot.casters.trail', '0.0', '(0.0, 10.0]']),
    ('drive_wheels.track_width', 0.0, ['robot.drive_wheels.track_width', '0.0']),
    ('casters.track_width', 0.0, ['robot.casters.track_width']),
    ('body.yaw_inertia', float('nan'), ['robot.body.yaw_inertia', 'nan', 'finite']),
    ('drive_wheels.radius', float('inf'), ['robot.drive_wheels.radius', 'inf']),
    ('body.com_y', 1.0, ['robot.body.com_y', '1.0', 'wheel polygon']),
    ('body.com_x', 4.0, ['robot.body.com_x', '4.0', '[0, 3.727]']),
    ('drive_wheels.rolling_resistance_left', 1.5, ['rolling_resistance_left', '[0.0, 1.0)']),
    ('motor.peak_torque', 1.0, ['robot.motor.peak_torque', 'nominal_torque']),
    ('model.load_passes', 0, ['robot.model.load_passes', '[1, 20]']),
    ('casters.enabled', 'yes', ['robot.casters.enabled', 'true or false']),
])
def test_invalid_values_name_key_value_and_range(key, value, words):
    robot = load_robot('archie_junior')
    with pytest.raises(ConfigError) as info:
        robot.replace(**{key: value})
    for word in words:
        assert word in str(info.value)


def test_com_outside_support_allowed_only_on_request():
    robot = load_robot('archie_junior').replace(**{'model.allow_com_outside_support': True,
                                                   'body.com_y': -1.0})
    assert robot.body.com_y == -1.0


def write_robot(tmp_path, change):
    document = yaml.safe_load((ROOT / 'config' / 'archie_junior.yaml').read_text())
    change(document['/**']['ros__parameters']['robot'])
    path = tmp_path / 'robot.yaml'
    path.write_text(yaml.safe_dump(document))
    return path


def test_unknown_keys_fail_with_the_key(tmp_path):
    path = write_robot(tmp_path, lambda r: r['body'].update(mas=1.0))
    with pytest.raises(ConfigError, match=r'robot\.body\.mas: unknown parameter'):
        load_robot(path)
    path = write_robot(tmp_path, lambda r: r.update(chassis={}))
    with pytest.raises(ConfigError, match=r'robot\.chassis: unknown parameter'):
        load_robot(path)


def test_missing_group_and_bad_file(tmp_path):
    path = write_robot(tmp_path, lambda r: r.pop('motor'))
    with pytest.raises(ConfigError, match=r'robot\.motor: missing parameter group'):
        load_robot(path)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('robot: [1, 2\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_robot(bad)
    with pytest.raises(ConfigError, match='no such robot'):
        load_robot('no_such_robot')


def test_channel_table_matches_the_kernel_indices():
    names = {c.name for c in channels.CHANNELS}
    assert len(names) == len(channels.CHANNELS) == kernels.N_CHANNELS
    for symbol in ['F1', 'F2', 'F3', 'F4', 'F5', 'F6', 'F7', 'F8', 'F9', 'F10', 'F11', 'F12',
                   'F13', 'F14', 'F15', 'F16', 'F17', 'F18', 'N1', 'N2', 'N3', 'N4', 'M1',
                   'M2', 'tau3', 'tau4']:
        assert channels.channel_index(symbol) == getattr(kernels, f'C_{symbol.upper()}')


def test_model_does_not_import_ros_or_can():
    code = ('import sys, ddmr_twin.model, ddmr_twin.config; '
            'bad = [m for m in sys.modules if m.split(".")[0] in '
            '("rclpy", "can", "geometry_msgs", "nav_msgs", "matplotlib")]; '
            'print(bad); sys.exit(1 if bad else 0)')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            cwd=ROOT, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def test_simulate_json_matches_the_closed_form(tmp_path):
    # Archie Junior without rolling resistance, contact patches and casters on level
    # ground: equal torques accelerate it straight, a = 2 tau / r / (m + 2 I_W / r^2).
    path = write_robot(tmp_path, lambda r: (
        r['drive_wheels'].update(rolling_resistance_left=0.0, rolling_resistance_right=0.0,
                                 scrub_torque_scale=0.0),
        r['casters'].update(enabled=False)))
    result = run_cli('simulate', '--robot', str(path), '--wheel-torques', '100,100',
                     '--duration', '4', '--json')
    assert result.returncode == 0, result.stderr
    final = json.loads(result.stdout)['final']
    assert set(final) == {'x', 'y', 'yaw', 'v', 'w'}
    accel = 2 * 100.0 / 0.38 / (1042.0 + 2 * 2.75 / 0.38 ** 2)
    assert final['v'] == pytest.approx(accel * 4.0, rel=1e-9)
    assert final['x'] == pytest.approx(0.5 * accel * 16.0, rel=1e-9)
    assert final['y'] == pytest.approx(0.0, abs=1e-12)
    # the same as drive forces F = tau / r, and uphill (90 deg) the slope pulls back:
    # a = (2 F - m g sin(theta)) / (m + 2 I_W / r^2), in the start frame
    result = run_cli('simulate', '--robot', str(path), '--wheel-forces', '300,300',
                     '--duration', '4', '--slope-deg', '3', '--initial-heading-deg', '90',
                     '--json')
    final = json.loads(result.stdout)['final']
    accel = (600.0 - 1042.0 * 9.81 * math.sin(math.radians(3))) / (1042.0 + 2 * 2.75 / 0.38 ** 2)
    assert final['v'] == pytest.approx(accel * 4.0, rel=1e-9)
    assert final['x'] == pytest.approx(0.5 * accel * 16.0, rel=1e-9)
    assert abs(final['y']) < 1e-9 and abs(final['yaw']) < 1e-12


def test_simulate_text_output_and_errors():
    result = run_cli('simulate', '--robot', 'nico_bot', '--wheel-torques', '20,25',
                     '--duration', '2')
    assert result.returncode == 0, result.stderr
    assert 'final pose' in result.stdout and 'loads N1..N4' in result.stdout
    result = run_cli('simulate', '--robot', 'nobody', '--wheel-torques', '1,1',
                     '--duration', '1')
    assert result.returncode == 2 and 'no such robot' in result.stderr
    result = run_cli('simulate', '--robot', 'nico_bot', '--wheel-torques', 'nan,1',
                     '--duration', '1')
    assert result.returncode == 2 and 'finite' in result.stderr
    result = run_cli('simulate', '--robot', 'nico_bot', '--duration', '1')
    assert result.returncode == 2 and 'wheel-torques' in result.stderr
    result = run_cli('frobnicate')
    assert result.returncode == 2 and 'unknown command' in result.stderr


def test_trajectory_command_reports_figures_of_merit():
    result = run_cli('trajectory', '--robot', 'nico_bot', '--trajectory', '6', '--json')
    assert result.returncode == 0, result.stderr
    figures = json.loads(result.stdout)
    assert figures['trajectory'] == 6 and figures['duration'] == 106.0
    # turning on the spot from rest: scrub torques and casters need drive and brake forces
    assert figures['peak_drive_force'] > 0.0 and figures['energy'] > 0.0
    text = run_cli('trajectory', '--trajectory', '1')
    assert text.returncode == 0 and 'peak drive force' in text.stdout


def test_compiled_and_plain_python_agree():
    # The same equations run as plain Python (numba disabled) give the same result: the
    # benchmark's baseline is the same model, and numba changes nothing but speed.
    args = ('simulate', '--robot', 'archie_junior', '--wheel-torques', '300,250',
            '--duration', '0.3', '--caster-angles-deg', '170,-20', '--json')
    compiled = json.loads(run_cli(*args).stdout)['final']
    env = dict(os.environ, NUMBA_DISABLE_JIT='1')
    plain = run_cli(*args, env=env)
    assert plain.returncode == 0, plain.stderr
    for key, value in json.loads(plain.stdout)['final'].items():
        assert value == pytest.approx(compiled[key], rel=1e-12, abs=1e-15)
