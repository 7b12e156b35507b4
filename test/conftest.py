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
Fixtures shared by the test files.

* ``run_cli``: the command line run in this process;
* ``ros``: an rclpy context of the test's own, its executor and a client node
  (:class:`node_harness.RosSession`: ``spin_until``, ``spin_for``, ``subscribe``), shut down
  after the test;
* ``node_process``: start ``python -m ddmr_twin node --ros-args ...`` as a user does; every
  process it started is stopped (SIGINT, then kill) after the test, and a failing test's
  report ends with what the nodes printed on stderr;
* ``private_netns``: skip unless the test runs in the private network namespace of
  ``tools/in-private-netns`` (python-can's ``udp_multicast`` bus must not leave the machine).

``node_harness`` (imported by the ROS fixtures only) sets the DDS environment before rclpy
loads, so the tests that need no ROS never import it.
"""

import os
import subprocess
import sys

import pytest

NETNS = os.environ.get('DDMR_TWIN_NETNS') == '1'


class Run:
    """What a command returned and printed."""

    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.fixture
def run_cli(capsys):
    """Run ``python -m ddmr_twin ...`` in-process (the same guard as the console entry)."""
    from ddmr_twin.cli import main

    def run(*args):
        capsys.readouterr()
        code = main([str(a) for a in args])
        out, err = capsys.readouterr()
        return Run(code, out, err)
    return run


@pytest.fixture
def private_netns():
    """Skip the test outside the private network namespace (``tools/in-private-netns``)."""
    if not NETNS:
        pytest.skip('udp_multicast only inside a private network namespace '
                    '(tools/in-private-netns): its frames would leave the machine')


@pytest.fixture
def ros():
    """Yield an rclpy context of the test's own with a client node in an executor."""
    from node_harness import RosSession
    session = RosSession()
    yield session
    session.close()


@pytest.fixture
def node_process(request):
    """
    Return ``start(*ros_args, env=None, stdout=PIPE)``: a node process as a user starts it.

    With the ``ros`` fixture, ``ros.spin_until`` ends early once the last process started
    has exited. After the test each process still running gets SIGINT (then kill);
    ``process.finish()`` does that at once and returns (status, stdout, stderr),
    ``process.stderr_text()`` what it printed; a failed test's report shows that for every
    process.
    """
    from node_harness import REPO, stop_process, subprocess_env
    ros = request.getfixturevalue('ros') if 'ros' in request.fixturenames else None
    started = []

    def start(*ros_args, env=None, stdout=subprocess.PIPE):
        process = subprocess.Popen(
            [sys.executable, '-m', 'ddmr_twin', 'node', '--ros-args', *ros_args], cwd=REPO,
            env=env or subprocess_env(), stdout=stdout, stderr=subprocess.PIPE, text=True)
        process.result = None

        def finish(timeout=15.0):
            """Stop the process (if running) once; return (status, stdout, stderr)."""
            if process.result is None:
                process.result = stop_process(process, timeout)
            return process.result
        process.finish = finish
        process.stderr_text = lambda: finish()[2] or ''
        started.append(process)
        if ros is not None:
            ros.alive = lambda: process.poll() is None
        return process
    yield start
    for process in started:
        process.finish()
    report = getattr(request.node, 'rep_call', None)
    if report is not None and report.failed:
        for process in started:
            report.sections.append((f'node process {process.args[4:]} stderr',
                                    process.stderr_text()))


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    """Keep each phase's report on the test item (``node_process`` reads the call's)."""
    report = yield
    setattr(item, f'rep_{report.when}', report)
    return report
