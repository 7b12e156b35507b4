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
The compiled model ahead of use: ``python -m ddmr_twin compile``, and the node's cold start.

numba compiles the model's kernels on first use and keeps them in its cache (see
:mod:`ddmr_twin.model._jit`); a cold cache costs 10-30 s of compiling. Two ways keep that
out of the user's path:

* **At set-up time.** ``python -m ddmr_twin compile`` compiles every kernel the node and
  the offline commands call, with the arguments they call them with, into the cache the
  runtime then finds. ``make venv`` runs it (and ``make colcon-test`` after its
  ``colcon build``); after a ``colcon build`` or a ``pip install`` a user may run it
  (``ros2 run ddmr_twin ddmr_twin compile``).
* **At the node's start** (:class:`NodeKernels`). When ``configure`` finds a kernel the node
  needs missing from the cache, it does not compile it: the node's entry points are
  switched to their plain-Python twins (:func:`~ddmr_twin.model._jit.python_twin`, the
  same equations; the 1 kHz physics tick then costs about 0.15 ms instead of 10 us), a
  separate, lower-priority process (``python -m ddmr_twin.precompile --node``) compiles
  them into the cache, and ``configure`` returns at once. When that process has finished,
  a thread of the node loads the compiled kernels from the cache and puts them back; each
  entry point is swapped between two calls, so the physics swaps on a tick boundary.
  Where the cache cannot be written at all, numba's code lands in a private temporary
  folder (:data:`~ddmr_twin.model._jit.FALLBACK_CACHE`): the node still starts at once and
  swaps when its compiler is done, and the next start after a reboot compiles again in the
  background.

Both compile with a fixed ``PYTHONHASHSEED`` (:data:`COMPILE_HASH_SEED`): numba's
machine code for the same source differs with the hash seed of the compiling process, by up
to 1.5x in speed.
"""

from __future__ import annotations

import argparse
import importlib
import os
import subprocess
import sys
import threading
import time
from typing import Callable

# The node's entry points into compiled code, called from Python at run time: (module,
# attribute). A module attribute that is a module (``k``: the kernels) is replaced whole.
NODE_ENTRY_POINTS = (
    ('ddmr_twin.drive.sim', 'physics_tick'),
    ('ddmr_twin.model.forward', 'k'),
    ('ddmr_twin.model.inverse', 'k'),
    ('ddmr_twin.control.wheel_controller', 'pi_step'),
)
# numba's output depends on Python's string hashing (the order of sets in its passes): the
# same kernels compiled in two processes ran 0.26 or 0.41 s for the same forward run, and a
# seed gives the same code every time (seed 0: the fast one, on x86-64 with numba 0.68).
# The compile step and the node's compiler run with this seed, so an install gets the
# same, measured code instead of a draw.
COMPILE_HASH_SEED = '0'
NOTICE = 'compiling the model with numba (once per install and model version; up to about ' \
    '30 s)'


def node_functions() -> list:
    """Return the compiled functions the node calls from Python (its cold-start check)."""
    from ddmr_twin.model import kernels as k
    sim = importlib.import_module('ddmr_twin.drive.sim')
    wheel = importlib.import_module('ddmr_twin.control.wheel_controller')
    return [sim.physics_tick, k.forward_step, k.forward_rhs, k.inverse_sample,
            k._kinematic_rates, wheel.pi_step]


def warm_node(robot=None) -> None:
    """Make every call the node's ``configure`` and its run time make into compiled code."""
    from ddmr_twin.config import load_robot
    from ddmr_twin.control.estimator import warm_up_force_model
    from ddmr_twin.control.wheel_controller import PIController, wheel_controller_gains
    from ddmr_twin.drive.sim import SimDrive
    robot = robot if robot is not None else load_robot('archie_junior')
    drive = SimDrive(robot, threaded=False)
    drive.open()                                # the physics tick, a step, a sample
    drive.advance(2)
    drive.read()
    drive.close()
    controller = PIController(wheel_controller_gains(robot, 10.0, 1.0), 100.0)
    controller.update(1.0, 0.0, 1e-3)
    warm_up_force_model(robot)                  # the force model (inverse, online)


def warm_offline() -> None:
    """Make the calls of ``simulate``, ``trajectory``, ``study`` and ``calibrate``."""
    import numpy as np

    from ddmr_twin.config import load_robot
    from ddmr_twin.model import (constant_motion, initial_state, inverse_dynamics,
                                 inverse_summary_batch, pack, simulate, simulate_batch,
                                 simulate_caster_rig, spin)
    robot = load_robot('archie_junior')
    simulate(robot, (1.0, 1.0), 0.01, record_every=10)
    simulate(robot, (1.0, 1.0), 0.01, record_every=1, caster_angles=(0.3, 0.3))
    simulate_batch([robot, robot], np.array([(1.0, 1.0), (2.0, 2.0)]), 0.01,
                   x0s=np.stack([initial_state(0.0, 0.3, 0.3)] * 2))
    inverse_dynamics(robot, constant_motion(0.1, 0.01, 0.01), record_every=1)
    inverse_summary_batch(pack(robot)[None, :], spin(duration=0.01))
    simulate_caster_rig(500.0, 0.05, duration=0.01)             # study caster-rig


def compile_all(node_only: bool = False) -> bool:
    """Compile (or load) what the node, and unless ``node_only`` the commands, call."""
    from ddmr_twin.model._jit import compile_notice
    with compile_notice('', stream=_Discard()) as watch:
        warm_node()
        if not node_only:
            warm_offline()
    return watch.compiled


class _Discard:

    def write(self, text: str) -> None:
        pass

    def flush(self) -> None:
        pass


# --- the node's cold start ---------------------------------------------------------------
class NodeKernels:
    """
    The node's compiled kernels, or their plain-Python twins while a process compiles them.

    One per process (:meth:`ensure`): every node of the process shares the kernels.
    """

    _instance = None
    _lock = threading.Lock()

    def __init__(self, log: Callable[[str], None]) -> None:
        self.log = log
        self.process = None
        self.thread = None
        self.serving = 'compiled'       # or 'python' until the compiled kernels are back
        self.started = time.monotonic()
        self._saved = {}
        self._functions = []
        self.ready = threading.Event()

    @classmethod
    def ensure(cls, log: Callable[[str], None] = print) -> 'NodeKernels':
        """Return the process's kernels; on a cold cache switch to Python and compile."""
        with cls._lock:
            if cls._instance is None:
                cls._instance = cls(log)
                cls._instance._start()
            return cls._instance

    def _start(self) -> None:
        from ddmr_twin.model._jit import HAVE_NUMBA, is_cached
        self._functions = node_functions() if HAVE_NUMBA else []
        if all(is_cached(f) for f in self._functions):
            self.ready.set()
            return
        self._use_python()
        env = dict(os.environ, PYTHONHASHSEED=COMPILE_HASH_SEED)
        import numba
        if numba.config.CACHE_DIR:
            env['NUMBA_CACHE_DIR'] = numba.config.CACHE_DIR
        self.process = subprocess.Popen(
            [sys.executable, '-m', 'ddmr_twin.precompile', '--node', '--nice', '--parent',
             str(os.getpid())], env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, text=True)
        self.log(f'numba: the compiled model is not in the cache (first start after an '
                 f'install or a model change); process {self.process.pid} compiles it, the '
                 'plain-Python model serves until it is ready')
        self.thread = threading.Thread(target=self._wait, name='ddmr_twin_compile',
                                       daemon=True)
        self.thread.start()

    def _use_python(self) -> None:
        from ddmr_twin.model._jit import python_module, python_twin
        import types
        for module_name, attribute in NODE_ENTRY_POINTS:
            module = importlib.import_module(module_name)
            value = getattr(module, attribute)
            self._saved[(module_name, attribute)] = value
            twin = python_module(value) if isinstance(value, types.ModuleType) \
                else python_twin(value)
            setattr(module, attribute, twin)
        self.serving = 'python'

    def _wait(self) -> None:
        _, errors = self.process.communicate()
        status = self.process.returncode
        if status != 0:
            last = (errors or '').strip().splitlines()[-1:] or ['']
            self.log(f'numba: compiling the model failed (exit status {status}: {last[0]}); '
                     'the plain-Python model keeps serving')
            return
        # load from the cache here, in this thread, before any entry point is swapped
        for function in self._functions:
            try:
                _load_cached(function)
            except Exception as err:  # noqa: B902 - keep serving Python on any failure
                self.log(f'numba: loading the compiled model failed ({err}); the '
                         'plain-Python model keeps serving')
                return
        for (module_name, attribute), value in self._saved.items():
            setattr(sys.modules[module_name], attribute, value)
        self.serving = 'compiled'
        self.ready.set()
        self.log(f'numba: compiled model ready after {time.monotonic() - self.started:.1f} s; '
                 'switched from the plain-Python model')

    def stop(self) -> None:
        """End the compiling process (tests); the Python kernels keep serving."""
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def _load_cached(function) -> None:
    """Load every cached overload of ``function`` (its cache index) into this process."""
    index = function._cache._cache_file._load_index()
    magic = function.targetctx.codegen().magic_tuple()
    for key in index:
        if key[1] == magic and key[0] not in function.overloads:
            function.compile(key[0])


def _exit_with_parent(parent: int) -> None:
    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(3)
            time.sleep(0.5)
    threading.Thread(target=watch, name='parent_watch', daemon=True).start()


def main(argv: list | None = None) -> int:
    """``python -m ddmr_twin compile``: fill the compile cache; one line says what it did."""
    from ddmr_twin.arguments import ArgumentParser, integer
    parser = ArgumentParser(
        prog='python -m ddmr_twin compile',
        description='Compile the model kernels that the node and the commands use into '
                    "numba's cache (an install's set-up step; later starts load them).")
    parser.add_argument('--node', action='store_true', help="only the node's kernels")
    parser.add_argument('--parent', type=integer(at_least=1, at_most=2 ** 31 - 1), default=0,
                        help=argparse.SUPPRESS)
    parser.add_argument('--nice', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if os.environ.get('PYTHONHASHSEED') != COMPILE_HASH_SEED:
        # the seed takes effect at interpreter start: run this command again under it
        sys.stdout.flush()
        env = dict(os.environ, PYTHONHASHSEED=COMPILE_HASH_SEED)
        os.execve(sys.executable, [sys.executable, '-m', 'ddmr_twin.precompile',
                                   *(sys.argv[1:] if argv is None else argv)], env)
    if args.parent:
        _exit_with_parent(args.parent)
    if args.nice:
        try:
            os.nice(10)                 # the node's physics thread comes first
        except OSError:
            pass
    from ddmr_twin.model._jit import HAVE_NUMBA
    if not HAVE_NUMBA:
        if not args.parent:
            print('compile: numba is not installed; the model runs as plain Python')
        return 0
    start = time.monotonic()
    compiled = compile_all(node_only=args.node)
    if not args.parent:
        import numba
        where = numba.config.CACHE_DIR or "numba's default (beside the sources)"
        what = 'compiled' if compiled else 'already in the cache:'
        print(f'compile: {what} the model kernels in {time.monotonic() - start:.1f} s '
              f'(cache: {where})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
