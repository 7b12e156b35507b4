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
loop, not a ``can.Notifier`` (whose thread ends silently when a listener raises): an
exception of the frame handler or a tap is counted and the loop goes on; a ``CanError`` of
the receive is counted and retried. Each pass stamps a monotonic heartbeat, so a reader
that died or hangs is seen by :meth:`CanTransport.health`.

Frames are read in batches: the reader waits for the first frame (``bus.recv(timeout)``),
takes every frame already queued behind it (``bus.recv(0)``), hands them on, and then
pauses ``coalesce`` seconds before it waits again, so at a high frame rate one wake-up
serves several frames (as a network card's interrupt coalescing does): a wake-up costs
more than reading and decoding a frame. Each frame keeps its own receive timestamp, so
odometry and the force estimates are unaffected; a frame reaches the drive at most
``coalesce`` later. The drive sets it to 0.4 control periods, at most ``COALESCE`` (4 ms):
feedback is consumed at the control and publish ticks, as ros2_control reads its hardware
once per update.

``udp_multicast`` (python-can's cross-process bus, used by the tests and the emulator) has
a faster path than python-can's ``recv`` (a select, one datagram, a validating
constructor per frame): :class:`UdpMulticastReader` reads the same socket itself (a
duplicate of ``bus.fileno()``, non-blocking reads until the queue is empty), unpacks each
datagram with :func:`udp_multicast_unpacker` into a ``can.Message`` with the kernel's
receive timestamp, as ``recv`` does, and applies the bus's filters and drops FD frames on a
classic bus as ``BusABC.recv`` does. :func:`udp_multicast_unpacker` is the one place that
knows python-can's datagram layout (``UDP_MULTICAST_FIELDS``, the msgpack map of
``can.interfaces.udp_multicast.utils.pack_message``) and the slots of ``can.Message`` it
fills one by one; it falls back to python-can's ``unpack_message`` if ``can.Message`` has
slots it does not know, and a test checks both against the installed python-can. Other
interfaces (socketcan, vendor drivers, virtual) use ``bus.recv``.

Sending never blocks: ``bus.send(message, timeout=0)``; a ``CanError`` (full TX queue,
bus-off) is counted and reported to the caller, which retries next period.

``udp_multicast`` loops every datagram back to its sender (python-can cannot turn that
off): the transport remembers what it sent for ``ECHO_WINDOW`` and drops a received frame
equal to one of them (counted as ``rx_echo``, not tapped as 'rx', not handled), so
``~/can/rx`` holds what the bus delivered from others.

Error frames (SocketCAN's error classes in the id) are counted, with error-passive and
bus-off states taken from the controller-problem and bus-off classes.
"""

from __future__ import annotations

from collections import Counter, deque
import os
import select
import socket
import struct
import sys
import threading
import time
from typing import Callable

import can
from ddmr_twin.control.periodic import name_os_thread
from ddmr_twin.errors import HardwareError

READ_TIMEOUT = 0.02             # [s] recv timeout: the reader's heartbeat period at idle
COALESCE = 0.004                # [s] longest pause after a batch (see the module)
MAX_BATCH = 256                 # frames per pass at most (the heartbeat is stamped per pass)
STALL_LIMIT = 0.5               # [s] a reader heartbeat older than this: stalled
# [bytes] socket receive buffer asked for (the kernel caps it at net.core.rmem_max): the
# default (~200 kB) holds ~150 frames on udp_multicast, 40 ms of feedback at 4,000 frames/s,
# so a process descheduled that long on a loaded machine lost datagrams
RECEIVE_BUFFER = 4 * 1024 * 1024
ECHO_WINDOW = 0.5               # [s] udp_multicast: a sent frame's echo is expected this long
CAN_ERR_CRTL = 0x004            # SocketCAN error class: controller problems (data[1])
CAN_ERR_BUSOFF = 0x040
CAN_ERR_CRTL_PASSIVE = 0x10 | 0x20  # RX / TX error-passive


class CanTransport:
    """A bus, its reader thread and the counters of what went over it."""

    def __init__(self, interface: str, channel: str, on_frame: Callable, filters: list | None
                 = None, direct_reads: bool = True, coalesce: float = COALESCE,
                 **bus_options) -> None:
        self.interface = interface
        self.coalesce = min(max(float(coalesce), 0.0), COALESCE)   # [s] see the module
        self.direct_reads = direct_reads        # False: python-can's recv on every interface
        self.channel = channel
        self.on_frame = on_frame
        self.filters = filters
        self.bus_options = bus_options
        self.bus = None
        self.receive_buffer = 0                 # [bytes] the socket's, 0 = not a socket
        self._taps: list = []
        self._reader = None
        self._thread = None
        self._running = False
        self._heartbeat = time.monotonic()
        self._lock = threading.Lock()
        self.rx_counts: Counter = Counter()     # arbitration id -> data frames received
        self.counters: Counter = Counter()      # event -> count
        self.last_handler_error = ''
        self.last_send_error = ''
        self.bus_state = 'active'               # 'active', 'error-passive', 'bus-off'
        self.echoes = interface == 'udp_multicast'  # the bus loops our frames back
        self._pending = {}                      # key -> deque of send times: echoes due
        self._swept = 0.0

    # life cycle -------------------------------------------------------------------------
    def open(self) -> None:  # noqa: A003 - as python-can
        """Open the bus and start the reader; HardwareError naming interface and channel."""
        try:
            self.bus = can.Bus(interface=self.interface, channel=self.channel,
                               ignore_config=True, **self.bus_options)
            if self.filters:
                self.bus.set_filters(self.filters)
            self.receive_buffer = enlarge_receive_buffer(self.bus)
            self._reader = create_reader(self.bus, self.counters, self.direct_reads)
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
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.close()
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
        if self.echoes:
            key = _echo_key(message)
            with self._lock:
                self._pending.setdefault(key, deque()).append(message.timestamp)
        try:
            bus.send(message, timeout=0.0)
        except (can.CanError, OSError, ValueError) as err:
            self.counters['send_errors'] += 1
            self.last_send_error = f'{type(err).__name__}: {err}'
            if self.echoes:
                with self._lock:
                    self._pending[key].pop()
            return False
        self.counters['tx_frames'] += 1
        for tap in self._taps:
            try:
                tap('tx', message)
            except Exception:  # noqa: B902 - a tap must never break sending
                self.counters['tap_errors'] += 1
        return True

    # the reader -------------------------------------------------------------------------
    @property
    def reader_kind(self) -> str:
        """Return the receive path in use: 'udp_multicast' (direct reads) or 'recv'."""
        return self._reader.kind if self._reader is not None else ''

    def _read_loop(self) -> None:
        name_os_thread('ddmr_twin_can_rx')
        counts = self.rx_counts
        counters = self.counters
        taps = self._taps
        handler = self.on_frame
        read = self._reader.read
        while self._running:
            self._heartbeat = time.monotonic()
            try:
                batch = read(READ_TIMEOUT)
            except Exception as err:  # noqa: B902 - a receive error must not end the reader
                counters['receive_errors'] += 1
                self.last_handler_error = f'recv: {type(err).__name__}: {err}'
                time.sleep(READ_TIMEOUT)
                continue
            if not batch:
                continue
            for message in batch:
                if self.echoes and self._is_echo(message):
                    counters['rx_echo'] += 1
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
            if self._running and self.coalesce > 0.0:
                time.sleep(self.coalesce)

    def _is_echo(self, message: can.Message) -> bool:
        """Return True for the bus's copy of a frame this transport sent (udp_multicast)."""
        key = _echo_key(message)
        now = time.time()
        limit = now - ECHO_WINDOW
        with self._lock:
            pending = self._pending
            if now - self._swept > ECHO_WINDOW:     # echoes that never came: forget them
                self._swept = now
                for old in [k for k, times in pending.items() if not times or
                            times[-1] < limit]:
                    del pending[old]
            times = pending.get(key)
            while times and times[0] < limit:
                times.popleft()
            if times:
                times.popleft()
                return True
        return False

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


def _echo_key(message: can.Message) -> tuple:
    return (message.arbitration_id, message.is_extended_id, message.is_remote_frame,
            bytes(message.data))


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


class BusReader:
    """Reads batches with python-can's ``recv``: any interface."""

    kind = 'recv'

    def __init__(self, bus, counters: Counter) -> None:
        self.bus = bus
        self.counters = counters

    def read(self, timeout: float) -> list:
        """
        Wait up to ``timeout`` [s] for a frame; return it and every frame queued behind it.

        An error of the first ``recv`` is raised; one while taking the queued frames is
        counted (``receive_errors``) and ends the batch, which keeps what it has.
        """
        bus = self.bus
        message = bus.recv(timeout)
        if message is None:
            return []
        batch = [message]
        while len(batch) < MAX_BATCH:
            try:
                message = bus.recv(0.0)
            except Exception:  # noqa: B902 - as the reader loop: counted, not fatal
                self.counters['receive_errors'] += 1
                break
            if message is None:
                break
            batch.append(message)
        return batch

    def close(self) -> None:
        self.bus = None


SO_TIMESTAMPNS = 35             # Linux: receive timestamps as struct timespec (python-can's too)
_TIMESPEC = struct.Struct('@ll')
MAX_DATAGRAM = 4096             # python-can's udp_multicast receive size


class UdpMulticastReader:
    """
    Reads python-can's ``udp_multicast`` socket directly, a batch per wake-up (see the module).

    The datagrams are python-can's own (msgpack of the message's fields, packed by
    ``can.interfaces.udp_multicast.utils.pack_message``); they become the messages ``recv``
    returns. A datagram that does not unpack, or whose id or length is impossible, is
    counted as a receive error.
    """

    kind = 'udp_multicast'

    def __init__(self, bus, counters: Counter) -> None:
        self.unpack = udp_multicast_unpacker()
        self.counters = counters
        self.filters = [(f['can_id'], f['can_mask'], f.get('extended'))
                        for f in (bus.filters or ())]
        protocol = getattr(bus, 'protocol', None)
        self.fd = protocol is None or protocol is not can.CanProtocol.CAN_20
        # a duplicate descriptor of the bus's socket: the same queue, closed on its own
        self.socket = socket.socket(fileno=os.dup(bus.fileno()))
        try:
            self.socket.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
            self.ancillary = socket.CMSG_SPACE(_TIMESPEC.size)
        except OSError:
            self.ancillary = 0          # no kernel timestamps: the time of the read
        self._poll = select.poll()
        self._poll.register(self.socket.fileno(), select.POLLIN)

    def read(self, timeout: float) -> list:
        """Wait up to ``timeout`` [s] for a datagram; return every frame queued."""
        if not self._poll.poll(timeout * 1e3):
            return []
        sock = self.socket
        batch = []
        while len(batch) < MAX_BATCH:
            try:
                data, ancillary, _, _ = sock.recvmsg(MAX_DATAGRAM, self.ancillary,
                                                     socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                if not batch:
                    raise               # the reader loop counts it and retries
                self.counters['receive_errors'] += 1
                break
            stamp = None
            for level, kind, payload in ancillary:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and \
                        len(payload) >= _TIMESPEC.size:
                    seconds, nanoseconds = _TIMESPEC.unpack_from(payload)
                    stamp = seconds + nanoseconds * 1e-9
            try:
                message = self.unpack(data, stamp if stamp is not None else time.time())
            except Exception:  # noqa: B902 - msgpack and Message raise several kinds
                self.counters['receive_errors'] += 1
                continue
            if message.is_fd and not self.fd:
                continue
            if self.filters and not self._matches(message):
                continue
            batch.append(message)
        return batch

    def _matches(self, message) -> bool:
        """``BusABC._matches_filters``: any filter whose masked id (and id type) match."""
        arbitration_id = message.arbitration_id
        for can_id, mask, extended in self.filters:
            if extended is not None and extended != message.is_extended_id:
                continue
            if (can_id ^ arbitration_id) & mask == 0:
                return True
        return False

    def close(self) -> None:
        self.socket.close()


#: python-can's udp_multicast datagram: a msgpack map of these fields of the message
UDP_MULTICAST_FIELDS = frozenset({
    'timestamp', 'arbitration_id', 'is_extended_id', 'is_remote_frame', 'is_error_frame',
    'channel', 'dlc', 'data', 'is_fd', 'bitrate_switch', 'error_state_indicator'})
#: the slots of ``can.Message`` that :func:`udp_multicast_unpacker` fills
MESSAGE_SLOTS = frozenset(UDP_MULTICAST_FIELDS | {'is_rx'})
_new_message = object.__new__


def udp_multicast_unpacker() -> Callable[[bytes, float], can.Message]:
    """
    Return ``unpack(datagram, stamp)``: the ``can.Message`` of one udp_multicast datagram.

    The message is received at ``stamp`` [s]. It is filled slot by slot (cheaper than the
    keyword constructor), with the checks that matter here (id range, data length: a
    ValueError); with a ``can.Message`` whose slots are not ``MESSAGE_SLOTS``, python-can's
    own ``unpack_message`` (with its checks) does it.
    """
    import msgpack
    from can.interfaces.udp_multicast.utils import unpack_message
    if set(getattr(can.Message, '__slots__', ())) - {'__weakref__'} != MESSAGE_SLOTS:
        def unpack_checked(data: bytes, stamp: float) -> can.Message:
            return unpack_message(data, replace={'timestamp': stamp}, check=True)
        unpack_checked.slot_filling = False
        return unpack_checked
    unpackb = msgpack.unpackb

    def unpack(data: bytes, stamp: float) -> can.Message:
        fields = unpackb(data, raw=False)
        message = _new_message(can.Message)
        message.timestamp = stamp
        message.arbitration_id = arbitration_id = fields['arbitration_id']
        message.is_extended_id = extended = bool(fields['is_extended_id'])
        message.is_remote_frame = bool(fields['is_remote_frame'])
        message.is_error_frame = bool(fields['is_error_frame'])
        message.channel = fields['channel']
        message.is_fd = is_fd = bool(fields['is_fd'])
        message.data = payload = bytearray(fields['data'])
        message.dlc = fields['dlc']
        message.is_rx = True
        message.bitrate_switch = bool(fields['bitrate_switch'])
        message.error_state_indicator = bool(fields['error_state_indicator'])
        if not (isinstance(arbitration_id, int) and
                0 <= arbitration_id < (1 << 29 if extended else 1 << 11)) or \
                len(payload) > (64 if is_fd else 8):
            raise ValueError(f'impossible frame: id {arbitration_id!r}, {len(payload)} bytes')
        return message
    unpack.slot_filling = True
    return unpack


def create_reader(bus, counters: Counter, direct: bool = True):
    """Return the receive path for ``bus``: direct udp_multicast reads, or ``bus.recv``."""
    if direct and sys.platform.startswith('linux') and \
            type(bus).__name__ == 'UdpMulticastBus':
        try:
            return UdpMulticastReader(bus, counters)
        except (OSError, ImportError, AttributeError, NotImplementedError):
            pass                        # an unexpected python-can: its own recv works
    return BusReader(bus, counters)
