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
Any motor controller described by a DBC file (cantools), mapped by parameters.

One DBC describes one controller; ``left_id_offset`` / ``right_id_offset`` are added to
every frame id of it, so the same file serves both wheels. The mapping names signals as
``Message.Signal``:

* ``velocity_setpoint`` (required) with ``velocity_setpoint_scale``, signal units per motor
  rev/s (60 for rpm); ``enable`` (optional) is set to 1 in every set-point frame while
  driving and 0 in the stop frame; the command frame's other signals are sent as 0.
* ``position`` (optional) in ``counts`` (``counts_per_revolution``, wrapping at
  ``counter_bits``; 0: no wrap) or ``revolutions``; the counter is unwrapped in both
  directions (a step of more than half the counter range is taken as a wrap).
* ``velocity`` (optional) with ``velocity_scale`` (signal units per rev/s); at least one of
  position and velocity is needed: a missing position is integrated from the velocity with
  the frame timestamps, a missing velocity is the position difference over the timestamps.
* ``current`` (motor current [A] times ``current_scale``), ``fault`` (non-zero: fault,
  named by the DBC's value table) and ``bus_voltage``, all optional.

The shipped ``config/generic_motor_controller.dbc`` and ``config/can_dbc_example.yaml`` are
a complete example.
"""

from __future__ import annotations

import math
from pathlib import Path

import can
from ddmr_twin.drive.can.codec import BUS, BusFeedback, CURRENT, CurrentFeedback, ENCODER, \
    EncoderFeedback, HostCodec, MalformedFrame, STATUS, StatusFeedback
from ddmr_twin.drive.can.settings import DbcMapping
from ddmr_twin.errors import ConfigError


def resolve_dbc_file(name: str) -> Path:
    """Find a DBC file by path, or by name in the package's config/ directory."""
    from ddmr_twin.config import config_directory
    if not name:
        raise ConfigError("can.dbc.file = '': a DBC file is required with can.protocol: dbc")
    path = Path(name).expanduser()
    if not path.is_file():
        candidate = Path(config_directory()) / name
        if candidate.is_file():
            return candidate
        raise ConfigError(f'can.dbc.file = {name!r}: no such file (nor in config/)')
    return path


class _Unwrap:
    """A wrapping counter unwrapped into a continuous count."""

    def __init__(self, bits: int) -> None:
        self.modulus = 1 << bits if bits else 0
        self.last = None
        self.total = 0

    def update(self, raw: int) -> int:
        if self.last is None:
            self.total = raw
        elif self.modulus:
            half = self.modulus >> 1
            step = (raw - self.last + half) % self.modulus - half
            self.total += step
        else:
            self.total += raw - self.last
        self.last = raw
        return self.total


class DbcCodec(HostCodec):
    """Two controllers of one DBC, at the frame-id offsets of the mapping."""

    name = 'dbc'
    needs_activation = False

    def __init__(self, mapping: DbcMapping) -> None:
        import cantools
        self.mapping = mapping
        path = resolve_dbc_file(mapping.file)
        try:
            self.database = cantools.database.load_file(str(path))
        except Exception as err:  # noqa: B902 - cantools raises parser-specific errors
            raise ConfigError(f'can.dbc.file = {mapping.file!r}: cannot load: {err}') from None
        self.offsets = (mapping.left_id_offset, mapping.right_id_offset)
        self._command, self._setpoint = self._signal('velocity_setpoint')
        self._enable = self._signal('enable', self._command)[1] if mapping.enable else None
        self._signals = {}          # kind-field -> (message, signal)
        for field in ('position', 'velocity', 'current', 'fault', 'bus_voltage'):
            if getattr(mapping, field):
                self._signals[field] = self._signal(field)
        kinds = []
        self._by_id = {}            # arbitration id -> (side, message, fields)
        for field, (message, signal) in self._signals.items():
            for side, offset in enumerate(self.offsets):
                entry = self._by_id.setdefault(message.frame_id + offset, (side, message, []))
                entry[2].append((field, signal))
        fields = set(self._signals)
        if fields & {'position', 'velocity'}:
            kinds.append(ENCODER)
        if 'current' in fields:
            kinds.append(CURRENT)
        if 'fault' in fields:
            kinds.append(STATUS)
        if 'bus_voltage' in fields:
            kinds.append(BUS)
        self.kinds = tuple(kinds)
        self._kind_message = {}
        for kind, field in ((ENCODER, 'position'), (ENCODER, 'velocity'), (CURRENT, 'current'),
                            (STATUS, 'fault'), (BUS, 'bus_voltage')):
            if field in self._signals:
                self._kind_message.setdefault(kind, self._signals[field][0])
        for message_id in self._by_id:
            if message_id in (self._command.frame_id + o for o in self.offsets):
                raise ConfigError('can.dbc: a feedback message and the command message share '
                                  f'the frame id 0x{message_id:x}')
        self.reset()

    def _signal(self, field: str, message=None) -> tuple:
        text = getattr(self.mapping, field)
        try:
            message_name, signal_name = text.split('.')
            message = self.database.get_message_by_name(message_name)
            signal = message.get_signal_by_name(signal_name)
        except (ValueError, KeyError):
            raise ConfigError(f'can.dbc.{field} = {text!r}: expected Message.Signal of '
                              f'{self.mapping.file}') from None
        return message, signal

    def reset(self) -> None:
        """Forget the counters' history (a new session)."""
        self._unwrap = [_Unwrap(self.mapping.counter_bits) for _ in (0, 1)]
        self._last = [None, None]   # (timestamp, position) for derived position / velocity

    def filters(self) -> list:
        return [{'can_id': message_id, 'can_mask': 0x7FF if message_id < 0x800 else 0x1FFFFFFF,
                 'extended': message_id >= 0x800} for message_id in sorted(self._by_id)]

    def describe(self, side: int) -> str:
        return f'id offset {self.offsets[side]}'

    def decode(self, message):
        if message.is_remote_frame or message.is_error_frame:
            return None
        entry = self._by_id.get(message.arbitration_id)
        if entry is None:
            return None
        side, dbc_message, fields = entry
        if len(message.data) != dbc_message.length:
            raise MalformedFrame(f'{dbc_message.name} of controller {side}: '
                                 f'{len(message.data)} bytes, expected {dbc_message.length}')
        try:
            values = dbc_message.decode(bytes(message.data), decode_choices=False)
        except Exception as err:  # noqa: B902 - cantools raises several decode errors
            raise MalformedFrame(f'{dbc_message.name}: {err}') from None
        for field, signal in fields:
            value = values[signal.name]
            if not math.isfinite(value):
                raise MalformedFrame(f'{dbc_message.name}.{signal.name}: non-finite {value}')
        found = {field: values[signal.name] for field, signal in fields}
        mapping = self.mapping
        out = []
        if 'position' in found or 'velocity' in found:
            out.append(self._encoder(side, found, message.timestamp))
        if 'current' in found:
            out.append(CurrentFeedback(side, found['current'] * mapping.current_scale))
        if 'fault' in found:
            code = int(found['fault'])
            signal = self._signals['fault'][1]
            names = () if code == 0 else (
                str(signal.choices[code]) if signal.choices and code in signal.choices
                else f'FAULT_{code}',)
            out.append(StatusFeedback(side, 'FAULT' if code else 'RUNNING', code == 0, names,
                                      code))
        if 'bus_voltage' in found:
            out.append(BusFeedback(side, float(found['bus_voltage'])))
        return out[0] if len(out) == 1 else tuple(out)

    def _encoder(self, side: int, found: dict, stamp: float) -> EncoderFeedback:
        mapping = self.mapping
        last = self._last[side]
        velocity = found['velocity'] / mapping.velocity_scale if 'velocity' in found else None
        if 'position' in found:
            if mapping.position_unit == 'counts':
                count = self._unwrap[side].update(int(round(found['position'])))
                position = count / mapping.counts_per_revolution
            else:
                position = float(found['position'])
        else:
            position = 0.0 if last is None else last[1] + velocity * max(stamp - last[0], 0.0)
        if velocity is None:
            dt = 0.0 if last is None else stamp - last[0]
            velocity = (position - last[1]) / dt if dt > 0.0 else 0.0
        self._last[side] = (stamp, position)
        return EncoderFeedback(side, position, velocity)

    def velocity_command(self, side: int, velocity: float, enable: bool = True) -> can.Message:
        signal = self._setpoint
        value = velocity * self.mapping.velocity_setpoint_scale
        if signal.minimum is not None:
            value = max(signal.minimum, value)
        if signal.maximum is not None:
            value = min(signal.maximum, value)
        values = {s.name: 0 for s in self._command.signals}
        values[signal.name] = value
        if self._enable is not None:
            values[self._enable.name] = 1 if enable else 0
        data = self._command.encode(values)
        frame_id = self._command.frame_id + self.offsets[side]
        return can.Message(arbitration_id=frame_id, is_extended_id=frame_id >= 0x800,
                           data=data)

    def deactivation(self, side: int) -> list:
        return [self.velocity_command(side, 0.0, enable=False)]

    def poll(self, side: int, kind: str):
        message = self._kind_message.get(kind)
        if message is None:
            return None
        frame_id = message.frame_id + self.offsets[side]
        return can.Message(arbitration_id=frame_id, is_extended_id=frame_id >= 0x800,
                           is_remote_frame=True, dlc=message.length)

    # the controller's side (the emulator) -------------------------------------------------
    def device_decode_command(self, message):
        """``(side, velocity [rev/s], enabled)`` of a command frame, else None."""
        if message.is_remote_frame or message.is_error_frame:
            return None
        for side, offset in enumerate(self.offsets):
            if message.arbitration_id == self._command.frame_id + offset:
                break
        else:
            return None
        if len(message.data) != self._command.length:
            return None
        values = self._command.decode(bytes(message.data), decode_choices=False)
        enabled = True if self._enable is None else bool(values[self._enable.name])
        return side, values[self._setpoint.name] / self.mapping.velocity_setpoint_scale, \
            enabled

    def device_frames(self, side: int, position: float, velocity: float, current: float,
                      fault: int = 0, bus_voltage: float = 48.0, which=None) -> list:
        """Feedback frames of one controller (``which``: message names, None = all)."""
        mapping = self.mapping
        field_values = {'velocity': velocity * mapping.velocity_scale,
                        'current': current / mapping.current_scale, 'fault': fault,
                        'bus_voltage': bus_voltage}
        if mapping.position_unit == 'counts':
            count = int(round(position * mapping.counts_per_revolution))
            field_values['position'] = count % (1 << mapping.counter_bits) \
                if mapping.counter_bits else count
        else:
            field_values['position'] = position
        frames = []
        messages = {}
        for field, (message, signal) in self._signals.items():
            messages.setdefault(message.name, (message, {}))[1][signal.name] = \
                field_values[field]
        for name, (message, values) in messages.items():
            if which is not None and name not in which:
                continue
            full = {s.name: 0 for s in message.signals}
            for signal in message.signals:
                if signal.name in values:
                    value = values[signal.name]
                    if signal.minimum is not None:
                        value = max(signal.minimum, value)
                    if signal.maximum is not None:
                        value = min(signal.maximum, value)
                    full[signal.name] = value
            frame_id = message.frame_id + self.offsets[side]
            frames.append(can.Message(arbitration_id=frame_id, is_extended_id=frame_id >= 0x800,
                                      data=message.encode(full)))
        return frames

    def message_names(self) -> dict:
        """Feedback kind -> DBC message name."""
        return {kind: message.name for kind, message in self._kind_message.items()}
