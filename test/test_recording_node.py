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
Recording in the node: bags of a node driven through real topics, read back independently.

In process (the Harness): what a subscriber received is in the bag, value for value; the
cmd_vel sent is recorded; rotation; ``~/log/start`` / ``~/log/stop``; deactivation finishes
the bag. As a user runs it (subprocesses): SIGTERM finishes the file; ``kill -9`` loses at
most the flush period and ``log recover`` restores the rest; a full disk and a read-only
folder stop the recording with an ERROR on /diagnostics while the robot keeps driving.
"""

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
import pytest
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from node_harness import Harness, overrides, REPO, STARTUP_TIMEOUT, \
    stop_process, subprocess_env  # noqa: I100

from ddmr_twin.recording.reading import recover, scan_file  # noqa: I100
from rosbags.highlevel import AnyReader  # noqa: I100
import yaml  # noqa: I100

FLUSH_PERIOD = 0.2


def _stamp_ns(message) -> int:
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def _read(bag: Path) -> dict:
    out = {}
    with AnyReader([bag]) as reader:
        for connection, stamp, raw in reader.messages():
            out.setdefault(connection.topic, []).append(
                (stamp, reader.deserialize(raw, connection.msgtype)))
    return out


def _call(harness: Harness, client, timeout: float = 10.0):
    assert client.wait_for_service(timeout_sec=timeout)
    future = client.call_async(Trigger.Request())
    assert harness.spin_until(future.done, timeout)
    return future.result()


def test_bag_holds_what_subscribers_received_and_services_control_it(tmp_path):
    harness = Harness(overrides(log__enabled=True, log__directory=str(tmp_path),
                                log__flush_period=FLUSH_PERIOD, log__max_duration=0.6),
                      topics={'odom': Odometry, 'joint_states': JointState,
                              '/ddmr_twin/chassis': Vector3Stamped})
    try:
        assert harness.started
        first = harness.node.recorder.bag_path
        assert harness.wait_for_subscriber()
        sent = []
        end = time.monotonic() + 1.6
        while time.monotonic() < end:
            stamp = harness.client.get_clock().now().nanoseconds
            harness.send(0.4, 0.1, stamp)
            sent.append(stamp)
            harness.spin_for(0.05)
        # all of these went out before the stop below: the bag must hold them
        received = {k: list(v) for k, v in harness.recorder.messages.items()}
        stop = harness.client.create_client(Trigger, '/ddmr_twin/log/stop')
        start = harness.client.create_client(Trigger, '/ddmr_twin/log/start')
        response = _call(harness, stop)
        assert response.success and str(first) in response.message
        # run-time control: a second bag; refusals say why
        assert _call(harness, start).success
        second = harness.node.recorder.bag_path
        assert second != first
        again = _call(harness, start)
        assert not again.success and 'already recording' in again.message
        harness.spin_for(0.3)
        harness.node.trigger_deactivate()       # deactivation finishes the bag
        assert not _call(harness, stop).success
    finally:
        harness.close()
    files = sorted(first.glob('*.mcap'))
    assert len(files) >= 3                      # 1.6 s in files of 0.6 s (log.max_duration)
    assert all(scan_file(f).closed for f in files)
    assert scan_file(next(second.glob('*.mcap'))).closed
    bag = _read(first)

    def fields(topic, message):
        if topic == 'odom':
            return (message.pose.pose.position.x, message.twist.twist.angular.z,
                    list(message.pose.covariance))
        if topic == 'joint_states':
            return list(message.position), list(message.name)
        return message.vector.x, message.vector.y

    for topic, name in (('odom', '/odom'), ('joint_states', '/joint_states'),
                        ('/ddmr_twin/chassis', '/ddmr_twin/chassis')):
        # every message a subscriber got is in the bag, unchanged and in order (a subsequence:
        # stamps alone are not unique when the physics thread stalls between two publishes)
        recorded = iter([(_stamp_ns(m), fields(topic, m)) for _, m in bag[name]])
        assert len(received[topic]) > 40
        for message in received[topic]:
            wanted = (_stamp_ns(message), fields(topic, message))
            assert any(entry == wanted for entry in recorded), (topic, wanted)
    commands = bag['/cmd_vel']
    assert [_stamp_ns(m) for _, m in commands] == sent
    assert all(m.twist.linear.x == 0.4 for _, m in commands)
    # log times are the node's clock when the message went out: the stamp order holds
    odom_times = [t for t, _ in bag['/odom']]
    assert odom_times == sorted(odom_times)
    statuses = [s for _, m in bag['/diagnostics'] for s in m.status if s.name.endswith(
        'recording')]
    assert statuses and statuses[0].level == 0 and 'recording to' in statuses[0].message
    with open(files[0], 'rb') as stream:
        from mcap.reader import make_reader
        metadata = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
    explain = metadata['ddmr_twin']
    assert explain['robot_name'] == 'archie_junior' and explain['mode'] == 'sim'
    assert yaml.safe_load(explain['robot'])['robot']['name'] == 'archie_junior'
    parameters = yaml.safe_load(explain['parameters'])
    assert parameters['log.flush_period'] == FLUSH_PERIOD and parameters['publish_rate'] == 50


@pytest.mark.parametrize('name, value, expected', [
    ('log.compression', 'gzip', "expected 'zstd', 'lz4' or 'none'"),
    ('log.directory', ' ', 'expected a folder name'),
    ('log.topics', ['odom', ''], 'expected a list of topic names'),
    ('log.flush_period', 0.0, 'allowed range is [0.05, 60] s'),
])
def test_bad_log_parameters_are_refused_by_name(name, value, expected):
    from ddmr_twin.errors import ConfigError
    from ddmr_twin.ros.parameters import PARAMETERS, settings_from_values
    values = {spec.name: spec.default for spec in PARAMETERS}
    values.update({spec.name: float('nan') for spec in PARAMETERS if spec.default is None})
    assert settings_from_values(values).log.topics == ('*',)
    values[name] = value
    with pytest.raises(ConfigError, match=name.replace('.', r'\.')) as error:
        settings_from_values(values)
    assert expected in str(error.value)


def _node(tmp_path: Path, namespace: str, *extra: str, wrap: list | None = None):
    command = [*(wrap or []), sys.executable, '-m', 'ddmr_twin', 'node', '--ros-args',
               '-r', f'__ns:={namespace}', '-p', 'log.enabled:=true',
               '-p', f'log.flush_period:={FLUSH_PERIOD}', *extra]
    return subprocess.Popen(command, cwd=REPO, env=subprocess_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait_for_bytes(directory: Path, size: int, process, timeout=STARTUP_TIMEOUT) -> Path:
    end = time.monotonic() + timeout
    while time.monotonic() < end and process.poll() is None:
        files = list(directory.glob('*/*.mcap'))
        if files and files[0].stat().st_size > size:
            return files[0]
        time.sleep(0.05)
    raise AssertionError(f'no recording in {directory}: {process.communicate()[1]}')


def test_sigterm_finishes_the_bag_and_kill_9_loses_at_most_the_flush_period(tmp_path):
    term_dir, kill_dir = tmp_path / 'term', tmp_path / 'kill'
    term = _node(tmp_path, '/term', '-p', f'log.directory:={term_dir}')
    kill = _node(tmp_path, '/kill', '-p', f'log.directory:={kill_dir}')
    try:
        _wait_for_bytes(term_dir, 40_000, term)
        cut = _wait_for_bytes(kill_dir, 40_000, kill)
        time.sleep(0.5)
        killed_ns = time.time_ns()
        kill.send_signal(signal.SIGKILL)
        term.send_signal(signal.SIGTERM)
        assert term.wait(timeout=20) == 0
    finally:
        for process in (term, kill):
            if process.poll() is None:
                process.kill()
            process.communicate()
    bag = next(term_dir.iterdir())
    assert all(scan_file(f).closed for f in bag.glob('*.mcap'))
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert metadata['message_count'] == sum(scan_file(f).message_count
                                            for f in bag.glob('*.mcap')) > 100
    assert not scan_file(cut).closed
    recover(cut.parent, tmp_path / 'recovered')
    recovered = _read(tmp_path / 'recovered')
    last = max(t for messages in recovered.values() for t, _ in messages)
    # lost: the open chunk (< flush period) and the wake-up of the writer thread (20 ms),
    # plus scheduling slack on a loaded machine
    assert (killed_ns - last) * 1e-9 < FLUSH_PERIOD + 0.2
    assert len(recovered['/kill/odom']) > 20


def _mount_namespace_available() -> bool:
    if shutil.which('unshare') is None or os.geteuid() != 0:
        return False
    probe = subprocess.run(['unshare', '-m', 'true'], capture_output=True)
    return probe.returncode == 0


@pytest.mark.skipif(not _mount_namespace_available(), reason='needs root and unshare -m '
                    '(a private mount namespace for a tiny tmpfs)')
def test_full_disk_and_read_only_folder_stop_recording_not_the_robot(tmp_path, ros):
    full_dir, ro_dir = tmp_path / 'full', tmp_path / 'ro'
    full_dir.mkdir()
    ro_dir.mkdir()
    # each node in its own mount namespace: a 128 KiB tmpfs, a read-only tmpfs
    mount = lambda options, where: ['unshare', '-m', 'sh', '-c', (  # noqa: E731
        f'mount -t tmpfs -o {options} none {where} && exec "$0" "$@"')]
    nodes = {
        'full': _node(tmp_path, '/full', '-p', f'log.directory:={full_dir}', '-p',
                      'log.compression:=none', wrap=mount('size=128k', full_dir)),
        'ro': _node(tmp_path, '/ro', '-p', f'log.directory:={ro_dir}/bags', '-p',
                    'robot_preset:=nico_bot', wrap=mount('ro', ro_dir)),
    }
    client, executor = ros.client, ros.executor
    odom = {name: [] for name in nodes}
    errors = {}

    def on_diagnostics(message):
        for status in message.status:
            if status.name.endswith('recording') and status.level == b'\x02':
                # hardware_id: <namespace frame prefix><robot name>
                errors.setdefault(status.hardware_id.rsplit('/', 1)[-1], status.message)
    try:
        for name in nodes:
            client.create_subscription(Odometry, f'/{name}/odom',
                                       lambda m, n=name: odom[n].append(
                                           (time.monotonic(), m)), 10)
        client.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
        publishers = {n: client.create_publisher(TwistStamped, f'/{n}/cmd_vel', 10)
                      for n in nodes}

        def drive(seconds, until=None):
            end = time.monotonic() + seconds
            while time.monotonic() < end and not (until and until()):
                for publisher in publishers.values():
                    command = TwistStamped()
                    command.header.stamp = client.get_clock().now().to_msg()
                    command.twist.linear.x = 0.3
                    publisher.publish(command)
                executor.spin_once(timeout_sec=0.05)
        drive(STARTUP_TIMEOUT, until=lambda: len(errors) == 2 or any(
            p.poll() is not None for p in nodes.values()))
        assert len(errors) == 2, {n: p.poll() for n, p in nodes.items()}
        assert 'No space left on device' in errors['archie_junior']
        assert 'cannot start recording' in errors['nico_bot']
        assert 'Read-only file system' in errors['nico_bot']
        mark = time.monotonic()
        drive(1.0)
        for name in nodes:       # control and publishing go on: ~50 Hz odom, still driving
            after = [m for t, m in odom[name] if t > mark]
            assert len(after) > 30, name
            assert after[-1].twist.twist.linear.x > 0.05, name
        assert all(p.poll() is None for p in nodes.values())
    finally:
        for process in nodes.values():
            process.send_signal(signal.SIGINT)
        for process in nodes.values():
            stop_process(process)
