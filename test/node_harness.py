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
Shared set-up of the node tests: an isolated ROS environment and an in-process harness.

Importing this module sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a
``ROS_DOMAIN_ID`` of this test session (70-99, from the process id) before rclpy starts, and
``subprocess_env()`` passes the same to the nodes started as users start them.
:class:`RosSession` (an rclpy context, its executor and a client node) and
:func:`spin_until` are what the fixtures of ``conftest.py`` hand to the tests.
"""

import gc
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

REPO = Path(__file__).resolve().parents[1]
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_DOMAIN_ID'] = str(70 + os.getpid() % 30)
os.environ.setdefault('NUMBA_CACHE_DIR', str(REPO / '.cache' / 'numba'))
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
os.environ.setdefault('ROS_LOG_DIR', str(REPO / '.cache' / 'ros_log'))

import rclpy  # noqa: E402 - the environment above must be set first
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

STARTUP_TIMEOUT = 60.0          # [s] numba may compile the model on a cold cache


def subprocess_env() -> dict:
    """Return the environment of a node subprocess: this session's domain, the source tree."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(REPO), env.get('PYTHONPATH')]))
    env['PYTHONUNBUFFERED'] = '1'
    return env


def start_node_process(*ros_args: str) -> subprocess.Popen:
    """``python -m ddmr_twin node --ros-args ...`` as a user starts it."""
    return subprocess.Popen([sys.executable, '-m', 'ddmr_twin', 'node', '--ros-args',
                             *ros_args], cwd=REPO, env=subprocess_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def stop_process(process: subprocess.Popen, timeout: float = 15.0) -> tuple:
    """SIGINT (as Ctrl-C), then kill after ``timeout`` [s]; return (status, stdout, stderr)."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
    return process.returncode, out, err


def spin_until(executor, predicate, timeout: float, step: float = 0.01,
               alive=lambda: True) -> bool:
    """
    Spin ``executor`` until ``predicate()`` or ``timeout`` [s] of wall time; return it.

    ``alive()`` false ends the wait early (a node process that exited answers nothing more).
    """
    end = time.monotonic() + timeout
    while time.monotonic() < end and alive():
        if predicate():
            return True
        executor.spin_once(timeout_sec=step)
    return predicate()


class RosSession:
    """An rclpy context of its own with a client node in a SingleThreadedExecutor."""

    def __init__(self, name: str = 'test_client', args: list | None = None,
                 namespace: str = '') -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=args)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.client = rclpy.create_node(name, namespace=namespace, context=self.context)
        self.executor.add_node(self.client)
        self.nodes: list = []
        self.messages: dict = {}
        self.alive = lambda: True       # e.g. a node process: false ends spin_until early

    def add_node(self, node):
        """Spin ``node`` in this session's executor; it is destroyed with the session."""
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def subscribe(self, topic: str, message_type, qos=50) -> list:
        """Keep every message on ``topic`` in ``messages[topic]``; return that list."""
        received = self.messages.setdefault(topic, [])
        self.client.create_subscription(message_type, topic, received.append, qos)
        return received

    def last(self, topic: str):
        """Return the last message on ``topic``, None before the first."""
        received = self.messages.get(topic)
        return received[-1] if received else None

    def spin_until(self, predicate, timeout: float, step: float = 0.01) -> bool:
        return spin_until(self.executor, predicate, timeout, step, self.alive)

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds``, taking every callback that becomes ready meanwhile."""
        end = time.monotonic() + seconds
        while (remaining := end - time.monotonic()) > 0.0:
            self.executor.spin_once(timeout_sec=min(remaining, 0.01))

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        for node in self.nodes:
            node.destroy_node()
        self.client.destroy_node()
        rclpy.try_shutdown(context=self.context)


def overrides(**values) -> list:
    """Parameter overrides from keyword arguments (``__`` stands for ``.``)."""
    return [Parameter(name.replace('__', '.'), value=value) for name, value in values.items()]


class Recorder:
    """Keeps every message of the subscribed topics, with the receive time."""

    def __init__(self) -> None:
        self.messages: dict = {}

    def callback(self, topic: str):
        def store(message):
            self.messages.setdefault(topic, []).append(message)
        return store

    def last(self, topic: str):
        return self.messages.get(topic, [None])[-1]

    def clear(self) -> None:
        self.messages = {}


class Harness:
    """A TwinNode and a test node in one executor, with their own rclpy context."""

    def __init__(self, parameters: list, namespace: str = '', topics: dict | None = None,
                 start: bool = True) -> None:
        from geometry_msgs.msg import TwistStamped
        from ddmr_twin.twin_node import TwinNode
        # the node runs in pytest's process, whose heap holds what every earlier test left:
        # a full garbage collection there took up to 0.2 s here, with the GIL held, which
        # stalls the node's threads as a node process of its own never is. Collect now and
        # freeze the survivors, so that collections during the test see only its objects.
        gc.collect()
        gc.freeze()
        self.session = RosSession('test_driver', namespace=namespace)
        self.context, self.executor = self.session.context, self.session.executor
        self.client = self.session.client
        self.node = self.session.add_node(TwinNode(namespace=namespace, context=self.context,
                                                   parameter_overrides=parameters))
        self.recorder = Recorder()
        self.cmd_vel = self.client.create_publisher(TwistStamped, 'cmd_vel', 10)
        for name, message_type in (topics or {}).items():
            self.client.create_subscription(message_type, name, self.recorder.callback(name),
                                            100)
        self.started = self.node.startup() if start else False

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds``, taking every callback that becomes ready meanwhile."""
        self.session.spin_for(seconds)

    def spin_until(self, predicate, timeout: float) -> bool:
        return self.session.spin_until(predicate, timeout)

    def send(self, linear: float, angular: float, stamp_ns: int | None = None) -> None:
        from geometry_msgs.msg import TwistStamped
        message = TwistStamped()
        now = self.client.get_clock().now().nanoseconds if stamp_ns is None else stamp_ns
        message.header.stamp.sec = now // 1_000_000_000
        message.header.stamp.nanosec = now % 1_000_000_000
        message.twist.linear.x = float(linear)
        message.twist.angular.z = float(angular)
        self.cmd_vel.publish(message)

    def _drive_until(self, linear: float, angular: float, done, rate: float) -> None:
        """Publish the command at ``rate`` while spinning, until ``done()``."""
        next_send = 0.0
        while not done():
            if time.monotonic() >= next_send:
                self.send(linear, angular)
                next_send = time.monotonic() + 1.0 / rate
            self.executor.spin_once(timeout_sec=0.005)

    def drive(self, linear: float, angular: float, seconds: float, rate: float = 20.0) -> None:
        """Publish the command at ``rate`` for ``seconds`` while spinning."""
        end = time.monotonic() + seconds
        self._drive_until(linear, angular, lambda: time.monotonic() >= end, rate)

    def drive_until(self, linear: float, angular: float, done, timeout: float,
                    rate: float = 20.0) -> bool:
        """Publish the command at ``rate`` until ``done()`` or ``timeout`` [s] of wall time."""
        end = time.monotonic() + timeout
        self._drive_until(linear, angular, lambda: done() or time.monotonic() >= end, rate)
        return done()

    def drive_recorded(self, linear: float, angular: float, seconds: float,
                       rate: float = 20.0) -> bool:
        """
        Publish the command at ``rate`` until the recorded odom spans ``seconds``.

        ``seconds`` count on the node's clock from the first command to the stamp of the last
        odom message received, not in wall time: on a loaded machine the executor that records
        can fall behind the node, and a wall-time drive would then look at older messages.
        Returns False when that is not reached within ``3 seconds + 10 s`` of wall time.
        """
        target_ns = self.node.now_ns() + int(seconds * 1e9)
        deadline = time.monotonic() + 3.0 * seconds + 10.0
        self._drive_until(linear, angular, lambda: self.recorded_since('odom', target_ns) or
                          time.monotonic() >= deadline, rate)
        return self.recorded_since('odom', target_ns)

    def recorded_since(self, topic: str, since_ns: int) -> bool:
        """Return True when the last message on ``topic`` is stamped ``since_ns`` or later."""
        last = self.recorder.last(topic)
        return last is not None and stamp_ns(last) >= since_ns

    def wait_recorded(self, topic: str = 'odom', timeout: float = 5.0) -> bool:
        """
        Spin until ``topic`` was recorded with a stamp from 50 ms before now or later.

        On a loaded machine the recording executor can fall behind the node: this waits for
        it to catch up with what the node publishes now.
        """
        since_ns = self.node.now_ns() - 50_000_000
        return self.spin_until(lambda: self.recorded_since(topic, since_ns), timeout)

    def wait_for_subscriber(self, timeout: float = 10.0) -> bool:
        return self.spin_until(lambda: self.cmd_vel.get_subscription_count() > 0, timeout)

    def close(self) -> None:
        self.session.close()
        gc.unfreeze()                   # what the test left is collected again from now on


def stamp_seconds(message) -> float:
    return message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec


def stamp_ns(message) -> int:
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def yaw_of(orientation) -> float:
    return 2.0 * math.atan2(orientation.z, orientation.w)
