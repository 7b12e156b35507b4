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
A baseline in the same run: a pinned commit's ``ddmr_twin`` built in a folder of its own.

This machine's speed changes by tens of percent from one hour to the next (other users),
so a figure means something only against the same figure of a known version measured in
the same minutes. :func:`baseline_tree` extracts ``ddmr_twin/`` and ``config/`` of a commit
with ``git archive`` into ``.cache/bench/<commit>`` (never into the working tree; its numba
cache lives there as well, so only the first run compiles it). :class:`Worker` is a Python
process that imports ``ddmr_twin`` from such a tree (or from this repository) and runs
measurement functions of a probe module on request, so the two versions can be measured
alternately, pair by pair, in one run.
"""

import json
import os
from pathlib import Path
import shutil
import statistics
import subprocess
import sys
import tempfile

REPO = Path(__file__).resolve().parents[1]
# the commit before the numba compile-time change (418a4ed)
BASELINE_COMMIT = '399bb0256bf0b0bdf05508444e725dd770488f2c'

_WORKER_LOOP = (
    'import importlib, json, sys\n'
    'sys.path.insert(0, sys.argv[1])\n'            # the probe module's folder
    'probe = importlib.import_module(sys.argv[2])\n'
    'for line in sys.stdin:\n'
    '    name, args = json.loads(line)\n'
    '    result = getattr(probe, name)(*args)\n'
    "    sys.stdout.write(json.dumps(result) + '\\n')\n"
    '    sys.stdout.flush()\n')


def baseline_tree(commit: str = BASELINE_COMMIT) -> Path | None:
    """
    Return a folder holding ``commit``'s ``ddmr_twin/`` and ``config/``, or None without git.

    The folder is ``.cache/bench/<commit>`` (12 digits); it is made once (extracted to a temporary
    folder first, renamed when complete).
    """
    target = REPO / '.cache' / 'bench' / commit[:12]
    if (target / 'ddmr_twin' / '__init__.py').exists():
        return target
    if shutil.which('git') is None or not (REPO / '.git').exists():
        return None
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f'{commit}.', dir=target.parent))
    try:
        archive = subprocess.run(['git', '-C', str(REPO), 'archive', commit, 'ddmr_twin',
                                  'config'], capture_output=True, check=True).stdout
        subprocess.run(['tar', '-x', '-C', str(staging)], input=archive, check=True)
        staging.rename(target)
    except (subprocess.CalledProcessError, OSError):
        shutil.rmtree(staging, ignore_errors=True)
        return None
    return target


def seeded_env(side: str, seed: str = '0') -> dict:
    """
    Return this process's environment with a numba cache for ``side`` and a fixed hash seed.

    numba's machine code depends on the hash seed of the compiling process (up to 1.5x in
    speed for the same source), so both sides of an A/B compile under the same seed, the one
    ``python -m ddmr_twin compile`` uses, each into ``.cache/bench/numba-<side>-<seed>``.
    """
    return dict(os.environ, PYTHONHASHSEED=seed,
                NUMBA_CACHE_DIR=str(REPO / '.cache' / 'bench' / f'numba-{side}-{seed}'))


class Worker:
    """A Python process with ``tree`` first on sys.path, running ``probe`` functions."""

    def __init__(self, tree: Path, probe: str, env: dict | None = None) -> None:
        environment = dict(os.environ if env is None else env)
        environment['PYTHONPATH'] = os.pathsep.join(
            filter(None, [str(tree), environment.get('PYTHONPATH')]))
        environment.setdefault('NUMBA_CACHE_DIR', str(tree / '.cache' / 'numba'))
        self.tree = tree
        self.process = subprocess.Popen(
            [sys.executable, '-c', _WORKER_LOOP, str(Path(__file__).parent), probe],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=environment,
            cwd=str(tree))

    def call(self, name: str, *args):
        """Run ``probe.name(*args)`` in the worker; return its (JSON) result."""
        self.process.stdin.write(json.dumps([name, list(args)]) + '\n')
        self.process.stdin.flush()
        line = self.process.stdout.readline()
        if not line:
            raise RuntimeError(f'the benchmark worker of {self.tree} ended '
                               f'(exit status {self.process.wait()})')
        return json.loads(line)

    def close(self) -> None:
        """End the worker process."""
        if self.process.poll() is None:
            self.process.stdin.close()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def interleaved(current: Worker, baseline: Worker, name: str, args: list, rounds: int,
                key: str) -> dict:
    """
    Measure ``name(*args)`` alternately in both workers; medians and the paired ratios.

    The order alternates from round to round (current first, then baseline first), so a
    trend in the machine's speed does not favour one side. ``key`` names the figure of the
    result (lower is better, e.g. CPU seconds). Returns the per-side values, their medians
    and the median of the per-pair ratios current / baseline.
    """
    values = {'current': [], 'baseline': []}
    for index in range(rounds):
        order = (('current', current), ('baseline', baseline))
        if index % 2:
            order = order[::-1]
        for side, worker in order:
            values[side].append(worker.call(name, *args)[key])
    ratios = [c / b for c, b in zip(values['current'], values['baseline'])]
    return {'current': values['current'], 'baseline': values['baseline'],
            'median_current': statistics.median(values['current']),
            'median_baseline': statistics.median(values['baseline']),
            'median_ratio': statistics.median(ratios), 'ratios': ratios}
