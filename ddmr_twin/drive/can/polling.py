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
The RTR poll scheduler: ask a controller for what it does not send by itself.

Each service tick :meth:`PollScheduler.due` adds the remote frames due for one motor.
Encoder, current (Iq), bus voltage/current and temperature are polled when their codec
has them: a kind that has not arrived for ``POLL_AFTER`` control periods starts being
polled; while polling (a request within the last second) it is asked every half period
(a period for the slow kinds, bus and temperature, at most every ``BUS_POLL_PERIOD``)
until it turns out to be cyclic: more frames than requests since the polling began
(answers that come late, several at once on a loaded machine, are not). Half a period
since the last request, not a whole one: after a late tick the next comes less than a
period later. A silent motor (no encoder feedback) answers no request either: only its
encoder is asked for, and the others start afresh when it speaks again. Get_Error is asked
once when the arming machine wants to know why an axis disarmed. Nothing here reads a
clock or touches a bus.
"""

from __future__ import annotations

import math

from ddmr_twin.drive.can.codec import BUS, CURRENT, ENCODER, ERROR as ERRORS, TEMPERATURE

POLL_AFTER = 2.5                # control periods without a needed feedback: poll it (RTR)
BUS_POLL_PERIOD = 1.0           # [s] bus voltage (diagnostics only) is polled at most this often
POLLED_KINDS = (ENCODER, CURRENT, BUS, TEMPERATURE)


class PollScheduler:
    """The polls of one codec at the control ``period`` [s]."""

    def __init__(self, codec, period: float) -> None:
        self.codec = codec
        self.period = period
        self.kinds = tuple(kind for kind in POLLED_KINDS if kind in codec.kinds)

    def due(self, side: int, motor, now: float, silent: bool, out: list) -> None:
        """Add the remote frames due for ``motor`` at ``now`` to ``out``; count them."""
        codec = self.codec
        if motor.ask_errors and not silent:
            motor.ask_errors = False
            out.append(codec.poll(side, ERRORS))
        for kind in self.kinds:
            if silent and kind is not ENCODER:
                # a silent controller answers no request either; polling again afterwards
                # starts afresh
                motor.polled.pop(kind, None)
                continue
            slow = kind in (BUS, TEMPERATURE)
            period = BUS_POLL_PERIOD if slow else self.period
            seen_kind = motor.received.get(kind, -math.inf)
            asked = motor.polled.get(kind, -math.inf)
            polling = now - asked < 1.0 + period
            if polling:
                base_polls, base_counts = motor.poll_base.get(kind, (0, 0))
                cyclic = motor.counts[kind] - base_counts > motor.polls[kind] - base_polls + 1
                gap = period if slow else 0.5 * period
                due = now - asked >= gap and not cyclic
            else:
                due = now - seen_kind > POLL_AFTER * period
            if due:
                message = codec.poll(side, kind)
                if message is not None:
                    if not polling:
                        motor.poll_base[kind] = (motor.polls[kind], motor.counts[kind])
                    motor.polled[kind] = now
                    motor.polls[kind] += 1
                    out.append(message)
