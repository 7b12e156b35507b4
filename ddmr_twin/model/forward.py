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
Forward dynamics: wheel torques in, motion, casters, loads and forces out.

``dynamics(t, x, u, p)`` is the model as one function (python-control's ``updfcn`` shape);
``step`` and ``simulate`` integrate it with a fixed step (RK4 by default, the thesis's 1 ms).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

from ddmr_twin.config import RobotParameters
from ddmr_twin.errors import ModelError
from ddmr_twin.model import kernels as k
from ddmr_twin.model.parameters import pack, pack_many
from ddmr_twin.model.results import Samples, SimulationResult, StateSeries, VehicleState
import numpy as np

METHODS = {'euler': k.METHOD_EULER, 'heun': k.METHOD_HEUN, 'rk4': k.METHOD_RK4}
DEFAULT_DT = 1e-3   # [s], Sec. 5.1


def method_code(method: str) -> int:
    """Kernel code of an integration method name ('rk4', 'heun', 'euler')."""
    try:
        return METHODS[method]
    except KeyError:
        raise ModelError(f'method = {method!r}: expected one of {", ".join(METHODS)}') from None


def _check_dt(dt: float) -> float:
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 0.0 < dt <= 0.1):
        raise ModelError(f'dt = {dt!r}: allowed range is (0, 0.1] s')
    return float(dt)


def initial_state(heading: float = 0.0, caster_left: float = 0.0, caster_right: float = 0.0,
                  x: float = 0.0, y: float = 0.0, speed: float = 0.0,
                  yaw_rate: float = 0.0) -> np.ndarray:
    """
    Build a state vector, at rest by default, with heading theta_1i and casters theta_5,6.

    ``heading`` follows the thesis: 0 drives across the slope with downhill on the right,
    pi/2 drives straight uphill.
    """
    x0 = np.zeros(k.N_STATE)
    x0[k.X_X] = x
    x0[k.X_Y] = y
    x0[k.X_YAW] = heading
    x0[k.X_V] = speed
    x0[k.X_W] = yaw_rate
    x0[k.X_CASTER_LEFT] = caster_left
    x0[k.X_CASTER_RIGHT] = caster_right
    return x0


def dynamics(t: float, x: np.ndarray, u: Sequence[float], p: np.ndarray) -> np.ndarray:
    """
    ``xdot = f(t, x, u, p)``: the forward model (time-invariant, ``t`` unused).

    ``x`` is the state vector (``kernels.X_*``), ``u`` the wheel torques (left, right)
    [N m], ``p`` the parameter vector of :func:`~ddmr_twin.model.parameters.pack`.
    """
    xdot = np.empty(k.N_STATE)
    out = np.empty(k.N_CHANNELS)
    k.forward_rhs(np.asarray(x, dtype=float), float(u[0]), float(u[1]), p, out, xdot, True)
    return xdot


def outputs(x: np.ndarray, u: Sequence[float], p: np.ndarray) -> Samples:
    """Every channel at state ``x`` with wheel torques ``u``."""
    xdot = np.empty(k.N_STATE)
    out = np.empty(k.N_CHANNELS)
    k.forward_rhs(np.asarray(x, dtype=float), float(u[0]), float(u[1]), p, out, xdot, True)
    return Samples(out)


class ForwardModel:
    """
    The forward model as a stepper, for the node's physics loop and for scripts.

    >>> model = ForwardModel(load_robot('archie_junior'))       # doctest: +SKIP
    >>> model.step(100.0, 100.0)                                # one dt with 100 N m each
    """

    def __init__(self, robot: RobotParameters, dt: float = DEFAULT_DT, method: str = 'rk4',
                 initial_heading: float = 0.0, caster_angles: tuple = (0.0, 0.0)) -> None:
        self.robot = robot
        self.dt = _check_dt(dt)
        self.method = method
        self._method = method_code(method)
        self._p = pack(robot)
        self._x = initial_state(initial_heading, *caster_angles)
        self._work = np.empty((6, k.N_CHANNELS))
        self._out = np.empty(k.N_CHANNELS)
        self._torques = (0.0, 0.0)
        self.time = 0.0

    @property
    def parameters(self) -> np.ndarray:
        """Return a copy of the parameter vector."""
        return self._p.copy()

    @property
    def state(self) -> VehicleState:
        return VehicleState.from_vector(self._x)

    @property
    def state_vector(self) -> np.ndarray:
        return self._x.copy()

    def reset(self, state: np.ndarray | None = None, initial_heading: float = 0.0,
              caster_angles: tuple = (0.0, 0.0)) -> None:
        """Put the robot back at rest (or at ``state``) and the clock at zero."""
        self._x = np.array(state, dtype=float) if state is not None \
            else initial_state(initial_heading, *caster_angles)
        self.time = 0.0

    def set_terrain(self, slope_primary: float, slope_secondary: float) -> None:
        """Change the two-angle slope [rad] from now on (validated like a robot file)."""
        self.robot = self.robot.replace(**{'terrain.slope_primary': slope_primary,
                                           'terrain.slope_secondary': slope_secondary})
        self._p = pack(self.robot)

    def step(self, torque_left: float, torque_right: float,
             torque_left_end: float | None = None,
             torque_right_end: float | None = None) -> None:
        """
        Advance one ``dt`` with the wheel torques [N m] (constant, or ramping to ``*_end``).

        Non-finite torques raise ModelError and leave the state unchanged.
        """
        tl1 = torque_left if torque_left_end is None else torque_left_end
        tr1 = torque_right if torque_right_end is None else torque_right_end
        if not all(math.isfinite(v) for v in (torque_left, torque_right, tl1, tr1)):
            raise ModelError(f'wheel torques ({torque_left}, {torque_right}) must be finite')
        k.forward_step(self._x, float(torque_left), float(torque_right),
                       0.5 * (torque_left + tl1), 0.5 * (torque_right + tr1), float(tl1),
                       float(tr1), self.dt, self._method, self._p, self._work, self._out)
        self._torques = (float(tl1), float(tr1))
        self.time += self.dt
        if not np.all(np.isfinite(self._x)):
            raise ModelError('the forward model diverged (non-finite state); reduce dt')

    def kernel_buffers(self) -> tuple:
        """
        Return (x, p, work, out, method code): the arrays a compiled caller steps in place.

        For callers that run :func:`kernels.forward_step` themselves inside a larger compiled
        step (the sim drive's physics tick); they call :meth:`record_step` afterwards.
        """
        return self._x, self._p, self._work, self._out, self._method

    def record_step(self, torque_left: float, torque_right: float) -> None:
        """Note that a compiled caller advanced the state by one dt with these torques."""
        self._torques = (float(torque_left), float(torque_right))
        self.time += self.dt

    def sample(self) -> Samples:
        """Every channel at the current state with the last torques."""
        return outputs(self._x, self._torques, self._p)

    def wheel_speeds(self) -> tuple:
        """(left, right) wheel angular speeds theta_3,4 dot [rad/s], (3.18)/(3.19)."""
        v, w = self._x[k.X_V], self._x[k.X_W]
        l2, r1 = self._p[k.P_L2], self._p[k.P_R1]
        return (float((v - l2 * w) / r1), float((v + l2 * w) / r1))


def _torque_table(torques, n_steps: int) -> np.ndarray:
    table = np.atleast_2d(np.asarray(torques, dtype=float))
    if table.shape[-1] != 2 or table.shape[0] not in (1, n_steps + 1, 2 * n_steps + 1):
        raise ModelError(f'torques: expected shape (2,), (1, 2), ({n_steps + 1}, 2) or '
                         f'({2 * n_steps + 1}, 2); got {np.shape(torques)}')
    if not np.all(np.isfinite(table)):
        raise ModelError('torques must be finite')
    return np.ascontiguousarray(table)


def _steps(duration: float, dt: float) -> int:
    if not (math.isfinite(duration) and duration >= 0.0):
        raise ModelError(f'duration = {duration!r}: must be finite and >= 0')
    return int(round(duration / dt))


CHUNK_STEPS = 10_000        # steps per compiled call: about 0.1 s, so Ctrl-C acts at once
MAX_RECORD_BYTES = 4 << 30  # 4 GiB of recorded states and samples


def check_record_memory(n_records: int, values_per_record: int, what: str) -> None:
    """Raise ModelError naming the size if the records would exceed MAX_RECORD_BYTES."""
    size = float(n_records) * values_per_record * 8
    if size > MAX_RECORD_BYTES:
        raise ModelError(f'{what}: {n_records:.3g} records need {size / (1 << 30):.3g} GiB; '
                         f'at most {MAX_RECORD_BYTES >> 30} GiB (record less often or run '
                         'shorter)')


def _check_finite(**values) -> None:
    for name, value in values.items():
        if not np.all(np.isfinite(np.asarray(value, dtype=float))):
            raise ModelError(f'{name} = {value!r}: must be finite')


def simulate(robot: RobotParameters, torques, duration: float, dt: float = DEFAULT_DT,
             method: str = 'rk4', initial_heading: float = 0.0,
             caster_angles: tuple = (0.0, 0.0), record_every: int = 1,
             x0: np.ndarray | None = None, progress=None) -> SimulationResult:
    """
    Run the forward model from rest (or ``x0``) for ``duration`` seconds.

    ``torques``: wheel torques (left, right) [N m], constant, or one row per step boundary
    (``round(duration/dt) + 1`` rows, linear in between), or one row per half step
    (``2 round(duration/dt) + 1`` rows). Records every ``record_every``
    steps and the final state.

    The compiled loop runs :data:`CHUNK_STEPS` steps per call, so Ctrl-C (KeyboardInterrupt)
    stops a long run within a fraction of a second; ``progress(done_steps, total_steps)`` is
    called after each chunk. A non-finite state stops the run at once. The result is
    bit-identical to one compiled call over all steps.
    """
    dt = _check_dt(dt)
    n_steps = _steps(duration, dt)
    table = _torque_table(torques, n_steps)
    if record_every < 1:
        raise ModelError(f'record_every = {record_every!r}: must be >= 1')
    _check_finite(initial_heading=initial_heading, caster_angles=caster_angles)
    if x0 is not None:
        _check_finite(x0=x0)
    n_rec = (n_steps + record_every - 1) // record_every + 1
    check_record_memory(n_rec, k.N_STATE + k.N_CHANNELS, 'simulate')
    states = np.empty((n_rec, k.N_STATE))
    samples = np.empty((n_rec, k.N_CHANNELS))
    x = initial_state(initial_heading, *caster_angles) if x0 is None \
        else np.array(x0, dtype=float)
    work = np.empty((6, k.N_CHANNELS))
    out = np.empty(k.N_CHANNELS)
    p, code = pack(robot), method_code(method)
    rec, start = 0, 0
    while True:
        end = min(n_steps, start + CHUNK_STEPS)
        rec = k.simulate_forward_chunk(x, table, dt, n_steps, start, end, code, p,
                                       record_every, states, samples, rec, work, out)
        if not np.all(np.isfinite(x)):
            raise ModelError(f'the forward model diverged (non-finite state) at t = '
                             f'{end * dt:g} s; reduce dt')
        if progress is not None:
            progress(end, n_steps)
        start = end
        if end >= n_steps:
            break
    steps = np.arange(n_rec) * record_every
    steps[-1] = n_steps
    time = steps[:rec] * dt
    if not np.all(np.isfinite(states[:rec])):
        raise ModelError('the forward model diverged (non-finite state); reduce dt')
    return SimulationResult(robot.name, StateSeries.from_matrix(time, states[:rec]),
                            Samples(samples[:rec]))


@dataclass(frozen=True)
class BatchResult:
    """Forward runs of many variants: arrays with the variant as first axis."""

    time: np.ndarray            # (R,)
    states: np.ndarray          # (B, R, N_STATE)
    samples: np.ndarray         # (B, R, N_CHANNELS)

    def result(self, b: int, name: str = '') -> SimulationResult:
        return SimulationResult(name, StateSeries.from_matrix(self.time, self.states[b]),
                                Samples(self.samples[b]))


def simulate_batch(robots: Sequence[RobotParameters] | np.ndarray, torques, duration: float,
                   dt: float = DEFAULT_DT, method: str = 'rk4', x0s: np.ndarray | None = None,
                   record_every: int = 0) -> BatchResult:
    """
    Advance many vehicle variants at once (studies, calibration).

    ``robots`` is a list of RobotParameters or a (B, N_PARAMS) parameter matrix.
    ``torques``: (2,) shared and constant, (B, 2) constant per variant, or (B, n_in, 2).
    ``x0s``: (B, N_STATE) initial states (default: at rest, heading 0, casters aligned).
    With ``record_every = 0`` only the final states are kept.
    """
    dt = _check_dt(dt)
    ps = robots if isinstance(robots, np.ndarray) else pack_many(robots)
    n_var = ps.shape[0]
    n_steps = _steps(duration, dt)
    table = np.asarray(torques, dtype=float)
    if table.ndim == 1:
        table = np.broadcast_to(table, (n_var, 1, 2))
    elif table.ndim == 2:
        table = table[:, None, :]
    if table.shape[0] != n_var or table.shape[2] != 2 \
            or table.shape[1] not in (1, n_steps + 1, 2 * n_steps + 1):
        raise ModelError(f'torques: shape {np.shape(torques)} does not fit {n_var} variants')
    if not np.all(np.isfinite(table)):
        raise ModelError('torques must be finite')
    table = np.ascontiguousarray(table)
    x = np.zeros((n_var, k.N_STATE)) if x0s is None else np.array(x0s, dtype=float)
    n_rec = (n_steps + record_every - 1) // record_every + 1 if record_every > 0 else 1
    states = np.empty((n_var, n_rec, k.N_STATE))
    samples = np.empty((n_var, n_rec, k.N_CHANNELS))
    k.simulate_forward_batch(x, table, dt, n_steps, method_code(method), ps, record_every,
                             states, samples)
    if record_every <= 0:
        states[:, 0, :] = x
        time = np.array([n_steps * dt])
    else:
        steps = np.arange(n_rec) * record_every
        steps[-1] = n_steps
        time = steps * dt
    return BatchResult(time, states, samples)
