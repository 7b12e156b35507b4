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
The node's MCAP recorder: taps, a bounded queue and a writer thread (off the control path).

The node hands every message it publishes (publish tap), the ``cmd_vel`` it receives
(receive tap) and, in hardware mode, every raw CAN frame (the drive's frame tap) to
:class:`NodeRecorder`. A tap does only the work that cannot wait (serialising a message
object the node reuses: struct encoders for the node's own types, rclpy for the rest; a
clock read) and appends to a bounded queue; the writer thread drains it into
:class:`ddmr_twin.recording.BagWriter` (:class:`ddmr_twin.recording.QueuedWriter`). When
the queue is full (the disk cannot keep up) messages are dropped and counted; when writing
fails (disk full, folder not writable) recording stops. Either way the status
``recording`` on /diagnostics is ERROR and control and publishing go on untouched.
"""

from __future__ import annotations

import datetime
import fnmatch
import os
import time

from ddmr_twin.control.diagnostics import DiagnosticLevel, StatusReport
from ddmr_twin.errors import LogError
from ddmr_twin.recording.cdr import serializer
from ddmr_twin.recording.definitions import CAN_FRAME, TF_MESSAGE
from ddmr_twin.recording.rosbag2_metadata import qos_from_rclpy, qos_profile
from ddmr_twin.ros.rclpy_private import declared_parameters

CAN_TOPICS = {'rx': '~/can/rx', 'tx': '~/can/tx'}


def _plain(value):
    """Parameter values as YAML-safe Python (rclpy gives array.array for number arrays)."""
    if isinstance(value, (list, tuple)) or type(value).__name__ == 'array':
        return [_plain(v) for v in value]
    return value


class NodeRecorder:
    """Records what a TwinNode publishes and receives; ``start``/``stop`` at run time."""

    def __init__(self, node) -> None:
        self.node = node
        self.settings = None
        self._selected: dict = {}       # table topic name -> (resolved name, type)
        self._encoders: dict = {}       # table topic name -> message -> CDR bytes
        self._active = None             # the QueuedWriter while recording
        self._writer = None             # the bag being (or last) recorded
        self._error = ''
        self._dropped = 0               # over all bags
        self._dropped_reported = 0
        self._services: list = []
        self._drive = None
        self._clock = node.get_clock()
        self._system_clock = False
        self.bag_path = None
        node.add_publish_tap(self._on_published)

    # configuration -----------------------------------------------------------------------
    def configure(self, settings, topic_table) -> None:
        """Select the topics (``log.topics``), create the services, tap the drive's frames."""
        from rclpy.serialization import serialize_message
        from std_srvs.srv import Trigger
        self.settings = settings.log
        node = self.node
        candidates = {t.name: t.type for t in topic_table
                      if t.direction == 'pub' and (t.name in node._topic_publishers
                                                   or t.name == '/tf')}
        candidates['cmd_vel'] = next(t.type for t in topic_table if t.name == 'cmd_vel') \
            if settings.use_stamped_vel else 'geometry_msgs/msg/Twist'
        drive = node.drive
        if drive.has_motor_controllers:
            candidates.update({name: CAN_FRAME for name in CAN_TOPICS.values()})
        self._selected = {}
        for name, type_name in candidates.items():
            resolved = node.resolve_topic_name(name)
            if any(fnmatch.fnmatchcase(name, p) or fnmatch.fnmatchcase(resolved, p)
                   for p in self.settings.topics):
                self._selected[name] = (resolved, TF_MESSAGE if name == '/tf' else type_name)
        self._encoders = {name: serializer(type_name) or serialize_message
                          for name, (_, type_name) in self._selected.items()}
        if drive.has_motor_controllers and any(n in self._selected
                                               for n in CAN_TOPICS.values()):
            drive.add_frame_tap(self._on_frame)
        self._services = [
            node.create_service(Trigger, '~/log/start', self._on_start_service),
            node.create_service(Trigger, '~/log/stop', self._on_stop_service),
        ]

    def _offered_qos(self, name: str) -> list:
        node = self.node
        if name in node._topic_publishers:
            return [qos_from_rclpy(node._topic_publishers[name].qos_profile)]
        if name == 'cmd_vel' and node._subscription is not None:
            return [qos_from_rclpy(node._subscription.qos_profile)]
        if name == '/tf':
            return [qos_profile(depth=100)]
        return [qos_profile()]

    def _file_metadata(self) -> dict:
        from importlib.metadata import PackageNotFoundError, version
        import yaml
        from ddmr_twin.config import robot_to_mapping
        try:
            package_version = version('ddmr_twin')
        except PackageNotFoundError:
            package_version = 'unknown'
        node = self.node
        parameters = {name: _plain(p.value) for name, p in sorted(
            declared_parameters(node).items())}
        return {
            'robot_name': node.robot.name,
            'mode': node.settings.mode,
            'robot': yaml.safe_dump({'robot': robot_to_mapping(node.robot)}, sort_keys=False),
            'parameters': yaml.safe_dump(parameters, sort_keys=False),
            'node': node.get_fully_qualified_name(),
            'ddmr_twin_version': package_version,
            # joint_states effort, ~/motor_current, ~/motor_torque: interval means
            'effort': 'interval_mean',
        }

    # start and stop ----------------------------------------------------------------------
    def start(self) -> tuple:
        """Open a new bag and start writing; (success, message)."""
        from ddmr_twin.recording import BagWriter
        from ddmr_twin.recording.queue import QueuedWriter
        if self._active is not None:
            return False, f'already recording to {self.bag_path}'
        if self.settings is None or self.node.settings is None:
            return False, 'the node is not configured'
        log = self.settings
        directory = os.path.expanduser(log.directory)
        stamp = datetime.datetime.now().strftime('%Y_%m_%d-%H_%M_%S')
        base = f'{self.node.robot.name}_{stamp}'
        name, suffix = base, 0
        while os.path.exists(os.path.join(directory, name)):
            suffix += 1
            name = f'{base}_{suffix}'
        try:
            writer = BagWriter(directory, name, compression=log.compression,
                               max_size_mb=log.max_size_mb, max_duration=log.max_duration,
                               flush_period=log.flush_period, metadata=self._file_metadata())
            for topic, (resolved, type_name) in self._selected.items():
                writer.declare_topic(resolved, type_name, self._offered_qos(topic))
        except LogError as err:
            self._error = f'cannot start recording: {err}'
            self.node.get_logger().error(self._error)
            return False, self._error
        self._writer = writer
        self.bag_path = writer.path
        self._error = ''
        self._active = QueuedWriter(writer, on_error=self._fail,
                                    before_drain=self._refresh_clock)
        self.node.get_logger().info(f'recording {len(self._selected)} topics to {writer.path}')
        return True, f'recording to {writer.path}'

    def stop(self) -> tuple:
        """Write what is queued, finish the bag; (success, message)."""
        active, self._active = self._active, None
        if active is None:
            return False, 'not recording' + (f' ({self._error})' if self._error else '')
        try:
            active.stop()
        except LogError as err:
            self._fail(err)
            return False, self._error
        finally:
            self._dropped += active.dropped
        message = f'recorded {active.writer.message_count} messages to {self.bag_path}'
        self.node.get_logger().info(message)
        return True, message

    def activate(self) -> None:
        """On activation: start when ``log.enabled``."""
        if self.settings is not None and self.settings.enabled:
            self.start()

    def deactivate(self) -> None:
        """On deactivation: finish the bag."""
        if self._active is not None:
            self.stop()

    def release(self) -> None:
        """Finish the bag, destroy the services (cleanup, shutdown, destroy_node)."""
        self.deactivate()
        for service in self._services:
            self.node.destroy_service(service)
        self._services = []
        self._drive = None
        self.settings = None

    def _on_start_service(self, request, response):
        response.success, response.message = self.start()
        return response

    def _on_stop_service(self, request, response):
        response.success, response.message = self.stop()
        return response

    # taps (called from the node's threads and the bus thread: cheap, never blocking) -----
    def _now_ns(self) -> int:
        # the node's clock (the simulation's or /clock when that is the source); when it is
        # the system time (checked by the writer thread), time.time_ns() is the same clock
        # at a tenth of the cost
        if self._system_clock:
            return time.time_ns()
        return self.node.now_ns()

    def _refresh_clock(self) -> None:
        drive = self.node.drive
        self._system_clock = not ((drive is not None and drive.is_clock_source)
                                  or self._clock.ros_time_is_active)

    def _on_published(self, topic: str, message, data=None) -> None:
        active = self._active
        if active is None:
            return
        selected = self._selected.get(topic)
        if selected is None:
            return
        if topic == '/tf':          # a fresh TransformStamped: encoded by the writer thread
            payload = {'transforms': [message]}
        elif data is not None:      # the bytes the node published
            payload = data
        else:                       # the node reuses its message objects: serialise now
            payload = self._encoders[topic](message)
        active.put((selected[0], selected[1], payload, self._now_ns(), None))

    def on_received(self, topic: str, message) -> None:
        """Receive tap: a message the node took in (``cmd_vel``)."""
        active = self._active
        if active is None:
            return
        selected = self._selected.get(topic)
        if selected is not None:
            active.put((selected[0], selected[1], self._encoders[topic](message),
                        self._now_ns(), None))

    def _on_frame(self, direction: str, frame) -> None:
        # log time: the bus timestamp (the receive time; encoded by the writer thread)
        active = self._active
        if active is None:
            return
        selected = self._selected.get(CAN_TOPICS.get(direction, ''))
        if selected is not None:
            active.put_frame(selected[0], frame)

    def _fail(self, err: Exception) -> None:
        active, self._active = self._active, None
        if active is not None:
            self._dropped += active.dropped
        self._error = f'recording stopped: {err}'
        self.node.get_logger().error(self._error)

    # diagnostics -------------------------------------------------------------------------
    def report(self) -> StatusReport:
        """Return the ``recording`` status of /diagnostics (ERROR: failed or dropping)."""
        active = self._active
        total = self._dropped + (active.dropped if active is not None else 0)
        dropped = total - self._dropped_reported
        self._dropped_reported = total
        writer = self._writer
        values = (('bag', str(self.bag_path or '')),
                  ('queued', str(len(active) if active is not None else 0)),
                  ('dropped_total', str(total)),
                  ('messages', str(writer.message_count if writer else 0)))
        if self._error:
            return StatusReport('recording', DiagnosticLevel.ERROR, self._error, values)
        if dropped:
            return StatusReport('recording', DiagnosticLevel.ERROR,
                                f'writer falling behind: {dropped} messages dropped', values)
        if active is not None:
            return StatusReport('recording', DiagnosticLevel.OK,
                                f'recording to {self.bag_path}', values)
        return StatusReport('recording', DiagnosticLevel.OK, 'not recording', values)
