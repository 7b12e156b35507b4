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
``replay`` with the calibrated file must lower the node's residual.
"""

import json

from ddmr_twin.calibration.bag import read_drive_log
from ddmr_twin.calibration.fit import wheel_torque_from_current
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
