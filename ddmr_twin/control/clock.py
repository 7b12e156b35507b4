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
Time for the simulation: the model follows the node's clock, or is the clock itself.

The node has one clock, its ROS clock (system time, or ``/clock`` with ``use_sim_time``).
The sim drive's physics thread paces the forward model with a :class:`ModelPacer`:

* **follow** (default): the model time tracks a clock given as a function returning
  nanoseconds (the node's ROS clock). With system time this is real time; with
  ``use_sim_time`` and an external ``/clock`` (a Gazebo-style launch) the model advances as
  ``/clock`` does: paused or absent ``/clock`` (ROS time 0), nothing moves; a clock that
  runs 3x runs the model 3x, as far as the CPU allows. The wheel states are stamped
  ``epoch + model time``, which is the clock's time when the tick was due. A clock that
  jumps (back, or forward by more than ``lag_limit``) re-anchors the epoch: the model
  continues from its state, the stamps jump with the clock.
* **source** (``sim.publish_clock``): the model is the clock, running at
  ``real_time_factor`` times the steady clock; the node publishes ``epoch + model time`` on
  ``/clock``. When the CPU cannot keep up the model runs as fast as it can (no burst later):
  :class:`RateMeter` measures the factor achieved.

Times are integer nanoseconds; the model time is a whole number of ticks, so it does not
drift against the stamps.
"""

from __future__ import annotations

import math
from typing import Callable

from ddmr_twin.control.diagnostics import DiagnosticLevel, StatusReport


class ModelPacer:
    """Decides how many physics ticks of ``dt_ns`` are due, and stamps them."""

    def __init__(self, dt_ns: int, clock: Callable[[], int] | None = None,
                 real_time_factor: float = 0.0, lag_limit_ns: int = 200_000_000,
                 max_burst: int = 50) -> None:
        if real_time_factor <= 0.0 and clock is None:
            raise ValueError('ModelPacer needs a clock to follow or a real-time factor')
        self.dt_ns = int(dt_ns)
        self.clock = clock
        self.real_time_factor = float(real_time_factor)
        self.lag_limit_ns = int(lag_limit_ns)
        self.max_burst = int(max_burst)
        self.model_ns = 0           # model time: ticks x dt_ns
        self.epoch_ns = None        # clock time of model time 0 (None: not anchored yet)
        self.skips = 0              # re-anchorings (clock jumps, or the CPU fell behind)
        self._anchor = None         # source mode: (steady ns, model ns) of the last anchor

    @property
    def is_source(self) -> bool:
        return self.real_time_factor > 0.0

    def start(self, steady_ns: int, start_ns: int = 0) -> None:
        """(Re)start pacing; a source clock starts at ``start_ns`` on its first start."""
        if self.is_source:
            if self.epoch_ns is None:
                self.epoch_ns = int(start_ns) - self.model_ns
            self._anchor = (steady_ns, self.model_ns)
        else:
            self.epoch_ns = None    # anchored on the first reading of the clock

    def now_ns(self) -> int:
        """Return the clock [ns]: the followed clock, or the model's own (source mode)."""
        if self.is_source:
            return (self.epoch_ns or 0) + self.model_ns
        return self.clock()

    def stamp_ns(self) -> int:
        """Return the clock time of the model's state (the clock's now until anchored)."""
        if self.epoch_ns is None:
            return self.clock() if self.clock is not None else self.model_ns
        return self.epoch_ns + self.model_ns

    def due(self, steady_ns: int) -> int:
        """Return the number of ticks to run now (at most ``max_burst``)."""
        if self.is_source:
            anchor_steady, anchor_model = self._anchor
            target = anchor_model + int((steady_ns - anchor_steady) * self.real_time_factor)
            if target - self.model_ns > self.lag_limit_ns:    # the CPU cannot keep up
                self.skips += 1
                self._anchor = (steady_ns, self.model_ns)
                target = self.model_ns + self.max_burst * self.dt_ns
        else:
            now = self.clock()
            if now <= 0:
                return 0            # use_sim_time and no /clock yet: the model waits
            if self.epoch_ns is None:
                self.epoch_ns = now - self.model_ns
            target = now - self.epoch_ns
            if target < self.model_ns - self.dt_ns or target - self.model_ns > self.lag_limit_ns:
                self.skips += 1     # the clock jumped: continue from here
                self.epoch_ns = now - self.model_ns
                target = self.model_ns
        return max(0, min(self.max_burst, (target - self.model_ns) // self.dt_ns))

    def advanced(self, ticks: int = 1) -> None:
        """Count ``ticks`` ticks run."""
        self.model_ns += ticks * self.dt_ns


class RateMeter:
    """The factor a clock runs at against the steady clock, over the last window."""

    def __init__(self) -> None:
        self._last = None

    def sample(self, clock_ns: int, steady_ns: int) -> float:
        """Return the clock's rate against the steady one since the last call (NaN at first)."""
        last, self._last = self._last, (clock_ns, steady_ns)
        if last is None or steady_ns <= last[1]:
            return float('nan')
        return (clock_ns - last[0]) / (steady_ns - last[1])


def clock_report(source: str, now_ns: int, achieved: float, target: float, stalled: bool,
                 skips: int) -> StatusReport:
    """
    Return the ``clock`` status: which clock, its time, the real-time factor achieved.

    ``source`` is ``'system'``, ``'/clock'`` (use_sim_time) or ``'sim'`` (the simulation
    publishes /clock); WARN when ROS time stood still over the window (use_sim_time and no
    /clock, or a paused simulator: the robot does not move and commands do not age).
    """
    level = DiagnosticLevel.OK
    factor = 'n/a' if math.isnan(achieved) else f'{achieved:.3g}'
    if stalled and source != 'system':
        level = DiagnosticLevel.WARN
        message = 'ROS time is not advancing (use_sim_time: true; is /clock published?)'
    elif source == 'sim':
        message = f'simulation publishes /clock at {factor}x real time (target {target:g}x)'
    elif source == '/clock':
        message = f'following /clock at {factor}x real time'
    else:
        message = 'system time'
    return StatusReport('clock', level, message, (
        ('source', source), ('ros_time', f'{now_ns * 1e-9:.3f}'),
        ('real_time_factor', factor), ('real_time_factor_target', f'{target:g}'),
        ('clock_skips', str(skips))))
