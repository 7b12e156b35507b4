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
What the node benchmarks share: the environment of every rclpy run and CPU time from /proc.

Importing this module sets, for this process and the subprocesses it starts:
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (DDS discovery stays on this machine), a
``ROS_DOMAIN_ID`` of the run's own unless one is set, ``AMENT_PREFIX_PATH`` (the venv, for
the PyPI ROS wheels) unless set, and the repository on ``PYTHONPATH`` and ``sys.path``.
"""

import os
from pathlib import Path
import sys
import time

REPO = Path(__file__).resolve().parents[1]
CLOCK_TICKS = os.sysconf('SC_CLK_TCK')

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(70 + os.getpid() % 30))
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
os.environ['PYTHONPATH'] = os.pathsep.join(filter(None, [str(REPO),
                                                         os.environ.get('PYTHONPATH')]))
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def cpu_seconds(pid: int, tid: int | None = None) -> float:
    """Return utime + stime [s] of a process (all its threads) or of one of its threads."""
    path = f'/proc/{pid}/stat' if tid is None else f'/proc/{pid}/task/{tid}/stat'
    with open(path) as stream:
        fields = stream.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def thread_seconds(pid: int) -> dict:
    """Return {OS thread name: utime + stime [s]} of a process's threads (names summed)."""
    times = {}
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            with open(f'/proc/{pid}/task/{tid}/comm') as stream:
                name = stream.read().strip()
            seconds = cpu_seconds(pid, int(tid))
        except OSError:
            continue            # a thread that ended meanwhile
        times[name] = times.get(name, 0.0) + seconds
    return times


def stop_node_process(executor, node, context, process) -> None:
    """
    End a node benchmark: this process's executor, node and rclpy context, then the node.

    The node process gets SIGINT (its clean shutdown: zero set-points, closed bag) and is
    killed when it has not exited 10 s later.
    """
    import signal
    import subprocess
    import rclpy
    executor.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        process.kill()


def send_commands(node, executor, publisher, start: float, duration: float) -> None:
    """
    Publish the benchmarks' cmd_vel from ``start`` for ``duration`` [s], spinning ``executor``.

    TwistStamped at 50 Hz, stamped with ``node``'s clock: linear.x 0.1 / 0.05 m/s every
    other second, angular.z +-0.05 rad/s every other half second (monotonic seconds).
    """
    from geometry_msgs.msg import TwistStamped
    next_send = start
    while time.monotonic() - start < duration:
        now = time.monotonic()
        if now >= next_send:
            message = TwistStamped()
            message.header.stamp = node.get_clock().now().to_msg()
            message.twist.linear.x = 0.1 if int(now - start) % 2 == 0 else 0.05
            message.twist.angular.z = 0.05 if int(2 * (now - start)) % 2 == 0 else -0.05
            publisher.publish(message)
            next_send += 1.0 / 50.0
        executor.spin_once(timeout_sec=0.002)
