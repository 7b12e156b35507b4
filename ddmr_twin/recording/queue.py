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
A bounded queue and a writer thread in front of a :class:`~ddmr_twin.recording.BagWriter`.

Producers (a node's publish tap, a CAN bus thread) call :meth:`QueuedWriter.put` or
:meth:`QueuedWriter.put_frame`: an append to a deque, never blocking; when the queue is
full the message is dropped and counted. The writer thread wakes every ``wake_period``,
drains the queue in batches, encodes raw CAN frames (python-can ``can.Message``) as
``can_msgs/msg/Frame`` and lets the bag close its chunk on the flush period. A write error
(disk full, folder gone) ends the thread, closes what it can and is reported through
``on_error`` and :attr:`QueuedWriter.error`.
"""

from __future__ import annotations

import collections
import threading
import time
from typing import Callable

from ddmr_twin.errors import LogError
from ddmr_twin.recording.can_frame import frame_to_cdr
from ddmr_twin.recording.definitions import CAN_FRAME

MAX_QUEUE = 20_000          # messages waiting for the writer (~7 s at 2,750 messages/s)
WAKE_PERIOD = 0.02          # [s] the writer thread drains the queue this often
BATCH = 500                 # messages per BagWriter.write_batch call


class QueuedWriter:
    """Queue ``(topic, type, message, log_time_ns, publish_time_ns)`` for a writer thread."""

    def __init__(self, writer, *, max_queue: int = MAX_QUEUE, wake_period: float = WAKE_PERIOD,
                 on_error: Callable[[LogError], None] | None = None,
                 before_drain: Callable[[], None] | None = None,
                 name: str = 'ddmr_twin_recorder') -> None:
        self.writer = writer
        self.max_queue = int(max_queue)
        self.wake_period = float(wake_period)
        self.on_error = on_error
        self.before_drain = before_drain
        self.dropped = 0
        self.error: LogError | None = None
        self.running = True
        self._queue: collections.deque = collections.deque()
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def __len__(self) -> int:
        return len(self._queue)

    def put(self, item: tuple) -> None:
        """Queue one message tuple (drop and count it when the queue is full)."""
        if len(self._queue) >= self.max_queue:
            self.dropped += 1
        else:
            self._queue.append(item)

    def put_frame(self, topic: str, frame, log_time_ns: int | None = None) -> None:
        """
        Queue a python-can frame as ``can_msgs/msg/Frame`` (encoded by the writer thread).

        Log and publish time: ``log_time_ns``, else the bus timestamp, else the time of the
        call (a frame built for sending may carry no timestamp yet).
        """
        if log_time_ns is None and not frame.timestamp:
            log_time_ns = time.time_ns()
        self.put((topic, CAN_FRAME, frame, log_time_ns, None))

    def _loop(self) -> None:
        queue, writer = self._queue, self.writer
        try:
            while True:
                running = self.running
                if self.before_drain is not None:
                    self.before_drain()
                batch = []
                while queue:
                    topic, type_name, payload, log_ns, publish_ns = queue.popleft()
                    if type_name == CAN_FRAME and type(payload) is not bytes:
                        frame = payload
                        if log_ns is None:
                            log_ns = int(frame.timestamp * 1e9)
                        publish_ns = int(frame.timestamp * 1e9) if frame.timestamp else log_ns
                        channel = frame.channel
                        payload = frame_to_cdr(frame, str(channel) if channel else 'can')
                    batch.append((topic, type_name, payload, log_ns, publish_ns))
                    if len(batch) >= BATCH:
                        writer.write_batch(batch)
                        batch = []
                if batch:
                    writer.write_batch(batch)
                if not running:
                    break
                writer.flush_if_due()
                time.sleep(self.wake_period)
        except LogError as err:
            self.error = err
            self.running = False
            queue.clear()
            try:
                writer.close()
            except LogError:
                pass
            if self.on_error is not None:
                self.on_error(err)

    def stop(self, timeout: float = 10.0) -> None:
        """Write what is queued, finish the bag (raises LogError if that fails)."""
        self.running = False
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=timeout)
        if self.error is not None:
            raise self.error
        self.writer.close()
