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
Lifecycle glue of the node: autostart, refusing invalid transitions, ending on shutdown.

:func:`start_up` configures and activates the node at start-up (``autostart: true``), or
only checks its parameters and leaves it Unconfigured for a lifecycle manager.

rclpy's ``LifecycleNode`` answers a ``~/change_state`` request that is invalid in the
current state (``configure`` while active, what a lifecycle manager sends to a node that
activated itself) with an uncaught ``RCLError`` that ends ``rclpy.spin``.
:func:`refuse_invalid_transitions` wraps the service callback: such a request is refused
(``success: false``) with one WARN naming the state, and the node runs on. After the
``shutdown`` transition (state Finalized) a node has nothing left to do;
:func:`end_context_after_response` shuts its context down once the service response is
out, so ``rclpy.spin`` returns and the process ends (``ros2 lifecycle set <node>
shutdown``, a lifecycle manager's shutdown).
"""

from __future__ import annotations

from ddmr_twin.ros.rclpy_private import change_state_service, lifecycle_state_label, \
    rclpy_implementation
from lifecycle_msgs.msg import Transition
from rclpy.clock import Clock, ClockType

_rclpy = rclpy_implementation()

AUTOSTART_HINT = ('set autostart: false to leave the transitions to a lifecycle manager')


def refuse_invalid_transitions(node) -> None:
    """Make ``node``'s ``~/change_state`` service refuse invalid transitions, not crash."""
    service = change_state_service(node)
    handle = service.callback

    def change_state(request, response):
        state = lifecycle_state_label(node)
        try:
            return handle(request, response)
        except _rclpy.RCLError:
            label = request.transition.label or _label(request.transition.id)
            hint = f' ({AUTOSTART_HINT})' if state == 'active' and \
                getattr(node, 'autostarted', False) else ''
            node.get_logger().warning(
                f'lifecycle transition {label!r} refused: not possible in state {state!r}'
                f'{hint}')
            response.success = False
            return response

    service.callback = change_state


def _label(transition_id: int) -> str:
    for name in dir(Transition):
        if name.startswith('TRANSITION_') and getattr(Transition, name) == transition_id:
            return name[len('TRANSITION_'):].lower()
    return str(transition_id)


def end_context_after_response(node) -> None:
    """Shut ``node``'s context down on the executor's next turn (after the response)."""
    timers = []

    def shut_down():
        for timer in timers:
            timer.cancel()
        node.context.try_shutdown()

    timers.append(node.create_timer(0.0, shut_down,
                                    clock=Clock(clock_type=ClockType.STEADY_TIME)))


def start_up(node) -> bool:
    """
    Configure and activate ``node`` (what a lifecycle manager would do); False on failure.

    With ``autostart: false`` only the parameters are checked (a bad file still stops the
    node at start-up) and the node stays Unconfigured.
    """
    from ddmr_twin.errors import ConfigError
    if not node.get_parameter('autostart').value:
        try:
            node.parameters.settings()
        except ConfigError as err:
            node.configure_error = err
            return False
        node.get_logger().info('autostart: false: Unconfigured, waiting for a lifecycle '
                               'manager (~/change_state)')
        return True
    node.trigger_configure()
    if node.configure_error is not None or node.settings is None:
        return False
    node.trigger_activate()
    node.autostarted = node._active
    return node.drive is not None and node._active
