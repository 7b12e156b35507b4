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
End to end: record the node in hardware mode against the CAN emulator, then calibrate.

The node (nominal Nico Bot) drives over python-can's virtual bus; the emulator on that bus
is a "true" Nico Bot with other drive rolling resistances, and it adds Gaussian noise to
the encoder speeds and currents it reports. The node records its own topics (MCAP, the
recording of the node) while a test client drives it through cmd_vel: standstill,
straight runs, an arc, a spin, reverse. ``calibrate`` from the nominal file must recover
the emulator's rolling resistances within 10 % with the 95 % intervals covering them, and
``replay`` with the calibrated file must lower the node's residual, and ``replay`` with the
recording robot must reproduce what the node published, row by row.
"""

import json

from ddmr_twin.calibration.bag import read_drive_log, recording_robot
from ddmr_twin.calibration.fit import wheel_torque_from_current
from ddmr_twin.calibration.replay import replay, resolve_topic
from ddmr_twin.cli import main as ddmr_twin_main
from ddmr_twin.config import load_robot
from ddmr_twin.drive.can.emulator import CanEmulator
from ddmr_twin.drive.can.settings import CanSettings
from node_harness import Harness, overrides
import numpy as np
import pytest

K1L, K1R = 'drive_wheels.rolling_resistance_left', 'drive_wheels.rolling_resistance_right'
TRUTH = {K1L: 0.13, K1R: 0.14}          # nominal 0.096, 0.172
CHANNEL = 'test_calibration_node'
# [s], forward speed [m/s], yaw rate [rad/s]; the node's limiter ramps between them
PROFILE = ((0.5, 0.0, 0.0), (2.5, 0.5, 0.0), (0.5, 0.0, 0.0), (2.0, 0.3, 0.6),
           (1.5, 0.0, -0.8), (0.5, 0.0, 0.0), (2.0, -0.35, 0.0), (0.5, 0.0, 0.0))


def run_cli(capsys, *args):
    capsys.readouterr()
    code = ddmr_twin_main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope='module')
def recorded_bag(tmp_path_factory):
    directory = tmp_path_factory.mktemp('node_bags')
    truth = load_robot('nico_bot').replace(**TRUTH)
    settings = CanSettings(interface='virtual', channel=CHANNEL)
    # noise on the reported motor speeds [rev/s] (0.05 rev/s = 0.01 rad/s at the wheel)
    # and currents [A]
    emulator = CanEmulator(truth, 'virtual', CHANNEL, settings, noise=0.05, iq_rate=100.0,
                           seed=3)
    emulator.start()
    harness = None
    try:
        harness = Harness(overrides(robot_preset='nico_bot', mode='hardware',
                                    can__interface='virtual', can__channel=CHANNEL,
                                    log__enabled=True, log__directory=str(directory),
                                    log__flush_period=0.5))
        assert harness.started, harness.node.configure_error
        assert harness.wait_for_subscriber()
        for seconds, linear, angular in PROFILE:
            harness.drive(linear, angular, seconds)
        bag = harness.node.recorder.bag_path
    finally:
        if harness is not None:
            harness.close()
        emulator.stop()
    return bag


def test_node_recording_calibrates_the_emulated_robot(recorded_bag, tmp_path, capsys):
    out = tmp_path / 'calibrated.yaml'
    code, stdout, stderr = run_cli(capsys, 'calibrate', recorded_bag, '--robot', 'nico_bot',
                                   '--fit', f'{K1L},{K1R}', '--out', out, '--json')
    assert code == 0, stderr
    result = json.loads(stdout)
    for row in result['parameters']:
        true = TRUTH[row['key']]
        assert row['identifiable'], row
        # the 10 %; the interval must cover the emulator's value
        assert abs(row['fitted'] - true) <= 0.10 * true, row
        assert row['ci95'][0] <= true <= row['ci95'][1], row
    assert load_robot(out).drive_wheels.rolling_resistance_left == pytest.approx(
        result['parameters'][0]['fitted'], rel=1e-6)
    # the robot defaults to the one the node recorded with (the bag's metadata)
    code, before, _ = run_cli(capsys, 'replay', recorded_bag, '--json')
    assert code == 0 and json.loads(before)['robot'] == 'nico_bot'
    code, after, _ = run_cli(capsys, 'replay', recorded_bag, '--robot', out, '--json')
    assert code == 0
    rms_before = json.loads(before)['residual_rms']
    rms_after = json.loads(after)['residual_rms']
    assert all(a < b for a, b in zip(rms_after, rms_before)), (rms_before, rms_after)


def test_motor_currents_are_rebuilt_from_the_recorded_can_frames(recorded_bag):
    log = read_drive_log(recorded_bag)
    assert log.current is not None, log.warnings
    inside = np.isfinite(log.current).all(axis=1)
    assert inside.mean() > 0.9
    # the node's effort is the same relation applied to the current it had at publish time:
    # the currents decoded from the frames (100 Hz, interpolated to the JointState stamps)
    # give the effort back to within the current's change over one feedback period
    nominal = load_robot('nico_bot')
    rebuilt = wheel_torque_from_current(nominal.motor, log.current[inside],
                                        log.velocity[inside])
    error = np.abs(rebuilt - log.effort[inside])
    span = np.ptp(log.effort[inside], axis=0)
    assert np.median(error, axis=0).max() < 0.05 * span.min(), (np.median(error, axis=0), span)


def _field(message, path: str) -> float:
    for attribute in path.split('.'):
        message = getattr(message, attribute)
    return float(message)


def test_replay_reproduces_what_the_node_published(recorded_bag):
    """
    Every model field the node published, and its drive force residual, from ``replay``.

    The bag holds the node's own inputs to its force chain: the JointState rows (float64
    wheel angles, speeds, torques and the integer-ns stamps of the drive readings) and the
    robot it ran with (the bag's metadata); replay runs the same DriveForceTracker on them.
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
