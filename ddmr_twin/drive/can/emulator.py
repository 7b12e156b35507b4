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
A robot on the bus without a robot: two emulated motor controllers driving the model.

``python -m ddmr_twin can-emulator --robot nico_bot --interface socketcan --channel vcan0``
(any python-can interface), or ``-p can.emulator:=true`` in the node (a ``virtual`` bus in
the node's process). The physics is the sim drive's (:class:`ddmr_twin.drive.sim.SimDrive`,
un-threaded: PI wheel velocity loops standing in for the controllers' velocity loops, the
motor limit and the forward model), stepped here at ``physics_rate`` against the wall
clock. Its robot file may differ from the node's: a "true" robot against the nominal one.

ODrive (0.6 or 0.5 layouts of :mod:`~ddmr_twin.drive.can.odrive`): heartbeat and encoder
estimates at ODrive's default rates (100 ms, 10 ms), Iq and bus voltage/current cyclic only
when their rates are set (else on RTR only, as a real ODrive), the axis state machine (IDLE
-> CLOSED_LOOP_CONTROL on Set_Axis_State, velocity control mode required), errors cleared by
Clear_Errors, and the watchdog, off by default as on a real ODrive: with ``watchdog_timeout``
> 0 (``--watchdog-timeout``) an armed axis without Set_Input_Vel for that long reports
WATCHDOG_TIMER_EXPIRED and goes IDLE. An axis that is not in closed loop holds zero
speed in the emulation (a real one coasts).

DBC (:mod:`~ddmr_twin.drive.can.dbc`): the command frame's velocity and enable signals, the
feedback and status messages of the mapping, at ``encoder_rate`` and 10 Hz; with a
``watchdog_timeout`` > 0, without a command for that long the controller reports fault code 5
and holds zero until commands return.

The reported current (Iq, or the DBC current signal) is the mean of the motor law's current
(:mod:`ddmr_twin.model.motor`) since that motor's previous current report, as a
controller's filtered current is. The controllers interpolate their input as a velocity-ramp
input mode would (:mod:`~ddmr_twin.drive.can.emulated_axis`: over the set-point frames'
interval, so a late frame does not flip the wheel torque within one current report).

Feedback can be degraded: ``noise`` (Gaussian, on the reported velocity [rev/s] and current
[A]), ``drop_rate`` (probability that a feedback frame is not sent), :meth:`CanEmulator.mute`
(a motor falls silent for a while), :meth:`CanEmulator.inject_garbage` (malformed, unknown
and error frames), :meth:`CanEmulator.inject_error` (an axis error). The command line
(:mod:`~ddmr_twin.drive.can.emulator_cli`) takes the same as lines on stdin.
"""

from __future__ import annotations

from collections import Counter
import math
import random
import threading
import time

import can
from ddmr_twin.control.periodic import PeriodicThread
from ddmr_twin.drive.can import odrive
from ddmr_twin.drive.can.emulated_axis import EmulatedAxis, input_ramp
from ddmr_twin.drive.can.factory import create_codec
from ddmr_twin.drive.can.settings import CanSettings
from ddmr_twin.drive.can.units import motor_revolutions
from ddmr_twin.errors import ConfigError, HardwareError

TICKS_PER_WAKEUP = 2
RESYNC_AFTER = 0.1              # [s] a loop further behind than this does not catch up
CATCH_UP_LIMIT = 10             # cyclic frames per kind and motor sent at most per wake-up
STATUS_RATE = 10.0              # [Hz] DBC status message


class CanEmulator:
    """Two emulated controllers on ``interface``/``channel`` driving the forward model."""

    def __init__(self, robot, interface: str = 'virtual', channel: str = 'ddmr_twin',
                 settings: CanSettings | None = None, noise: float = 0.0,
                 drop_rate: float = 0.0, encoder_rate: float = 100.0,
                 heartbeat_rate: float = 10.0, iq_rate: float = 0.0, bus_rate: float = 0.0,
                 watchdog_timeout: float = 0.0, physics_rate: float = 1000.0,
                 controller_bandwidth: float = 10.0, bus_voltage: float = 48.0,
                 encoder_offsets: tuple = (12.25, -3.5), seed: int = 0,
                 bus_options: dict | None = None, setpoint_period: float = 0.01) -> None:
        for name, value, low, high in (('noise', noise, 0.0, 1e3),
                                       ('drop_rate', drop_rate, 0.0, 1.0),
                                       ('encoder_rate', encoder_rate, 1.0, 10000.0),
                                       ('heartbeat_rate', heartbeat_rate, 0.1, 1000.0),
                                       ('iq_rate', iq_rate, 0.0, 10000.0),
                                       ('bus_rate', bus_rate, 0.0, 10000.0),
                                       ('watchdog_timeout', watchdog_timeout, 0.0, 60.0),
                                       ('setpoint_period', setpoint_period, 1e-3, 1.0)):
            if not (math.isfinite(value) and low <= value <= high):
                raise ConfigError(f'{name} = {value!r}: allowed range is [{low:g}, {high:g}]')
        self.robot = robot
        self.interface = interface
        self.channel = channel
        self.settings = settings if settings is not None else CanSettings()
        self.protocol = self.settings.protocol
        self.firmware = self.settings.odrive_firmware
        self.codec = create_codec(self.settings) if self.protocol == 'dbc' else None
        self.node_ids = tuple(self.settings.node_ids)
        self.directions = tuple(self.settings.directions)
        self.noise = noise
        self.drop_rate = drop_rate
        self.rates = {'encoder': encoder_rate, 'heartbeat': heartbeat_rate, 'iq': iq_rate,
                      'bus': bus_rate, 'status': STATUS_RATE}
        self.watchdog_timeout = watchdog_timeout
        self.physics_rate = physics_rate
        self.controller_bandwidth = controller_bandwidth
        self.setpoint_period = setpoint_period
        self.bus_voltage = bus_voltage
        self.bus_options = dict(bus_options or {})
        self._random = random.Random(seed)
        self._axes = (EmulatedAxis(encoder_offsets[0]), EmulatedAxis(encoder_offsets[1]))
        self._lock = threading.Lock()
        self._pending = []          # RTR answers: (side, kind)
        self._sim = None
        self._ticks = 0                 # physics ticks run
        # per motor: (charge [A s], ticks) when its current was last reported, and that
        # current [A]: a report is the mean current since the previous one
        self._reported = [(0.0, 0), (0.0, 0)]
        self._reported_current = [0.0, 0.0]
        self.bus = None
        self._thread = None
        self.frames_sent = 0
        self.sent_by_id = Counter()     # arbitration id -> frames sent
        self.commands_received = 0
        self.send_errors = 0

    # life cycle -------------------------------------------------------------------------
    def start(self) -> None:
        from ddmr_twin.drive.sim import SimDrive
        sim = SimDrive(self.robot, physics_rate=self.physics_rate,
                       controller_bandwidth=self.controller_bandwidth, threaded=False,
                       setpoint_period=self.setpoint_period)
        sim.open()
        options = dict(self.bus_options)
        if self.interface == 'virtual':
            # the frames carry the model's clock (see _wakeup): restamped on send, a wake-up
            # that catches up would bunch the stamps of states further apart
            options.setdefault('preserve_timestamps', True)
        try:
            self.bus = can.Bus(interface=self.interface, channel=self.channel,
                               ignore_config=True, **options)
        except Exception as err:  # noqa: B902 - backends raise CanError, OSError, ...
            raise HardwareError(f'cannot open the CAN bus: interface {self.interface!r}, '
                                f'channel {self.channel!r}: {type(err).__name__}: {err}'
                                ) from err
        self._sim = sim
        # wake every two physics ticks, or every tick when a feedback rate needs it; a late
        # wake-up runs the missed ones (a controller's timer keeps its rates), a stall of
        # more than RESYNC_AFTER restarts the schedule
        self._wakeup_ticks = 1 if max(self.rates.values()) > 0.5 * self.physics_rate \
            else TICKS_PER_WAKEUP
        self._epoch = time.time() - self._ticks * self._sim.dt
        first = time.monotonic() + self._wakeup_ticks / self.physics_rate
        self._due = {kind: first for kind in self.rates}
        self._thread = PeriodicThread('ddmr_twin_can_emulator',
                                      self.physics_rate / self._wakeup_ticks, self._wakeup,
                                      catch_up=RESYNC_AFTER, on_resync=self._resync)

    def stop(self) -> None:
        if self._thread is not None:
            self._thread.stop()
            self._thread = None
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None

    # fault injection --------------------------------------------------------------------
    def mute(self, side: int | None, seconds: float) -> None:
        """No feedback from ``side`` (None: both) for ``seconds``."""
        until = time.monotonic() + seconds
        with self._lock:
            for index in ((0, 1) if side is None else (side,)):
                self._axes[index].muted_until = until

    def inject_error(self, side: int, bits: int | None = None) -> None:
        """Raise an axis error (ODrive: state IDLE; DBC: a fault code)."""
        with self._lock:
            axis = self._axes[side]
            if self.protocol == 'odrive':
                axis.error |= bits if bits is not None else 0x20   # DRV_FAULT (0.6)
                axis.state = odrive.IDLE
                axis.disarm_reason = axis.error
            else:
                axis.fault = bits if bits is not None else 1

    def garbage_frames(self) -> list:
        """Frames a robust host must drop and count, for the node's ids."""
        if self.protocol == 'odrive':
            node = self.node_ids[0]
            return [
                can.Message(arbitration_id=odrive.arbitration_id(node, odrive.HEARTBEAT),
                            is_extended_id=False, data=b'\x01\x02\x03'),
                can.Message(arbitration_id=odrive.arbitration_id(
                    node, odrive.GET_ENCODER_ESTIMATES), is_extended_id=False,
                    data=b'\x00\x00\xc0\x7f\x00\x00\x80\x7f'),          # NaN, +Inf
                can.Message(arbitration_id=odrive.arbitration_id(node, 0x1E),
                            is_extended_id=False, data=bytes(8)),         # unknown id
                can.Message(arbitration_id=0x004, is_error_frame=True, is_extended_id=False,
                            data=bytes([0, 0x10, 0, 0, 0, 0, 0, 0])),   # error-passive
            ]
        frames = []
        names = self.codec.message_names()
        message = self.codec.database.get_message_by_name(names['encoder'])
        frames.append(can.Message(arbitration_id=message.frame_id + self.codec.offsets[0],
                                  is_extended_id=False, data=b'\x01\x02'))
        frames.append(can.Message(arbitration_id=0x004, is_error_frame=True,
                                  is_extended_id=False, data=bytes([0, 0x10, 0, 0, 0, 0, 0, 0])))
        return frames

    def inject_garbage(self) -> int:
        frames = self.garbage_frames()
        for frame in frames:
            self._send(frame)
        return len(frames)

    # ground truth -----------------------------------------------------------------------
    def truth(self) -> dict:
        """Return the model's state: pose, wheel angles/speeds/torques, controller states."""
        with self._lock:
            states = self._sim.read()
            axes = [{'state': odrive.state_name(a.state), 'error': a.error,
                     'enabled': a.enabled, 'fault': a.fault, 'limits': a.limits}
                    for a in self._axes]
        truth = states.ground_truth
        return {'x': truth.x, 'y': truth.y, 'yaw': truth.yaw,
                'forward_speed': truth.forward_speed, 'yaw_rate': truth.yaw_rate,
                'wheel_angles': list(states.position), 'wheel_speeds': list(states.velocity),
                'wheel_torques': list(states.effort), 'axes': axes,
                'frames_sent': self.frames_sent, 'commands_received': self.commands_received,
                'sent_by_id': {f'0x{k:x}': n for k, n in sorted(self.sent_by_id.items())}}

    # the loop ---------------------------------------------------------------------------
    def _send(self, message) -> None:
        try:
            self.bus.send(message, timeout=0.0)
            self.frames_sent += 1
            self.sent_by_id[message.arbitration_id] += 1
        except can.CanError:
            self.send_errors += 1

    def _receive(self) -> None:
        bus = self.bus
        while True:
            try:
                message = bus.recv(0.0)
            except can.CanError:
                return
            if message is None:
                return
            if self.protocol == 'odrive':
                self._odrive_frame(message)
            else:
                self._dbc_frame(message)

    def _odrive_frame(self, message) -> None:
        if message.is_extended_id or message.is_error_frame:
            return
        node, cmd_id = message.arbitration_id >> 5, message.arbitration_id & 0x1F
        if node not in self.node_ids:
            return
        side = self.node_ids.index(node)
        axis = self._axes[side]
        if message.is_remote_frame:
            kind = {odrive.GET_ENCODER_ESTIMATES: 'encoder', odrive.GET_IQ: 'iq',
                    odrive.GET_BUS_VOLTAGE_CURRENT: 'bus', odrive.HEARTBEAT: 'heartbeat',
                    odrive.GET_ERROR: 'error', odrive.GET_TEMPERATURE: 'temperature'}.get(cmd_id)
            if kind is not None:
                self._pending.append((side, kind))
            return
        command = odrive.decode_command(bytes(message.data), cmd_id, self.firmware)
        if command is None:
            return
        self.commands_received += 1
        name, values = command
        now = time.monotonic()
        if name == 'input_vel':
            if math.isfinite(values[0]):
                axis.input_velocity = values[0]
                axis.last_input = now
                axis.setpoint_stamp = message.timestamp
        elif name == 'controller_mode':
            axis.velocity_mode = values[0] == odrive.VELOCITY_CONTROL
        elif name == 'axis_state':
            if values[0] == odrive.CLOSED_LOOP_CONTROL:
                if axis.error == 0 and axis.velocity_mode:
                    axis.state = odrive.CLOSED_LOOP_CONTROL
                    axis.last_input = now
                    axis.input_velocity = 0.0
            elif values[0] == odrive.IDLE:
                axis.state = odrive.IDLE
            elif values[0] == odrive.FULL_CALIBRATION_SEQUENCE and axis.error == 0:
                axis.state = odrive.FULL_CALIBRATION_SEQUENCE   # 0.3 s, then IDLE
                axis.calibrated_at = now + 0.3
        elif name == 'clear_errors':
            axis.error = 0
        elif name == 'limits':
            axis.limits = values
        elif name == 'read_endpoint' and values[0] == self.settings.odrive_watchdog_endpoint \
                and values[0]:
            self._pending.append((side, 'watchdog'))    # <axis>.config.enable_watchdog
        elif name == 'estop':
            axis.error |= 0x2000000 if self.firmware == '0.6' else 0x4000
            axis.state = odrive.IDLE
            axis.disarm_reason = axis.error

    def _dbc_frame(self, message) -> None:
        if message.is_remote_frame:
            names = self.codec.message_names()
            for side, offset in enumerate(self.codec.offsets):
                for kind, name in names.items():
                    frame_id = self.codec.database.get_message_by_name(name).frame_id
                    if message.arbitration_id == frame_id + offset:
                        self._pending.append((side, name))
            return
        command = self.codec.device_decode_command(message)
        if command is None:
            return
        self.commands_received += 1
        side, velocity, enabled = command
        axis = self._axes[side]
        axis.last_input = time.monotonic()
        axis.setpoint_stamp = message.timestamp
        if axis.fault == 5:
            axis.fault = 0
        axis.enabled = enabled and axis.fault == 0 and math.isfinite(velocity)
        axis.input_velocity = velocity if axis.enabled else 0.0

    def _wakeup(self) -> None:
        """Run one wake-up of the loop: commands in, physics ticks, feedback frames out."""
        now = time.monotonic()
        ticks = self._wakeup_ticks
        with self._lock:
            self._receive()
            self._watchdog(now)
            setpoints = []
            for side, axis in enumerate(self._axes):
                active = axis.running if self.protocol == 'odrive' else axis.enabled
                speed = axis.input_velocity * 2.0 * math.pi / self.robot.motor.gear_ratio
                setpoints.append(self.directions[side] * speed if active else 0.0)
            self._input_ramp()
            self._sim.set_wheel_velocities(*setpoints)
            self._sim.advance(ticks)
            self._ticks += ticks
            frames = self._feedback(now, self._due)
            # the model's clock: the time of the state the frames report (the virtual bus
            # is opened to preserve it; udp_multicast and real buses stamp on receipt)
            model_time = self._epoch + self._ticks * self._sim.dt
            for frame in frames:
                frame.timestamp = model_time
        for frame in frames:
            self._send(frame)

    def _input_ramp(self) -> None:
        """Set the ramp of the set-points that came since the last wake-up (the module)."""
        intervals = []
        for axis in self._axes:
            if axis.setpoint_stamp is None or axis.setpoint_stamp == axis.applied_stamp:
                continue
            if axis.applied_stamp is not None:
                intervals.append(axis.setpoint_stamp - axis.applied_stamp)
            axis.applied_stamp = axis.setpoint_stamp
        if not intervals:
            return
        sim = self._sim
        sim.setpoint_period = input_ramp(max(intervals), sim.setpoint_ramp_remaining(),
                                         self.setpoint_period)

    def _resync(self) -> None:
        """After a long stall: the model's clock restarts from the wall clock."""
        self._epoch = time.time() - self._ticks * self._sim.dt

    def _watchdog(self, now: float) -> None:
        for axis in self._axes:
            if axis.state == odrive.FULL_CALIBRATION_SEQUENCE and now >= axis.calibrated_at:
                axis.state = odrive.IDLE
        if self.watchdog_timeout <= 0.0:
            return
        for axis in self._axes:
            if axis.last_input is None or now - axis.last_input <= self.watchdog_timeout:
                continue
            if self.protocol == 'odrive' and axis.running:
                axis.error |= odrive.WATCHDOG_ERROR[self.firmware]
                axis.state = odrive.IDLE
                axis.disarm_reason = axis.error
            elif self.protocol == 'dbc' and axis.enabled:
                axis.fault = 5
                axis.enabled = False
                axis.input_velocity = 0.0

    def _feedback(self, now: float, due: dict) -> list:
        """
        Return the feedback frames due at ``now``: cyclic ones and answers to requests.

        A wake-up that comes late (a loaded machine) sends the cyclic frames of the missed
        periods too, up to ``CATCH_UP_LIMIT`` per kind, so the rates hold on average as a
        controller's own timer keeps them; a longer stall is not made up.
        """
        requested = set(self._pending)
        self._pending.clear()
        repeats = {}                    # cyclic kind -> frames due since the last wake-up
        for kind, rate in self.rates.items():
            if rate > 0.0 and now >= due[kind]:
                missed = int((now - due[kind]) * rate) + 1
                repeats[kind] = min(missed, CATCH_UP_LIMIT)
                due[kind] += missed / rate
        if not repeats and not requested:
            return []
        states = self._sim.read()
        motor = self.robot.motor
        frames = []
        for side, axis in enumerate(self._axes):
            if now < axis.muted_until:
                continue
            direction = self.directions[side]
            wheel_speed = states.velocity[side]
            position = motor_revolutions(states.position[side], motor.gear_ratio,
                                         direction) + axis.offset
            velocity = motor_revolutions(wheel_speed, motor.gear_ratio, direction)
            current = direction * self._mean_current(side, states, repeats, requested)
            if self.noise > 0.0:
                velocity += self._random.gauss(0.0, self.noise)
                current += self._random.gauss(0.0, self.noise)
            feedback = self._odrive_feedback if self.protocol == 'odrive' \
                else self._dbc_feedback
            for repeat in range(max(repeats.values(), default=1)):
                cyclic = {kind for kind, count in repeats.items() if count > repeat}
                frames.extend(feedback(side, axis, cyclic, requested if repeat == 0 else (),
                                       position, velocity, current))
        if self.drop_rate > 0.0:
            frames = [f for f in frames if self._random.random() >= self.drop_rate]
        return frames

    def _mean_current(self, side: int, states, repeats: dict, requested: set) -> float:
        """
        Return the motor current to report [A], forward sense: its mean since the last one.

        A controller reports a filtered Iq, not one sample of its PWM-rate current; here the
        filter is the mean over the interval since the motor's previous current report (the
        sim drive integrates the currents the motor law draws, tick by tick), so that the
        torque the node rebuilds from it has the inertial torques of every tick in it. Only
        an Iq report closes the interval: an ODrive bus voltage/current answer (diagnostics)
        shows the mean so far and leaves the filter running (it used to restart it, so the
        next Iq covered only the time since the bus answer while the node held it over the
        whole interval since the previous Iq: up to 2.9 A off, about once a second).
        """
        if self.protocol == 'odrive':
            closing = 'iq' in repeats or (side, 'iq') in requested
            reporting = closing or 'bus' in repeats or (side, 'bus') in requested
        else:
            closing = reporting = 'encoder' in repeats or any(s == side for s, _ in requested)
        charge, ticks = self._reported[side]
        if not reporting or states.current_impulse is None or self._ticks <= ticks:
            return self._reported_current[side]
        mean = (states.current_impulse[side] - charge) / ((self._ticks - ticks) * self._sim.dt)
        if closing:
            self._reported_current[side] = mean
            self._reported[side] = (states.current_impulse[side], self._ticks)
        return mean

    def _odrive_feedback(self, side, axis, cyclic, requested, position, velocity,
                         current) -> list:
        node = self.node_ids[side]
        frames = []
        if 'encoder' in cyclic or (side, 'encoder') in requested:
            frames.append(odrive.encoder_estimates(node, position, velocity))
        if 'iq' in cyclic or (side, 'iq') in requested:
            frames.append(odrive.iq(node, current, current))
        if 'bus' in cyclic or (side, 'bus') in requested:
            frames.append(odrive.bus_voltage_current(node, self.bus_voltage, abs(current)
                                                     * 0.1))
        if 'heartbeat' in cyclic or (side, 'heartbeat') in requested:
            frames.append(odrive.heartbeat(node, axis.error, axis.state, 0, self.firmware,
                                           motor_error_flag=bool(axis.error)))
        if (side, 'error') in requested and self.firmware == '0.6':
            frames.append(odrive.get_error(node, axis.error, axis.disarm_reason))
        if (side, 'watchdog') in requested:
            frames.append(odrive.endpoint_value(node, self.settings.odrive_watchdog_endpoint,
                                                bytes([self.watchdog_timeout > 0.0])))
        if (side, 'temperature') in requested and self.firmware == '0.6':
            frames.append(odrive.temperature(node, 35.0, math.nan))     # no motor thermistor
        return frames

    def _dbc_feedback(self, side, axis, cyclic, requested, position, velocity,
                      current) -> list:
        names = self.codec.message_names()
        which = set()
        if 'encoder' in cyclic:
            which.update(names.get(k) for k in ('encoder', 'current') if k in names)
        if 'status' in cyclic:
            which.update(names.get(k) for k in ('status', 'bus') if k in names)
        which.update(name for s, name in requested if s == side)
        if not which:
            return []
        return self.codec.device_frames(side, position, velocity, current, axis.fault,
                                        self.bus_voltage, which)
