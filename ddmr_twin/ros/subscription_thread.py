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
A subscription served by a thread of its own instead of the node's executor (``cmd_vel``).

Every wake-up of rclpy's executor rebuilds its wait set over all of the node's entities (the
lifecycle and parameter services, the publishers, the subscription): on the benchmark
machine 1.2 ms of CPU per ``cmd_vel`` message, 6 % of a core at 50 Hz. Here the subscription
belongs to a callback group that the executor never runs, so the executor does not wait on
it; a thread waits on a wait set of two entities (the subscription and a guard condition
that stops it) and takes the messages itself, as ``rclpy.wait_for_message`` does: 0.3 ms
per message. The subscription is still the node's (``ros2 node info``, the graph, QoS
overrides are unchanged).

It has no QoS event handlers. rclpy gives a subscription two by default (warnings for a
publisher with incompatible QoS or type), and with Fast DDS each of them woke the executor
on every message that arrived, although neither event had happened (two empty wake-ups per
``cmd_vel``, 1 ms of CPU each). The node checks the publishers of ``cmd_vel`` in the ROS graph
instead (:class:`ddmr_twin.ros.cmd_vel.TwistTypeWatch`: the other twist type, best-effort
reliability).

The callback runs in this thread; an exception in it is handed to ``on_error`` and the
thread goes on.
"""

from __future__ import annotations

import threading
import time
from typing import Callable

from ddmr_twin.control.periodic import name_os_thread
from ddmr_twin.ros.rclpy_private import rclpy_implementation
from rclpy.callback_groups import CallbackGroup
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import InvalidHandle
from rclpy.guard_condition import GuardCondition

_rclpy = rclpy_implementation()

WAIT_TIMEOUT_NS = 500_000_000   # the loop checks that it should go on at least this often


class _NotForTheExecutor(CallbackGroup):
    """A callback group whose entities the executor never waits on or runs."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


class SubscriptionThread:
    """``node.create_subscription(...)`` whose callback runs in a dedicated thread."""

    def __init__(self, node, message_type, topic: str, callback: Callable, qos_profile,
                 name: str = 'ddmr_twin_cmd_vel',
                 on_error: Callable[[Exception], None] | None = None) -> None:
        self.node = node
        self.callback = callback
        self.on_error = on_error
        self.subscription = node.create_subscription(
            message_type, topic, callback, qos_profile, callback_group=_NotForTheExecutor(),
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self.taken = 0
        self._guard = GuardCondition(None, None, context=node.context)
        self._running = True
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    @property
    def topic_name(self) -> str:
        return self.subscription.topic_name

    @property
    def qos_profile(self):
        return self.subscription.qos_profile

    @property
    def msg_type(self):
        return self.subscription.msg_type

    def _loop(self) -> None:
        name_os_thread(self._thread.name)
        subscription, guard = self.subscription, self._guard
        wait_set = _rclpy.WaitSet(1, 1, 0, 0, 0, 0, self.node.context.handle)
        while self._running:
            try:
                with subscription.handle, guard.handle:
                    wait_set.clear_entities()
                    wait_set.add_subscription(subscription.handle)
                    wait_set.add_guard_condition(guard.handle)
                    wait_set.wait(WAIT_TIMEOUT_NS)
                    if not self._running:
                        break
                    if subscription.handle.pointer not in \
                            wait_set.get_ready_entities('subscription'):
                        continue
                    while self._running:
                        taken = subscription.handle.take_message(subscription.msg_type,
                                                                 subscription.raw)
                        if taken is None:
                            break
                        self.taken += 1
                        self._deliver(taken[0])
            except InvalidHandle:
                break                   # destroyed under us (context shut down)
            except Exception as err:  # noqa: B902 - rcl errors: reported, the thread goes on
                if not self.node.context.ok():
                    break               # the context ended: nothing more will arrive
                if self.on_error is not None:
                    self.on_error(err)
                time.sleep(0.1)         # not a busy loop on a persistent error

    def _deliver(self, message) -> None:
        try:
            self.callback(message)
        except Exception as err:  # noqa: B902 - one bad callback must not end the input
            if self.on_error is not None:
                self.on_error(err)

    def destroy(self) -> None:
        """Stop the thread, then destroy the subscription (idempotent)."""
        if self._running:
            self._running = False
            try:
                self._guard.trigger()
            except InvalidHandle:
                pass
            if self._thread is not threading.current_thread():
                self._thread.join(timeout=2.0)
            self.node.destroy_subscription(self.subscription)
            self._guard.destroy()
