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
Benchmark of ``python -m ddmr_twin calibrate`` (issue: bag replay and offline calibration).

Target: 4 parameters from a 5-minute recording at 50 Hz in <= 10 s wall with ``inverse``
and <= 60 s with ``forward``, on the 2-core development machine. Each figure is the wall
time of the command as a user runs it (a fresh interpreter: imports, reading the bag,
preparing, fitting, writing the YAML). Scaling: the same fit on 1, 2.5 and 5 minutes of the
recording, and 1, 2 and 4 parameters; ``forward`` with the default workers (min(2, CPUs),
sharing the shooting windows) and with ``--workers 1``; several bags with ``--workers 1``
and ``2``. The
baseline, measured in the same run, is ``replay`` of the 5-minute bag (read it, run the
node's estimation chain once): the ratios say how many "passes over the bag" a fit costs.

The recording is synthetic: Nico Bot with other rolling resistances, yaw inertia and
drive scrub-torque scale driving a mixed profile through the sim drive's physics, sampled
at 50 Hz with sensor noise (``ddmr_twin.calibration.synthetic``).

Usage: python bench/bench_calibration.py [--json] [--quick]
"""

import argparse
import json
from pathlib import Path
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
KEYS = ['drive_wheels.rolling_resistance_left', 'drive_wheels.rolling_resistance_right',
        'body.yaw_inertia', 'drive_wheels.scrub_torque_scale']
TRUTH = {KEYS[0]: 0.12, KEYS[1]: 0.15, KEYS[2]: 16.0, KEYS[3]: 0.6}


def make_bags(directory: Path, minutes: float, fleet: int, fleet_minutes: float) -> dict:
    """Write the 5-minute bag, its 1- and 2.5-minute beginnings and a few fleet bags."""
    import dataclasses
    from ddmr_twin.calibration import synthetic as syn
    from ddmr_twin.config import load_robot
    truth = load_robot('nico_bot').replace(**TRUTH)

    def drive(seed, duration):
        commands = syn.command_series(syn.mixed_profile(seed=seed, duration=duration))
        return syn.synthesize(truth, commands, velocity_noise=0.01, effort_noise=0.5,
                              seed=seed + 100).log

    full = drive(1, minutes * 60.0)
    bags = {}
    for fraction, name in ((0.2, 'first_1min'), (0.5, 'first_2_5min'), (1.0, 'full')):
        n = int(full.time.size * fraction)
        part = dataclasses.replace(full, time=full.time[:n], position=full.position[:n],
                                   velocity=full.velocity[:n], effort=full.effort[:n])
        bags[name] = syn.write_joint_state_bag(directory, name, part)
    bags['fleet'] = [syn.write_joint_state_bag(directory, f'fleet{i}',
                                               drive(10 + i, fleet_minutes * 60.0))
                     for i in range(fleet)]
    return bags


def run(*args) -> tuple:
    """Wall time [s] and the JSON output of one command."""
    start = time.perf_counter()
    out = subprocess.run([sys.executable, '-m', 'ddmr_twin', *map(str, args)], cwd=ROOT,
                         capture_output=True, text=True, timeout=1200)
    elapsed = time.perf_counter() - start
    if out.returncode != 0:
        raise SystemExit(f'{" ".join(map(str, args))} failed:\n{out.stderr}')
    return elapsed, json.loads(out.stdout.splitlines()[-1])


def calibrate(bags, keys, method, out: Path, workers=None) -> tuple:
    """Wall time and JSON of ``calibrate`` (``workers`` None: the command's default)."""
    bags = bags if isinstance(bags, list) else [bags]
    extra = [] if workers is None else ['--workers', workers]
    return run('calibrate', *bags, '--robot', 'nico_bot', '--fit', ','.join(keys),
               '--method', method, '--out', out, '--json', *extra)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--json', action='store_true', help='print one JSON line')
    parser.add_argument('--quick', action='store_true',
                        help='1-minute recording, no scaling runs (a smoke test)')
    args = parser.parse_args()
    minutes = 1.0 if args.quick else 5.0
    figures: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        start = time.perf_counter()
        bags = make_bags(tmp, minutes, 2 if args.quick else 4, 0.5 if args.quick else 1.5)
        figures['synthesis_s'] = time.perf_counter() - start
        out = tmp / 'calibrated.yaml'
        run('replay', bags['full'], '--robot', 'nico_bot', '--json')     # warm the caches
        figures['baseline_replay_s'], _ = run('replay', bags['full'], '--robot', 'nico_bot',
                                              '--json')
        for method in ('inverse', 'forward'):
            elapsed, result = calibrate(bags['full'], KEYS, method, out)
            figures[f'{method}_4_params_s'] = elapsed
            figures[f'{method}_evaluations'] = result['evaluations']
            figures[f'{method}_errors_percent'] = {
                p['key']: 100.0 * (p['fitted'] / TRUTH[p['key']] - 1.0)
                for p in result['parameters']}
        figures['forward_4_params_workers_1_s'], _ = calibrate(
            bags['full'], KEYS, 'forward', out, 1)
        if not args.quick:
            for name in ('first_1min', 'first_2_5min'):
                figures[f'inverse_4_params_{name}_s'], _ = calibrate(bags[name], KEYS,
                                                                     'inverse', out)
                figures[f'forward_4_params_{name}_s'], _ = calibrate(bags[name], KEYS,
                                                                     'forward', out)
            for count in (1, 2):
                figures[f'inverse_{count}_params_s'], _ = calibrate(bags['full'], KEYS[:count],
                                                                    'inverse', out)
        for workers in (1, 2):
            figures[f'fleet_forward_workers_{workers}_s'], _ = calibrate(
                bags['fleet'], KEYS, 'forward', out, workers)
    base = figures['baseline_replay_s']
    figures['ratio_inverse_to_replay'] = figures['inverse_4_params_s'] / base
    figures['ratio_forward_to_inverse'] = figures['forward_4_params_s'] / \
        figures['inverse_4_params_s']
    figures['ratio_fleet_workers_2_to_1'] = figures['fleet_forward_workers_2_s'] / \
        figures['fleet_forward_workers_1_s']
    if args.json:
        print(json.dumps(figures))
        return 0
    print(f'calibration benchmark, Nico Bot, {minutes:g} min at 50 Hz, 4 parameters '
          f'(synthesis of the bags: {figures["synthesis_s"]:.1f} s)')
    print(f'  baseline: replay of the bag            {base:7.2f} s')
    for method, target in (('inverse', 10.0), ('forward', 60.0)):
        elapsed = figures[f'{method}_4_params_s']
        errors = ', '.join(f'{k.split(".")[-1]} {v:+.2f} %'
                           for k, v in figures[f'{method}_errors_percent'].items())
        print(f'  {method:<8} 4 parameters                 {elapsed:7.2f} s   (target <= '
              f'{target:g} s: {"met" if elapsed <= target else "MISSED"}; '
              f'{figures[f"{method}_evaluations"]} evaluations, {elapsed / base:.1f} x '
              f'replay)')
        print(f'           errors against the truth: {errors}')
    single = figures['forward_4_params_workers_1_s']
    print(f'  forward  4 parameters, --workers 1     {single:7.2f} s   (the default above: '
          'min(2, CPUs) workers share the shooting windows)')
    if not args.quick:
        for method in ('inverse', 'forward'):
            t1 = figures[f'{method}_4_params_first_1min_s']
            t2 = figures[f'{method}_4_params_first_2_5min_s']
            t5 = figures[f'{method}_4_params_s']
            print(f'  {method:<8} scaling with length: 1 min {t1:.2f} s, 2.5 min {t2:.2f} s, '
                  f'5 min {t5:.2f} s (5 min / 1 min = {t5 / t1:.2f})')
        p1, p2 = figures['inverse_1_params_s'], figures['inverse_2_params_s']
        p4 = figures['inverse_4_params_s']
        print(f'  inverse  scaling with parameters: 1: {p1:.2f} s, 2: {p2:.2f} s, 4: {p4:.2f} s '
              f'(4 / 1 = {p4 / p1:.2f})')
    w1, w2 = figures['fleet_forward_workers_1_s'], figures['fleet_forward_workers_2_s']
    print(f'  fleet of bags, forward: --workers 1 {w1:.2f} s, --workers 2 {w2:.2f} s '
          f'(ratio {w2 / w1:.2f})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
