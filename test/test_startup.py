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
A fresh install: the first configure does not wait for numba, the commands need no exports.

* A node process started on an empty compile cache answers ``configure`` while the
  process it started to compile the model is still at work (the plain-Python kernels
  serve), drives on them, and its compiler ends with it.
* The plain-Python twins swap to the compiled kernels between two physics ticks, and the
  run matches a compiled run.
* After the install step (``python -m ddmr_twin compile``) the commands load and never
  compile; a compile says so on one line.
* Without ``AMENT_PREFIX_PATH`` the venv's interpreter prefix serves as the ament prefix;
  a folder a failed command created is removed again.
"""

import os
import re
import subprocess
import sys
import time

from nav_msgs.msg import Odometry
import numpy as np

from node_harness import REPO, subprocess_env  # noqa: I100
from test_node_lifecycle import LifecycleManager  # noqa: I100

from ddmr_twin.model import _jit  # noqa: I100

COMPILER = re.compile(r'process (\d+) compiles it')


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (ended, not yet reaped by the node) counts as ended
    with open(f'/proc/{pid}/stat') as stream:
        return stream.read().rsplit(')', 1)[1].split()[0] != 'Z'


def test_cold_cache_node_answers_configure_while_its_compiler_works(tmp_path, ros, node_process):
    env = dict(subprocess_env(), NUMBA_CACHE_DIR=str(tmp_path / 'numba'))
    namespace = '/cold_start'
    process = node_process('--params-file', str(REPO / 'config' / 'archie_junior.yaml'), '-p',
                           'autostart:=false', '-r', f'__ns:={namespace}', env=env,
                           stdout=subprocess.DEVNULL)
    odom = ros.subscribe(f'{namespace}/odom', Odometry, 10)
    compiler = None
    compiling_at_response = None
    try:
        manager = LifecycleManager(ros.client, ros.spin_until, f'{namespace}/ddmr_twin', 5.0)
        assert manager.state() == 'unconfigured'
        assert manager.set('configure')
        # the response came while the compiler was still at work: configure did not wait
        cache_index = list((tmp_path / 'numba').rglob('sim.physics_tick-*.nbi'))
        compiling_at_response = not cache_index
        assert manager.set('activate')
        assert ros.spin_until(lambda: len(odom) >= 5, 10.0), 'no odom on the Python kernels'
        assert manager.set('shutdown')
        process.wait(timeout=15.0)
    finally:
        err = process.stderr_text()
        match = COMPILER.search(err)
        if match is not None:
            compiler = int(match.group(1))
            end = time.monotonic() + 10.0       # it notices its parent is gone (0.5 s)
            while _alive(compiler) and time.monotonic() < end:
                time.sleep(0.1)
    assert 'the plain-Python model serves until it is ready' in err, err
    assert compiler is not None and compiling_at_response, err
    assert not _alive(compiler), 'the compiling process outlived the node'


def test_python_twins_swap_to_compiled_kernels_between_ticks():
    from ddmr_twin.config import load_robot
    from ddmr_twin.drive import sim
    from ddmr_twin.model import forward, inverse
    from ddmr_twin.precompile import NodeKernels
    robot = load_robot('archie_junior')
    reference = sim.SimDrive(robot, threaded=False)
    reference.open()
    reference.set_wheel_velocities(2.0, 1.0)
    reference.advance(400)
    compiled_tick, compiled_kernels = sim.physics_tick, forward.k
    kernels = NodeKernels(log=lambda text: None)
    kernels._functions = [sim.physics_tick]
    try:
        kernels._use_python()
        assert sim.physics_tick is not compiled_tick and not _jit.is_compiled(sim.physics_tick)
        assert inverse.k is forward.k is not compiled_kernels
        drive = sim.SimDrive(robot, threaded=False)
        drive.open()                            # on the twins: nothing compiled or loaded
        drive.set_wheel_velocities(2.0, 1.0)
        drive.advance(200)
        # the compiler of a warm cache: loads and exits; then the thread swaps back
        kernels.process = subprocess.Popen(
            [sys.executable, '-m', 'ddmr_twin.precompile', '--node', '--parent',
             str(os.getpid())], env=subprocess_env(), stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, text=True)
        kernels._wait()
        assert kernels.serving == 'compiled' and sim.physics_tick is compiled_tick
        assert forward.k is compiled_kernels
        drive.advance(200)
    finally:
        for (module, attribute), value in kernels._saved.items():
            setattr(sys.modules[module], attribute, value)
        kernels.stop()
    # same equations, strict order vs the compiled floating point (FASTMATH): last bits
    state, expected = drive.read().ground_truth, reference.read().ground_truth
    assert np.allclose([state.x, state.y, state.yaw, state.forward_speed, state.yaw_rate],
                       [expected.x, expected.y, expected.yaw, expected.forward_speed,
                        expected.yaw_rate], rtol=1e-9, atol=1e-12)
    assert state.x > 0.001


def test_commands_load_after_the_install_step_and_say_when_they_compile(tmp_path):
    env = subprocess_env()
    run = subprocess.run([sys.executable, '-m', 'ddmr_twin', 'compile'], env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0 and run.stdout.startswith('compile: '), run.stderr
    run = subprocess.run([sys.executable, '-m', 'ddmr_twin', 'simulate', '--robot',
                          'archie_junior', '--wheel-torques', '300,300', '--duration', '0.5'],
                         env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and 'final pose' in run.stdout, run.stderr
    assert 'compiling' not in run.stderr, run.stderr

    # a function no cache holds compiles, and says so once
    @_jit.njit(cache=False)
    def fresh(x):
        return 2.0 * x + 1.0

    @_jit.njit(cache=False)
    def other(x):
        return fresh(x) - 1.0

    from io import StringIO
    stream = StringIO()
    with _jit.compile_notice('simulate: compiling the model', stream) as notice:
        assert other(1.5) == 3.0
    if _jit.HAVE_NUMBA:
        assert notice.compiled and stream.getvalue() == 'simulate: compiling the model\n'
    with _jit.compile_notice('again', stream) as notice:
        assert other(2.5) == 5.0                    # compiled: no word
    assert not notice.compiled


def test_no_exported_ament_prefix_and_no_folder_left_by_a_failure(tmp_path):
    import ddmr_twin.calibration.synthetic as syn
    from ddmr_twin.config import load_robot
    commands = syn.command_series(syn.mixed_profile(seed=3, duration=4.0, turning=True))
    drive = syn.synthesize(load_robot('nico_bot'), commands, seed=7)
    bag = syn.write_joint_state_bag(tmp_path, 'short', drive.log)
    env = {k: v for k, v in subprocess_env().items() if k != 'AMENT_PREFIX_PATH'}
    out = tmp_path / 'out'
    run = subprocess.run([sys.executable, '-m', 'ddmr_twin', 'replay', str(bag), '--robot',
                          'nico_bot', '--out', str(out)], env=env, capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert list(out.glob('*.mcap')), 'no bag written'
    # a command that fails after creating its output folder removes it (and only it)
    from ddmr_twin.arguments import run_guarded, will_create
    from ddmr_twin.errors import ModelError
    kept = tmp_path / 'existing'
    kept.mkdir()

    def failing(argv):
        target = kept / 'new' / 'deeper'
        will_create(target)
        target.mkdir(parents=True)
        (target / 'partial.csv').write_text('t,x\n')
        raise ModelError('diverged')
    assert run_guarded(failing, []) == 2
    assert kept.is_dir() and not (kept / 'new').exists()
