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
The one progress printer of the commands (``simulate``, ``study``, ``calibrate``, ...).

The model, the studies and the fit report progress through callbacks and never print
themselves; :class:`Progress` is the callback the commands hand them.
"""

from __future__ import annotations

import sys
import time


class Progress:
    """
    Progress of a long run on stderr.

    On a terminal: one line that overwrites itself, from ``delay`` seconds into the run
    (short runs stay quiet), at most ``1 / INTERVAL`` times a second. Elsewhere (a batch
    job's log) with ``batch``: a plain ``progress: ...`` line every ``PERIOD`` seconds;
    without ``batch``: nothing. With ``quiet``: nothing anywhere.

    Two ways to use it:

    - as a ``(done, total)`` callback: ``label: 3/10 steps ( 30 %, 1.2 s)``; on a terminal
      the line ends when ``done >= total`` (unless nothing was printed yet);
    - :meth:`step` (a run of phases, with an estimate of the time left), :meth:`show` (any
      text) and :meth:`close` at the end (clears the line on a terminal).
    """

    PERIOD = 5.0                # [s] between lines on a non-terminal stream (with batch)
    INTERVAL = 0.2              # [s] at least between two updates of a terminal line

    def __init__(self, label: str = '', quiet: bool = False, unit: str = 'steps', *,
                 batch: bool = False, delay: float = 1.0, stream=None) -> None:
        self._clock = time.monotonic
        self.stream = sys.stderr if stream is None else stream
        self.label = label
        self.unit = unit
        self.enabled = not quiet
        self.terminal = self.enabled and self.stream.isatty()
        self.batch = batch
        self.delay = delay
        self.start = self._clock()
        self._last = -1.0               # when the terminal line was last written; < 0: never
        self._last_line = self.start    # when the last batch line was written
        self._phase = None
        self._phase_start = self.start

    def __call__(self, done: int, total: int) -> None:
        """Report ``done`` of ``total`` units."""
        if not self.enabled or total <= 0:
            return
        final = done >= total
        if final and self.terminal and self._last < 0.0:
            return                  # finished before the first line: nothing to close
        self.show(f'{self.label}: {done}/{total} {self.unit} '
                  f'({100.0 * done / total:3.0f} %, {self._clock() - self.start:.1f} s)',
                  force=final)
        if final and self.terminal:
            self.stream.write('\n')
            self.stream.flush()

    def step(self, phase: str, done: int, total: int, what: str = '') -> None:
        """Report ``done`` of ``total`` (at most) in ``phase``; estimate the rest."""
        now = self._clock()
        if phase != self._phase:
            self._phase, self._phase_start = phase, now
        elapsed = now - self._phase_start
        remaining = ''
        if done > 0 and total > done:
            left = elapsed / done * (total - done)
            remaining = f', about {left:.0f} s left at most' if phase == 'fitting' \
                else f', about {left:.0f} s left'
        self.show(f'{phase}: {done}/{total}{" " + what if what else ""} '
                  f'({elapsed:.0f} s{remaining})')

    def show(self, text: str, force: bool = False) -> None:
        """Show ``text`` now if due (``force``: on a terminal, whatever the rate)."""
        if not self.enabled:
            return
        now = self._clock()
        if self.terminal:
            if not force and (now - self.start < self.delay
                              or (self._last >= 0.0 and now - self._last < self.INTERVAL)):
                return
            self._last = now
            self.stream.write(f'\r{text}\x1b[K')
            self.stream.flush()
        elif self.batch and now - self._last_line >= self.PERIOD:
            self._last_line = now
            self.stream.write(f'progress: {text}\n')
            self.stream.flush()

    def close(self) -> None:
        """Clear the terminal line (a run reported with :meth:`step` / :meth:`show`)."""
        if self.terminal and self._last >= 0.0:
            self.stream.write('\r\x1b[K')
            self.stream.flush()


__all__ = ['Progress']
