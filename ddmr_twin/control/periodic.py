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
Periodic work in plain threads (deadline scheduling), and OS thread names.

The node's periodic work (command limiter, publishing, diagnostics) and the CAN drive's
service loop run in :class:`PeriodicThread`, not in rclpy timers: every wake-up of rclpy's
Python executor rebuilds its wait set over all of the node's services and topics, which
costs several times the work itself.

:func:`name_os_thread` gives the calling thread its name at the OS level too (Linux
``prctl(PR_SET_NAME)``, 15 characters), so ``top -H``, ``ps -L`` and ``/proc/PID/task/*/comm``
tell the node's threads apart (``ddmr_twin_can_r``, ``ddmr_twin_comma`` ...); the
benchmarks read the CPU time of each thread that way.
"""

from __future__ import annotations

import ctypes
import sys
import threading
import time
from typing import Callable

PR_SET_NAME = 15


def name_os_thread(name: str) -> None:
    """Name the calling thread for the OS (best effort: Linux only, silently skipped)."""
    if not sys.platform.startswith('linux'):
        return
    try:
        ctypes.CDLL(None).prctl(PR_SET_NAME, name.encode()[:15], 0, 0, 0)
    except (OSError, AttributeError):
        pass


class PeriodicThread:
    """
    Call ``callback`` at ``rate`` [Hz] from a plain thread (deadline scheduling).

    The period is steady time divided by ``speed`` (the simulation's real-time factor when it
    is the clock); a callback that reads the node's clock sees dt = 0 over a clock that stood
    still. A late wake-up skips the missed periods (no burst of catch-up calls).
    ``on_lateness(seconds)``, when given, is told how late each wake-up was (0 when on time)
    before the callback runs. An exception in ``callback`` does not end the thread:
    ``on_error(name, exception)`` is told of the first and of every 100th after it, and the
    next period runs as usual.

    ``catch_up`` [s] (None: skip as above) keeps the deadlines instead, as a controller's
    timer does: after a late wake-up the next deadline is still one period after the missed
    one, so the missed periods run back to back, as long as the wake-up was at most
    ``catch_up`` behind that next deadline; beyond, the schedule restarts one period after
    the wake-up and ``on_resync()`` is told. ``catch_up`` 0 runs a period that is due at
    once but never makes up a whole missed one. Lateness is then measured at the wake-up.
    ``clock`` and ``sleep`` (monotonic seconds) are for tests on a fake clock.
    """

    def __init__(self, name: str, rate: float, callback: Callable[[], None],
                 speed: float = 1.0, on_error: Callable | None = None,
                 on_lateness: Callable[[float], None] | None = None,
                 catch_up: float | None = None, on_resync: Callable[[], None] | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.name = name
        self.period = 1.0 / (rate * speed)
        self.callback = callback
        self.on_error = on_error
        self.on_lateness = on_lateness
        self.catch_up = catch_up
        self.on_resync = on_resync
        self.errors = 0
        self._clock = clock
        self._sleep = sleep
        self._running = True
        loop = self._loop if catch_up is None else self._catch_up_loop
        self._thread = threading.Thread(target=loop, name=name, daemon=True)
        self._thread.start()

    @property
    def native_id(self) -> int | None:
        """Return the OS thread id (for per-thread CPU time)."""
        return self._thread.native_id

    def _run_period(self, late: float) -> None:
        """Report the lateness [s] (clamped at 0) and run the callback; errors are counted."""
        try:
            if self.on_lateness is not None:
                self.on_lateness(max(late, 0.0))
            self.callback()
        except Exception as err:  # noqa: B902 - the loop must go on; reported below
            self.errors += 1
            if self.on_error is not None and self.errors % 100 == 1:
                self.on_error(self.name, err)

    def _loop(self) -> None:
        name_os_thread(self.name)
        period = self.period
        next_time = time.monotonic() + period
        while self._running:
            delay = next_time - time.monotonic()
            if delay > 0.0:
                time.sleep(delay)
            if not self._running:
                break
            self._run_period(time.monotonic() - next_time)
            next_time += period
            now = time.monotonic()
            if next_time <= now:
                next_time = now + period    # late: skip the missed periods, never burst

    def _catch_up_loop(self) -> None:
        name_os_thread(self.name)
        period, catch_up = self.period, self.catch_up
        clock, sleep = self._clock, self._sleep
        next_time = clock() + period
        while self._running:
            woke = clock()
            if woke < next_time:
                sleep(next_time - woke)
                woke = clock()
            if not self._running:
                break
            self._run_period(woke - next_time)
            next_time += period
            if next_time <= woke - catch_up:
                next_time = woke + period   # too far behind: restart the schedule
                if self.on_resync is not None:
                    self.on_resync()

    def stop(self) -> None:
        """Stop and join (idempotent)."""
        self._running = False
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
