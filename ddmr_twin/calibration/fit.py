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
Offline calibration of the robot parameters from drive logs (numpy/scipy, no ROS).

This automates what the thesis did by hand for Nico Bot (Sec. 4.3.1.1): raise the drive
rolling resistances until the model's drive forces match the measured ones, find the
left/right imbalance, the torque-current relation and the contact-patch scrub-torque
reduction. Two methods:

``inverse`` (default)
    The logged wheel speeds are resampled on a uniform grid, smoothed with a
    Savitzky-Golay filter, which also gives the accelerations (a plain difference of 50 ms
    samples gives the thesis's spiky inverse torques); the inverse model (3.36)/(3.37),
    integrating the caster angles along the motion, predicts the drive forces F1, F2 the
    motion needs; they are compared with the measured forces (wheel torque / r1, the
    torque logged as effort or rebuilt from motor current, smoothed by the same filter).
    Samples where either wheel is (nearly) at rest are masked: there sgn(v) of the
    rolling resistance (3.58) is meaningless. ``scipy.optimize.least_squares`` fits the
    parameters within their valid ranges with a robust loss.

``forward``
    The forward model is driven by the measured torques over short windows, each
    re-initialised from the measured state (speeds, heading, the caster angles of the
    inverse pass), and the simulated wheel speeds are matched to the measured ones
    (multiple shooting: the forward model has unstable modes while the casters' scrub
    forces saturate, docs/MODEL.md, so long open-loop runs drift).

The 95 % intervals come from the Jacobian at the solution: a cluster-robust (sandwich)
covariance over blocks of a few seconds with the robust loss's weights, and Student's t
for the number of blocks (smoothed residuals are not independent sample to sample). They
describe the noise, not model error. Parameters the data cannot move are reported (yaw
inertia from straight driving), as are poorly identified ones and strongly correlated
pairs.

Fitted keys are the robot file's dotted keys under ``robot`` (``body.yaw_inertia``), any
numeric one, bounded by its valid range, plus the synthetic per-wheel keys
``torque_scale_left`` / ``torque_scale_right``: a factor on the measured wheel torque of
that wheel (true torque = scale x logged torque), for logs whose torque is mis-scaled. They
are not robot-file parameters: the calibrated file records them in a comment.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Callable, Sequence

from ddmr_twin.calibration.bag import DriveLog
from ddmr_twin.config import parameter_range, RobotParameters
from ddmr_twin.errors import CalibrationError, ConfigError
from ddmr_twin.model import kernels as k
from ddmr_twin.model.motor import motor_current, wheel_torque
from ddmr_twin.model.parameters import pack
import numpy as np

TORQUE_SCALE_KEYS = ('torque_scale_left', 'torque_scale_right')
TORQUE_SCALE_RANGE = (0.2, 5.0)
METHODS = ('inverse', 'forward')
CORRELATION_WARN = 0.95         # |rho| above: the pair is reported as strongly correlated
CORRELATION_REJECT = 0.99       # |rho| above: neither is identified, both left unchanged
RELATIVE_CI_WARN = 0.25         # 95 % half-width above this fraction: poorly identified
RELATIVE_CI_REJECT = 0.5        # above this (or wider than the range): not identified
GAP_PERIODS = 3.0               # a gap longer than this many sample periods is masked


@dataclass(frozen=True)
class FitOptions:
    """Numerical choices of the fit (defaults suit 20-100 Hz logs)."""

    method: str = 'inverse'
    smoothing_window: float = 0.3     # [s] Savitzky-Golay window (odd number of samples)
    smoothing_order: int = 3
    standstill_speed: float = 0.02    # [m/s] at least; raised to 5 sigma of the speed noise
    settle_trails: float = 10.0       # mask until the casters travelled this many trails
    caster_swivel_mask: float = math.radians(45.0)  # mask while a caster is misaligned more
    torque_source: str = 'auto'       # 'effort', 'current' or 'auto' (current when logged)
    loss: str = 'soft_l1'
    loss_scale: float = 3.0           # robust loss: residuals beyond ~3 sigma count less
    window: float = 2.0               # [s] forward method: length of a shooting window
    block: float = 5.0                # [s] longest block of the cluster-robust covariance
    min_blocks: int = 10              # shorter blocks (down to 1 s) for short logs
    forward_dt: float = 0.005         # [s] forward method: largest integration step
    max_evaluations: int = 200
    tolerance: float = 1e-5           # least_squares ftol, xtol, gtol (intervals are ~1e-3)


@dataclass
class Dataset:
    """One bag, prepared on a uniform grid for both methods."""

    source: str
    dt: float                       # grid step [s]
    time: np.ndarray                # (n,) [s]
    wheel_speed: np.ndarray         # (n, 2) smoothed theta_3,4 dot [rad/s]
    wheel_accel: np.ndarray         # (n, 2) their derivatives [rad/s^2]
    wheel_speed_raw: np.ndarray     # (n, 2) resampled, unsmoothed [rad/s]
    effort: np.ndarray              # (n, 2) resampled logged torque [N m]
    current: np.ndarray | None      # (n, 2) resampled motor current [A]
    valid: np.ndarray               # (n,) bool: not in a gap, not at the filter edges
    moving: np.ndarray              # (n,) bool: both wheels above the standstill speed
    caster_start: tuple             # (theta_5, theta_6) at the first sample [rad]
    slope_primary: float | None     # [rad], None: the robot file's
    slope_secondary: float | None
    initial_heading: float          # theta_1i [rad]
    speed_noise: float              # estimated noise of the wheel speeds [rad/s]
    smoothing_samples: int
    noise_reduction: float = 1.0    # noise of the smoothed / of the raw speeds
    torque_source: str = 'effort'
    mask: np.ndarray = None         # (n,) bool: samples in the inverse fit
    warnings: list = field(default_factory=list)
    terrain_source: str = ''        # where slope and heading came from (for the report)


def resolve_terrain(log: DriveLog, robot: RobotParameters, slope_primary, slope_secondary,
                    initial_heading) -> tuple:
    """
    Slopes and heading of one log: the options', else what the recording says, else defaults.

    A ddmr_twin recording stores its terrain (the recording robot's, with the node's
    ``sim.slope_*``) and heading (sim: the true heading at the first row); a foreign bag
    has the robot file's slopes and heading 0. Also returns a line saying which was used.
    """
    from ddmr_twin.calibration.bag import recorded_terrain
    recorded = recorded_terrain(log)
    parts = []
    if slope_primary is not None:
        parts.append(f'slope {math.degrees(slope_primary):.3g} deg (--slope-deg)')
    elif recorded is not None:
        slope_primary = recorded.slope_primary
        if slope_secondary is None:
            slope_secondary = recorded.slope_secondary
        parts.append(f'slope {math.degrees(slope_primary):.3g} / '
                     f'{math.degrees(slope_secondary):.3g} deg (recorded)')
    else:
        parts.append(f'slope {math.degrees(robot.terrain.slope_primary):.3g} / '
                     f'{math.degrees(robot.terrain.slope_secondary):.3g} deg (robot file)')
    if initial_heading is not None:
        parts.append(f'initial heading {math.degrees(initial_heading):.4g} deg '
                     '(--heading-deg)')
    elif recorded is not None:
        initial_heading = recorded.initial_heading
        parts.append(f'initial heading {math.degrees(initial_heading):.4g} deg (recorded, '
                     f'{recorded.heading_source})')
    else:
        initial_heading = 0.0
        parts.append('initial heading 0 deg (default)')
    return slope_primary, slope_secondary, initial_heading, ', '.join(parts)


def savgol_coefficients(window: int, order: int, deriv: int = 0, delta: float = 1.0):
    """
    Savitzky-Golay convolution weights: the ``deriv``-th derivative at the window centre.

    The least-squares polynomial of degree ``order`` through ``window`` (odd) samples of
    spacing ``delta``; the same weights as scipy.signal.savgol_coeffs (use='dot'), computed
    here so that a calibration does not pay for importing scipy.signal.
    """
    half = window // 2
    x = np.arange(-half, half + 1, dtype=float)
    vandermonde = x[:, None] ** np.arange(order + 1)[None, :]
    pseudo = np.linalg.pinv(vandermonde)
    return pseudo[deriv] * math.factorial(deriv) / delta ** deriv


def savgol(values: np.ndarray, window: int, order: int, deriv: int = 0,
           delta: float = 1.0) -> np.ndarray:
    """Savitzky-Golay filter along axis 0 (edges: nearest value; callers mask them)."""
    weights = savgol_coefficients(window, order, deriv, delta)[::-1]
    half = window // 2
    values = np.asarray(values, dtype=float)
    padded = np.concatenate([np.repeat(values[:1], half, axis=0), values,
                             np.repeat(values[-1:], half, axis=0)])
    if values.ndim == 1:
        return np.convolve(padded, weights, mode='valid')
    return np.column_stack([np.convolve(padded[:, j], weights, mode='valid')
                            for j in range(values.shape[1])])


def _smoothing_gain(window: int, order: int) -> float:
    """White-noise gain of the Savitzky-Golay smoother (centre point): sqrt(sum c^2)."""
    return float(np.sqrt(np.sum(savgol_coefficients(window, order) ** 2)))


def _odd(n: int) -> int:
    return n if n % 2 == 1 else n + 1


def prepare(log: DriveLog, robot: RobotParameters, options: FitOptions = FitOptions(),
            slope_primary: float | None = None, slope_secondary: float | None = None,
            initial_heading: float | None = None,
            recorded_with: RobotParameters | None = None) -> Dataset:
    """
    Resample, smooth and mask one log (see the module docstring).

    ``recorded_with`` is the robot whose motor section turned current into the logged
    effort (the node's hardware mode, the motor law of :mod:`ddmr_twin.model.motor`); with
    ``torque_source = 'current'`` and no currents in the bag, the currents are recovered
    from the effort with it (default: the robot the bag's ddmr_twin metadata records, else
    ``robot``).
    """
    if log.time.size < 10:
        raise CalibrationError(f'{log.source}: only {log.time.size} samples; need >= 10')
    slope_primary, slope_secondary, initial_heading, terrain = resolve_terrain(
        log, robot, slope_primary, slope_secondary, initial_heading)
    dt = log.sample_period()
    if not (math.isfinite(dt) and dt > 0.0):
        raise CalibrationError(f'{log.source}: cannot find a sample period')
    n = int(math.floor(log.time[-1] / dt)) + 1
    time = np.arange(n) * dt
    # nearest logged sample: a grid point far from any is in a gap
    idx = np.clip(np.searchsorted(log.time, time), 1, log.time.size - 1)
    nearest = np.minimum(np.abs(log.time[idx] - time), np.abs(log.time[idx - 1] - time))
    valid = nearest <= GAP_PERIODS * dt * 0.5 + 1e-9
    window = _odd(max(options.smoothing_order + 2, int(round(options.smoothing_window / dt))))
    if window > n:
        raise CalibrationError(f'{log.source}: {log.duration:.3g} s is shorter than the '
                               f'smoothing window ({options.smoothing_window} s)')

    def resample(values):
        return np.column_stack([np.interp(time, log.time, values[:, j]) for j in (0, 1)])

    position = resample(log.position)
    if log.has_velocity:
        raw = resample(log.velocity)
        speed = savgol(raw, window, options.smoothing_order)
        # the accelerations get the measured torques' smoothing filter, applied to the
        # difference of the speeds: the inertial forces of model and measurement then see
        # one filter (a Savitzky-Golay derivative filter passes more of an acceleration
        # step than the smoothing filter does of the torque step, which biased the yaw
        # inertia low by a few per cent). Interval-mean torques: the mean acceleration of
        # each interval, (v_i - v_{i-1}) / dt, at the interval's middle where the torque
        # is placed (both exact means of the same interval); samples: central differences
        if log.interval_means:
            middle = 0.5 * (log.time[1:] + log.time[:-1])
            steps = np.diff(log.velocity, axis=0) / np.diff(log.time)[:, None]
            rates = np.column_stack([np.interp(time, middle, steps[:, j]) for j in (0, 1)])
        else:
            rates = np.gradient(raw, dt, axis=0)
        accel = savgol(rates, window, options.smoothing_order)
    else:
        raw = np.gradient(position, dt, axis=0)
        order = max(options.smoothing_order, 3)
        speed = savgol(position, window, order, deriv=1, delta=dt)
        accel = savgol(position, window, order, deriv=2, delta=dt)
    noise = float(1.4826 * np.median(np.abs(raw - speed)[valid]))
    measured_time = log.time
    if log.interval_means:
        # a row's effort and current are means over the interval since the previous row:
        # they belong to that interval's middle, half a sample before the stamp
        half = 0.5 * np.diff(log.time, prepend=log.time[0] - dt)
        measured_time = log.time - half

    def resample_measured(values):
        return np.column_stack([np.interp(time, measured_time, values[:, j])
                                for j in (0, 1)])

    effort = resample_measured(log.effort) if log.has_effort else np.full((n, 2), np.nan)
    current = resample_measured(log.current) if log.current is not None else None
    # a gap spoils the smoothing window around it; so do the filter's edges
    valid = np.convolve((~valid).astype(float), np.ones(window), mode='same') < 0.5
    half = window // 2
    valid[:half] = False
    valid[n - half:] = False
    r1 = robot.drive_wheels.radius
    threshold = max(options.standstill_speed, 5.0 * noise * r1)
    moving = (np.abs(speed[:, 0]) * r1 > threshold) & (np.abs(speed[:, 1]) * r1 > threshold)
    # at rest (both wheels below the threshold) the encoder noise is not motion: without
    # this the casters would random-walk in the inverse model while the robot stands
    resting = (np.abs(speed[:, 0]) * r1 <= threshold) & (np.abs(speed[:, 1]) * r1 <= threshold)
    speed = np.where(resting[:, None], 0.0, speed)
    accel = np.where(resting[:, None], 0.0, accel)
    # the casters' initial angles are unknown unless logged: mask until they settled
    travel = np.cumsum(np.abs(speed).mean(axis=1) * r1 * dt)
    caster_start = (0.0, 0.0)
    settled = np.ones(n, dtype=bool)
    if log.caster_angles is not None:
        caster_start = (float(log.caster_angles[0, 0]), float(log.caster_angles[0, 1]))
    elif robot.casters.enabled:
        settled = travel > options.settle_trails * robot.casters.trail
    source = options.torque_source
    if source == 'auto':
        source = 'current' if current is not None and np.isfinite(current).any() else 'effort'
    warnings = []
    if source == 'current' and current is None:
        if not log.has_effort:
            raise CalibrationError(f'{log.source}: --torque-from current, but the bag has '
                                   'neither motor currents nor efforts')
        from ddmr_twin.calibration.bag import recording_robot
        recorder = recorded_with or recording_robot(log)
        which = 'the recording node' if recorded_with is None and recorder is not None \
            else None
        recorder = recorder or robot
        current = current_from_wheel_torque(recorder.motor, effort, raw)
        warnings.append('no motor currents in the bag: recovered from the JointState effort '
                        'with the motor law and the motor section of '
                        f'{which or recorder.name}')
    measured = current if source == 'current' else effort
    finite = np.isfinite(measured).all(axis=1)
    raw_measured = log.current if source == 'current' and log.current is not None \
        else log.effort
    non_finite = int((~np.isfinite(raw_measured).all(axis=1)).sum())
    if non_finite and finite.any():
        # the smoothing filter of the torques reaches half a window either side: drop the
        # neighbourhood of every non-finite sample too, so no filled value biases the fit
        spoiled = np.convolve((~finite).astype(float), np.ones(window), mode='same') > 0.5
        lost = int((spoiled & finite & valid).sum())
        finite &= ~spoiled
        warnings.append(f'{non_finite} of {log.time.size} samples have a non-finite measured '
                        f'torque ({source}): dropped, with {lost} grid samples of their '
                        'smoothing neighbourhood')
    if not finite.any():
        raise CalibrationError(f'{log.source}: the bag has no measured wheel torques '
                               '(JointState effort or motor currents); calibration compares '
                               'measured with model drive forces')
    dataset = Dataset(log.source, dt, time, speed, accel, raw, effort, current, valid, moving,
                      caster_start, slope_primary, slope_secondary, initial_heading, noise,
                      window, 1.0, source, warnings=warnings)
    dataset.noise_reduction = _smoothing_gain(window, options.smoothing_order)
    dataset.terrain_source = terrain
    dataset.mask = valid & moving & settled & finite
    if robot.casters.enabled:
        # a caster far from trailing (after a reversal) swivels through its unstable
        # equilibrium; which way it turns depends on noise, and the forces during the swivel
        # with it: mask those samples (the caster kinematics do not depend on the fit)
        _, _, samples = inverse_forces(dataset, robot)
        calm = np.cos(samples[:, k.C_THETA9]) > math.cos(options.caster_swivel_mask)
        calm &= np.cos(samples[:, k.C_THETA10]) > math.cos(options.caster_swivel_mask)
        dataset.mask &= np.convolve((~calm).astype(float), np.ones(window), mode='same') < 0.5
    if dataset.mask.sum() < 20:
        raise CalibrationError(f'{log.source}: only {int(dataset.mask.sum())} usable samples '
                               '(the robot must drive: samples at standstill are masked)')
    return dataset


# --- parameters -----------------------------------------------------------------------

@dataclass(frozen=True)
class FitParameter:
    """One fitted key with its initial value, bounds and scale."""

    key: str
    initial: float
    low: float
    high: float
    scale: float


def fit_parameters(robot: RobotParameters, keys: Sequence[str]) -> list:
    """Check the ``--fit`` keys against the robot; ConfigError names an unknown one."""
    out = []
    seen = set()
    for key in keys:
        key = key.strip()
        if key.startswith('robot.'):
            key = key[len('robot.'):]
        if not key or key in seen:
            continue
        seen.add(key)
        if key in TORQUE_SCALE_KEYS:
            low, high, low_open, high_open = (*TORQUE_SCALE_RANGE, False, False)
            value = 1.0
        else:
            low, high, low_open, high_open = parameter_range(key)
            group, _, name = key.partition('.')
            value = getattr(getattr(robot, group), name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f'robot.{key}: not a numeric parameter')
            value = float(value)
        span = high - low
        margin = 1e-9 * max(1.0, abs(low), abs(high)) if math.isfinite(span) else 1e-9
        low_b = low + margin if low_open else low
        high_b = high - margin if high_open else high
        scale = abs(value) if value != 0.0 else min(1.0, 0.1 * span)
        initial = min(max(value, low_b), high_b)
        out.append(FitParameter(key, initial, low_b, high_b, scale))
    if not out:
        raise ConfigError('--fit: no parameter given')
    return out


def apply(robot: RobotParameters, parameters: Sequence[FitParameter], values) -> tuple:
    """(robot with the values, per-wheel torque scales)."""
    changes = {}
    scales = [1.0, 1.0]
    for parameter, value in zip(parameters, values):
        if parameter.key in TORQUE_SCALE_KEYS:
            scales[TORQUE_SCALE_KEYS.index(parameter.key)] = float(value)
        else:
            changes[parameter.key] = float(value)
    try:
        return (robot.replace(**changes) if changes else robot), tuple(scales)
    except ConfigError as err:
        raise CalibrationError(f'parameters left the valid region: {err}') from err


# --- the model side -------------------------------------------------------------------

def _robot_for(dataset: Dataset, robot: RobotParameters) -> RobotParameters:
    changes = {}
    if dataset.slope_primary is not None:
        changes['terrain.slope_primary'] = dataset.slope_primary
    if dataset.slope_secondary is not None:
        changes['terrain.slope_secondary'] = dataset.slope_secondary
    return robot.replace(**changes) if changes else robot


def motion(dataset: Dataset, robot: RobotParameters) -> tuple:
    """(v3, w, v3dot, wdot) on the grid from the smoothed wheel speeds, (3.18)-(3.21)."""
    r1 = robot.drive_wheels.radius
    l2 = robot.drive_wheels.half_track
    s, a = dataset.wheel_speed, dataset.wheel_accel
    w = 0.5 * r1 * (s[:, 1] - s[:, 0]) / l2
    return (0.5 * r1 * (s[:, 0] + s[:, 1]), w,
            0.5 * r1 * (a[:, 0] + a[:, 1]), 0.5 * r1 * (a[:, 1] - a[:, 0]) / l2)


def _half_steps(values: np.ndarray) -> np.ndarray:
    out = np.empty(2 * values.size - 1)
    out[0::2] = values
    out[1::2] = 0.5 * (values[:-1] + values[1:])
    return out


def inverse_forces(dataset: Dataset, robot: RobotParameters) -> tuple:
    """Model drive forces (n, 2) [N] and kinematics (n, 5) along the logged motion."""
    robot = _robot_for(dataset, robot)
    v, w, vd, wd = motion(dataset, robot)
    n = v.size
    kin = np.empty((n, 5))
    samples = np.empty((n, k.N_CHANNELS))
    summary = np.empty(k.N_SUMMARY)
    z0 = np.array([0.0, 0.0, dataset.initial_heading, *dataset.caster_start])
    k.simulate_inverse(z0, _half_steps(v), _half_steps(w), _half_steps(vd), _half_steps(wd),
                       dataset.dt, n - 1, pack(robot), robot.model.standstill_speed, 1, kin,
                       samples, summary)
    return samples[:, [k.C_F1, k.C_F2]], kin, samples


def wheel_torque_from_current(motor, current: np.ndarray, wheel_speed: np.ndarray):
    """
    Wheel torques (n, 2) [N m] from motor currents (n, 2) [A], as the hardware drive does.

    The package's one motor law, :func:`ddmr_twin.model.motor.wheel_torque`
    (``tau_w = G k_t (I - I0 sgn(omega_w)) eta^s``, Sec. 4.3.1.1), for both motors.
    """
    return wheel_torque(motor, (0, 1), current, wheel_speed)


def current_from_wheel_torque(motor, torque: np.ndarray, wheel_speed: np.ndarray):
    """Invert :func:`wheel_torque_from_current`: the currents behind logged torques [A]."""
    return motor_current(motor, (0, 1), torque, wheel_speed)


def measured_torque(dataset: Dataset, robot: RobotParameters, scales: tuple,
                    smooth: bool = True) -> np.ndarray:
    """Measured wheel torques (n, 2) [N m]: effort, or rebuilt from current (Sec. 4.3.1.1)."""
    if dataset.torque_source == 'current':
        torque = wheel_torque_from_current(robot.motor, dataset.current,
                                           dataset.wheel_speed_raw)
    else:
        torque = dataset.effort
    torque = torque * np.asarray(scales)
    if smooth:
        # non-finite samples and their smoothing neighbourhood are masked (prepare): the
        # filling only keeps the filter's arithmetic finite
        filled = np.where(np.isfinite(torque), torque, 0.0)
        torque = savgol(filled, dataset.smoothing_samples,
                        3 if dataset.smoothing_samples > 4 else 1)
    return torque


def inverse_residual(dataset: Dataset, robot: RobotParameters, scales: tuple) -> np.ndarray:
    """Model minus measured drive force [N] at the masked samples, both wheels (m, 2)."""
    model, _, _ = inverse_forces(dataset, robot)
    measured = measured_torque(dataset, robot, scales) / robot.drive_wheels.radius
    return (model - measured)[dataset.mask]


@dataclass
class ShootingWindows:
    """The forward method's windows of one dataset: start rows and initial states."""

    starts: np.ndarray          # (B,) grid index of each window's first sample
    length: int                 # samples per window (including the first)
    substeps: int               # integration steps per grid step
    states: np.ndarray          # (B, N_STATE) initial states
    mask: np.ndarray            # (B, length) compared samples
    torque_cache: dict = field(default_factory=dict)


def shooting_windows(dataset: Dataset, robot: RobotParameters,
                     options: FitOptions) -> ShootingWindows:
    """Windows of ``options.window`` seconds, initialised from the measured motion."""
    robot = _robot_for(dataset, robot)
    length = max(3, int(round(options.window / dataset.dt)) + 1)
    substeps = max(1, int(math.ceil(dataset.dt / options.forward_dt - 1e-9)))
    n = dataset.time.size
    _, kin, _ = inverse_forces(dataset, robot)
    v, w, _, _ = motion(dataset, robot)
    starts = []
    start = 0
    while start + length <= n:
        if dataset.valid[start:start + length].all():
            starts.append(start)
            start += length - 1
        else:
            start += 1
    if not starts:
        raise CalibrationError(f'{dataset.source}: no gap-free window of {options.window} s')
    starts = np.array(starts)
    states = np.zeros((starts.size, k.N_STATE))
    states[:, k.X_YAW] = kin[starts, 2]
    states[:, k.X_V] = v[starts]
    states[:, k.X_W] = w[starts]
    states[:, k.X_CASTER_LEFT] = kin[starts, 3]
    states[:, k.X_CASTER_RIGHT] = kin[starts, 4]
    rows = starts[:, None] + np.arange(length)[None, :]
    mask = dataset.valid[rows].copy()
    mask[:, 0] = False
    return ShootingWindows(starts, length, substeps, states, mask)


def forward_speeds(dataset: Dataset, robot: RobotParameters, scales: tuple,
                   windows: ShootingWindows) -> np.ndarray:
    """Return the simulated wheel speeds (B, length, 2) [rad/s] of every window."""
    robot_d = _robot_for(dataset, robot)
    steps = (windows.length - 1) * windows.substeps
    fine = dataset.dt / windows.substeps
    key = (tuple(scales), robot_d.motor) if dataset.torque_source == 'current' \
        else tuple(scales)
    cached = windows.torque_cache.get(key)
    if cached is None:
        # the torques per half step of every window (they change only with the torque
        # scales or the motor parameters: cached)
        torque = measured_torque(dataset, robot_d, scales)
        local = np.arange(2 * steps + 1) * (0.5 * fine)
        t = (dataset.time[windows.starts][:, None] + local[None, :]).ravel()
        cached = np.empty((windows.starts.size, 2 * steps + 1, 2))
        for side in (0, 1):
            cached[:, :, side] = np.interp(t, dataset.time, torque[:, side]).reshape(
                windows.starts.size, -1)
        if len(windows.torque_cache) > 64:
            windows.torque_cache.clear()
        windows.torque_cache[key] = cached
    table = cached
    p = pack(robot_d)
    ps = np.ascontiguousarray(np.broadcast_to(p, (windows.starts.size, p.size)))
    x = windows.states.copy()
    n_rec = windows.length
    states = np.empty((windows.starts.size, n_rec, k.N_STATE))
    samples = np.empty((windows.starts.size, n_rec, k.N_CHANNELS))
    k.simulate_forward_batch(x, table, fine, steps, k.METHOD_RK4, ps, windows.substeps,
                             states, samples)
    r1 = robot_d.drive_wheels.radius
    l2 = robot_d.drive_wheels.half_track
    v, w = states[:, :, k.X_V], states[:, :, k.X_W]
    return np.stack([(v - l2 * w) / r1, (v + l2 * w) / r1], axis=-1)


def forward_residual(dataset: Dataset, robot: RobotParameters, scales: tuple,
                     windows: ShootingWindows) -> np.ndarray:
    """Return simulated minus measured wheel speed [rad/s] at the compared samples."""
    simulated = forward_speeds(dataset, robot, scales, windows)
    rows = windows.starts[:, None] + np.arange(windows.length)[None, :]
    measured = dataset.wheel_speed[rows]
    diff = simulated - measured
    if not np.all(np.isfinite(diff)):
        diff = np.where(np.isfinite(diff), diff, 1e3)
    return diff[windows.mask]


# --- the fit --------------------------------------------------------------------------

@dataclass(frozen=True)
class ParameterResult:
    """One row of the calibration table."""

    key: str
    initial: float
    fitted: float
    interval: tuple             # 95 % (low, high)
    identifiable: bool
    note: str = ''


@dataclass(frozen=True)
class CalibrationResult:
    """What :func:`calibrate` found."""

    method: str
    unit: str                   # of the residuals: 'N' (inverse) or 'rad/s' (forward)
    parameters: tuple           # ParameterResult
    rms_before: float
    rms_after: float
    rms_before_per_wheel: tuple
    rms_after_per_wheel: tuple
    samples: int
    correlation: np.ndarray
    warnings: tuple
    evaluations: int
    robot: RobotParameters      # the calibrated robot
    torque_scales: tuple

    def fitted_values(self) -> dict:
        """Fitted robot-file keys (dotted, under ``robot``) -> value; synthetic keys apart."""
        return {p.key: p.fitted for p in self.parameters
                if p.identifiable and p.key not in TORQUE_SCALE_KEYS}

    def as_dict(self) -> dict:
        return {
            'method': self.method, 'residual_unit': self.unit,
            'rms_before': self.rms_before, 'rms_after': self.rms_after,
            'rms_before_per_wheel': list(self.rms_before_per_wheel),
            'rms_after_per_wheel': list(self.rms_after_per_wheel),
            'samples': self.samples, 'evaluations': self.evaluations,
            'parameters': [{'key': p.key, 'initial': p.initial, 'fitted': _finite(p.fitted),
                            'ci95': [_finite(v) for v in p.interval],
                            'identifiable': p.identifiable, 'note': p.note}
                           for p in self.parameters],
            'correlation': self.correlation.tolist(),
            'warnings': list(self.warnings),
        }


def block_length(durations: Sequence[float], options: FitOptions) -> float:
    """
    Length [s] of the blocks of the cluster-robust covariance, for logs of ``durations``.

    Blocks are ``options.block`` seconds long, shorter (down to 1 s) when the logs hold
    fewer than ``options.min_blocks`` of them: the cluster-robust covariance needs many
    blocks, and residuals decorrelate within the smoothing window (0.3 s).
    """
    total = sum(float(d) for d in durations)
    return min(options.block, max(1.0, total / options.min_blocks))


def block_labels(dataset: Dataset, windows, length: float, index: int) -> np.ndarray:
    """Block label of every residual of one dataset (``windows``: the forward method's)."""
    if windows is not None:
        rows = (windows.starts[:, None] + np.arange(windows.length)[None, :])[windows.mask]
    else:
        rows = np.flatnonzero(dataset.mask)
    block = np.floor(dataset.time[rows] / length).astype(np.int64)
    return np.repeat(block + index * 10_000_000, 2)


class _Problem:
    """Residuals of every dataset for a vector of normalised parameters, in this process."""

    def __init__(self, datasets, robot, parameters, options, progress=None, windows=None):
        self.datasets = datasets
        self.robot = robot
        self.parameters = parameters
        self.options = options
        self.scale = np.array([p.scale for p in parameters])
        self.evaluations = 0
        self.progress = progress
        self.windows = windows
        if options.method == 'forward' and windows is None:
            self.windows = [shooting_windows(d, robot, options) for d in datasets]

    def groups(self) -> np.ndarray:
        """Block label of every residual (:func:`block_length`, :func:`block_labels`)."""
        length = block_length([d.time[-1] for d in self.datasets], self.options)
        windows = self.windows if self.options.method == 'forward' else \
            [None] * len(self.datasets)
        return np.concatenate([block_labels(d, w, length, i) for i, (d, w)
                               in enumerate(zip(self.datasets, windows))])

    def values(self, u):
        return np.asarray(u) * self.scale

    def many(self, us) -> list:
        """Residuals per dataset of each parameter vector of ``us`` (one round)."""
        out = []
        for u in us:
            self.evaluations += 1
            if self.progress is not None:
                self.progress(self.evaluations)
            out.append(self.local(u))
        return out

    def per_dataset(self, u) -> list:
        return self.many([u])[0]

    def local(self, u) -> list:
        robot, scales = apply(self.robot, self.parameters, self.values(u))
        if self.options.method == 'forward':
            return [forward_residual(d, robot, scales, w)
                    for d, w in zip(self.datasets, self.windows)]
        return [inverse_residual(d, robot, scales) for d in self.datasets]

    def __call__(self, u) -> np.ndarray:
        return np.concatenate([r.ravel() for r in self.per_dataset(u)])


def _flat(parts: list) -> np.ndarray:
    return np.concatenate([r.ravel() for r in parts])


def _steps(u: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """
    Forward-difference steps: scipy's ``2-point`` rule (``least_squares`` default).

    ``sqrt(eps) max(1, |u|)``, with the sign of u, turned round where it would leave the
    bounds (or cut to the room there is) as ``scipy.optimize._numdiff`` does: the fit takes
    the same path as with ``jac='2-point'``, with all columns in one round.
    """
    sign = (u >= 0).astype(float) * 2 - 1
    h = np.finfo(float).eps ** 0.5 * sign * np.maximum(1.0, np.abs(u))
    lower, upper = u - low, high - u
    x = u + h
    violated = (x < low) | (x > high)
    fitting = np.abs(h) <= np.maximum(lower, upper)
    h[violated & fitting] *= -1
    forward = (upper >= lower) & ~fitting
    h[forward] = upper[forward]
    backward = (upper < lower) & ~fitting
    h[backward] = -lower[backward]
    return h


def _jacobian(problem, u: np.ndarray, low: np.ndarray, high: np.ndarray,
              r0: np.ndarray | None = None, columns: np.ndarray | None = None,
              divide: float = 1.0, relative_step: float | None = 1e-4) -> tuple:
    """
    Forward-difference Jacobian of the residuals (/ ``divide``) in the normalised parameters.

    Steps of ``relative_step`` max(1, |u|) (backwards at the upper bound), or with None
    scipy's rule (:func:`_steps`). All the vectors (u itself unless ``r0`` is given, and
    one per column) go to ``problem.many`` at once: one round trip to the workers for the
    whole Jacobian.
    """
    columns = np.arange(u.size) if columns is None else np.asarray(columns)
    if relative_step is None:
        h = _steps(u, low, high)
    else:
        h = relative_step * np.maximum(1.0, np.abs(u))
        h = np.where(u + h <= high, h, -h)
    vectors = [] if r0 is not None else [u.copy()]
    for j in columns:
        uj = u.copy()
        uj[j] = u[j] + h[j]
        vectors.append(uj)
    replies = [_flat(parts) / divide for parts in problem.many(vectors)]
    if r0 is None:
        r0 = replies.pop(0)
    jac = np.empty((r0.size, columns.size))
    for c, (j, r) in enumerate(zip(columns, replies)):
        # scipy's rule divides by the step as represented (x + h - x), the other by h
        dx = vectors[-columns.size + c][j] - u[j] if relative_step is None else h[j]
        jac[:, c] = (r - r0) / dx
    return r0, jac


def calibrate(datasets, robot: RobotParameters, keys: Sequence[str],
              options: FitOptions = FitOptions(),
              progress: Callable[[int], None] | None = None,
              workers=1) -> CalibrationResult:
    """
    Fit ``keys`` of ``robot`` to the datasets (see the module docstring).

    ``datasets`` are :class:`Dataset` objects, or bags read and prepared on Dask workers
    (:func:`ddmr_twin.calibration.remote.load`, which the CLI uses: the data stay there and
    each model evaluation is one round of parameter vectors out, residuals back). With
    ``workers`` > 1 (or an :class:`ddmr_twin.parallel.Executor`) and several datasets (or
    the forward method, whose windows are independent), datasets prepared here are sent to
    the workers first. Raises CalibrationError when nothing can be fitted (no key has any
    effect on the data).
    """
    if options.method not in METHODS:
        raise CalibrationError(f'method {options.method!r}: expected one of {", ".join(METHODS)}')
    parameters = fit_parameters(robot, keys)
    own = remote = None
    try:
        if hasattr(datasets, 'problem'):
            remote = datasets
        else:
            datasets = list(datasets)
            from ddmr_twin.parallel import Executor
            executor = workers
            if not isinstance(executor, Executor):
                executor = Executor(workers=int(workers)) if int(workers) > 1 else None
                own = executor
            if executor is not None and executor.distributed and \
                    (len(datasets) > 1 or options.method == 'forward'):
                from ddmr_twin.calibration.remote import scatter
                remote = scatter(executor, datasets, options.method)
        if remote is not None:
            # the data stay on the workers: the excitation statistics are computed there,
            # and every evaluation (the refits without what is not identified too) goes
            # through the remote problem
            problem = remote.problem(robot, parameters, options, progress)
            return _calibrate(problem, remote.summaries, robot, parameters, options,
                              remote.excitation(robot))
        problem = _Problem(datasets, robot, parameters, options, progress)
        return _calibrate(problem, datasets, robot, parameters, options)
    finally:
        if own is not None:
            own.close()


def _calibrate(problem, datasets, robot, parameters, options,
               excitation: list | None = None) -> CalibrationResult:
    """
    Fit with ``problem`` (here or on the workers); ``datasets``: their data or summaries.

    ``excitation``: the :func:`excitation_statistics` of each dataset where the datasets
    are elsewhere (None: computed from ``datasets``).
    """
    warnings: list = []
    for dataset in datasets:
        warnings.extend(f'{dataset.source}: {w}' for w in dataset.warnings)
    warnings.extend(excitation_warnings(datasets if excitation is None else excitation, robot,
                                        [p.key for p in parameters]))
    unit = 'rad/s' if options.method == 'forward' else 'N'
    u0 = np.array([p.initial for p in parameters]) / problem.scale
    low = np.array([p.low for p in parameters]) / problem.scale
    high = np.array([p.high for p in parameters]) / problem.scale
    r0, jac0 = _jacobian(problem, u0, low, high)
    if r0.size <= len(parameters):
        raise CalibrationError(f'only {r0.size} residuals for {len(parameters)} parameters')
    column = np.linalg.norm(jac0, axis=0)
    strongest = float(column.max()) if column.size else 0.0
    active = column > 1e-7 * max(strongest, 1e-300)
    if strongest == 0.0:
        active[:] = False
    notes = {}
    for j, parameter in enumerate(parameters):
        if not active[j]:
            notes[j] = _no_effect_reason(parameter.key, datasets)
            warnings.append(f'{parameter.key}: {notes[j]}; left unchanged')
    if not active.any():
        raise CalibrationError('none of the parameters has any effect on the residuals of '
                               'these logs: ' + '; '.join(f'{parameters[j].key}: {notes[j]}'
                                                          for j in notes))
    sigma0 = max(1.4826 * float(np.median(np.abs(r0 - np.median(r0)))), 1e-12)
    # fit, then leave out what the logs cannot determine and fit the rest again (once per
    # round; a parameter once found not identified stays at its initial value)
    first = solved = None
    unidentified: dict = {}         # parameter index -> note
    while True:
        index = np.array([j for j in np.flatnonzero(active) if j not in unidentified],
                         dtype=int)
        if index.size == 0:
            solved = None
            break
        solved = _solve(problem, u0, low, high, index, sigma0, options)
        if first is None:
            first = solved
        found = _unidentified(parameters, solved, index, low, high, problem.scale)
        if not found:
            break
        unidentified.update(found)
    u_fit = u0.copy() if solved is None else solved.u
    rows = []
    values = problem.values(u_fit)
    for j, parameter in enumerate(parameters):
        if not active[j]:
            rows.append(ParameterResult(parameter.key, parameter.initial, parameter.initial,
                                        (math.nan, math.nan), False, notes[j]))
            continue
        if j in unidentified:
            note = unidentified[j]
            warnings.append(f'{parameter.key}: {note}; left unchanged')
            rows.append(ParameterResult(parameter.key, parameter.initial, math.nan,
                                        (math.nan, math.nan), False, note))
            continue
        a = int(np.flatnonzero(solved.index == j)[0])
        half = solved.quantile * solved.sd[a] * problem.scale[j]
        fitted = float(values[j])
        note = ''
        if fitted != 0.0 and half > RELATIVE_CI_WARN * abs(fitted):
            note = 'poorly identified (95 % interval wider than +-25 %)'
            warnings.append(f'{parameter.key}: {note}{_weak_reason(parameter.key, ": ")}')
        at_bound = abs(u_fit[j] - low[j]) < 1e-9 * max(1.0, abs(low[j])) or \
            abs(u_fit[j] - high[j]) < 1e-9 * max(1.0, abs(high[j]))
        if at_bound:
            note = (note + '; ' if note else '') + 'at the bound of its valid range'
            warnings.append(f'{parameter.key}: fitted value {fitted:.6g} is at the bound of '
                            'its valid range')
        rows.append(ParameterResult(parameter.key, parameter.initial, fitted,
                                    (fitted - half, fitted + half), True, note))
    # the correlations of the first fit (all parameters), for the report and the warnings
    correlation = first.correlation
    first_keys = [parameters[j].key for j in first.index]
    for a in range(first.index.size):
        for b in range(a + 1, first.index.size):
            rho = correlation[a, b]
            if abs(rho) > CORRELATION_REJECT:
                continue        # reported as not identified, with what would separate them
            if abs(rho) > CORRELATION_WARN:
                warnings.append(f'{first_keys[a]} and {first_keys[b]} are strongly '
                                f'correlated (rho = {rho:+.3f}): these logs determine a '
                                'combination of them, not each')
    robot_fit, scales = apply(robot, parameters, values)
    before, per = problem.many([u0, u_fit])        # one round
    rms_before, rms_after = _rms(before), _rms(per)
    if rms_after > 0.8 * rms_before:
        warnings.append(f'the RMS residual fell only from {rms_before:.4g} to {rms_after:.4g}: '
                        'the initial values were right already, or these parameters do not '
                        'explain the mismatch (do others differ, or the slope and heading?)')
    return CalibrationResult(
        options.method, unit, tuple(rows), rms_before, rms_after,
        _rms_wheels(before), _rms_wheels(per), int(sum(p.shape[0] for p in per)),
        correlation, tuple(warnings), problem.evaluations, robot_fit, scales)


MIN_SAMPLES = 200              # fewer usable samples than this: a warning
MIN_USED_FRACTION = 0.1         # a smaller share of the samples usable: a warning
#: what a parameter needs to be seen: (motion, p90 threshold, unit, what to drive)
EXCITATION = {
    'body.yaw_inertia': ('yaw acceleration', 0.1, 'rad/s^2', 'turns and spins that start '
                         'and stop'),
    'body.mass': ('acceleration', 0.1, 'm/s^2', 'accelerations and braking'),
    'drive_wheels.inertia': ('acceleration', 0.1, 'm/s^2', 'accelerations and braking'),
    'motor.torque_constant': ('acceleration', 0.1, 'm/s^2', 'accelerations, braking and '
                              'slopes'),
    'motor.drivetrain_efficiency': ('acceleration', 0.1, 'm/s^2', 'accelerations, braking '
                                    'and slopes'),
    'drive_wheels.scrub_torque_scale': ('yaw rate', 0.1, 'rad/s', 'turns and spins'),
    'drive_wheels.friction_coefficient': ('yaw rate', 0.1, 'rad/s', 'turns and spins'),
    'casters.relaxation_angle': ('yaw rate', 0.1, 'rad/s', 'curvature changes'),
}


def _excitation_thresholds() -> dict:
    """Per motion of :data:`EXCITATION`, the thresholds some parameter needs."""
    out: dict = {}
    for what, threshold, _, _ in EXCITATION.values():
        out.setdefault(what, set()).add(threshold)
    return {what: sorted(values) for what, values in out.items()}


@dataclass(frozen=True)
class ExcitationStatistics:
    """
    What one dataset holds of the motions the parameters need, in mergeable numbers.

    ``counts[what][t]``: (usable samples, how many reach ``t``, the largest value below
    ``t``, the smallest value that reaches it) of the magnitude of motion ``what``: enough
    to decide exactly whether the 90th percentile over all datasets together reaches ``t``
    (and to give it where it lies between those two values), wherever the datasets are.
    """

    samples: int
    used: int
    counts: dict


def excitation_statistics(dataset: Dataset, robot: RobotParameters) -> ExcitationStatistics:
    """Return the :class:`ExcitationStatistics` of one dataset (run where its data are)."""
    v, w, vd, wd = motion(dataset, robot)
    mask = dataset.mask
    values = {'acceleration': np.abs(vd[mask]), 'yaw acceleration': np.abs(wd[mask]),
              'yaw rate': np.abs(w[mask])}
    counts = {}
    for what, thresholds in _excitation_thresholds().items():
        x = values[what]
        counts[what] = {}
        for t in thresholds:
            below, above = x[x < t], x[x >= t]
            counts[what][t] = (int(x.size), int(above.size),
                               float(below.max()) if below.size else -math.inf,
                               float(above.min()) if above.size else math.inf)
    return ExcitationStatistics(int(dataset.time.size), int(mask.sum()), counts)


def _p90_below(parts: list, t: float) -> tuple:
    """
    Tell whether the 90th percentile is below ``t`` (and its value where known).

    Exactly as ``np.quantile(all values, 0.9) < t``: with n values sorted, c of them >= t,
    the percentile interpolates the values k = floor(0.9 (n - 1)) and k + 1; it is below t
    when value k + 1 is (c < n - k - 1), not when value k reaches t (c > n - k - 1), and in
    between it lies between the largest value below t and the smallest that reaches it.
    """
    n = sum(p[0] for p in parts)
    if n == 0:
        return True, 0.0
    c = sum(p[1] for p in parts)
    virtual = 0.9 * (n - 1)
    k = int(math.floor(virtual))
    if k + 1 > n - 1:
        if c == 0:
            return True, max(p[2] for p in parts)       # the largest value, below t
        return False, None
    if c < n - k - 1:
        return True, None
    if c > n - k - 1:
        return False, None
    a = max(p[2] for p in parts)
    b = min(p[3] for p in parts)
    g = virtual - k
    q = b - (b - a) * (1.0 - g) if g >= 0.5 else a + (b - a) * g     # numpy's lerp
    return q < t, q


def excitation_warnings(datasets, robot: RobotParameters, keys) -> list:
    """
    Warnings when the usable samples are few, or cover little of what the keys need.

    The usable samples are those of the inverse fit (moving, settled, no gaps or non-finite
    torques); 97 % standstill leaves a handful, and an interval computed from them rests
    on little. Per parameter the 90th percentile of the motion it needs (yaw acceleration
    for the yaw inertia, acceleration for masses, yaw rate for scrub torques) over those
    samples must reach a minimum. ``datasets``: :class:`Dataset` objects, or their
    :class:`ExcitationStatistics` (computed on the workers that hold the data).
    """
    stats = [d if isinstance(d, ExcitationStatistics) else excitation_statistics(d, robot)
             for d in datasets]
    out = []
    total = sum(s.samples for s in stats)
    used = sum(s.used for s in stats)
    if used < MIN_SAMPLES or used < MIN_USED_FRACTION * total:
        out.append(f'only {used} of {total} samples are usable (the rest at standstill, in '
                   'gaps, settling casters or non-finite): the intervals rest on little '
                   'data; drive more (straight runs, turns, accelerations)')
    for key in keys:
        need = EXCITATION.get(key)
        if need is None:
            continue
        what, threshold, unit, drive = need
        parts = [s.counts[what][threshold] for s in stats]
        below, value = _p90_below(parts, threshold)
        if below:
            n = sum(p[0] for p in parts)
            share = 100.0 * sum(p[1] for p in parts) / n if n else 0.0
            seen = f'90th percentile {value:.3g} {unit}' if value is not None else \
                f'90th percentile below it, {share:.3g} % of them reach it'
            out.append(f'{key}: little {what} in the usable samples ({seen}; needs '
                       f'{threshold:g} {unit}): drive {drive}')
    return out


@dataclass
class _Solution:
    """One least-squares fit of the parameters ``index`` (the others at their initials)."""

    index: np.ndarray
    u: np.ndarray               # all normalised parameters at the solution
    sd: np.ndarray              # standard deviations of the fitted ones (normalised)
    correlation: np.ndarray
    quantile: float             # Student's t for the 95 % interval


def _solve(problem, u0, low, high, index, sigma0, options) -> _Solution:
    from scipy.optimize import least_squares

    def full(ua):
        u = u0.copy()
        u[index] = ua
        return u

    last: list = [None, None]       # the last vector least_squares evaluated, its residuals

    def scaled(ua):
        r = problem(full(ua)) / sigma
        last[:] = [np.array(ua), r]
        return r

    def scaled_jacobian(ua):
        # least_squares asks for the Jacobian where it evaluated last: reuse those residuals
        r0 = last[1] if last[0] is not None and np.array_equal(last[0], ua) else None
        _, jac_a = _jacobian(problem, full(ua), low, high, r0, columns=index, divide=sigma,
                             relative_step=None)
        return jac_a

    ua = u0[index]
    for _ in range(2):      # the second pass re-scales the robust loss to the fitted noise
        sigma = sigma0
        last[:] = [None, None]
        solution = least_squares(scaled, ua, jac=scaled_jacobian,
                                 bounds=(low[index], high[index]),
                                 loss=options.loss, f_scale=options.loss_scale,
                                 x_scale=1.0, max_nfev=options.max_evaluations,
                                 method='trf', ftol=options.tolerance,
                                 xtol=options.tolerance, gtol=options.tolerance)
        ua = solution.x
        r = problem(full(ua))
        sigma0 = max(1.4826 * float(np.median(np.abs(r - np.median(r)))), 1e-12)
        if abs(sigma0 / sigma - 1.0) < 0.25:
            break           # the loss was scaled right already: no second pass needed
    u_fit = full(ua)
    r1_, jac = _jacobian(problem, u_fit, low, high, r)
    ja = jac[:, index]
    z = r1_ / sigma0
    c = options.loss_scale
    weights = 1.0 / np.sqrt(1.0 + (z / c) ** 2) if options.loss == 'soft_l1' else np.ones_like(z)
    # cluster-robust (sandwich) covariance over blocks of a few seconds: residuals
    # of smoothed signals are correlated sample to sample, and a systematic misfit is
    # correlated with the regressors; both widen the interval, as they should
    groups = problem.groups()
    hessian = ja.T @ (weights[:, None] * ja)
    score = ja * (weights * r1_)[:, None]
    labels, inverse_index = np.unique(groups, return_inverse=True)
    block_scores = np.zeros((labels.size, index.size))
    np.add.at(block_scores, inverse_index, score)
    meat = block_scores.T @ block_scores * (labels.size / max(labels.size - 1, 1))
    bread = np.linalg.pinv(hessian)
    covariance = bread @ meat @ bread
    # few blocks: Student's t with (blocks - 1) degrees of freedom instead of 1.96
    from scipy.special import stdtrit
    quantile = float(stdtrit(max(labels.size - 1, 1), 0.975))
    sd = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    with np.errstate(invalid='ignore', divide='ignore'):
        correlation = covariance / np.outer(sd, sd)
    correlation = np.nan_to_num(correlation)
    # the information matrix itself: a pair the data cannot tell apart has a (nearly)
    # singular Hessian, whatever the sandwich's meat says
    with np.errstate(invalid='ignore', divide='ignore'):
        h_sd = np.sqrt(np.clip(np.diag(bread), 0.0, None))
        h_corr = np.nan_to_num(bread / np.outer(h_sd, h_sd))
    correlation = np.where(np.abs(h_corr) > np.abs(correlation), h_corr, correlation)
    np.fill_diagonal(correlation, 1.0)
    return _Solution(index, u_fit, sd, correlation, quantile)


def _unidentified(parameters, solved: _Solution, index, low, high, scale) -> dict:
    """Return the parameters of one fit that the logs do not determine -> their note."""
    found = {}
    keys = [parameters[j].key for j in index]
    for a in range(index.size):
        for b in range(a + 1, index.size):
            rho = solved.correlation[a, b]
            if abs(rho) > CORRELATION_REJECT:
                why = (f'not identified: cannot be told apart from {{other}} in these logs '
                       f'(rho = {rho:+.3f}); {_separating_data(keys[a], keys[b])}')
                found.setdefault(int(index[a]), why.format(other=keys[b]))
                found.setdefault(int(index[b]), why.format(other=keys[a]))
    for a, j in enumerate(index):
        j = int(j)
        if j in found:
            continue
        half = solved.quantile * solved.sd[a] * scale[j]
        fitted = float(solved.u[j] * scale[j])
        span = (high[j] - low[j]) * scale[j]
        if math.isfinite(span) and 2.0 * half > span:
            found[j] = ('not identified by these logs (95 % interval wider than the valid '
                        f'range){_weak_reason(parameters[j].key, "; ")}')
        elif fitted != 0.0 and half > RELATIVE_CI_REJECT * abs(fitted):
            found[j] = ('not identified by these logs (95 % interval wider than +-50 %)'
                        f'{_weak_reason(parameters[j].key, "; ")}')
    return found


def _separating_data(a: str, b: str) -> str:
    """Say what kind of drive would tell the parameters ``a`` and ``b`` apart."""
    names = (a.split('.')[-1], b.split('.')[-1])

    def has(word):
        return any(word in name for name in names)
    if has('no_load_current') and has('rolling_resistance'):
        return ('both oppose the motion with a constant force on flat ground (I0 sgn(omega) '
                'and k1 N sgn(v)); drives that change the normal load N separate them: '
                'slopes driven with heading changes (up, down and across), load changes')
    if has('torque_constant') or has('drivetrain_efficiency'):
        return ('drives with a wide range of torques (accelerations and slopes, motoring '
                'and braking) separate them')
    if has('scrub_torque_scale') and has('friction_coefficient'):
        return 'they enter only as a product (the scrub torques M1, M2): fit one of them'
    return ('drives that excite them differently separate them (accelerations, turns and '
            'spins, slopes with heading changes, load changes)')


def residual_rms(datasets, robot: RobotParameters, scales: tuple,
                 options: FitOptions = FitOptions()) -> float:
    """
    RMS residual of ``robot`` on the datasets, as the fit defines it.

    The CLI evaluates it for the robot file it is about to write: it must reproduce the RMS
    the fit reports. ``datasets``: :class:`Dataset` objects, or bags kept on Dask workers
    (:class:`~ddmr_twin.calibration.remote.RemoteData`: evaluated there, one round).
    """
    if hasattr(datasets, 'residuals'):
        return _rms(datasets.residuals(robot, scales, options))
    if options.method == 'forward':
        parts = [forward_residual(d, robot, scales, shooting_windows(d, robot, options))
                 for d in datasets]
    else:
        parts = [inverse_residual(d, robot, scales) for d in datasets]
    return _rms(parts)


def _finite(value):
    """Return a float for JSON, None where there is no value (NaN: not identified)."""
    value = float(value)
    return value if math.isfinite(value) else None


def _rms(parts) -> float:
    allr = np.concatenate([p.ravel() for p in parts])
    return float(np.sqrt(np.mean(allr ** 2))) if allr.size else math.nan


def _rms_wheels(parts) -> tuple:
    stacked = np.concatenate(parts, axis=0)
    return tuple(float(np.sqrt(np.mean(stacked[:, side] ** 2))) for side in (0, 1))


def _no_effect_reason(key: str, datasets) -> str:
    if key.startswith('motor.') and all(d.torque_source == 'effort' for d in datasets):
        return ('no effect: the logs give wheel torque directly (JointState effort), not '
                'motor current, so the motor parameters do not enter (fit a per-wheel '
                'torque_scale_left/right instead)')
    if key in ('body.yaw_inertia',):
        return 'no effect: the logs have no yaw acceleration (straight driving only)'
    return 'no effect on the residuals of these logs'


def _weak_reason(key: str, separator: str) -> str:
    hints = {
        'body.yaw_inertia': 'little yaw acceleration in these logs (drive turns and spins)',
        'drive_wheels.scrub_torque_scale': 'little turning in these logs',
        'drive_wheels.friction_coefficient': 'little turning in these logs (it enters '
                                             'through the scrub torques M1, M2)',
        'casters.relaxation_angle': 'few caster swivels (curvature changes) in these logs',
    }
    return separator + hints[key] if key in hints else ''


__all__ = ['block_labels', 'block_length', 'calibrate', 'CalibrationResult', 'Dataset',
           'excitation_statistics', 'excitation_warnings', 'ExcitationStatistics',
           'fit_parameters', 'FitOptions', 'FitParameter', 'forward_residual',
           'inverse_forces', 'inverse_residual', 'measured_torque', 'METHODS', 'motion',
           'ParameterResult', 'prepare', 'residual_rms', 'resolve_terrain', 'shooting_windows',
           'TORQUE_SCALE_KEYS']
