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
The CAN transport: owns the python-can bus and the one thread that reads it.

The bus is opened with ``ignore_config=True`` (no ``~/.canrc`` or environment variables
choose it behind the user's back) and the codec's receive filters. The reader is a plain
loop over ``bus.recv(timeout)``, not a ``can.Notifier`` (whose thread ends silently when a
listener raises): an exception of the frame handler or a tap is counted and the loop goes
on; a ``CanError`` of ``recv`` is counted and retried. Each pass stamps a monotonic
heartbeat, so a reader that died or hangs is seen by :meth:`CanTransport.health`.

Sending never blocks: ``bus.send(message, timeout=0)``; a ``CanError`` (full TX queue,
bus-off) is counted and reported to the caller, which retries next period.

Error frames (SocketCAN's error classes in the id) are counted, with error-passive and
bus-off states taken from the controller-problem and bus-off classes.
"""

from __future__ import annotations

from collections import Counter
import os
import socket
import threading
import time
from typing import Callable

import can
from ddmr_twin.errors import HardwareError

READ_TIMEOUT = 0.02             # [s] recv timeout: the reader's heartbeat period at idle
STALL_LIMIT = 0.5               # [s] a reader heartbeat older than this: stalled
# [bytes] socket receive buffer asked for (the kernel caps it at net.core.rmem_max): the
# default (~200 kB) holds ~150 frames on udp_multicast, 40 ms of feedback at 4,000 frames/s,
# so a process descheduled that long on a loaded machine lost datagrams
RECEIVE_BUFFER = 4 * 1024 * 1024
CAN_ERR_CRTL = 0x004            # SocketCAN error class: controller problems (data[1])
CAN_ERR_BUSOFF = 0x040
CAN_ERR_CRTL_PASSIVE = 0x10 | 0x20  # RX / TX error-passive


class CanTransport:
    """A bus, its reader thread and the counters of what went over it."""

    def __init__(self, interface: str, channel: str, on_frame: Callable, filters: list | None
                 = None, **bus_options) -> None:
        self.interface = interface
        self.channel = channel
        self.on_frame = on_frame
        self.filters = filters
        self.bus_options = bus_options
        self.bus = None
        self.receive_buffer = 0                 # [bytes] the socket's, 0 = not a socket
        self._taps: list = []
        self._thread = None
        self._running = False
        self._heartbeat = time.monotonic()
        self._lock = threading.Lock()
        self.rx_counts: Counter = Counter()     # arbitration id -> data frames received
        self.counters: Counter = Counter()      # event -> count
        self.last_handler_error = ''
        self.last_send_error = ''
        self.bus_state = 'active'               # 'active', 'error-passive', 'bus-off'

    # life cycle -------------------------------------------------------------------------
    def open(self) -> None:  # noqa: A003 - as python-can
        """Open the bus and start the reader; HardwareError naming interface and channel."""
        try:
            self.bus = can.Bus(interface=self.interface, channel=self.channel,
                               ignore_config=True, **self.bus_options)
            if self.filters:
                self.bus.set_filters(self.filters)
            self.receive_buffer = enlarge_receive_buffer(self.bus)
        except Exception as err:  # noqa: B902 - backends raise CanError, OSError, ImportError...
            self.bus = None
            raise HardwareError(f'cannot open the CAN bus: interface {self.interface!r}, '
                                f'channel {self.channel!r}: {type(err).__name__}: {err}'
                                ) from err
        self._running = True
        self._heartbeat = time.monotonic()
        self._thread = threading.Thread(target=self._read_loop, name='ddmr_twin_can_rx',
                                        daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the reader and shut the bus down (idempotent)."""
        self._running = False
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        self._thread = None
        bus, self.bus = self.bus, None
        if bus is not None:
            try:
                bus.shutdown()
            except Exception:  # noqa: B902 - a failing shutdown must not mask the caller's
                self.counters['shutdown_errors'] += 1

    def add_tap(self, tap: Callable) -> None:
        """Call ``tap(direction, message)`` ('rx'/'tx') for every frame, from the bus thread."""
        self._taps.append(tap)

    # sending ----------------------------------------------------------------------------
    def send(self, message: can.Message) -> bool:
        """Send without blocking; False (and counted) when the bus refused it."""
        bus = self.bus
        if bus is None:
            self.counters['send_errors'] += 1
            self.last_send_error = 'bus closed'
            return False
        message.timestamp = time.time()
        try:
            bus.send(message, timeout=0.0)
        except (can.CanError, OSError, ValueError) as err:
            self.counters['send_errors'] += 1
            self.last_send_error = f'{type(err).__name__}: {err}'
            return False
        self.counters['tx_frames'] += 1
        for tap in self._taps:
            try:
                tap('tx', message)
            except Exception:  # noqa: B902 - a tap must never break sending
                self.counters['tap_errors'] += 1
        return True

    # the reader -------------------------------------------------------------------------
    def _read_loop(self) -> None:
        counts = self.rx_counts
        counters = self.counters
        taps = self._taps
        handler = self.on_frame
        while self._running:
            self._heartbeat = time.monotonic()
            bus = self.bus
            if bus is None:
                break
            try:
                message = bus.recv(READ_TIMEOUT)
            except Exception as err:  # noqa: B902 - recv must not end the reader
                counters['receive_errors'] += 1
                self.last_handler_error = f'recv: {type(err).__name__}: {err}'
                time.sleep(READ_TIMEOUT)
                continue
            if message is None:
                continue
            if message.is_remote_frame:
                # requests (on udp_multicast our own polls come back): not feedback, so
                # they must not make a silent controller's id look alive in rx_by_id
                counters['rx_remote'] += 1
            else:
                counts[message.arbitration_id] += 1
            if message.is_error_frame:
                self._error_frame(message)
            for tap in taps:
                try:
                    tap('rx', message)
                except Exception:  # noqa: B902 - a tap must never break reading
                    counters['tap_errors'] += 1
            if message.is_error_frame:
                continue
            try:
                handler(message)
            except Exception as err:  # noqa: B902 - one bad frame must not end the reader
                counters['handler_errors'] += 1
                self.last_handler_error = f'{type(err).__name__}: {err}'

    def _error_frame(self, message: can.Message) -> None:
        self.counters['error_frames'] += 1
        error_class = message.arbitration_id
        if error_class & CAN_ERR_BUSOFF:
            self.bus_state = 'bus-off'
            self.counters['bus_off'] += 1
        elif error_class & CAN_ERR_CRTL and len(message.data) > 1 and \
                message.data[1] & CAN_ERR_CRTL_PASSIVE:
            self.bus_state = 'error-passive'
            self.counters['error_passive'] += 1

    def health(self) -> str:
        """'' when the reader runs; else why not ('reader thread died', 'reader stalled')."""
        if self.bus is None:
            return 'bus closed'
        if self._thread is None or not self._thread.is_alive():
            return 'CAN reader thread died'
        age = time.monotonic() - self._heartbeat
        if age > STALL_LIMIT:
            return f'CAN reader stalled for {age:.2f} s'
        return ''


def enlarge_receive_buffer(bus, size: int = RECEIVE_BUFFER) -> int:
    """
    Ask for a ``size``-byte receive buffer on the bus's socket; return what it has [bytes].

    For interfaces with a socket file descriptor (socketcan, udp_multicast); others
    (virtual, vendor drivers) keep their own queues and return 0. Best effort: a refused
    option leaves the default buffer.
    """
    try:
        descriptor = bus.fileno()
    except Exception:  # noqa: B902 - NotImplementedError, or a backend without fileno
        return 0
    if not isinstance(descriptor, int) or descriptor < 0:
        return 0
    try:
        # a duplicate of the descriptor: closing it leaves the bus's socket open
        with socket.socket(fileno=os.dup(descriptor)) as sock:
            if sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF) < size:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size)
            return sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
    except OSError:
        return 0
