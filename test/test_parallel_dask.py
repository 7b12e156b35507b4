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
Calibration, fleet calibration and a design sweep on real Dask clusters, against one process.

Two clusters, each shared by the tests of this module: a ``LocalCluster`` of two worker
processes (what the commands start by default, here through the executor), and a
``dask scheduler`` with two ``dask worker`` processes started as separate programs over TCP,
all on 127.0.0.1 with free ports, and stopped by the fixture that started them. The
commands reach both with ``--scheduler``. The numbers must equal those of ``--workers 1``:
calibration to 1e-9 relative (the same arithmetic, assembled from the workers' parts),
sweeps bit for bit (the same kernels on the same blocks). Faults: a worker killed in the
middle of a fit, a scheduler address where nothing listens, bags the workers cannot read,
another ddmr_twin version on the workers.
"""

import csv
import json
import os
from pathlib import Path
import signal
import socket
import subprocess
import sys
import time

from ddmr_twin.calibration import fit
from ddmr_twin.calibration import remote
from ddmr_twin.calibration import synthetic as syn
from ddmr_twin.calibration.bag import DEFAULT_JOINTS
from ddmr_twin.config import load_robot
from ddmr_twin.errors import CalibrationError
from ddmr_twin.parallel import Executor, LoopbackCluster, ParallelError
from ddmr_twin.recording import BagWriter
import pytest

NOMINAL = 'nico_bot'
K1L, K1R = ('drive_wheels.rolling_resistance_left', 'drive_wheels.rolling_resistance_right')
KEYS = f'{K1L},{K1R}'
FLEET = {'alpha': (0.12, 0.15), 'bravo': (0.10, 0.18)}     # nominal: 0.096, 0.172
RELATIVE = 1e-9


def _write_bag(directory: Path, name: str, truth, seed: int, robot_name=None,
               duration: float = 12.0) -> Path:
    commands = syn.command_series(syn.mixed_profile(seed=seed, duration=duration))
    log = syn.synthesize(truth, commands, velocity_noise=0.01, effort_noise=0.5,
                         seed=seed + 100).log
    writer = BagWriter(directory, name,
                       metadata={'robot_name': robot_name} if robot_name else None)
    try:
        for stamp, message in syn.joint_state_messages(log):
            writer.write('/joint_states', 'sensor_msgs/msg/JointState', message, stamp)
    finally:
        writer.close()
    return directory / name


@pytest.fixture(scope='module')
def fleet(tmp_path_factory):
    """Two robots of two bags each (recorded names), and one robot whose bag is empty."""
    root = tmp_path_factory.mktemp('fleet')
    nominal = load_robot(NOMINAL)
    bags = {}
    for i, (name, (left, right)) in enumerate(FLEET.items()):
        truth = nominal.replace(**{K1L: left, K1R: right})
        bags[name] = [_write_bag(root, f'{name}_{k}', truth, 10 * i + k, name) for k in (1, 2)]
    BagWriter(root, 'charlie_1', metadata={'robot_name': 'charlie'}).close()
    return root, bags


@pytest.fixture(scope='module')
def one_robot(fleet, tmp_path_factory):
    """
    Four bags of robot alpha: its two of the fleet and two more, in a folder of their own.

    One fit over the bags of robots that differ (alpha's and bravo's) cannot be one robot's
    parameters: the calibration reports the rolling resistances as not identified there
    (|rho| > 0.99), so the fits compared across executors use one robot's bags.
    """
    _, bags = fleet
    root = tmp_path_factory.mktemp('alpha')
    truth = load_robot(NOMINAL).replace(**dict(zip((K1L, K1R), FLEET['alpha'])))
    return bags['alpha'] + [_write_bag(root, f'alpha_{k}', truth, k, 'alpha') for k in (3, 4)]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _listening(pids) -> list:
    """(address, port) of every TCP socket in LISTEN state that ``pids`` hold."""
    inodes = set()
    for pid in pids:
        try:
            for fd in os.listdir(f'/proc/{pid}/fd'):
                target = os.readlink(f'/proc/{pid}/fd/{fd}')
                if target.startswith('socket:['):
                    inodes.add(target[8:-1])
        except OSError:
            continue
    out = []
    for table, width in (('tcp', 8), ('tcp6', 32)):
        with open(f'/proc/net/{table}') as stream:
            for line in list(stream)[1:]:
                fields = line.split()
                if fields[3] == '0A' and fields[9] in inodes:       # 0A: LISTEN
                    address, port = fields[1].split(':')
                    out.append((address if width == 32 else socket.inet_ntoa(
                        bytes.fromhex(address)[::-1]), int(port, 16)))
    return out


@pytest.fixture(scope='module')
def local_cluster():
    """Start the local default (a LocalCluster of two processes) for this module."""
    executor = Executor(workers=2)
    executor.client
    yield executor
    executor.close()


@pytest.fixture(scope='module')
def remote_cluster():
    """Start a scheduler and two workers as separate processes (TCP on 127.0.0.1)."""
    cluster = LoopbackCluster()
    yield cluster
    cluster.stop()
    assert all(p.poll() is not None for p in cluster.processes)


def _fitted(result_json) -> list:
    return [p['fitted'] for p in result_json['parameters']]


def _close(a, b) -> bool:
    return all(abs(x - y) <= RELATIVE * max(abs(x), abs(y)) for x, y in zip(a, b)) and \
        len(a) == len(b)


def test_dask_listens_on_loopback_only(local_cluster, remote_cluster):
    pids = [os.getpid()] + [p.pid for p in remote_cluster.processes]
    pids += [w['pid'] for w in local_cluster.client.scheduler_info(
        n_workers=-1)['workers'].values() if 'pid' in w]
    listening = _listening(pids)
    assert listening, 'no Dask listening sockets found'
    assert all(address == '127.0.0.1' for address, _ in listening), listening


@pytest.mark.parametrize('cluster', ['local', 'remote'])
def test_calibrate_on_a_cluster_equals_one_process(cluster, fleet, one_robot, local_cluster,
                                                   remote_cluster, run_cli, tmp_path):
    address = remote_cluster.address if cluster == 'remote' else \
        local_cluster.client.scheduler.address
    three = one_robot[:3]
    results = []
    for extra in (['--workers', '1'], ['--scheduler', address]):
        run = run_cli('calibrate', *three, '--robot', NOMINAL, '--fit', KEYS, '--json',
                      '--out', tmp_path / f'{extra[0][2:]}.yaml', *extra)
        assert run.returncode == 0, run.stderr
        results.append(json.loads(run.stdout))
    one, many = results
    assert _close(_fitted(one), _fitted(many))
    assert _close([one['rms_after']], [many['rms_after']]) and one['samples'] == many['samples']
    assert _close([p['ci95'][0] for p in one['parameters']],
                  [p['ci95'][0] for p in many['parameters']])
    assert one['evaluations'] == many['evaluations']
    # the fit found the truth (alpha's 0.12): the cluster did real work
    assert abs(_fitted(many)[0] - 0.115) < 0.015
    # the checks that need the data ran where the data are: the written file replayed on
    # the workers, the excitation warnings from their statistics
    assert one['written_reproduces_fit'] and many['written_reproduces_fit']
    assert _close([one['written_rms']], [many['written_rms']])
    assert abs(many['written_rms'] - many['rms_after']) <= 1e-3 * many['rms_after']
    assert one['warnings'] == many['warnings'] and one['terrain'] == many['terrain']
    # --skip-bad on the workers: charlie's empty bag is left out with a warning, the fit is
    # that of the other three
    root, _ = fleet
    run = run_cli('calibrate', *three, root / 'charlie_1', '--robot', NOMINAL, '--fit', KEYS,
                  '--json', '--out', tmp_path / 'skip.yaml', '--skip-bad', '--scheduler',
                  address)
    assert run.returncode == 0, run.stderr
    skipped = json.loads(run.stdout)
    assert len(skipped['skipped']) == 1 and 'charlie_1' in skipped['skipped'][0]
    assert any('charlie_1' in line and 'skipped (--skip-bad)' in line
               for line in run.stderr.splitlines())
    assert _fitted(skipped) == _fitted(many) and skipped['samples'] == many['samples']


def test_forward_method_splits_one_bag_over_the_workers(fleet, remote_cluster):
    _, bags = fleet
    nominal = load_robot(NOMINAL)
    options = fit.FitOptions(method='forward')
    job = remote.BagJob(str(bags['alpha'][0]), DEFAULT_JOINTS,
                        None, nominal, options)
    here = fit.calibrate([remote.read_and_prepare(job)], nominal, [K1L, K1R], options)
    with Executor(scheduler=remote_cluster.address) as executor:
        data = remote.load(executor, [job], 'forward')
        assert len(data.shares) == 2            # the windows of one bag on both workers
        there = fit.calibrate(data, nominal, [K1L, K1R], options)
    assert _close([p.fitted for p in here.parameters], [p.fitted for p in there.parameters])
    assert _close([here.rms_after], [there.rms_after]) and here.samples == there.samples


def test_a_round_brings_back_a_few_numbers_per_bag_not_its_residuals(one_robot,
                                                                     local_cluster):
    import pickle
    from ddmr_twin.calibration.problem import perturbed_vectors, Problem, relative_steps
    import numpy as np
    nominal = load_robot(NOMINAL)
    options = fit.FitOptions()
    jobs = [remote.BagJob(str(b), DEFAULT_JOINTS, None, nominal, options) for b in one_robot]
    parameters = fit.fit_parameters(nominal, [K1L, K1R])
    data = remote.load(local_cluster, jobs, 'inverse')
    there = data.problem(nominal, parameters, options)
    here = Problem([remote.read_and_prepare(j) for j in jobs], nominal, parameters, options)
    u = np.array([p.initial for p in parameters]) / here.scale
    vectors, dx = perturbed_vectors(u, relative_steps(u, u + 1.0), np.arange(u.size))
    # the workers' normal equations are the sums of this process's, bag by bag
    for problem in (here, there):
        problem.costs([u], 1.0, 'soft_l1', 3.0)
    a, b = (p.normal(u, vectors, dx, 1.0, 'soft_l1', 3.0) for p in (here, there))
    np.testing.assert_array_equal(a.hessian, b.hessian)
    np.testing.assert_array_equal(a.gradient, b.gradient)
    assert a.cost == b.cost and a.count == b.count
    # what travels: a Normal per bag (a 2 x 2 matrix, a gradient, a cost and a count),
    # whatever the bag's length; the residuals of these 12 s bags are already 30 times that
    # (and 240 kB per 5-minute bag)
    replies = there._round(remote._unit_call, 'normals', u, vectors, dx, 1.0, 'soft_l1', 3.0)
    travelled = len(pickle.dumps(replies))
    residuals = sum(r.nbytes for r in here.many([u])[0])
    assert travelled < 300 * len(jobs) and 30 * travelled < residuals, (travelled, residuals)
    data.close()


def _fleet_numbers(path: Path) -> dict:
    with open(path) as stream:
        rows = list(csv.DictReader(stream))
    return {(r['robot'], r['parameter']): r for r in rows}


def test_calibrate_fleet_on_a_cluster_equals_one_process(fleet, remote_cluster, run_cli,
                                                         tmp_path):
    root, bags = fleet
    runs = {}
    for extra in (['--workers', '1'], ['--scheduler', remote_cluster.address]):
        out = tmp_path / extra[0][2:]
        run = run_cli('calibrate-fleet', root, '--robot', NOMINAL, '--fit', KEYS, '--out-dir',
                      out, *extra)
        # charlie's bag is empty: its fit fails, the others finish; the status counts it
        assert run.returncode == 1, run.stderr
        assert run.stderr.strip().splitlines()[-1] == 'error: 1 of 3 robots failed: charlie'
        runs[extra[0]] = _fleet_numbers(out / 'fleet.csv')
        for name in FLEET:
            assert load_robot(out / f'{name}.yaml').name
        assert not (out / 'charlie.yaml').exists()
        assert (out / 'fleet.png').stat().st_size > 10_000
    one, many = runs['--workers'], runs['--scheduler']
    assert one.keys() == many.keys()
    failed = one[('charlie', '')]
    assert failed['status'] == 'failed' and 'no messages' in failed['reason']
    for name, truth in FLEET.items():
        for key, value in zip((K1L, K1R), truth):
            a, b = one[(name, key)], many[(name, key)]
            assert a['status'] == 'fitted' and a['bags'] == '2'
            for column in ('fitted', 'ci95_low', 'ci95_high', 'rms_after', 'seconds'):
                assert _close([float(a[column])], [float(b[column])]), (name, key, column)
            assert abs(float(a['fitted']) - value) < 0.1 * value      # each robot's own
            assert float(a['ci95_low']) < float(a['fitted']) < float(a['ci95_high'])


def test_a_sweep_on_a_cluster_is_bit_for_bit_one_process(remote_cluster, run_cli, tmp_path):
    outputs = []
    for extra in (['--workers', '1'], ['--scheduler', remote_cluster.address]):
        run = run_cli('study', 'sensitivity', '--robot', 'nico_bot', '--trajectory', '6',
                      '--dimension', 'd4', '--values', '0.03,0.06,0.09,0.12,0.15,0.18',
                      '--json', '--no-plot', '--out', tmp_path / extra[0][2:], *extra)
        assert run.returncode == 0, run.stderr
        outputs.append(run.stdout)
    assert outputs[0] == outputs[1]
    assert len(json.loads(outputs[0])['results']) == 6      # six blocks of one variant


def test_a_worker_killed_mid_fit(one_robot, remote_cluster):
    # a third worker takes a share of the bags and is killed after a few evaluations: Dask
    # reads its share again on the others and the fit ends with the same numbers
    nominal = load_robot(NOMINAL)
    options = fit.FitOptions()
    jobs = [remote.BagJob(str(b), DEFAULT_JOINTS, None, nominal,
                          options) for b in one_robot]
    here = fit.calibrate([remote.read_and_prepare(j) for j in jobs], nominal, [K1L, K1R],
                         options)
    victim = remote_cluster.add_worker()
    remote_cluster.wait_for(3)
    killed = []

    def progress(evaluations):
        if evaluations == 6 and not killed:
            victim.send_signal(signal.SIGKILL)
            victim.wait(timeout=10)
            killed.append(time.monotonic())

    with Executor(scheduler=remote_cluster.address) as executor:
        data = remote.load(executor, jobs, 'inverse')
        assert len(data.shares) == 3
        there = fit.calibrate(data, nominal, [K1L, K1R], options, progress=progress)
    assert killed and victim.returncode == -signal.SIGKILL
    assert _close([p.fitted for p in here.parameters], [p.fitted for p in there.parameters])
    assert _close([here.rms_after], [there.rms_after])


def test_nothing_listens_at_the_scheduler_address(tmp_path, fleet):
    _, bags = fleet
    address = f'tcp://127.0.0.1:{_free_port()}'
    env = dict(os.environ, DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT='2s')
    start = time.monotonic()
    process = subprocess.run(
        [sys.executable, '-m', 'ddmr_twin', 'calibrate', str(bags['alpha'][0]), '--robot',
         NOMINAL, '--fit', KEYS, '--out', str(tmp_path / 'x.yaml'), '--scheduler', address],
        capture_output=True, text=True, env=env, timeout=60)
    elapsed = time.monotonic() - start
    assert process.returncode == 2, process.stderr
    lines = process.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: ') and address in lines[0], lines
    assert 'within 2 s' in lines[0]
    assert elapsed < 30.0           # the 2 s connect timeout, plus start-up; never a hang
    assert not (tmp_path / 'x.yaml').exists()


def test_bags_the_workers_cannot_read(remote_cluster, tmp_path):
    nominal = load_robot(NOMINAL)
    missing = tmp_path / 'only_on_the_laptop' / 'drive.mcap'
    job = remote.BagJob(str(missing), DEFAULT_JOINTS, None,
                        nominal, fit.FitOptions())
    with Executor(scheduler=remote_cluster.address) as executor:
        with pytest.raises(CalibrationError) as caught:
            remote.load(executor, [job, job], 'inverse')
    text = str(caught.value)
    assert str(missing) in text and 'Dask worker tcp://127.0.0.1:' in text
    assert 'readable by the workers' in text


def test_another_version_on_the_workers(remote_cluster, monkeypatch):
    import ddmr_twin
    monkeypatch.setattr(ddmr_twin, '__version__', '0.0.0-other')
    with pytest.raises(ParallelError) as caught:
        Executor(scheduler=remote_cluster.address).client
    assert 'another version of ddmr_twin' in str(caught.value)
    assert remote_cluster.address in str(caught.value)


def test_without_dask_more_workers_name_the_package(one_robot, run_cli, monkeypatch,
                                                    tmp_path):
    # an install without Dask distributed (rosdistro has no key for it): one worker runs in
    # this process as before; more workers get one error line naming what to install
    monkeypatch.setitem(sys.modules, 'distributed', None)
    monkeypatch.setitem(sys.modules, 'dask', None)
    with pytest.raises(ParallelError) as caught:
        Executor(workers=2).client
    assert 'pip install "dask[distributed]"' in str(caught.value)
    run = run_cli('calibrate', *one_robot[:2], '--robot', 'nico_bot', '--fit',
                  'body.yaw_inertia', '--out', tmp_path / 'two.yaml', '--workers', '2')
    assert run.returncode == 2, run
    assert run.stderr.count('error:') == 1 and 'dask[distributed]' in run.stderr, run.stderr
    run = run_cli('calibrate', *one_robot[:2], '--robot', 'nico_bot', '--fit',
                  'body.yaw_inertia', '--out', tmp_path / 'one.yaml', '--workers', '1',
                  '--json')
    assert run.returncode == 0, run.stderr
