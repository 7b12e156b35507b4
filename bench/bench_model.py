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
Benchmark of the dynamics model (issue: package foundation and model).

1. Forward simulation of Archie Junior with casters, 160 s at 1 ms RK4 (target <= 1 s),
   against a straightforward per-step Python loop of the same equations (the same code
   with numba disabled, run in a subprocess of this benchmark and timed per step).
2. Batched forward runs of >= 100 variants: vehicle-steps per second on one core
   (target >= 1e6).
3. Both against a baseline measured in the same run: the kernels of a pinned commit
   (``_baseline.BASELINE_COMMIT``, 399bb02, before the numba compile-time change), built in
   ``.cache/bench``. The two versions run in worker processes of their own, alternately,
   pair by pair, in both orders; each pair is a fresh pair of processes (one process's JIT
   code placement can be a few percent faster or slower than the next one's). Figures are
   CPU time of the measuring thread; printed are the medians and the median of the
   per-pair ratios (this tree / baseline, < 1: faster): the forward run of
   ``simulate --robot archie_junior --wheel-torques=300,300`` and a 128-variant batch.
   Both sides compile into caches of their own under ``PYTHONHASHSEED=0``, as the install
   step does (``python -m ddmr_twin compile``; numba's code depends on the hash seed).

Usage: python bench/bench_model.py [--json] [--rounds N] [--no-baseline]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import _baseline

DURATION = 160.0
PLAIN_DURATION = 1.0        # the plain-Python loop is timed on this much simulated time


def steady_circle_torques(robot):
    """Constant wheel torques that hold a 0.13 m/s, 0.03 rad/s circle (casters active)."""
    from ddmr_twin.model import constant_motion, inverse_dynamics
    inv = inverse_dynamics(robot, constant_motion(0.13, 0.03, 60.0), record_every=60000)
    return (float(inv.samples.F1[-1] * robot.drive_wheels.radius),
            float(inv.samples.F2[-1] * robot.drive_wheels.radius))


def time_forward(duration):
    """Seconds of wall time for one forward run of ``duration`` s (after compilation)."""
    from ddmr_twin.config import load_robot
    from ddmr_twin.model import simulate
    robot = load_robot('archie_junior')
    torques = steady_circle_torques(robot)
    simulate(robot, torques, 0.01, caster_angles=(0.3, 0.3))      # compile / load cache
    start = time.perf_counter()
    result = simulate(robot, torques, duration, caster_angles=(0.3, 0.3), record_every=100)
    elapsed = time.perf_counter() - start
    return elapsed, result


def plain_python_seconds_per_step():
    """Run the same equations with numba disabled in a subprocess; seconds per step."""
    code = ('import sys, time; sys.path.insert(0, %r); import bench_model as b; '
            'e, r = b.time_forward(%r); print(e / %d)' % (
                os.path.dirname(os.path.abspath(__file__)), PLAIN_DURATION,
                int(round(PLAIN_DURATION / 1e-3))))
    env = dict(os.environ, NUMBA_DISABLE_JIT='1')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         env=env, check=True, timeout=1800)
    return float(out.stdout.strip().splitlines()[-1])


def time_batch(n_variants=128, duration=20.0):
    from ddmr_twin.config import load_robot
    from ddmr_twin.model import initial_state, simulate_batch
    import numpy as np
    robot = load_robot('archie_junior')
    torques = steady_circle_torques(robot)
    variants = [robot.replace(**{'casters.trail': 0.05 + 0.4 * i / n_variants})
                for i in range(n_variants)]
    x0s = np.stack([initial_state(0.0, 0.3, 0.3)] * n_variants)
    table = np.array([torques] * n_variants)
    simulate_batch(variants[:2], table[:2], 0.01, x0s=x0s[:2])      # compile / load cache
    start = time.perf_counter()
    result = simulate_batch(variants, table, duration, x0s=x0s)
    elapsed = time.perf_counter() - start
    assert np.all(np.isfinite(result.states))
    steps = n_variants * int(round(duration / 1e-3))
    return elapsed, steps


AB_FORWARD = ('forward', [400.0])          # simulated seconds of one forward run
AB_BATCH = ('batch', [128, 4.0])            # variants, simulated seconds


def same_run_baseline(rounds: int) -> dict | None:
    """Forward and batch CPU time of this tree and of the baseline, pair by pair."""
    tree = _baseline.baseline_tree()
    if tree is None:
        return None
    values = {name: {'current': [], 'baseline': []} for name in ('forward', 'batch')}
    for index in range(rounds):
        sides = [('current', _baseline.REPO), ('baseline', tree)]
        if index % 2:
            sides.reverse()
        for side, root in sides:
            worker = _baseline.Worker(root, '_probe_model', env=_baseline.seeded_env(side))
            try:
                worker.call('forward', 0.01)
                worker.call('batch', 2, 0.01)
                for name, args in (AB_FORWARD, AB_BATCH):
                    values[name][side].append(worker.call(name, *args)['cpu_s'])
            finally:
                worker.close()
    figures = {}
    for name, sides in values.items():
        ratios = [c / b for c, b in zip(sides['current'], sides['baseline'])]
        figures[name] = {'median_cpu_s_current': statistics.median(sides['current']),
                         'median_cpu_s_baseline': statistics.median(sides['baseline']),
                         'median_ratio': statistics.median(ratios),
                         'ratios': ratios, 'rounds': rounds}
    steps = AB_BATCH[1][0] * int(round(AB_BATCH[1][1] / 1e-3))
    figures['batch']['vehicle_steps_per_s_current'] = \
        steps / figures['batch']['median_cpu_s_current']
    figures['batch']['vehicle_steps_per_s_baseline'] = \
        steps / figures['batch']['median_cpu_s_baseline']
    return figures


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--json', action='store_true', help='print the figures as JSON')
    parser.add_argument('--rounds', type=int, default=7,
                        help='pairs of the same-run A/B against the baseline (7)')
    parser.add_argument('--no-baseline', action='store_true',
                        help='skip the A/B against the baseline commit')
    args = parser.parse_args(argv)
    from ddmr_twin.model._jit import HAVE_NUMBA
    forward_s, result = time_forward(DURATION)
    n_steps = int(round(DURATION / 1e-3))
    plain_per_step = plain_python_seconds_per_step()
    plain_s = plain_per_step * n_steps
    batch_s, batch_steps = time_batch()
    figures = {
        'numba': HAVE_NUMBA,
        'forward_160s_wall_s': forward_s,
        'forward_real_time_factor': DURATION / forward_s,
        'forward_steps_per_s': n_steps / forward_s,
        'plain_python_s_per_step': plain_per_step,
        'plain_python_160s_wall_s_extrapolated': plain_s,
        'speedup_vs_plain_python': plain_s / forward_s,
        'batch_variants': 128,
        'batch_vehicle_steps_per_s_one_core': batch_steps / batch_s,
        'final_x_m': float(result.states.x[-1]),
    }
    ab = None if args.no_baseline else same_run_baseline(args.rounds)
    if ab is not None:
        figures['baseline_commit'] = _baseline.BASELINE_COMMIT
        figures['same_run_baseline'] = ab
    if args.json:
        print(json.dumps(figures, indent=2))
        return 0
    print('ddmr_twin model benchmark (Archie Junior, casters on, RK4, dt = 1 ms)')
    print(f'  forward 160 s:        {forward_s:8.3f} s wall  '
          f'({figures["forward_real_time_factor"]:.0f}x real time; target <= 1 s)')
    print(f'  plain Python loop:    {plain_per_step * 1e6:8.1f} us/step -> '
          f'{plain_s:.0f} s for 160 s (same equations, numba disabled)')
    print(f'  speed-up:             {figures["speedup_vs_plain_python"]:8.0f}x')
    print(f'  batch, 128 variants:  {figures["batch_vehicle_steps_per_s_one_core"] / 1e6:8.2f} '
          'M vehicle-steps/s on one core (target >= 1)')
    if ab is not None:
        forward, batch = ab['forward'], ab['batch']
        print(f'  against {_baseline.BASELINE_COMMIT[:7]} in the same run ({args.rounds} '
              'interleaved pairs of fresh processes, CPU time, medians; ratio < 1: faster):')
        print(f'    forward {AB_FORWARD[1][0]:g} s, 300/300 N m: '
              f'{forward["median_cpu_s_current"]:.3f} s vs '
              f'{forward["median_cpu_s_baseline"]:.3f} s, ratio {forward["median_ratio"]:.3f}')
        print(f'    batch {AB_BATCH[1][0]} x {AB_BATCH[1][1]:g} s: '
              f'{batch["vehicle_steps_per_s_current"] / 1e6:.2f} vs '
              f'{batch["vehicle_steps_per_s_baseline"] / 1e6:.2f} M vehicle-steps/s, '
              f'ratio {batch["median_ratio"]:.3f} (CPU time)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
