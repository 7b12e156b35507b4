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
Start-up benchmark: how long a lifecycle manager waits for the node's first ``configure``.

The node is started as a user starts it, ``python -m ddmr_twin node --ros-args
--params-file config/archie_junior.yaml -p autostart:=false``; this process is its
lifecycle manager. It waits for ``~/get_state`` to answer (the node is up and its service
matched), then times ``~/change_state`` configure from the request to the response:

* **cold**: an empty numba cache folder (a fresh install), and **warm**: the same folder
  again once the cache is full;
* for this tree and for the baseline commit :data:`BASELINE` (the main branch before the
  cold-start change: it compiled in ``configure``; built in ``.cache/bench``) in the same
  run, interleaved, printed as ratios; the target is cold <= 2 s;
* with ``--install-paths`` also this tree installed as docs/INSTALL.md's other paths do:
  ``colcon build`` (the installed ``lib/ddmr_twin/twin_node``, what ``ros2 run`` starts)
  and ``pip install`` into a read-only folder (no cache beside the sources, no
  ``NUMBA_CACHE_DIR``, a fresh home folder).

For this tree a cold configure leaves a process compiling; the benchmark also reports when
the node said the compiled model was ready (after configure).

Usage: python bench/bench_startup.py [--rounds N] [--install-paths] [--json]
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time

import _baseline
import _common  # noqa: F401 - the ROS environment of the run

REPO = _common.REPO
NODE_ARGS = ['--ros-args', '--params-file', str(REPO / 'config' / 'archie_junior.yaml'),
             '-p', 'autostart:=false']
READY_TEXT = 'compiled model ready'
BASELINE = 'c6617235b199eb206c20931d5e918991baffea8b'     # compiled in configure (12-13 s)


class NodeRun:
    """One node process, its stderr collected by a thread."""

    def __init__(self, command: list, env: dict, cwd: str) -> None:
        self.lines = []
        self.ready_at = None
        self.process = subprocess.Popen(command, env=env, cwd=cwd, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.PIPE, text=True)
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        for line in self.process.stderr:
            self.lines.append(line.rstrip())
            if READY_TEXT in line and self.ready_at is None:
                self.ready_at = time.monotonic()

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.thread.join(timeout=5)


class Manager:
    """A lifecycle manager node in this process."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('startup_bench', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def clients(self):
        from lifecycle_msgs.srv import ChangeState, GetState
        return (self.node.create_client(GetState, '/ddmr_twin/get_state'),
                self.node.create_client(ChangeState, '/ddmr_twin/change_state'))

    def call(self, client, request, timeout: float, retry: float = 5.0):
        """Return (seconds to the first response, response); ask again each ``retry`` s."""
        start = time.monotonic()
        futures = []
        while time.monotonic() - start < timeout:
            futures.append(client.call_async(request))
            end = min(start + timeout, time.monotonic() + retry)
            while time.monotonic() < end:
                self.executor.spin_once(timeout_sec=0.01)
                done = [f for f in futures if f.done()]
                if done:
                    elapsed = time.monotonic() - start
                    for future in futures:
                        client.remove_pending_request(future)
                    return elapsed, done[0].result(), len(futures)
        raise RuntimeError(f'no response in {timeout} s')

    def configure_time(self, run: NodeRun, timeout: float = 120.0) -> dict:
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState, GetState
        get, change = self.clients()
        try:
            end = time.monotonic() + 60.0
            while not get.service_is_ready() and time.monotonic() < end:
                if run.process.poll() is not None:
                    raise RuntimeError('the node exited: ' + '\n'.join(run.lines[-5:]))
                self.executor.spin_once(timeout_sec=0.05)
            self.call(get, GetState.Request(), 30.0)       # matched both ways
            request = ChangeState.Request()
            request.transition.id = Transition.TRANSITION_CONFIGURE
            sent = time.monotonic()
            seconds, response, attempts = self.call(change, request, timeout)
            return {'configure_s': seconds, 'success': bool(response.success),
                    'attempts': attempts, 'sent': sent}
        finally:
            self.node.destroy_client(get)
            self.node.destroy_client(change)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def measure(manager: Manager, command: list, env: dict, cwd: str, wait_ready: bool) -> dict:
    """Start the node, time configure; with ``wait_ready`` wait for the compiled model."""
    run = NodeRun(command, env, cwd)
    try:
        result = manager.configure_time(run)
        if wait_ready:
            end = time.monotonic() + 300.0
            while run.ready_at is None and time.monotonic() < end \
                    and run.process.poll() is None \
                    and not any('compiling the model failed' in line or 'loading the compiled'
                                in line for line in run.lines):
                time.sleep(0.1)
            if run.ready_at is not None:
                result['compiled_ready_after_configure_s'] = run.ready_at - result['sent']
        result['python_served'] = any('plain-Python model serves' in line
                                      for line in run.lines)
        return result
    finally:
        run.stop()


def tree_env(tree: Path, cache: Path) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONUNBUFFERED='1')
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(tree),
                                                      os.environ.get('PYTHONPATH')]))
    return env


def venv_rounds(manager: Manager, rounds: int, scratch: Path) -> dict:
    """Cold and warm configure of this tree and of the baseline, interleaved by round."""
    baseline = _baseline.baseline_tree(BASELINE)
    sides = {'current': REPO}
    if baseline is not None:
        sides['baseline'] = baseline
    figures = {side: {'cold': [], 'warm': [], 'ready': []} for side in sides}
    node = [sys.executable, '-m', 'ddmr_twin', 'node', *NODE_ARGS]
    for index in range(rounds):
        order = list(sides.items())
        if index % 2:
            order.reverse()
        for side, tree in order:
            cache = scratch / f'{side}-{index}'
            env = tree_env(tree, cache)
            cold = measure(manager, node, env, str(tree), wait_ready=(side == 'current'))
            warm = measure(manager, node, env, str(tree), wait_ready=False)
            figures[side]['cold'].append(cold['configure_s'])
            figures[side]['warm'].append(warm['configure_s'])
            if 'compiled_ready_after_configure_s' in cold:
                figures[side]['ready'].append(cold['compiled_ready_after_configure_s'])
            print(f'  round {index + 1} {side:8s}: configure cold {cold["configure_s"]:6.2f} s'
                  f' (success {cold["success"]}, Python served {cold["python_served"]}), '
                  f'warm {warm["configure_s"]:5.2f} s', flush=True)
            shutil.rmtree(cache, ignore_errors=True)
    return figures


def install_paths(manager: Manager, scratch: Path) -> dict:
    """Measure this tree via colcon build and via pip into a read-only folder, cold and warm."""
    results = {}
    venv_bin = Path(sys.executable).parent
    # colcon build (a copy install, as on a robot), then the installed executable
    ws = scratch / 'ws'
    (ws / 'src').mkdir(parents=True)
    (ws / 'src' / 'ddmr_twin').symlink_to(REPO)
    env = dict(os.environ, PATH=f'{venv_bin}{os.pathsep}{os.environ["PATH"]}')
    env.pop('PYTHONPATH', None)
    subprocess.run(['colcon', 'build', '--base-paths', 'src'], cwd=ws, env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    site = next((ws / 'install' / 'ddmr_twin' / 'lib').glob('python3*/site-packages'))
    run_env = dict(env, PYTHONPATH=str(site), PYTHONUNBUFFERED='1',
                   AMENT_PREFIX_PATH=os.pathsep.join([str(ws / 'install' / 'ddmr_twin'),
                                                      os.environ['AMENT_PREFIX_PATH']]))
    run_env.pop('NUMBA_CACHE_DIR', None)        # the cache beside the installed sources
    command = [str(ws / 'install' / 'ddmr_twin' / 'lib' / 'ddmr_twin' / 'twin_node'),
               *NODE_ARGS]
    cold = measure(manager, command, run_env, str(ws), wait_ready=True)
    warm = measure(manager, command, run_env, str(ws), wait_ready=False)
    results['colcon'] = {'cold': cold, 'warm': warm}
    # pip install into a folder that is then made read-only; a fresh, writable home
    target = scratch / 'site'
    source = scratch / 'source'         # a copy: pip's build folder stays out of the tree
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(
        '.git', '.venv', '.cache', 'build', 'install', 'log', '__pycache__', '*.egg-info'))
    subprocess.run([sys.executable, '-m', 'pip', 'install', '-q', '--no-deps', '--target',
                    str(target), str(source)], check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, env=dict(os.environ, PIP_NO_WARN_CONFLICTS='1'))
    home = scratch / 'home'
    home.mkdir()
    subprocess.run(['chmod', '-R', 'a-w', str(target)], check=True)
    pip_env = dict(os.environ, PYTHONPATH=str(target), HOME=str(home), PYTHONUNBUFFERED='1')
    pip_env.pop('NUMBA_CACHE_DIR', None)
    command = [sys.executable, '-m', 'ddmr_twin', 'node', *NODE_ARGS]
    cold = measure(manager, command, pip_env, str(home), wait_ready=True)
    warm = measure(manager, command, pip_env, str(home), wait_ready=False)
    results['pip_read_only'] = {'cold': cold, 'warm': warm}
    subprocess.run(['chmod', '-R', 'u+w', str(target)], check=True)
    return results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--rounds', type=int, default=3, help='interleaved rounds (3)')
    parser.add_argument('--install-paths', action='store_true',
                        help='also colcon build and a read-only pip install (this tree)')
    parser.add_argument('--json', action='store_true', help='print the figures as JSON')
    args = parser.parse_args(argv)
    scratch = Path(tempfile.mkdtemp(prefix='ddmr_twin_startup.'))
    manager = Manager()
    try:
        print('start-up benchmark: lifecycle configure of the node (Archie Junior, sim), '
              'this tree against the baseline commit, cold and warm numba cache', flush=True)
        figures = venv_rounds(manager, args.rounds, scratch)
        paths = install_paths(manager, scratch) if args.install_paths else {}
    finally:
        manager.close()
        shutil.rmtree(scratch, ignore_errors=True)
    summary = {}
    for side, values in figures.items():
        summary[side] = {kind: statistics.median(v) for kind, v in values.items() if v}
    if 'baseline' in summary:
        summary['ratio_cold'] = summary['current']['cold'] / summary['baseline']['cold']
        summary['ratio_warm'] = summary['current']['warm'] / summary['baseline']['warm']
    if args.json:
        print(json.dumps({'rounds': figures, 'medians': summary, 'install_paths': paths},
                         indent=2, default=str))
        return 0
    current = summary['current']
    print(f'  this tree: configure cold {current["cold"]:.2f} s (target <= 2 s), warm '
          f'{current["warm"]:.2f} s; compiled model ready '
          f'{current.get("ready", float("nan")):.1f} s after configure (medians)')
    if 'baseline' in summary:
        base = summary['baseline']
        print(f'  baseline {BASELINE[:7]}: configure cold {base["cold"]:.2f} '
              f's, warm {base["warm"]:.2f} s')
        print(f'  ratio this / baseline: cold {summary["ratio_cold"]:.3f}, warm '
              f'{summary["ratio_warm"]:.3f}')
    for name, result in paths.items():
        print(f'  {name}: configure cold {result["cold"]["configure_s"]:.2f} s (Python served '
              f'{result["cold"]["python_served"]}, compiled ready '
              f'{result["cold"].get("compiled_ready_after_configure_s", float("nan")):.1f} s '
              f'later), warm {result["warm"]["configure_s"]:.2f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
