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
recording, and 1, 2 and 4 parameters; ``forward`` with the default workers (the CPUs,
sharing the shooting windows) and with ``--workers 1``. The baseline, measured in the same
run, is ``replay`` of the 5-minute bag (read it, run the node's estimation chain once): the
ratios say how many "passes over the bag" a fit costs.

Fleet (on Dask): 20 bags of 5 minutes (``--fleet-bags``, ``--fleet-minutes``),
inverse and forward, 4 parameters: ``--workers 1`` (this process), ``--workers 2`` (the
local default: a LocalCluster of two processes, started by the command) and
``--scheduler`` of a ``dask scheduler`` with two ``dask worker`` processes that the
benchmark starts over TCP on 127.0.0.1 (an existing cluster: the command only connects).
Targets: ``--workers 2`` at least 1.7x faster than ``--workers 1``; TCP at most 15 %
slower than the LocalCluster. With each run's CPU time (the command and the processes it
waited for): two cores cannot finish the two-worker run in less than half its CPU time,
which bounds the speed-up (``--fleet-repeats N``: N alternating runs, the fastest counts).
Then, in this process against the TCP cluster with the 20 bags on its workers: a trial
round (one vector: the cost back) and a Jacobian round (4 vectors: the normal equations
back) against the compute they carry (the per-round overhead), and from these and the
per-bag costs a paper estimate of a month of a fleet (57,000 five-minute segments) on 64
and 512 workers.

The recording is synthetic: Nico Bot with other rolling resistances, yaw inertia and
drive scrub-torque scale driving a mixed profile through the sim drive's physics, sampled
at 50 Hz with sensor noise (``ddmr_twin.calibration.synthetic``).

Usage: python bench/bench_calibration.py [--json] [--quick] [--no-fleet] [--fleet-repeats N]
"""

import argparse
import json
import math
from pathlib import Path
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))
KEYS = ['drive_wheels.rolling_resistance_left', 'drive_wheels.rolling_resistance_right',
        'body.yaw_inertia', 'drive_wheels.scrub_torque_scale']
TRUTH = {KEYS[0]: 0.12, KEYS[1]: 0.15, KEYS[2]: 16.0, KEYS[3]: 0.6}


def make_bags(directory: Path, minutes: float) -> dict:
    """Write the 5-minute bag and its 1- and 2.5-minute beginnings."""
    import dataclasses
    from ddmr_twin.calibration import synthetic as syn
    from ddmr_twin.config import load_robot
    truth = load_robot('nico_bot').replace(**TRUTH)
    commands = syn.command_series(syn.mixed_profile(seed=1, duration=minutes * 60.0))
    full = syn.synthesize(truth, commands, velocity_noise=0.01, effort_noise=0.5,
                          seed=101).log
    bags = {}
    for fraction, name in ((0.2, 'first_1min'), (0.5, 'first_2_5min'), (1.0, 'full')):
        n = int(full.time.size * fraction)
        part = dataclasses.replace(full, time=full.time[:n], position=full.position[:n],
                                   velocity=full.velocity[:n], effort=full.effort[:n])
        bags[name] = syn.write_joint_state_bag(directory, name, part)
    return bags


def run(*args) -> tuple:
    """
    Wall time [s] and the JSON output of one command.

    The JSON gets ``cpu_s``: the CPU time [s] of the command and every process it waited for
    (a local cluster's workers too), user and system.
    """
    import resource

    def cpu():
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)
        return usage.ru_utime + usage.ru_stime
    before = cpu()
    start = time.perf_counter()
    out = subprocess.run([sys.executable, '-m', 'ddmr_twin', *map(str, args)], cwd=ROOT,
                         capture_output=True, text=True, timeout=1200)
    elapsed = time.perf_counter() - start
    if out.returncode != 0:
        raise SystemExit(f'{" ".join(map(str, args))} failed:\n{out.stderr}')
    result = json.loads(out.stdout.splitlines()[-1])
    result['cpu_s'] = cpu() - before
    return elapsed, result


def calibrate(bags, keys, method, out: Path, workers=None) -> tuple:
    """Wall time and JSON of ``calibrate`` (``workers``: a count, a list of options, None)."""
    bags = bags if isinstance(bags, list) else [bags]
    extra = [] if workers is None else workers if isinstance(workers, list) else \
        ['--workers', workers]
    return run('calibrate', *bags, '--robot', 'nico_bot', '--fit', ','.join(keys),
               '--method', method, '--out', out, '--json', *extra)


def _timed_evaluate(problem, us, repeat):
    """On a worker: seconds per vector of its share's evaluation (pickled by value)."""
    import time as clock
    start = clock.perf_counter()
    for _ in range(repeat):
        for u in us:
            problem.problem.residuals(u)
    return (clock.perf_counter() - start) / (repeat * len(us))


def _noop(problem):
    return None


def round_trips(address: str, bags: list, keys: list, method: str) -> dict:
    """Time a fit's rounds against their compute, on the cluster at ``address``."""
    import pickle
    import statistics
    from ddmr_twin.calibration import fit, remote
    from ddmr_twin.calibration.bag import DEFAULT_JOINTS
    from ddmr_twin.calibration.problem import perturbed_vectors, relative_steps
    from ddmr_twin.config import load_robot
    from ddmr_twin.parallel import Executor
    import numpy as np
    robot = load_robot('nico_bot')
    options = fit.FitOptions(method=method)
    jobs = [remote.BagJob(str(b), DEFAULT_JOINTS, None, robot, options) for b in bags]
    loss = (1.0, options.loss, options.loss_scale)

    with Executor(scheduler=address) as executor:
        data = remote.load(executor, jobs, method)
        parameters = fit.fit_parameters(robot, keys)
        problem = data.problem(robot, parameters, options)
        u0 = np.array([p.initial for p in parameters]) / problem.scale
        problem.many([u0])
        trial, jacobian = [], []
        for k in range(5):
            # a trial vector (evaluated afresh), then the Jacobian round at it, as in a fit
            u = u0 * (1.0 + 1e-3 * (k + 1))
            vectors, dx = perturbed_vectors(u, relative_steps(u, u + 1.0), np.arange(u.size))
            start = time.perf_counter()
            problem.costs([u], *loss)
            trial.append(time.perf_counter() - start)
            start = time.perf_counter()
            problem.normal(u, vectors, dx, *loss)
            jacobian.append(time.perf_counter() - start)
        reply = len(pickle.dumps(problem._round(remote._unit_call, 'normals', u, vectors, dx,
                                                *loss)))
        compute = executor.gather([executor.submit(_timed_evaluate, f, np.array([u0]), 3)
                                   for f in problem.problems])
        null = []
        for _ in range(11):
            start = time.perf_counter()
            executor.gather([executor.submit(_noop, f) for f in problem.problems])
            null.append(time.perf_counter() - start)
        # a whole fit with these data: how many rounds it takes
        made = []
        original = data.problem

        def counting(*args, **kwargs):
            made.append(original(*args, **kwargs))
            return made[-1]

        data.problem = counting
        start = time.perf_counter()
        result = fit.calibrate(data, robot, keys, options)
        fit_wall = time.perf_counter() - start
    one = statistics.median(trial)
    return {'round_s': one, 'compute_per_share_s': compute,
            'null_round_s': statistics.median(null), 'overhead_s': one - max(compute),
            'jacobian_round_s': statistics.median(jacobian), 'reply_bytes': reply,
            'per_bag_evaluation_s': sum(compute) / len(bags),
            'fit_rounds': made[0].rounds, 'fit_evaluations': result.evaluations,
            'fit_wall_s': fit_wall}


def fleet_estimate(per_bag_read: float, per_bag_evaluation: float, evaluations: int,
                   rounds: int, overhead: float, segments: int, workers: int) -> float:
    """Wall [s]: read/prepare + every evaluation's compute over the workers + round trips."""
    share = segments / workers
    return per_bag_read * share + evaluations * per_bag_evaluation * share + rounds * overhead


def fleet_benchmark(tmp: Path, count: int, minutes: float, figures: dict,
                    repeats: int = 1) -> None:
    """Measure the Dask fleet figures (module docstring) into ``figures``."""
    from ddmr_twin.parallel import LoopbackCluster
    start = time.perf_counter()
    bags = make_fleet(tmp, count, minutes)
    figures['fleet_synthesis_s'] = time.perf_counter() - start
    figures['fleet_bags'], figures['fleet_minutes'] = count, minutes
    out = tmp / 'fleet.yaml'
    for method in ('inverse', 'forward'):
        for _ in range(repeats):        # alternating; the least disturbed run counts
            for workers in (1, 2):
                elapsed, result = calibrate(bags, KEYS, method, out, workers)
                key = f'fleet_{method}_workers_{workers}'
                if elapsed < figures.get(f'{key}_s', math.inf):
                    figures[f'{key}_s'] = elapsed
                    figures[f'{key}_read_s'] = result['read_seconds']
                    figures[f'{key}_cpu_s'] = result['cpu_s']
                figures[f'fleet_{method}_evaluations'] = result['evaluations']
        with LoopbackCluster(2) as cluster:
            figures[f'fleet_{method}_tcp_2_s'], _ = calibrate(
                bags, KEYS, method, out, ['--scheduler', cluster.address])
            figures[f'fleet_{method}_round_trip'] = round_trips(cluster.address, bags, KEYS,
                                                                method)
        w1 = figures[f'fleet_{method}_workers_1_s']
        w2 = figures[f'fleet_{method}_workers_2_s']
        figures[f'fleet_{method}_speed_up_2_workers'] = w1 / w2
        # two cores cannot run the two-worker run's CPU time in less than half of it
        figures[f'fleet_{method}_speed_up_cpu_bound'] = \
            w1 / (figures[f'fleet_{method}_workers_2_cpu_s'] / 2.0)
        figures[f'fleet_{method}_tcp_to_local'] = figures[f'fleet_{method}_tcp_2_s'] / w2
        trip = figures[f'fleet_{method}_round_trip']
        per_bag_read = figures[f'fleet_{method}_workers_1_read_s'] / count
        figures[f'fleet_{method}_estimate_57000_segments_s'] = {
            workers: fleet_estimate(per_bag_read * 5.0 / minutes,
                                    trip['per_bag_evaluation_s'] * 5.0 / minutes,
                                    trip['fit_evaluations'], trip['fit_rounds'],
                                    trip['overhead_s'], 57_000, workers)
            for workers in (64, 512)}


def make_fleet(directory: Path, count: int, minutes: float) -> list:
    """``count`` bags of ``minutes``, each its own drive of the truth (seeds 10, 11, ...)."""
    from ddmr_twin.calibration import synthetic as syn
    from ddmr_twin.config import load_robot
    truth = load_robot('nico_bot').replace(**TRUTH)
    bags = []
    for i in range(count):
        commands = syn.command_series(syn.mixed_profile(seed=10 + i, duration=minutes * 60.0))
        log = syn.synthesize(truth, commands, velocity_noise=0.01, effort_noise=0.5,
                             seed=110 + i).log
        bags.append(syn.write_joint_state_bag(directory, f'fleet{i:02d}', log))
    return bags


def print_fleet(figures: dict) -> None:
    """Print the fleet lines of the report."""
    count, minutes = figures['fleet_bags'], figures['fleet_minutes']
    print(f'  fleet: {count} bags of {minutes:g} min, 4 parameters (synthesis '
          f'{figures["fleet_synthesis_s"]:.0f} s)')
    for method in ('inverse', 'forward'):
        w1, w2 = figures[f'fleet_{method}_workers_1_s'], figures[f'fleet_{method}_workers_2_s']
        tcp = figures[f'fleet_{method}_tcp_2_s']
        speed_up = w1 / w2
        ratio = tcp / w2
        print(f'    {method:<8} --workers 1 {w1:6.1f} s, --workers 2 {w2:6.1f} s: speed-up '
              f'{speed_up:.3f}x (target >= 1.7x: {"met" if speed_up >= 1.7 else "MISSED"}); '
              f'TCP scheduler + 2 workers {tcp:6.1f} s = {ratio:.2f} x LocalCluster (target '
              f'at most 15 % slower: {"met" if ratio <= 1.15 else "MISSED"})')
        c1 = figures[f'fleet_{method}_workers_1_cpu_s']
        c2 = figures[f'fleet_{method}_workers_2_cpu_s']
        print(f'             CPU time {c1:.1f} s with one process, {c2:.1f} s with two workers '
              f'(their start, imports and messages: +{c2 - c1:.1f} s): on two cores no '
              f'faster than {c2 / 2:.1f} s, a speed-up of at most '
              f'{figures[f"fleet_{method}_speed_up_cpu_bound"]:.2f}x')
        trip = figures[f'fleet_{method}_round_trip']
        print(f'             one trial round {1e3 * trip["round_s"]:.1f} ms for '
              f'{1e3 * max(trip["compute_per_share_s"]):.1f} ms of compute per worker: '
              f'overhead {1e3 * trip["overhead_s"]:.1f} ms'
              f'{" (within the compute noise)" if trip["overhead_s"] < 0 else ""} (empty round '
              f'{1e3 * trip["null_round_s"]:.1f} ms); the Jacobian round ({len(KEYS)} '
              f'vectors) {1e3 * trip["jacobian_round_s"]:.1f} ms, its replies '
              f'{trip["reply_bytes"]} bytes')
        estimate = figures[f'fleet_{method}_estimate_57000_segments_s']
        print(f'             a fit: {trip["fit_evaluations"]} evaluations in '
              f'{trip["fit_rounds"]} rounds; paper estimate for 57,000 segments of 5 min: '
              + ', '.join(f'{w} workers {estimate[w] / 60.0:.0f} min' for w in (64, 512)))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--json', action='store_true', help='print one JSON line')
    parser.add_argument('--quick', action='store_true',
                        help='1-minute recording, no scaling runs (a smoke test)')
    parser.add_argument('--no-fleet', action='store_true', help='skip the Dask fleet runs')
    parser.add_argument('--fleet-bags', type=int, default=None,
                        help='bags of the fleet runs (default 20, 4 with --quick)')
    parser.add_argument('--fleet-minutes', type=float, default=None,
                        help='minutes per fleet bag (default 5, 1 with --quick)')
    parser.add_argument('--fleet-repeats', type=int, default=1,
                        help='runs of --workers 1 and 2, alternating; the fastest of each '
                             'counts (default 1)')
    args = parser.parse_args()
    minutes = 1.0 if args.quick else 5.0
    figures: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        start = time.perf_counter()
        bags = make_bags(tmp, minutes)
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
        if not args.no_fleet:
            fleet_benchmark(tmp, args.fleet_bags or (4 if args.quick else 20),
                            args.fleet_minutes or (1.0 if args.quick else 5.0), figures,
                            max(1, args.fleet_repeats))
    base = figures['baseline_replay_s']
    figures['ratio_inverse_to_replay'] = figures['inverse_4_params_s'] / base
    figures['ratio_forward_to_inverse'] = figures['forward_4_params_s'] / \
        figures['inverse_4_params_s']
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
    print(f'  forward  4 parameters, --workers 1     {single:7.2f} s   (one bag runs in the '
          "command's process by default: the same as above)")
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
    if not args.no_fleet:
        print_fleet(figures)
    return 0


if __name__ == '__main__':
    sys.exit(main())
