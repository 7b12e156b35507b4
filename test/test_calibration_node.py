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
End to end: record the node (sim mode, and hardware mode against the CAN emulator), calibrate.

The "true" robot differs from the nominal Nico Bot in the drive rolling resistances and the
yaw inertia, and drives on a 12 deg slope: in sim mode it is the node's own robot (the
nominal file is what calibration starts from); in hardware mode it is the emulator's, on
python-can's virtual bus, with Gaussian noise on the encoder speeds and currents it
reports, while the node runs the nominal robot (with the slope). The node records its own
topics (MCAP) while a test client drives it through cmd_vel: accelerations up and across
the slope, spins (yaw accelerations of 1 and 2 rad/s^2), arcs, braking to standstill,
reverse. One bag per mode (a module fixture, about 17 s each) serves every test.

``calibrate`` from the nominal file, with the terrain and heading the bag records, must
recover the rolling resistances within 5 % and the yaw inertia within 15 % with the 95 %
intervals covering the truth, from the logged torque (effort) and from the logged motor
currents; ``replay`` with the recording robot must reproduce what the node published, row
by row. Before the logged torque was the interval mean (one 1 ms tick of the PI loops, which
put a set-point step's whole feed-forward torque into one tick), the yaw inertia came out
3.0 against 16.0.
"""

import json
import math

from ddmr_twin.calibration.bag import can_currents, read_drive_log, recording_robot
from ddmr_twin.calibration.fit import wheel_torque_from_current
from ddmr_twin.calibration.replay import replay, resolve_topic
from ddmr_twin.cli import main as ddmr_twin_main
from ddmr_twin.config import load_robot, robot_to_mapping
from ddmr_twin.drive.can.emulator import CanEmulator
from ddmr_twin.drive.can.settings import CanSettings
from node_harness import Harness, overrides
import numpy as np
import pytest
import yaml

from calibration_drive import IG, K1L, K1R, PROFILE, SLOPE, TRUTH  # noqa: I100

TOLERANCE = {K1L: 0.05, K1R: 0.05, IG: 0.15}      # the 5 % and 15 %
CHANNEL = 'test_calibration_node'


def run_cli(capsys, *args):
    capsys.readouterr()
    code = ddmr_twin_main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def _robot_file(path, robot):
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'robot': robot_to_mapping(robot)}}}))
    return path


def _record(directory, parameters, emulator=None):
    harness = None
    try:
        if emulator is not None:
            emulator.start()
        harness = Harness(overrides(**parameters, log__enabled=True,
                                    log__directory=str(directory), log__flush_period=0.5))
        assert harness.started, harness.node.configure_error
        assert harness.wait_for_subscriber()
        for seconds, linear, angular in PROFILE:
            harness.drive(linear, angular, seconds)
        return harness.node.recorder.bag_path
    finally:
        if harness is not None:
            harness.close()
        if emulator is not None:
            emulator.stop()


@pytest.fixture(scope='module')
def node_bags(tmp_path_factory):
    """{'sim': bag, 'hardware': bag}: the profile on the slope, recorded by the node."""
    directory = tmp_path_factory.mktemp('node_bags')
    nominal = load_robot('nico_bot')
    truth = nominal.replace(**TRUTH, **{'terrain.slope_primary': SLOPE})
    bags = {}
    # sim: the node's robot is the truth, facing uphill at the start
    bags['sim'] = _record(directory / 'sim', {
        'robot_preset': str(_robot_file(directory / 'truth.yaml', truth)), 'mode': 'sim',
        'sim__initial_heading': math.pi / 2})
    # hardware: the emulator is the truth; the node has the nominal robot on the slope.
    # Noise on the reported motor speeds [rev/s] (0.01 rev/s = 0.002 rad/s at the wheel)
    # and currents [A]. Speed noise biases the yaw inertia low (noise in the regressor, the
    # yaw acceleration): 0.05 rev/s gave about -1 %, as much as the interval's half-width
    # of this 15 s drive (docs/CALIBRATION.md, "calibrate"). The frames carry the emulator's
    # model time (its virtual bus preserves timestamps): on a loaded machine its physics
    # thread runs late and catches up, and the send times alone would stretch and squeeze
    # the motion the frames describe
    settings = CanSettings(interface='virtual', channel=CHANNEL)
    emulator = CanEmulator(truth, 'virtual', CHANNEL, settings, noise=0.01, iq_rate=100.0,
                           seed=3)
    node_robot = nominal.replace(**{'terrain.slope_primary': SLOPE})
    bags['hardware'] = _record(directory / 'hardware', {
        'robot_preset': str(_robot_file(directory / 'node.yaml', node_robot)),
        'mode': 'hardware', 'can__interface': 'virtual', 'can__channel': CHANNEL}, emulator)
    return bags


@pytest.mark.parametrize('mode', ['sim', 'hardware'])
@pytest.mark.parametrize('source', ['effort', 'current'])
def test_node_bags_calibrate_to_the_truth(node_bags, mode, source, tmp_path, capsys):
    out = tmp_path / 'calibrated.yaml'
    code, stdout, stderr = run_cli(capsys, 'calibrate', node_bags[mode], '--robot',
                                   'nico_bot', '--fit', ','.join(TRUTH), '--out', out,
                                   '--torque-from', source, '--json')
    assert code == 0, stderr
    result = json.loads(stdout)
    # the recorded slope (12 deg) and heading were used, not the nominal file's flat ground
    assert result['terrain'][0].startswith('slope 12 / 0 deg (recorded)'), result['terrain']
    heading = 'ground truth' if mode == 'sim' else 'sim.initial_heading'
    assert heading in result['terrain'][0]
    calibrated = load_robot(out)
    for row in result['parameters']:
        true = TRUTH[row['key']]
        assert row['identifiable'], row
        assert abs(row['fitted'] - true) <= TOLERANCE[row['key']] * true, row
        # hardware mode: late set-points (a starved control thread) used to end the
        # controllers' 10 ms input ramp early, so the wheel torque changed sign inside one
        # 10 ms Iq report and the mean current could not be turned back into torque (eta
        # driving, 1/eta braking): the yaw inertia came out 0.3-1 % low with intervals of
        # +-0.3-1 % under load. The emulator's input ramp lasts the frames' interval now
        print('ROW', mode, source, row['key'], row['fitted'], row['ci95'])
        assert row['ci95'][0] <= true <= row['ci95'][1], row
        group, name = row['key'].split('.')
        value = getattr(getattr(calibrated, group), name)
        assert value == pytest.approx(row['fitted'], rel=1e-6)
    assert result['written_reproduces_fit'], result
    assert result['rms_after'] < 0.3 * result['rms_before'], result


def test_replay_uses_the_recorded_terrain_and_lowers_the_residual(node_bags, tmp_path,
                                                                  capsys):
    bag = node_bags['sim']
    # the robot defaults to the one the node recorded with (the bag's metadata)
    code, before, _ = run_cli(capsys, 'replay', bag, '--json')
    assert code == 0 and json.loads(before)['robot'] == 'nico_bot'
    # the nominal file on flat ground: replay still takes the bag's slope and heading
    code, nominal, _ = run_cli(capsys, 'replay', bag, '--robot', 'nico_bot', '--json')
    nominal = json.loads(nominal)
    assert code == 0 and 'slope 12 / 0 deg (recorded)' in nominal['terrain']
    flat = json.loads(run_cli(capsys, 'replay', bag, '--robot', 'nico_bot', '--slope-deg', 0,
                              '--json')[1])
    assert '(--slope-deg)' in flat['terrain']
    assert min(flat['residual_rms']) > 3.0 * max(nominal['residual_rms']), (flat, nominal)
    # the recording robot is the truth: its residual is the smallest
    assert max(json.loads(before)['residual_rms']) < min(nominal['residual_rms'])


def test_logged_torque_is_the_interval_mean_with_the_inertial_force(node_bags):
    """
    The JointState effort of a node bag carries the inertial forces (issue: 5-7 kg per wheel).

    Straight accelerations in sim mode: the drive forces (effort / r1) against the wheels'
    acceleration, less the gravity, rolling resistance and casters the inverse model
    gives (the model at the truth: the recording robot), leave M_eff a per wheel. Per
    wheel that is half the body mass plus the wheel's inertia I_W / r1^2 and half the
    casters' share: about 45 kg on Nico Bot; the one-tick effort gave 5-7 kg.
    """
    log = read_drive_log(node_bags['sim'])
    assert log.interval_means
    robot = recording_robot(log)
    result = replay(log, robot)
    r1 = robot.drive_wheels.radius
    measured = log.effort / r1
    # the effort row is the interval's mean torque: the node's measured force, exactly
    np.testing.assert_allclose(result.measured_force[1:], measured[1:], rtol=1e-9, atol=1e-9)
    accel = np.gradient(log.velocity.mean(axis=1), log.time) * r1
    straight = np.abs(log.velocity[:, 0] - log.velocity[:, 1]) < 0.05
    ramping = straight & (np.abs(accel) > 0.3) & (np.abs(log.velocity[:, 0]) * r1 > 0.05)
    assert ramping.sum() > 30, ramping.sum()
    # what the model says the drive forces are, less the model's inertial part: the
    # regression of the remainder on the acceleration is the mass per wheel
    total = measured[ramping].sum(axis=1)
    expected_mass = robot.body.mass + 2.0 * robot.drive_wheels.inertia / r1 ** 2
    static = result.model_force[ramping].sum(axis=1) - expected_mass * accel[ramping]
    slope, _ = np.polyfit(accel[ramping], total - static, 1)
    assert slope / 2.0 == pytest.approx(expected_mass / 2.0, rel=0.15), slope / 2.0


@pytest.mark.parametrize('mode', ['sim', 'hardware'])
def test_the_logged_currents_give_the_logged_torque_by_the_motor_law(node_bags, mode):
    """
    ``~/motor_current`` (both modes) through the motor law is the logged effort.

    Both are means over the same publish interval; within an interval of one sign of speed
    and of power the law is affine in the current, so they agree to rounding there (sim).
    """
    log = read_drive_log(node_bags[mode])
    assert log.current is not None, log.warnings
    inside = np.isfinite(log.current).all(axis=1)
    assert inside.mean() > 0.95
    robot = recording_robot(log)
    rebuilt = wheel_torque_from_current(robot.motor, log.current[inside],
                                        log.velocity[inside])
    error = np.abs(rebuilt - log.effort[inside])
    if mode == 'sim':
        assert np.quantile(error, 0.9) < 1e-6, np.quantile(error, 0.9)
        assert np.median(error) < 1e-9
    else:
        # hardware: the torque integral holds each Iq frame over the time since the one
        # before, the node divides by its encoder interval: the I0 sgn(omega) term differs
        # by the frames' share of the interval (a few mN m against tens of N m)
        assert np.quantile(error, 0.9) < 0.02, np.quantile(error, 0.9)


def test_motor_currents_are_rebuilt_from_the_recorded_can_frames(node_bags):
    """The raw ~/can/rx frames still decode to the motor currents (the Iq feedback)."""
    from ddmr_twin.calibration.bag import iter_messages
    bag = node_bags['hardware']
    log = read_drive_log(bag)
    frames = list(iter_messages(bag, lambda t, ty: t.endswith('can/rx')))
    warnings: list = []
    per_side = can_currents(frames, log.metadata.get('ddmr_twin', {}), warnings)
    assert per_side is not None, warnings
    for side in (0, 1):
        stamps = (np.array([c[0] for c in per_side[side]]) - log.start_ns) * 1e-9
        values = np.array([c[1] for c in per_side[side]])
        assert values.size > 0.9 * 100.0 * log.duration      # Iq at 100 Hz
        # each frame is the mean over the 10 ms before it; the topic's rows are means over
        # 20 ms: compare the frames' 20 ms means with the topic
        order = np.argsort(stamps)
        interpolated = np.interp(log.time, stamps[order], values[order])
        inside = (log.time > stamps.min() + 0.05) & (log.time < stamps.max())
        error = np.abs(interpolated[inside] - log.current[inside, side])
        span = np.ptp(log.current[inside, side])
        assert np.median(error) < 0.05 * span, (np.median(error), span)


def _field(message, path: str) -> float:
    for attribute in path.split('.'):
        message = getattr(message, attribute)
    return float(message)


def test_replay_reproduces_what_the_node_published(node_bags):
    """
    Every model field the node published, and its drive force residual, from ``replay``.

    The bag holds the node's own inputs to its force chain: the JointState rows (float64
    wheel angles, speeds, interval-mean torques and the integer-ns stamps of the drive
    readings), its tracker's caster angles and the robot it ran with (the bag's metadata);
    replay runs the same DriveForceTracker on them. (Hardware mode: in sim mode the
    JointState caster angles are the model's true ones, not the tracker's, so replay starts
    its casters where the truth was and agrees only once they have settled.)
    The same arithmetic on the same float64 inputs: the values agree bit for bit (seen:
    difference 0). The tolerance, rtol 1e-9 and atol 1e-9 in the field's unit (for values
    that are zero up to rounding, lateral forces when driving straight), only leaves room
    for rounding should the row times (float seconds since the first stamp, back to
    integer ns: exact well below 1 ns over minutes) or a numba build ever differ; a
    different force chain (filtered derivatives, other casters) differs by newtons.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    from ddmr_twin.model.channels import channel_index
    from ddmr_twin.ros.interface import TOPICS

    recorded_bag = node_bags['hardware']
    log = read_drive_log(recorded_bag)
    robot = recording_robot(log)
    assert robot is not None and robot.name == 'nico_bot'
    result = replay(log, robot)
    stamps = {int(ns): row for row, ns in
              enumerate(log.start_ns + np.round(log.time * 1e9).astype(np.int64))}
    checked = {t.name: t for t in TOPICS if t.direction == 'pub' and not t.sim_only
               and any(f.channel for f in t.fields)}
    checked['~/drive_force_measured'] = None
    names = {resolve_topic(name): name for name in checked}
    published = {name: {} for name in checked}
    with AnyReader([recorded_bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) \
            as reader:
        connections = [c for c in reader.connections if c.topic in names]
        assert {c.topic for c in connections} == set(names)
        for connection, _, raw in reader.messages(connections=connections):
            message = reader.deserialize(raw, connection.msgtype)
            stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
            # a drive reading that did not advance between two publish ticks is published
            # again with the same stamp (the node's dt = 0 path); the bag reader skips such
            # rows, replay computes the interval the reading closed: its first publication
            published[names[connection.topic]].setdefault(stamp, message)
    rows = np.array([stamps[ns] for ns in published['~/drive_force_measured']])
    assert rows.size > 0.95 * log.time.size     # every row, bar a few at the bag's end
    fields = 0
    for name, topic in checked.items():
        messages = [published[name][ns] for ns in published['~/drive_force_measured']]
        if topic is None:
            continue
        for f in topic.fields:
            if not f.channel:
                continue
            node = np.array([_field(m, f.path) for m in messages])
            expected = f.sign * result.channels[rows, channel_index(f.channel)]
            np.testing.assert_allclose(node, expected, rtol=1e-9, atol=1e-9,
                                       err_msg=f'{name} {f.path}')
            fields += 1
    assert fields >= 20, fields
    node_measured = np.array([(m.vector.x, m.vector.y)
                              for m in published['~/drive_force_measured'].values()])
    np.testing.assert_allclose(node_measured, result.measured_force[rows], rtol=1e-9,
                               atol=1e-9)
    # the residual the node feeds its diagnostics: measured - model, where it evaluates it
    left, right = published['~/wheel_left/wrench'], published['~/wheel_right/wrench']
    node_model = np.array([(left[ns].wrench.force.x, right[ns].wrench.force.x)
                           for ns in published['~/drive_force_measured']])
    evaluated = np.isfinite(result.residual[rows]).all(axis=1)
    assert evaluated.mean() > 0.5, evaluated.mean()     # the profile is mostly moving
    np.testing.assert_allclose((node_measured - node_model)[evaluated],
                               result.residual[rows][evaluated], rtol=1e-9, atol=1e-9)
