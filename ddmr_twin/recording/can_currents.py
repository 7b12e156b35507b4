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
Motor currents rebuilt from the raw CAN frames of a hardware-mode bag (``~/can/rx``).

The frames are decoded with the node's own codec (:mod:`ddmr_twin.drive.can`), so a bag
without a current topic still gives the currents the motor controllers reported.
"""

from __future__ import annotations

from ddmr_twin.recording.bag_messages import message_stamp_ns


class _Frame:
    """A recorded can_msgs/msg/Frame in the shape a python-can codec decodes."""

    __slots__ = ('arbitration_id', 'is_extended_id', 'is_remote_frame', 'is_error_frame',
                 'dlc', 'data', 'timestamp')

    def __init__(self, message, stamp_ns: int) -> None:
        self.arbitration_id = int(message.id)
        self.is_extended_id = bool(message.is_extended)
        self.is_remote_frame = bool(message.is_rtr)
        self.is_error_frame = bool(message.is_error)
        self.dlc = int(message.dlc)
        self.data = bytearray(bytes(message.data)[:self.dlc])
        self.timestamp = stamp_ns * 1e-9


def can_currents(frames: list, explain: dict, warnings: list):
    """
    Motor currents [A] per side, ``[[(stamp_ns, I), ...], [...]]``, from raw CAN frames.

    The frames are decoded with the node's own codec (``ddmr_twin.drive.can``), configured
    by the ``can.*`` parameters the recording stored in its ``ddmr_twin`` metadata record;
    each current is turned into the wheel's forward sense by ``can.left/right.direction``,
    as the hardware drive does. None (and a warning) when the bag does not say how.
    """
    text = explain.get('parameters')
    if not text:
        warnings.append('raw CAN frames in the bag, but no recorded can.* parameters to '
                        'decode them with: motor currents not rebuilt')
        return None
    try:
        import yaml
        from ddmr_twin.drive.can.codec import CurrentFeedback
        from ddmr_twin.drive.can.factory import create_codec
        from ddmr_twin.drive.can.settings import can_settings_from_values
        parameters = yaml.safe_load(text) or {}
        settings = can_settings_from_values({k: v for k, v in parameters.items()
                                             if k.startswith('can.')})
        codec = create_codec(settings)
    except Exception as err:  # noqa: B902 - any failure here only loses the currents
        warnings.append(f'cannot decode the raw CAN frames ({type(err).__name__}: {err}): '
                        'motor currents not rebuilt')
        return None
    out: list = [[], []]
    bad = 0
    for item in frames:
        stamp = message_stamp_ns(item.message, item.log_time_ns)
        try:
            feedback = codec.decode(_Frame(item.message, stamp))
        except Exception:  # noqa: B902 - a malformed frame is skipped, as the drive does
            bad += 1
            continue
        if isinstance(feedback, CurrentFeedback):
            side = feedback.side
            out[side].append((stamp, settings.directions[side] * float(feedback.current)))
    if bad:
        warnings.append(f'{bad} CAN frames did not decode (skipped)')
    if not all(out):
        warnings.append('the raw CAN frames hold no motor current feedback of both motors')
        return None
    return out


__all__ = ['can_currents']
