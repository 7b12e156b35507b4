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
The node under a lifecycle manager: autostart, transitions by service, inactive means deaf.

:class:`LifecycleManager` does what nav2's lifecycle manager (or
``ros2 lifecycle set``) does: ``lifecycle_msgs/srv/ChangeState`` and ``GetState`` on the
node's ``~/change_state`` and ``~/get_state``.
"""

import time

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav_msgs.msg import Odometry
from node_harness import Harness, overrides, STARTUP_TIMEOUT
from rclpy.executors import ExternalShutdownException

ACCELERATION = 0.1      # [m/s^2] linear.x.max_acceleration (Archie Junior's file value)
TRANSITIONS = {'configure': Transition.TRANSITION_CONFIGURE,
               'activate': Transition.TRANSITION_ACTIVATE,
               'deactivate': Transition.TRANSITION_DEACTIVATE,
               'cleanup': Transition.TRANSITION_CLEANUP}
ATTEMPT_TIMEOUT = 5.0   # [s] one response from a node process (it answers in < 0.5 s)


class LifecycleManager:
    """Drives ``node_name``'s transitions through its lifecycle services."""

    def __init__(self, node, spin_until, node_name: str = '/ddmr_twin',
                 attempt_timeout: float = STARTUP_TIMEOUT) -> None:
        self.spin_until = spin_until
        self.attempt_timeout = attempt_timeout
        self.change = node.create_client(ChangeState, f'{node_name}/change_state')
        self.get = node.create_client(GetState, f'{node_name}/get_state')

    def _call(self, client, request, timeout: float = STARTUP_TIMEOUT):
        """
        Call and wait for the response; ask again each ``attempt_timeout`` without one.

        A server in another process can drop a response (rmw_fastrtps issue 842): it waits
        the response writer's ``max_blocking_time`` for that writer to match the client's
        reader, which the client's ``service_is_ready`` does not see, then gives up with
        "client will not receive response". The request is repeated, as a lifecycle
        manager that retries does, and the first response to any of the requests is taken.
        The calls made here are idempotent or refused when repeated, except ``shutdown``
        (its process exits): once a response has come, the writer has matched this client's
        reader, and no later response is dropped. A node in this process shares the client's
        participant: one attempt, as a transition can take long there (a cold numba cache).
        """
        end = time.monotonic() + timeout
        assert self.spin_until(lambda: client.service_is_ready(), timeout), 'no service'
        futures = []
        try:
            while time.monotonic() < end:
                futures.append(client.call_async(request))
                attempt_end = min(end, time.monotonic() + self.attempt_timeout)
                if self.spin_until(lambda: any(f.done() for f in futures),
                                   attempt_end - time.monotonic()):
                    return next(f for f in futures if f.done()).result()
                assert time.monotonic() >= attempt_end, 'the spin ended early (node exited?)'
            raise AssertionError(f'no response in {timeout} s to {len(futures)} requests')
        finally:
            for future in futures:
                client.remove_pending_request(future)

    def state(self) -> str:
        return self._call(self.get, GetState.Request()).current_state.label

    def set(self, transition: str) -> bool:  # noqa: A003 - as `ros2 lifecycle set`
        """Request ``transition`` by id (as nav2 does); shutdown by label (any state)."""
        request = ChangeState.Request()
        if transition == 'shutdown':
            request.transition.label = 'shutdown'
        else:
            request.transition.id = TRANSITIONS[transition]
        return self._call(self.change, request).success


def _speed(h) -> float:
    return h.recorder.last('odom').twist.twist.linear.x


def test_lifecycle_manager_brings_the_node_up_and_down():
    h = Harness(overrides(robot_preset='nico_bot', autostart=False, cmd_vel_timeout=0.5,
                          linear__x__max_acceleration=ACCELERATION),
                topics={'odom': Odometry})
    node = h.node
    manager = LifecycleManager(h.client, h.spin_until)
    try:
        assert h.started, node.configure_error
        assert manager.state() == 'unconfigured' and node.drive is None
        assert not manager.set('activate')                  # invalid: refused, no crash
        assert manager.state() == 'unconfigured'
        assert manager.set('configure') and manager.state() == 'inactive'
        # inactive means deaf (the subscription exists, the commands are dropped)
        assert h.wait_for_subscriber()
        h.drive(0.3, 0.0, 0.3)
        assert node.gate.statistics.ignored_inactive > 0
        assert node.gate.statistics.accepted == 0
        assert manager.set('activate') and manager.state() == 'active'
        h.recorder.clear()
        h.spin_until(lambda: len(h.recorder.messages.get('odom', [])) > 10, 5.0)
        assert abs(_speed(h)) < 1e-3                        # nothing heard before applies
        h.drive(0.3, 0.0, 0.6)
        before = _speed(h)
        assert 0.0 < before <= ACCELERATION * 0.6 + 0.005
        # deactivate while moving, command on while inactive, activate: no jump (the issue
        # saw 0.06 -> 0.30 m/s in 0.5 s); the limiter restarts from rest
        assert manager.set('deactivate') and manager.state() == 'inactive'
        h.drive(0.3, 0.0, 0.3)
        assert manager.set('activate')
        h.recorder.clear()
        h.drive(0.3, 0.0, 0.5)
        speeds = [m.twist.twist.linear.x for m in h.recorder.messages['odom']]
        assert max(speeds) <= before + ACCELERATION * 0.5 + 0.005, (before, max(speeds))
        assert not manager.set('configure')                 # invalid while active
        assert manager.set('deactivate') and manager.set('cleanup')
        assert manager.state() == 'unconfigured' and node.drive is None
        assert manager.set('configure') and manager.state() == 'inactive'   # again
        assert manager.set('shutdown')
        # Finalized: the node ends its context (the process would exit)
        end = time.monotonic() + 5.0
        while h.context.ok() and time.monotonic() < end:
            try:
                h.executor.spin_once(timeout_sec=0.01)
            except ExternalShutdownException:
                break
        assert not h.context.ok()
        assert node.drive is None
    finally:
        h.close()


def test_autostarted_node_refuses_configure_and_exits_on_shutdown(ros, node_process):
    # the observed crash: a lifecycle manager's configure to a node that activated itself
    namespace = '/lifecycle_under_test'
    process = node_process('-p', 'robot_preset:=nico_bot', '-r', f'__ns:={namespace}')
    manager = LifecycleManager(ros.client, ros.spin_until, f'{namespace}/ddmr_twin',
                               ATTEMPT_TIMEOUT)
    assert ros.spin_until(lambda: manager.state() == 'active', STARTUP_TIMEOUT)
    assert not manager.set('configure')
    assert manager.state() == 'active' and process.poll() is None
    assert manager.set('shutdown')
    code = process.wait(timeout=10.0)
    err = process.stderr_text()
    assert code == 0, err
    assert "'configure' refused" in err and 'autostart: false' in err, err


def test_a_failure_half_way_through_activation_fails_the_transition(monkeypatch):
    # an exception after the drive started (here: the recorder's) used to leave the node
    # "active" with no thread running; now the transition fails, the drive stops, and
    # startup() reports it (run_node: one error line, exit 2)
    from ddmr_twin.ros.recorder import NodeRecorder

    def broken(self):
        raise RuntimeError('recorder broke')
    monkeypatch.setattr(NodeRecorder, 'activate', broken)
    h = Harness(overrides(enable_odom_tf=False))
    try:
        assert not h.started
        assert 'activation failed: RuntimeError: recorder broke' in str(h.node.configure_error)
        assert not h.node._active and h.node._threads == []
        assert not h.node.drive._running
    finally:
        h.close()
