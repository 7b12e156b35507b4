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

from ddmr_twin.config import load_robot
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
