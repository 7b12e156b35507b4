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
A minimal ODrive 0.6 stand-in for the safety tests, and a sniffer that decodes every frame.

Written apart from the project's emulator (no model, no shared code but the frame layouts of
``ddmr_twin.drive.can.odrive``, which the codec tests check against ODrive's sources), with
the timing each case needs: :class:`StandIn` arms ``arming_delay`` after the request (a slow
calibration), can ``reboot`` (silence, then IDLE at position 0 with its first heartbeat
``heartbeat_delay`` after its first encoder frame) and raise errors. Its axes follow their
velocity input at once in closed loop and stop in IDLE. :class:`Sniffer` is a separate bus
on the same channel that keeps every frame with its receive time, decoded.
"""

import struct
import threading
import time

import can
from ddmr_twin.drive.can import odrive

ENCODER_PERIOD = 0.01           # [s] ODrive's defaults
HEARTBEAT_PERIOD = 0.1


class Axis:

    def __init__(self, node_id: int, position: float) -> None:
        self.node_id = node_id
        self.state = odrive.IDLE
        self.error = 0
        self.velocity_mode = False
        self.input = 0.0            # [rev/s]
        self.velocity = 0.0
        self.position = position    # [rev]
        self.closed_loop_at = None  # monotonic time the requested closed loop begins
        self.silent_until = 0.0
        self.heartbeat_from = 0.0   # no heartbeat before this (a rebooting controller)


class StandIn:
    """Two ODrive axes (node ids ``node_ids``) on ``channel`` of python-can's virtual bus."""

    def __init__(self, channel: str, node_ids=(3, 5), arming_delay: float = 0.0,
                 positions=(12.25, -3.5)) -> None:
        self.bus = can.Bus(interface='virtual', channel=channel, ignore_config=True)
        self.axes = [Axis(node_id, p) for node_id, p in zip(node_ids, positions)]
        self.arming_delay = arming_delay
        self.lock = threading.Lock()
        self.running = True
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.running = False
        self.thread.join(2.0)
        self.bus.shutdown()

    def reboot(self, side: int, silence: float, heartbeat_delay: float = 0.0,
               reset_position: bool = True) -> None:
        """
        Fall silent for ``silence``, come back IDLE, the heartbeat ``heartbeat_delay`` later.

        ``reset_position``: the encoder estimate starts again at 0 (an incremental encoder);
        False: where it was (an absolute encoder).
        """
        with self.lock:
            axis = self.axes[side]
            now = time.monotonic()
            axis.silent_until = now + silence
            axis.heartbeat_from = now + silence + heartbeat_delay
            axis.state, axis.error, axis.velocity_mode = odrive.IDLE, 0, False
            axis.input = axis.velocity = 0.0
            if reset_position:
                axis.position = 0.0
            axis.closed_loop_at = None

    def fault(self, side: int, bits: int = 0x20) -> None:
        """Raise errors (DRV_FAULT): the axis goes IDLE."""
        with self.lock:
            axis = self.axes[side]
            axis.error |= bits
            axis.state = odrive.IDLE
            axis.closed_loop_at = None

    def mute(self, side: int, seconds: float) -> None:
        with self.lock:
            self.axes[side].silent_until = time.monotonic() + seconds

    def _command(self, message, now: float) -> None:
        if message.is_remote_frame or message.is_extended_id:
            return
        node, cmd = message.arbitration_id >> 5, message.arbitration_id & 0x1F
        for axis in self.axes:
            if axis.node_id != node or now < axis.silent_until:
                continue
            data = bytes(message.data)
            if cmd == odrive.SET_INPUT_VEL and axis.state == odrive.CLOSED_LOOP_CONTROL:
                axis.input = struct.unpack_from('<f', data)[0]
            elif cmd == odrive.SET_CONTROLLER_MODE:
                axis.velocity_mode = struct.unpack_from('<I', data)[0] == odrive.VELOCITY_CONTROL
            elif cmd == odrive.SET_AXIS_STATE:
                state = struct.unpack_from('<I', data)[0]
                if state == odrive.IDLE:
                    axis.state, axis.closed_loop_at = odrive.IDLE, None
                elif state == odrive.CLOSED_LOOP_CONTROL and axis.error == 0 and \
                        axis.velocity_mode and axis.closed_loop_at is None and \
                        axis.state != odrive.CLOSED_LOOP_CONTROL:
                    axis.closed_loop_at = now + self.arming_delay
            elif cmd == odrive.CLEAR_ERRORS:
                axis.error = 0
            elif cmd == odrive.ESTOP:
                axis.error |= 0x2000000         # ESTOP_REQUESTED
                axis.state, axis.closed_loop_at = odrive.IDLE, None

    def _loop(self) -> None:
        next_encoder = next_heartbeat = time.monotonic()
        last = time.monotonic()
        while self.running:
            while (message := self.bus.recv(0.0)) is not None:
                with self.lock:
                    self._command(message, time.monotonic())
            now = time.monotonic()
            frames = []
            with self.lock:
                dt, last = now - last, now
                for axis in self.axes:
                    if axis.closed_loop_at is not None and now >= axis.closed_loop_at:
                        axis.state, axis.closed_loop_at, axis.input = \
                            odrive.CLOSED_LOOP_CONTROL, None, 0.0
                    axis.velocity = axis.input if axis.state == odrive.CLOSED_LOOP_CONTROL \
                        else 0.0
                    axis.position += axis.velocity * dt
                    if now < axis.silent_until:
                        continue
                    if now >= next_encoder:
                        frames.append(odrive.encoder_estimates(axis.node_id, axis.position,
                                                               axis.velocity))
                    if now >= next_heartbeat and now >= axis.heartbeat_from:
                        frames.append(odrive.heartbeat(axis.node_id, axis.error, axis.state))
                if now >= next_encoder:     # late: the missed periods are not made up
                    missed = int((now - next_encoder) / ENCODER_PERIOD) + 1
                    next_encoder += ENCODER_PERIOD * missed
                if now >= next_heartbeat:
                    next_heartbeat += HEARTBEAT_PERIOD
            for frame in frames:
                try:
                    self.bus.send(frame)
                except can.CanError:
                    pass
            time.sleep(0.002)


class Sniffer:
    """Every frame on ``channel`` with its send time, and the decoded set-points."""

    def __init__(self, channel: str) -> None:
        self.bus = can.Bus(interface='virtual', channel=channel, ignore_config=True,
                           rx_queue_size=0)
        self.frames = []            # (time.time() when sent, message)
        self.running = True
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self) -> None:
        while self.running:
            message = self.bus.recv(0.01)
            if message is not None:     # stamped when sent (the virtual bus's time.time())
                self.frames.append((message.timestamp, message))

    def close(self) -> None:
        self.running = False
        self.thread.join(1.0)
        self.bus.shutdown()

    def mark(self) -> int:
        return len(self.frames)

    def commands(self, cmd_id: int, start: int = 0) -> list:
        """``(time, node, data)`` of the data frames with command ``cmd_id`` since ``start``."""
        return [(t, m.arbitration_id >> 5, bytes(m.data)) for t, m in self.frames[start:]
                if not m.is_remote_frame and m.arbitration_id & 0x1F == cmd_id]

    def setpoints(self, node: int, start: int = 0) -> list:
        """``(time, velocity [rev/s])`` of the Set_Input_Vel frames to ``node``."""
        return [(t, struct.unpack_from('<f', data)[0])
                for t, n, data in self.commands(odrive.SET_INPUT_VEL, start) if n == node]

    def setpoints_with_heartbeat(self, node: int, start: int = 0,
                                 learning: float = 0.0) -> list:
        """
        ``(time, velocity, heartbeats)`` of each set-point to ``node``.

        ``heartbeats`` are the ``(error, state, age [s])`` the drive may have acted on: the
        last one sent at least ``learning`` [s] before the set-point (the drive cannot know
        a later one yet) and those sent since (it may know them already); empty: none yet.
        """
        beats = []                  # (time, (error, state))
        setpoints = []
        for index, (t, m) in enumerate(self.frames):
            if m.is_remote_frame or m.arbitration_id >> 5 != node:
                continue
            cmd = m.arbitration_id & 0x1F
            if cmd == odrive.HEARTBEAT:
                beats.append((t, struct.unpack_from('<IB', bytes(m.data))))
            elif cmd == odrive.SET_INPUT_VEL and index >= start:
                setpoints.append((t, struct.unpack_from('<f', bytes(m.data))[0]))
        out = []
        for t, velocity in setpoints:
            known = [beat for beat in beats if beat[0] <= t - learning][-1:]
            known += [beat for beat in beats if t - learning < beat[0] <= t]
            out.append((t, velocity, [(*state, t - sent) for sent, state in known]))
        return out
