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
Measurements of the forward model that run in a :class:`_baseline.Worker`.

Only the API that the baseline commit has too: ``load_robot``, ``simulate``,
``simulate_batch``, ``initial_state``. Every figure is CPU time of this thread
(``time.thread_time``), which other processes on the machine disturb less than wall time.
"""

import time


def where() -> dict:
    """Say which ddmr_twin this worker runs (a check that the tree is the one asked for)."""
    import ddmr_twin
    return {'file': ddmr_twin.__file__}


def forward(duration: float) -> dict:
    """``simulate --robot archie_junior --wheel-torques=300,300``: CPU seconds of the run."""
    from ddmr_twin.config import load_robot
    from ddmr_twin.model import simulate
    robot = load_robot('archie_junior')
    n_steps = int(round(duration / 1e-3))
    simulate(robot, (300.0, 300.0), 0.01, record_every=10)          # compiled / loaded
    start = time.thread_time()
    result = simulate(robot, (300.0, 300.0), duration, record_every=n_steps)
    cpu = time.thread_time() - start
    return {'cpu_s': cpu, 'steps_per_s': n_steps / cpu, 'final_x': float(result.states.x[-1])}


def batch(n_variants: int, duration: float) -> dict:
    """Batched forward runs of trail variants (casters on): CPU seconds, vehicle-steps/s."""
    from ddmr_twin.config import load_robot
    from ddmr_twin.model import initial_state, simulate_batch
    import numpy as np
    robot = load_robot('archie_junior')
    variants = [robot.replace(**{'casters.trail': 0.05 + 0.4 * i / n_variants})
                for i in range(n_variants)]
    x0s = np.stack([initial_state(0.0, 0.3, 0.3)] * n_variants)
    table = np.array([(60.0, 75.0)] * n_variants)
    simulate_batch(variants[:2], table[:2], 0.01, x0s=x0s[:2])      # compiled / loaded
    start = time.thread_time()
    result = simulate_batch(variants, table, duration, x0s=x0s)
    cpu = time.thread_time() - start
    steps = n_variants * int(round(duration / 1e-3))
    return {'cpu_s': cpu, 'vehicle_steps_per_s': steps / cpu,
            'finite': bool(np.all(np.isfinite(result.states)))}
