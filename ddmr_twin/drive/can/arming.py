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
The arming state machine of one motor controller: :class:`Arming`, one transition function.

``WAITING`` until the controller is first heard (not a fault: controllers may come up after
the node), ``ACTIVATING`` (velocity control and CLOSED_LOOP_CONTROL requested, with
Set_Limits, resent every ``ACTIVATION_RETRY``) until a heartbeat received after the first
request says closed loop, ``ARMED``, ``FAULTED`` (with its :class:`FaultRecord`); ``MANUAL``
while a state requested by ``~/axis_state`` holds; ``STOPPED`` while the drive is not
started. :meth:`ArmingMachine.transition` is the one place where the state changes, besides
the drive's start and stop, :meth:`ArmingMachine.rearm` (``~/clear_faults``, a requested
closed loop) and a manual request.

A FAULTED motor reports its record every tick until it is re-armed: by ``~/clear_faults``,
or with ``can.fault_recovery`` ``auto`` after ``REARM_DELAY`` (Clear_Errors first), while
the :class:`~ddmr_twin.drive.can.faults.FaultBook` allows another recovery. Nothing here
reads a clock or touches a bus: the caller passes ``now`` and sends the frames added to
``out``.
"""

from __future__ import annotations

import enum
import math
from typing import Callable

from ddmr_twin.drive.can.codec import ERROR as ERRORS, STATUS
from ddmr_twin.drive.can.faults import FaultBook, FaultRecord

ACTIVATION_RETRY = 0.5          # [s] resend the arming frames after this
ACTIVATION_TIMEOUT = 3.0        # [s] not armed after this: fault
REARM_DELAY = 1.0               # [s] can.fault_recovery auto waits this after a controller fault
WATCHDOG_ANSWER_TIMEOUT = 1.0   # [s] Read_Endpoint of enable_watchdog unanswered: cannot check
SIDES = ('left', 'right')


class Arming(str, enum.Enum):
    """A motor's arming state (see the module)."""

    STOPPED = 'stopped'         # the drive is not started
    WAITING = 'waiting'         # started, nothing heard from the controller yet
    ACTIVATING = 'activating'   # closed loop requested, not confirmed yet
    ARMED = 'armed'
    FAULTED = 'faulted'
    MANUAL = 'manual'           # a state requested by ~/axis_state: not armed by the drive


def motor_name(codec, side: int) -> str:
    """Return how faults and notices name a motor: 'left motor (node 3)'."""
    return f'{SIDES[side]} motor ({codec.describe(side)})'


class ArmingMachine:
    """
    Arms both motors of one codec (the drive's lock held around every call).

    ``limits``: per side (velocity [rev/s], current [A]) for Set_Limits with each request,
    or None. ``counters``: the drive's (appeared, controller_faults, rearms).
    ``notify(level, text)``: a line for the node's log.
    """

    def __init__(self, codec, settings, limits, faults: FaultBook, counters,
                 notify: Callable[[str, str], None]) -> None:
        self.codec = codec
        self.settings = settings
        self.limits = limits
        self.faults = faults
        self.counters = counters
        self.notify = notify
        self.watchdog_noted = False     # "cannot check the watchdog" said (once per drive)

    def rearm(self, motor, now: float) -> None:
        """Start arming again."""
        heard = bool(motor.received)
        motor.arming = Arming.ACTIVATING if heard else Arming.WAITING
        motor.arming_since = now
        motor.activation_sent = -math.inf

    def fault(self, side: int, motor, kind: str, text: str, now: float) -> list:
        """Move the motor to FAULTED with its fault record; return ``[record]``."""
        motor.arming = Arming.FAULTED
        motor.arming_since = now
        motor.fault_record = FaultRecord(side, kind, text, now)
        if kind == 'controller':
            self.counters['controller_faults'] += 1
        if ERRORS in self.codec.kinds and kind in ('controller', 'reboot', 'arming'):
            motor.ask_errors = True     # why it disarmed: Get_Error (0.6), next tick
        return [motor.fault_record]

    def transition(self, side: int, motor, now: float, out: list) -> list:
        """Advance one motor's arming state at ``now``; return its fault records."""
        codec = self.codec
        name = motor_name(codec, side)
        state = motor.arming
        if state in (Arming.STOPPED, Arming.MANUAL):
            motor.reboots.clear()
            return []
        if motor.reboots:
            record = motor.reboots[-1]
            motor.reboots.clear()
            if state is not Arming.FAULTED or motor.fault_record.kind != 'reboot':
                return self.fault(side, motor, 'reboot', record.text, now)
        seen = motor.received.get(STATUS)
        fresh = seen is not None and motor.status_trusted and \
            now - seen <= self.settings.heartbeat_timeout
        errors = f', errors {", ".join(motor.errors)}' if motor.errors else ''
        if state is Arming.WAITING:
            if not motor.received:
                return []
            self.notify('info', f'{name}: controller heard ({motor.state}): arming it')
            self.counters['appeared'] += 1
            motor.arming = state = Arming.ACTIVATING
            motor.arming_since = now
            motor.activation_sent = -math.inf
        if state is Arming.ACTIVATING:
            return self._activating(side, motor, now, out, name, fresh, seen, errors)
        if state is Arming.ARMED:
            self._check_watchdog(name, motor, now)
            if fresh and (motor.errors or not motor.running):
                if motor.gap_since is not None and not motor.errors:
                    return self.fault(side, motor, 'reboot', f'{name} rebooted (or was '
                                      f'disarmed): {motor.state} after a feedback gap', now)
                return self.fault(side, motor, 'controller', f'{name}: {motor.state}{errors}',
                                  now)
            if fresh and motor.gap_since is not None and now - motor.received.get(
                    'encoder', -math.inf) <= self.settings.feedback_timeout:
                motor.gap_since = None      # feedback and a closed-loop status are back
            return []
        # FAULTED: the record stays (with the errors the controller reports now) until a
        # re-arm
        record = motor.fault_record
        refreshed = fresh and motor.errors and record.kind == 'controller'
        if refreshed:
            record.text = f'{name}: {motor.state}{errors}'
        if motor.received.get(ERRORS, -math.inf) >= record.since and (
                refreshed or record.disarm_reason is None):     # Get_Error's answer
            record.disarm_reason = motor.disarm_reason
        if now - motor.arming_since >= REARM_DELAY and self.faults.may_rearm(now):
            out.extend(codec.clear_errors(side))
            self.counters['rearms'] += 1
            self.rearm(motor, now)
            return []
        return [record]

    def _activating(self, side: int, motor, now: float, out: list, name: str, fresh: bool,
                    seen: float | None, errors: str) -> list:
        codec = self.codec
        if not codec.needs_activation:
            if STATUS not in codec.kinds or (fresh and motor.running and not motor.errors):
                motor.arming = Arming.ARMED
                motor.gap_since = None
                return []
            if fresh and motor.errors:
                return self.fault(side, motor, 'controller', f'{name}: {motor.state}{errors}',
                                  now)
        elif fresh and motor.activation_sent > -math.inf and \
                seen > motor.activation_first and motor.running and not motor.errors:
            motor.arming = Arming.ARMED
            motor.gap_since = None
            query = codec.watchdog_query(side)
            if query and motor.watchdog_asked is None:
                motor.watchdog_asked = now
                out.extend(query)
            elif not query and not self.watchdog_noted:
                self.watchdog_noted = True
                self.notify('warn', 'cannot check the ODrive watchdog over CAN Simple (set '
                            'can.odrive.watchdog_endpoint on 0.6): make sure <axis>.config.'
                            'enable_watchdog = True and <axis>.config.watchdog_timeout is '
                            'about 0.2 s on both axes, or the controllers keep the last '
                            'set-point if this node dies')
            return []
        if now - motor.arming_since > ACTIVATION_TIMEOUT:
            heard = (f'last heartbeat {motor.state}{errors}, {now - seen:.2f} s ago'
                     if seen is not None else 'no heartbeat since the request')
            return self.fault(side, motor, 'arming', f'{name} did not enter closed-loop '
                              f'velocity control within {ACTIVATION_TIMEOUT:g} s ({heard})',
                              now)
        if codec.needs_activation and now - motor.activation_sent >= ACTIVATION_RETRY:
            if motor.activation_sent == -math.inf:
                motor.activation_first = now
            motor.activation_sent = now
            if self.limits is not None:
                out.extend(codec.limits(side, *self.limits[side]))
            out.extend(codec.activation(side))
        return []

    def _check_watchdog(self, name: str, motor, now: float) -> None:
        """Say once what the Read_Endpoint of ``enable_watchdog`` found."""
        if motor.watchdog_asked is None or motor.watchdog_asked is False:
            return
        if motor.watchdog_on is True:
            self.notify('info', f'{name}: watchdog enabled')
        elif motor.watchdog_on is False:
            self.notify('warn', f'{name}: the watchdog is off (<axis>.config.enable_watchdog '
                        '= False): the controller keeps the last set-point if this node '
                        'dies; enable it (watchdog_timeout about 0.2 s)')
        elif now - motor.watchdog_asked > WATCHDOG_ANSWER_TIMEOUT:
            self.notify('warn', f'{name}: no answer to Read_Endpoint '
                        f'{self.settings.odrive_watchdog_endpoint} (enable_watchdog): cannot '
                        'check the watchdog; is can.odrive.watchdog_endpoint the id of this '
                        "firmware's flat_endpoints.json?")
        else:
            return
        motor.watchdog_asked = False        # said once
