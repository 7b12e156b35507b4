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
Benchmark: the full sensitivity study of Table 5.4 against a per-step Python loop.

Runs every value of the five dimensions on all seven trajectories of Table 5.3 (1 ms
steps) with the compiled kernels, on the local default of two workers (a Dask LocalCluster
started by the run), on a ``dask scheduler`` with two ``dask worker`` processes over TCP on
127.0.0.1 (started before, as an existing cluster; target: at most 15 % slower than the
LocalCluster) and in one process, and
measures in the same run what the same cases would cost through the straightforward
per-step Python loop of the same equations: the kernels' plain-Python originals
(``DDMR_TWIN_DISABLE_NUMBA=1``) in a subprocess, on a shortened S-path and spin, scaled per
step to the full study. Prints the figures and writes ``bench/out/bench_studies.json``.

    NUMBA_CACHE_DIR=.cache/numba python bench/bench_studies.py [--workers 2] [--no-serial]
        [--no-tcp]
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / 'bench'))

PY_LOOP = r"""
import json, sys, time
import numpy as np
from ddmr_twin.config import load_robot
from ddmr_twin.model import inverse_summary_batch, Motion, study_trajectory
from ddmr_twin.model._jit import HAVE_NUMBA
steps = int(sys.argv[1])
robot = load_robot('archie_junior')
out = {'numba': HAVE_NUMBA, 'per_step': {}}
for number in (2, 7):
    motion, slope, heading = study_trajectory(number)
    m = 2 * steps + 1
    short = Motion(motion.dt, motion.speed[:m], motion.yaw_rate[:m], motion.accel[:m],
                   motion.yaw_accel[:m])
    variant = robot.replace(**{'terrain.slope_primary': slope})
    start = time.perf_counter()
    inverse_summary_batch([variant], short, initial_headings=heading)
    out['per_step'][number] = (time.perf_counter() - start) / steps
print(json.dumps(out))
"""


def python_loop_cost(steps: int) -> dict:
    """Per-step cost [s] of the plain-Python kernels, measured in a subprocess."""
    env = dict(os.environ, DDMR_TWIN_DISABLE_NUMBA='1', NUMBA_DISABLE_JIT='1',
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    done = subprocess.run([sys.executable, '-c', PY_LOOP, str(steps)], env=env, check=True,
                          capture_output=True, text=True, cwd=str(ROOT))
    result = json.loads(done.stdout.strip().splitlines()[-1])
    if result['numba']:
        raise RuntimeError('the Python-loop subprocess still has numba enabled')
    return {int(k): v for k, v in result['per_step'].items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--no-serial', action='store_true', help='skip the 1-process run')
    parser.add_argument('--no-tcp', action='store_true',
                        help='skip the run on a TCP scheduler with two worker processes')
    parser.add_argument('--python-steps', type=int, default=1500,
                        help='steps of each shortened pure-Python run (default 1500)')
    args = parser.parse_args()

    from ddmr_twin.config import load_robot
    from ddmr_twin.model import study_trajectory
    from ddmr_twin.studies.common import warm_up
    from ddmr_twin.studies.sensitivity import full_study

    robot = load_robot('archie_junior')
    start = time.perf_counter()
    warm_up()
    warm = time.perf_counter() - start

    start = time.perf_counter()
    results = full_study(robot, workers=args.workers)
    wall = time.perf_counter() - start
    cases = sum(len(r.points) for r in results.values())
    steps = {n: study_trajectory(n)[0].n_steps for n in range(1, 8)}
    total_steps = sum(len(r.points) * steps[n] for (n, _), r in results.items())

    tcp = None
    if not args.no_tcp:
        from ddmr_twin.parallel import Executor, LoopbackCluster
        with LoopbackCluster(args.workers) as cluster:
            with Executor(scheduler=cluster.address) as executor:
                executor.client
                start = time.perf_counter()
                tcp_results = full_study(robot, workers=executor)
                tcp = time.perf_counter() - start
        same = all(json.dumps(tcp_results[key].as_dict(), default=str) ==
                   json.dumps(results[key].as_dict(), default=str) for key in results)
        if not same:
            raise SystemExit('the TCP cluster gave other figures than the LocalCluster')

    serial = None
    if not args.no_serial:
        start = time.perf_counter()
        full_study(robot, workers=1)
        serial = time.perf_counter() - start

    per_step = python_loop_cost(args.python_steps)
    # S-path steps at the S-path cost, spin steps at the spin cost
    python_total = sum(len(r.points) * steps[n] * per_step[7 if n >= 6 else 2]
                       for (n, _), r in results.items())
    figures = {
        'cases': cases, 'steps': total_steps, 'warm_up_s': warm,
        'wall_s': wall, 'workers': args.workers, 'serial_wall_s': serial,
        'compiled_per_step_us': 1e6 * wall * args.workers / total_steps,
        'python_per_step_us': {n: 1e6 * v for n, v in per_step.items()},
        'python_loop_estimate_s': python_total,
        'speed_up_vs_python_loop': python_total / wall,
        'pool_speed_up_vs_one_process': (serial / wall) if serial else None,
        'tcp_wall_s': tcp, 'tcp_to_local_cluster': (tcp / wall) if tcp else None,
    }
    print(f'full Table 5.4 study: {cases} cases (5 dimensions x all values x 7 trajectories), '
          f'{total_steps / 1e6:.1f} M steps of 1 ms')
    print(f'  kernel load / compile (warm-up): {warm:.2f} s')
    print(f'  wall time, {args.workers} workers:  {wall:.2f} s  (target <= 60 s; the local '
          'default: a LocalCluster, its start included)')
    if tcp is not None:
        print(f'  wall time, TCP scheduler + {args.workers} workers: {tcp:.2f} s = '
              f'{tcp / wall:.2f} x LocalCluster (target within 15 %: '
              f'{"met" if tcp / wall <= 1.15 else "MISSED"}: at most 1.15; the same figures)')
    if serial is not None:
        print(f'  wall time, 1 process:   {serial:.2f} s  (speed-up of {args.workers} workers '
              f'{serial / wall:.2f}x)')
    print('  per-step Python loop (same equations, numba off): '
          + ', '.join(f'trajectory {n}: {1e6 * v:.0f} us' for n, v in per_step.items())
          + f' (measured on {args.python_steps} steps each)')
    print(f'  the same cases one by one in the Python loop: ~{python_total / 3600:.1f} h '
          f'({python_total:.0f} s)')
    print(f'  speed-up over the Python loop: {python_total / wall:.0f}x')
    out = ROOT / 'bench' / 'out'
    out.mkdir(parents=True, exist_ok=True)
    (out / 'bench_studies.json').write_text(json.dumps(figures, indent=1) + '\n')
    print(f'wrote {out / "bench_studies.json"}')
    return 0 if wall <= 60.0 else 1


if __name__ == '__main__':
    sys.exit(main())
