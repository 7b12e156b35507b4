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
Calibration recovers a "true" robot from synthetic bags; the commands and their errors.

The truth is the sim drive's physics (PI wheel loops, motor limit, forward model at 1 kHz)
with parameters that differ from the nominal robot file; its wheel states are sampled at
50 Hz with white sensor noise (0.01 rad/s on the wheel speeds, 0.5 N m on the torques,
i.e. 3 N of drive force on Nico Bot), standstill periods included, and written as real
MCAP bags. The calibration starts from the nominal file.

Tolerances: the issue's 10 % on every fitted value, and the 95 % interval must cover the
truth. The model cannot be exactly right here (50 Hz samples of a 1 kHz simulation, the
smoothing of the derivatives, the forward model's 2 load passes against the inverse
model's exact loads): residuals at the true parameters are about 1 N RMS, which is what
limits the accuracy, well inside 10 %.
"""

import dataclasses
import math
from pathlib import Path

from ddmr_twin.calibration import fit
from ddmr_twin.calibration import synthetic as syn
from ddmr_twin.calibration.bag import read_drive_log
from ddmr_twin.calibration.replay import replay
from ddmr_twin.config import load_robot
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = 'nico_bot'
K1L, K1R, IG = ('drive_wheels.rolling_resistance_left', 'drive_wheels.rolling_resistance_right',
                'body.yaw_inertia')
TRUTH = {K1L: 0.12, K1R: 0.15, IG: 16.0}     # nominal: 0.096, 0.172, 13.1
VELOCITY_NOISE = 0.01   # [rad/s]
EFFORT_NOISE = 0.5      # [N m]


def drive(truth, seed, duration=60.0, turning=True, torque_scale=(1.0, 1.0)):
    commands = syn.command_series(syn.mixed_profile(seed=seed, duration=duration,
                                                    turning=turning))
    return syn.synthesize(truth, commands, velocity_noise=VELOCITY_NOISE,
                          effort_noise=EFFORT_NOISE, seed=seed + 100,
                          torque_scale=torque_scale)


@pytest.fixture(scope='module')
def truth_bag(tmp_path_factory):
    """Write a 60 s mixed drive (straight, reverse, arcs, spins, standstills) of the truth."""
    truth = load_robot(NOMINAL).replace(**TRUTH)
    directory = tmp_path_factory.mktemp('bags')
    return syn.write_joint_state_bag(directory, 'mixed', drive(truth, seed=1).log), truth


def check_recovered(parameters, truth):
    for p in parameters:
        assert p.identifiable, p
        true = truth[p.key]
        assert abs(p.fitted - true) <= 0.10 * abs(true), (p.key, p.fitted, true)
        assert p.interval[0] <= true <= p.interval[1], (p.key, p.interval, true)


def test_calibrate_joint_state_bag_recovers_the_truth(truth_bag, tmp_path, run_cli):
    bag, truth = truth_bag
    out = tmp_path / 'calibrated.yaml'
    report = tmp_path / 'report.png'
    result = run_cli('calibrate', bag, '--robot', NOMINAL, '--fit', ','.join(TRUTH),
                     '--out', out, '--report', report, '--json')
    assert result.returncode == 0, result.stderr
    import json
    summary = json.loads(result.stdout)
    rows = {p['key']: p for p in summary['parameters']}
    for key, true in TRUTH.items():
        row = rows[key]
        assert abs(row['fitted'] - true) <= 0.10 * true, row
        assert row['ci95'][0] <= true <= row['ci95'][1], row
        assert row['initial'] == getattr(getattr(load_robot(NOMINAL), key.split('.')[0]),
                                         key.split('.')[1])
    # the residual falls to the noise and model-error level (3 N of torque noise, smoothed)
    assert summary['rms_after'] < 0.4 * summary['rms_before']
    assert report.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    # the file: only the fitted values changed; loads as a robot and as a params file
    calibrated = load_robot(out)
    nominal = load_robot(NOMINAL)
    assert calibrated.replace(**{k: rows[k]['initial'] for k in TRUTH}) == nominal
    text = out.read_text()
    source = (ROOT / 'config' / f'{NOMINAL}.yaml').read_text()
    body = [line for line in text.splitlines() if not line.startswith('#')]
    original = [line for line in source.splitlines() if not line.startswith('#')]
    assert len(body) == len(original)
    differing = [b for a, b in zip(original, body) if a != b]
    assert len(differing) == len(TRUTH)
    assert all(line.split('#')[1] for line in differing)      # comments kept
    from rclpy.parameter import parameter_dict_from_yaml_file
    from rcl_interfaces.msg import ParameterType
    params = parameter_dict_from_yaml_file(str(out), use_wildcard=True)
    for key in TRUTH:
        value = params[f'robot.{key}'].value
        assert value.type == ParameterType.PARAMETER_DOUBLE
        assert value.double_value == pytest.approx(rows[key]['fitted'], rel=1e-6)
    # replay with the calibrated file lowers the node's residual on both wheels (the raw
    # torque noise, averaged over two samples per interval, stays in both)
    before = run_cli('replay', bag, '--robot', NOMINAL, '--json')
    after = run_cli('replay', bag, '--robot', out, '--json')
    assert before.returncode == 0 and after.returncode == 0, after.stderr
    rms_before = json.loads(before.stdout)['residual_rms']
    rms_after = json.loads(after.stdout)['residual_rms']
    assert all(a < 0.8 * b for a, b in zip(rms_after, rms_before)), (rms_before, rms_after)


@pytest.mark.parametrize('interval_means', [True, False])
def test_replayed_bag_has_the_node_topics_read_by_an_independent_reader(
        tmp_path, run_cli, interval_means):
    truth = load_robot(NOMINAL).replace(**TRUTH)
    log = dataclasses.replace(drive(truth, seed=4, duration=8).log,
                              interval_means=interval_means)
    bag = syn.write_joint_state_bag(tmp_path, 'short', log)
    result = run_cli('replay', bag, '--robot', NOMINAL, '--out', tmp_path / 'out.mcap')
    assert result.returncode == 0, result.stderr
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    log = read_drive_log(bag)
    expected = replay(log, load_robot(NOMINAL))
    with AnyReader([tmp_path / 'out'], default_typestore=get_typestore(Stores.ROS2_JAZZY)) \
            as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics['/odom'] == 'nav_msgs/msg/Odometry'
        assert topics['/ddmr_twin/wheel_left/wrench'] == 'geometry_msgs/msg/WrenchStamped'
        connections = [c for c in reader.connections
                       if c.topic in ('/ddmr_twin/drive_force_measured',
                                      '/ddmr_twin/wheel_left/wrench')]
        measured, model = [], []
        for connection, _, raw in reader.messages(connections=connections):
            message = reader.deserialize(raw, connection.msgtype)
            if connection.topic.endswith('measured'):
                measured.append((message.vector.x, message.vector.y))
            else:
                model.append(message.wrench.force.x)
    # the measured drive force of each interval between rows: a ddmr_twin bag (metadata
    # effort: interval_mean) logs each interval's mean torque, taken as it is; a foreign
    # bag's torque samples give the trapezoid of the two samples; / r1; the first row has
    # no interval
    assert log.interval_means == interval_means
    r1 = truth.drive_wheels.radius
    if interval_means:
        expected_force = log.effort / r1
    else:
        expected_force = np.vstack([log.effort[:1],
                                    0.5 * (log.effort[1:] + log.effort[:-1])]) / r1
    np.testing.assert_allclose(np.array(measured), expected_force, rtol=1e-12)
    np.testing.assert_allclose(np.array(model), expected.model_force[:, 0], rtol=1e-12)


def test_forward_method_recovers_the_rolling_resistances(truth_bag):
    bag, truth = truth_bag
    nominal = load_robot(NOMINAL)
    options = fit.FitOptions(method='forward')
    dataset = fit.prepare(read_drive_log(bag), nominal, options)
    result = fit.calibrate([dataset], nominal, list(TRUTH), options)
    # the rolling resistances within 10 % and inside their intervals; the yaw inertia within
    # 10 % (its interval from the forward method is too narrow: window-start errors)
    check_recovered(result.parameters[:2], TRUTH)
    assert abs(result.parameters[2].fitted - TRUTH[IG]) <= 0.10 * TRUTH[IG]
    assert result.unit == 'rad/s' and result.rms_after < 0.3 * result.rms_before


def test_torque_scale_and_no_load_currents(tmp_path):
    nominal = load_robot(NOMINAL)
    # a mis-scaled left torque (the log says 1/1.15 of the true torque)
    truth = nominal.replace(**{K1L: 0.12, K1R: 0.15})
    d = drive(truth, seed=3, torque_scale=(1.15, 1.0))
    result = fit.calibrate([fit.prepare(d.log, nominal)], nominal,
                           ['torque_scale_left', K1L, K1R])
    check_recovered(result.parameters, {'torque_scale_left': 1.15, K1L: 0.12, K1R: 0.15})
    # torque from motor current: the no-load currents of Sec. 4.3.1.1 (nominal 2.55, 2.75 A)
    currents = {'motor.no_load_current_left': 3.2, 'motor.no_load_current_right': 2.0}
    truth = nominal.replace(**currents)
    d = drive(truth, seed=3)
    # the true motors draw these currents for the applied torques (as the CAN emulator's)
    current = fit.current_from_wheel_torque(truth.motor, d.true_effort, d.true_velocity)
    current += 0.05 * np.random.default_rng(7).standard_normal(current.shape)   # 50 mA
    import dataclasses
    for log in (dataclasses.replace(d.log, current=current),
                # the node's hardware mode logs only the effort it computes from current
                # with its (nominal) motor section; the currents are recovered from it
                dataclasses.replace(d.log, effort=fit.wheel_torque_from_current(
                    nominal.motor, current, d.log.velocity))):
        dataset = fit.prepare(log, nominal, fit.FitOptions(torque_source='current'))
        assert dataset.torque_source == 'current'
        result = fit.calibrate([dataset], nominal, list(currents))
        check_recovered(result.parameters, currents)


def test_unidentifiable_and_correlated_parameters_are_reported(tmp_path, run_cli):
    nominal = load_robot(NOMINAL)
    truth = nominal.replace(**TRUTH)
    straight = syn.write_joint_state_bag(tmp_path, 'straight',
                                         drive(truth, seed=2, duration=30, turning=False).log)
    # yaw inertia from straight driving, the torque constant without currents
    result = run_cli('calibrate', straight, '--robot', NOMINAL, '--fit',
                     f'{K1L},{K1R},{IG},motor.torque_constant', '--out',
                     tmp_path / 'c.yaml', '--quiet')
    assert result.returncode == 0, result.stderr
    warnings = [line for line in result.stderr.splitlines() if line.startswith('warning:')]
    assert any('motor.torque_constant: no effect' in w for w in warnings), warnings
    # straight driving leaves the yaw inertia (nearly) undetermined: not written
    assert any(IG in w and 'not identified' in w for w in warnings), warnings
    assert 'not identified, unchanged' in result.stdout
    calibrated = load_robot(tmp_path / 'c.yaml')
    assert calibrated.motor.torque_constant == nominal.motor.torque_constant
    assert calibrated.body.yaw_inertia == nominal.body.yaw_inertia
    assert abs(calibrated.drive_wheels.rolling_resistance_left - 0.12) < 0.012
    # nothing to fit: an error
    result = run_cli('calibrate', straight, '--robot', NOMINAL, '--fit',
                     'motor.torque_constant', '--out', tmp_path / 'd.yaml')
    assert result.returncode == 2
    assert result.stderr.startswith('error: ') and 'torque_constant' in result.stderr
    assert 'Traceback' not in result.stderr and not (tmp_path / 'd.yaml').exists()
    # the drive scrub-torque scale and the friction coefficient only enter as a product
    dataset = fit.prepare(read_drive_log(straight), nominal)
    turning = fit.prepare(drive(truth, seed=1, duration=30).log, nominal)
    result = fit.calibrate([dataset, turning], nominal,
                           ['drive_wheels.scrub_torque_scale',
                            'drive_wheels.friction_coefficient'])
    # they enter only as a product: neither is identified, both left unchanged
    assert not any(p.identifiable for p in result.parameters), result.parameters
    assert all(math.isnan(p.fitted) for p in result.parameters), result.parameters
    assert any('cannot be told apart' in w and 'product' in w for w in result.warnings), \
        result.warnings
    assert result.robot.drive_wheels.scrub_torque_scale == nominal.drive_wheels.scrub_torque_scale


@pytest.mark.parametrize('args, words', [
    (['--fit', 'body.nosuch'], 'robot.body.nosuch: unknown parameter'),
    (['--fit', 'nosuch.mass'], 'unknown parameter group'),
    (['--fit', 'model.load_passes'], 'not a continuous numeric parameter'),
    (['--fit', K1L, '--slope-deg', '1,2'], '2 values for 1 bags'),
])
def test_bad_fit_options_exit_2_with_one_error_line(truth_bag, tmp_path, args, words,
                                                    run_cli):
    bag, _ = truth_bag
    result = run_cli('calibrate', bag, '--robot', NOMINAL, '--out', tmp_path / 'x.yaml', *args)
    assert result.returncode == 2
    assert result.stderr.startswith('error: ') and words in result.stderr.splitlines()[0]
    assert 'Traceback' not in result.stderr


def test_bad_bags_exit_2(tmp_path, run_cli):
    from ddmr_twin.recording import BagWriter
    BagWriter(tmp_path, 'empty').close()
    writer = BagWriter(tmp_path, 'nojoints')
    writer.write('/joint_states', 'sensor_msgs/msg/JointState', {
        'header': {'stamp': {'sec': 1, 'nanosec': 0}, 'frame_id': ''}, 'name': ['a'],
        'position': [0.0], 'velocity': [0.0], 'effort': [0.0]}, 10**9)
    writer.close()
    for name, words in (('empty', 'no messages'), ('nojoints', 'joint names found: a')):
        for command in (['calibrate', tmp_path / name, '--robot', NOMINAL, '--fit', K1L,
                         '--out', tmp_path / 'x.yaml'],
                        ['replay', tmp_path / name, '--robot', NOMINAL]):
            result = run_cli(*command)
            assert result.returncode == 2, (command, result.stderr)
            assert result.stderr.startswith('error: ') and words in result.stderr, \
                result.stderr
            assert 'Traceback' not in result.stderr


def test_workers_split_the_bags_and_give_the_same_fit(tmp_path, run_cli):
    truth = load_robot(NOMINAL).replace(**TRUTH)
    bags = [syn.write_joint_state_bag(tmp_path, f'b{seed}', drive(truth, seed, 12).log)
            for seed in (5, 6)]
    results = []
    for workers in (1, 2):
        result = run_cli('calibrate', *bags, '--robot', NOMINAL, '--fit', f'{K1L},{K1R}',
                         '--out', tmp_path / f'w{workers}.yaml', '--workers', workers,
                         '--json')
        assert result.returncode == 0, result.stderr
        import json
        results.append(json.loads(result.stdout))
    # the same arithmetic in other processes: the same numbers
    assert [p['fitted'] for p in results[0]['parameters']] == \
        [p['fitted'] for p in results[1]['parameters']]
    assert results[0]['samples'] == results[1]['samples']
    check = {p['key']: p for p in results[1]['parameters']}
    assert abs(check[K1L]['fitted'] - 0.12) < 0.012 and abs(check[K1R]['fitted'] - 0.15) < 0.015
    # the forward method splits even one bag: its shooting windows, half on each worker;
    # the normal equations of the halves are added, so the sums differ from one process's
    # in the last bits (amplified by the conditioning of the fit): equal to 1e-9 relative
    nominal = load_robot(NOMINAL)
    options = fit.FitOptions(method='forward')
    dataset = fit.prepare(read_drive_log(bags[0]), nominal, options)
    one, two = (fit.calibrate([dataset], nominal, [K1L, K1R], options, workers=w)
                for w in (1, 2))
    for a, b in zip([p.fitted for p in one.parameters] + [one.rms_after],
                    [p.fitted for p in two.parameters] + [two.rms_after]):
        assert a == pytest.approx(b, rel=1e-9, abs=0.0)
    assert one.evaluations == two.evaluations and one.samples == two.samples


def test_coarse_sampling_of_the_thesis_still_calibrates():
    # Sec. 4.3.1.1: speeds and currents sampled every 50 ms gave spiky inverse torques; the
    # smoothed derivatives still recover the rolling resistances and the yaw inertia
    nominal = load_robot(NOMINAL)
    truth = nominal.replace(**TRUTH)
    commands = syn.command_series(syn.mixed_profile(seed=8, duration=60.0))
    d = syn.synthesize(truth, commands, sample_rate=20.0, velocity_noise=VELOCITY_NOISE,
                       effort_noise=EFFORT_NOISE, seed=108)
    dataset = fit.prepare(d.log, nominal)
    assert dataset.dt == pytest.approx(0.05)
    result = fit.calibrate([dataset], nominal, list(TRUTH))
    check_recovered(result.parameters, TRUTH)


@pytest.fixture(scope='module')
def mixed_drive():
    """Drive the 60 s mixed drive of the truth as a log (no bag), for fits of variants."""
    truth = load_robot(NOMINAL).replace(**TRUTH)
    return drive(truth, seed=1), truth


def test_non_finite_samples_are_dropped_with_their_neighbourhood(mixed_drive):
    """
    5 % of the rows with a NaN torque move no fitted value by more than 1 %.

    Filled with zeros before smoothing (as before), 3 % NaN rows moved the rolling
    resistance by 3 %; dropping each with its smoothing neighbourhood leaves fewer samples
    of the same drive, so the values change by their noise only.
    """
    d, truth = mixed_drive
    nominal = load_robot(NOMINAL)
    clean = fit.calibrate([fit.prepare(d.log, nominal)], nominal, list(TRUTH))
    effort = d.log.effort.copy()
    rows = np.random.default_rng(5).choice(effort.shape[0], effort.shape[0] // 20,
                                           replace=False)
    effort[rows, rows % 2] = np.nan         # either wheel's torque
    effort[rows[:10], :] = np.inf
    dataset = fit.prepare(dataclasses.replace(d.log, effort=effort), nominal)
    assert any(f'{rows.size} of {effort.shape[0]} samples have a non-finite' in w
               for w in dataset.warnings), dataset.warnings
    assert dataset.mask.sum() < 0.7 * fit.prepare(d.log, nominal).mask.sum()
    holed = fit.calibrate([dataset], nominal, list(TRUTH))
    for a, b in zip(clean.parameters, holed.parameters):
        assert abs(b.fitted - a.fitted) < 0.01 * abs(a.fitted), (a, b)
        assert b.interval[0] <= TRUTH[b.key] <= b.interval[1], b
    assert any('non-finite' in w for w in holed.warnings)


def test_no_load_current_and_rolling_resistance_on_flat_ground_are_not_identified(
        mixed_drive):
    """
    I0 sgn(omega) and k1 N sgn(v) look alike on flat ground: rho = -1, both unchanged.

    The torque comes from motor currents the true motors draw (the package's motor law);
    the fit starts at the truth. Before, it walked away (k1L 0.120 -> 0.078, I0L 3.10 ->
    4.71) and wrote both.
    """
    d, truth = mixed_drive
    truth = truth.replace(**{'motor.no_load_current_left': 3.1,
                             'motor.no_load_current_right': 2.2})
    current = fit.current_from_wheel_torque(truth.motor, d.true_effort, d.true_velocity)
    current += 0.05 * np.random.default_rng(7).standard_normal(current.shape)
    log = dataclasses.replace(d.log, current=current)
    dataset = fit.prepare(log, truth, fit.FitOptions(torque_source='current'))
    keys = [K1L, 'motor.no_load_current_left', K1R, 'motor.no_load_current_right', IG]
    result = fit.calibrate([dataset], truth, keys)
    rows = {p.key: p for p in result.parameters}
    for key in keys[:4]:
        assert not rows[key].identifiable, rows[key]
        assert math.isnan(rows[key].fitted) and math.isnan(rows[key].interval[0])
        assert 'cannot be told apart' in rows[key].note
        group, name = key.split('.')
        assert getattr(getattr(result.robot, group), name) == getattr(getattr(truth, group),
                                                                      name)
    assert any('no_load_current_left' in w and 'slopes driven with heading changes' in w
               for w in result.warnings), result.warnings
    # the yaw inertia is still fitted, with the others left at their (true) values
    assert rows[IG].identifiable
    assert rows[IG].interval[0] <= TRUTH[IG] <= rows[IG].interval[1], rows[IG]
    assert result.fitted_values() == {IG: rows[IG].fitted}


def test_little_excitation_is_warned_about(mixed_drive):
    """92 % standstill: a handful of usable samples and little yaw acceleration in them."""
    d, truth = mixed_drive
    nominal = load_robot(NOMINAL)
    log = d.log
    # keep 8 % of the drive (a run of it), the rest standing still
    n = log.time.size
    moving = np.zeros(n, dtype=bool)
    speed = np.abs(log.velocity).mean(axis=1)
    start = int(np.argmax(speed > 1.0))
    moving[start:start + n * 8 // 100] = True
    still = dataclasses.replace(
        log, position=np.where(moving[:, None], log.position, log.position[start]),
        velocity=np.where(moving[:, None], log.velocity, 0.0))
    dataset = fit.prepare(still, nominal)
    warnings = fit.excitation_warnings([dataset], nominal, [K1L, IG])
    assert any(f'of {n} samples are usable' in w for w in warnings), warnings
    # straight driving: no yaw acceleration for the yaw inertia
    straight = fit.prepare(drive(truth, seed=2, duration=20, turning=False).log, nominal)
    warnings = fit.excitation_warnings([straight], nominal, [K1L, IG])
    assert len(warnings) == 1 and IG in warnings[0] and 'little yaw acceleration' in \
        warnings[0], warnings
    # the full drive: none
    assert fit.excitation_warnings([fit.prepare(log, nominal)], nominal, [K1L, IG]) == []


def test_batch_progress_and_skip_bad(truth_bag, tmp_path, run_cli, monkeypatch):
    """A non-terminal stderr gets progress lines; --skip-bad leaves out an unreadable bag."""
    from ddmr_twin.progress import Progress
    bag, _ = truth_bag
    broken = tmp_path / 'broken.mcap'
    broken.write_bytes(b'\x89MCAP0\r\n' + b'\x00' * 64)
    missing_joints = tmp_path / 'other'
    from ddmr_twin.recording import BagWriter
    writer = BagWriter(tmp_path, 'other')
    writer.write('/joint_states', 'sensor_msgs/msg/JointState', {
        'header': {'stamp': {'sec': 1, 'nanosec': 0}, 'frame_id': ''}, 'name': ['a', 'b'],
        'position': [0.0, 0.0], 'velocity': [0.0, 0.0], 'effort': [0.0, 0.0]}, 10**9)
    writer.close()
    # strict by default: the first bad bag is an error, nothing written
    strict = run_cli('calibrate', bag, missing_joints, '--robot', NOMINAL, '--fit', K1L,
                     '--out', tmp_path / 'a.yaml', '--quiet')
    assert strict.returncode == 2 and strict.stderr.startswith('error: ')
    assert 'joint names found: a, b' in strict.stderr and not (tmp_path / 'a.yaml').exists()
    monkeypatch.setattr(Progress, 'PERIOD', 0.0)           # a line at every step
    result = run_cli('calibrate', bag, missing_joints, broken, '--robot', NOMINAL, '--fit',
                     f'{K1L},{K1R}', '--out', tmp_path / 'b.yaml', '--skip-bad',
                     '--workers', '2')
    assert result.returncode == 0, result.stderr
    lines = result.stderr.splitlines()
    skipped = [line for line in lines if 'skipped (--skip-bad)' in line]
    assert len(skipped) == 2 and str(missing_joints) in skipped[0], skipped
    progress = [line for line in lines if line.startswith('progress: ')]
    assert any('reading bags: 1/3' in line and 's left' in line for line in progress), lines
    assert any(line.startswith('progress: fitting: ') and 'model evaluations' in line and
               'left at most' in line for line in progress), progress
    assert '\r' not in result.stderr            # not a terminal: plain lines
    assert (tmp_path / 'b.yaml').exists()
