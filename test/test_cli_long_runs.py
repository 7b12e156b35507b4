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

"""Long runs: chunked compiled runs are bit-identical to one call, stop on Ctrl-C, report."""

import os
import signal
import subprocess
import sys
import time

from node_harness import subprocess_env  # noqa: I100

from ddmr_twin.config import load_robot  # noqa: I100
from ddmr_twin.model import forward, initial_state, kernels as k, pack
import numpy as np
import pytest

NICO = load_robot('nico_bot')
STATE_FIELDS = ('x', 'y', 'yaw', 'forward_speed', 'yaw_rate', 'caster_angle_left',
                'caster_angle_right', 'wheel_angle_left', 'wheel_angle_right', 'drive_energy')


@pytest.mark.parametrize('table_rows, record_every', [(1, 1), (1, 7), ('boundary', 3),
                                                      ('half', 50)])
def test_chunked_forward_run_is_bit_identical(monkeypatch, table_rows, record_every):
    n_steps, dt = 500, 1e-3
    rows = {1: 1, 'boundary': n_steps + 1, 'half': 2 * n_steps + 1}[table_rows]
    table = np.column_stack([np.linspace(50.0, -30.0, rows), np.linspace(20.0, 60.0, rows)])
    monkeypatch.setattr(forward, 'CHUNK_STEPS', 37)     # many chunks, none aligned to records
    calls = []
    result = forward.simulate(NICO, table, n_steps * dt, dt=dt, initial_heading=0.3,
                              record_every=record_every,
                              progress=lambda done, total: calls.append((done, total)))
    # the reference: the whole run in one compiled call
    n_rec = (n_steps + record_every - 1) // record_every + 1
    states = np.empty((n_rec, k.N_STATE))
    samples = np.empty((n_rec, k.N_CHANNELS))
    x = initial_state(0.3)
    rec = k.simulate_forward(x, np.ascontiguousarray(table), dt, n_steps, k.METHOD_RK4,
                             pack(NICO), record_every, states, samples)
    assert rec == len(result.states.time)
    got = np.column_stack([getattr(result.states, f) for f in STATE_FIELDS])
    assert np.array_equal(got, states[:rec])                          # bit for bit
    assert np.array_equal(result.samples.values, samples[:rec])
    assert calls[-1] == (n_steps, n_steps) and len(calls) == -(-n_steps // 37)
    assert [c[0] for c in calls] == sorted(c[0] for c in calls)


def _cpu_seconds(pid: int) -> float:
    try:
        fields = open(f'/proc/{pid}/stat').read().rsplit(')', 1)[1].split()
    except OSError:             # it has just ended
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _group(pgid: int) -> list:
    members = []
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                fields = open(f'/proc/{entry}/stat').read().rsplit(')', 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid:
                members.append(int(entry))
    return members


def _interrupt_when_busy(args, cpu_seconds, tmp_path, processes=1):
    """
    Start ``python -m ddmr_twin ARGS`` in its own session; Ctrl-C it once it computes.

    It computes when the group has ``processes`` members and they used ``cpu_seconds``.
    """
    # a terminal's child takes Ctrl-C; a test run started in the background of a shell
    # (`... &`) ignores SIGINT, and so would the command (Python keeps an inherited SIG_IGN):
    # with a handler here, the command starts with the default disposition, as from a terminal
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        process = subprocess.Popen([sys.executable, '-m', 'ddmr_twin', *args], cwd=tmp_path,
                                   env=subprocess_env(), stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True, start_new_session=True)
    finally:
        signal.signal(signal.SIGINT, previous)
    end = time.monotonic() + 60.0
    while process.poll() is None and time.monotonic() < end:
        members = _group(process.pid)
        if len(members) >= processes and sum(map(_cpu_seconds, members)) >= cpu_seconds:
            break
        time.sleep(0.05)
    assert process.poll() is None, process.communicate()
    os.killpg(process.pid, signal.SIGINT)          # as a terminal's Ctrl-C: the whole group
    sent = time.monotonic()
    out, err = process.communicate(timeout=30)
    return process, time.monotonic() - sent, out, err


def test_ctrl_c_stops_a_long_simulate(tmp_path):
    # `simulate --duration 1e6` could not be stopped with SIGINT (one compiled call);
    # 5e7 steps take over a minute, the chunks return to Python every CHUNK_STEPS steps
    process, elapsed, out, err = _interrupt_when_busy(
        ['simulate', '--robot', 'nico_bot', '--wheel-torques', '10,10', '--duration', '50000'],
        2.0, tmp_path)
    assert process.returncode == 130, err
    assert err == 'interrupted\n' and out == ''
    assert elapsed < 10.0       # generous: a chunk is ~0.05 s of compute; the run is > 60 s


def test_ctrl_c_stops_a_study_sweep_and_its_workers(tmp_path):
    # Ctrl-C on `study sweep` printed a 26-line KeyboardInterrupt traceback
    process, _, out, err = _interrupt_when_busy(
        ['study', 'sweep', '--robot', 'nico_bot', '--workers', '2', '--no-plot', '--out',
         str(tmp_path / 'sweep')], 4.0, tmp_path, processes=3)   # + 2 Dask worker processes
    assert process.returncode == 130, err
    assert err == 'interrupted\n', err
    with pytest.raises(ProcessLookupError):        # no worker of the group is left
        end = time.monotonic() + 10.0
        while time.monotonic() < end:
            os.killpg(process.pid, 0)
            time.sleep(0.05)


@pytest.mark.parametrize('args', [['robots'], ['study', 'sensitivity', '-h'],
                                  ['node', '--help']])
def test_closed_pipe_is_quiet(args, tmp_path):
    # `-h | head -3` and `robots | head -1` gave BrokenPipeError tracebacks
    process = subprocess.Popen([sys.executable, '-m', 'ddmr_twin', *args], cwd=tmp_path,
                               env=subprocess_env(), stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    process.stdout.close()                          # as `| head -1` does, before the output
    err = process.stderr.read()
    process.wait(timeout=30)
    assert err == ''
    assert process.returncode in (0, 141)          # argparse's help ignores the closed pipe
