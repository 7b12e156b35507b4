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
Faults of the CAN drive as records, and the one recovery policy (``can.fault_recovery``).

A fault is a :class:`FaultRecord` (side, kind, text, since). Kinds: ``feedback`` (no
encoder frames), ``status`` (no heartbeat), ``controller`` (errors, left closed loop, a DBC
fault code), ``reboot`` (a heartbeat without errors outside closed loop after a feedback
gap, or a position step the velocity does not explain), ``arming`` (not in closed loop in
time), ``bus``, ``send``, ``service`` (the drive's own), ``estop`` and ``policy``.

:class:`FaultBook` keeps the causes present now (``active``, rebuilt every service tick
from that tick's conditions) and the ``latched`` ones (held until :meth:`FaultBook.clear`,
the node's ``~/clear_faults``). ``latch`` (the default) latches every new fault; ``auto``
lets a fault end with its cause and allows ``can.auto_recovery_limit`` recoveries in
``can.auto_recovery_window``; the next fault then latches, with a ``policy`` record saying so.
It also keeps what the diagnostics report of each motor: the faults since start, the last
one, and the worst level since the last report (its window).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Callable

from ddmr_twin.control.diagnostics import DiagnosticLevel

LATCHED = ' (latched until ~/clear_faults)'


@dataclass
class FaultRecord:
    """One fault: ``side`` 0/1 (None: the bus or the drive), ``kind``, text, start time."""

    side: int | None
    kind: str                   # see the module
    text: str
    since: float                # monotonic [s]
    #: why the axis disarmed (ODrive 0.6 Get_Error's answer; None: not read)
    disarm_reason: tuple | None = None

    @property
    def key(self) -> tuple:
        return (self.side, self.kind)

    @property
    def message(self) -> str:
        """Return the text with the disarm reason, when it was read."""
        if self.disarm_reason is None:
            return self.text
        return f'{self.text} (disarm reason: {", ".join(self.disarm_reason) or "none"})'


class FaultBook:
    """The active and latched faults, the recovery policy and the per-motor fault history."""

    def __init__(self, policy: str, limit: int, window: float, counters,
                 notify: Callable[[str, str], None]) -> None:
        self.auto = policy == 'auto'
        self.limit = limit
        self.window = window
        self.counters = counters            # the drive's: faults, recoveries
        self.notify = notify                # notify(level, text): the node's log, once
        self.active = {}                    # key -> FaultRecord: the causes present now
        self.latched = {}                   # key -> FaultRecord: held until clear()
        self.recoveries = deque()           # monotonic times of automatic recoveries
        self.fault = None                   # the text of every active and latched fault
        self.recovered_at = float('-inf')
        self.last_fault = ''
        # per motor: faults since start, the last one and when, the worst since the report
        self.counts = [0, 0]
        self.last_texts = ['', '']
        self.last_times = [None, None]
        self.window_levels = [DiagnosticLevel.OK, DiagnosticLevel.OK]
        self.window_texts = ['', '']
        self.bus_window = DiagnosticLevel.OK
        self.bus_window_text = ''

    def may_recover(self, now: float) -> bool:
        """Tell whether an automatic recovery is allowed now (the limit in the window)."""
        window = self.window
        while self.recoveries and now - self.recoveries[0] > window:
            self.recoveries.popleft()
        return len(self.recoveries) < self.limit

    def may_rearm(self, now: float) -> bool:
        """Tell whether ``auto`` may re-arm a faulted controller now (nothing latched)."""
        return self.auto and not self.latched and self.may_recover(now)

    def apply(self, conditions: list, now: float) -> None:
        """Turn one service tick's fault conditions into the active and latched faults."""
        active = {}
        for record in conditions:
            key = record.key
            if key in active:
                if record is not active[key]:
                    active[key].text += f'; {record.text}'
                continue
            before = self.active.get(key)
            if before is not None:
                record.since = before.since
            else:
                self.new_fault(record, now)
            active[key] = record
        self.active = active
        self.update(now)

    def raise_active(self, record: FaultRecord, now: float) -> None:
        """Add one active fault between two ticks (a service error), counted once."""
        if record.key not in self.active:
            self.new_fault(record, now)
        self.active[record.key] = record
        self.update(now)

    def latch(self, record: FaultRecord, now: float) -> None:
        """Latch ``record`` whatever the policy (the emergency stop)."""
        if record.key not in self.latched:
            self.counters['faults'] += 1
            self.note_window(record)
        self.latched[record.key] = record
        self.update(now)

    def clear(self) -> list:
        """
        Forget the latched faults and the recoveries (``~/clear_faults``).

        The arming's records end (the motors are re-armed); causes still present stay.
        Returns the texts of the latched faults that were cleared.
        """
        cleared = [record.message for record in self.latched.values()]
        self.latched.clear()
        self.recoveries.clear()
        self.active = {key: record for key, record in self.active.items()
                       if record.kind not in ('controller', 'reboot', 'arming')}
        self.fault = '; '.join(self.texts()) or None
        return cleared

    def update(self, now: float) -> None:
        """Set the fault text from the active and latched faults."""
        fault = '; '.join(self.texts()) or None
        if fault is None and self.fault is not None:
            self.recovered_at = now
            self.last_fault = self.fault
            if self.auto:
                self.recoveries.append(now)        # an automatic recovery
                self.counters['recoveries'] += 1
        self.fault = fault

    def texts(self, side=all) -> list:
        """Return the texts of the active and latched faults (of ``side``)."""
        latched = self.latched
        texts = [r.message + (LATCHED if k in latched else '')
                 for k, r in self.active.items() if side is all or r.side == side]
        texts += [r.message + LATCHED for k, r in latched.items()
                  if k not in self.active and (side is all or r.side == side)]
        return texts

    def drive_wide(self) -> list:
        """Return the texts of the active and latched faults of the bus or the drive."""
        return [r.message for r in list(self.active.values()) + list(self.latched.values())
                if r.side is None]

    def new_fault(self, record: FaultRecord, now: float) -> None:
        """Count a fault that just appeared; latch it unless auto recovery may end it."""
        self.counters['faults'] += 1
        self.note_window(record)
        if not self.auto:
            self.latched[record.key] = record
        elif self.latched or not self.may_recover(now):
            self._latch_limit(record, now)

    def _latch_limit(self, record: FaultRecord, now: float) -> None:
        self.latched[record.key] = record
        key = (None, 'policy')
        if key not in self.latched:
            policy = FaultRecord(None, 'policy', f'can.fault_recovery auto: {self.limit} '
                                 f'recoveries in {self.window:g} s reached, latched until '
                                 '~/clear_faults', now)
            self.latched[key] = policy
            self.note_window(policy, count=False)
            self.notify('warn', policy.text)

    def note_window(self, record: FaultRecord, count: bool = True) -> None:
        """Count the fault for its motor (both, for a drive-wide fault) and its window."""
        sides = (0, 1) if record.side is None else (record.side,)
        for side in sides:
            self.counts[side] += count
            self.last_texts[side] = record.message
            self.last_times[side] = record.since
            self.window_levels[side] = DiagnosticLevel.ERROR
            self.window_texts[side] = record.message
        if record.side is None:
            self.bus_window = DiagnosticLevel.ERROR
            self.bus_window_text = record.message

    def take_window(self, side: int | None) -> tuple:
        """Return the worst level and its text since the last call, of a motor or the bus."""
        if side is None:
            window = self.bus_window, self.bus_window_text
            self.bus_window, self.bus_window_text = DiagnosticLevel.OK, ''
            return window
        window = self.window_levels[side], self.window_texts[side]
        self.window_levels[side], self.window_texts[side] = DiagnosticLevel.OK, ''
        return window
