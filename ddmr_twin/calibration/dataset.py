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
Drive logs prepared for the fit: resampled on a uniform grid, smoothed, masked.

:func:`prepare` turns one :class:`~ddmr_twin.calibration.bag.DriveLog` into a
:class:`Dataset`: the wheel speeds resampled and smoothed with a Savitzky-Golay filter
(which also gives the accelerations), the measured torque (logged, or the currents behind
it by the motor law of :mod:`ddmr_twin.model.motor`), the samples the fit may use (gaps,
filter edges, standstill, settling and swivelling casters masked), and the terrain the
recording says it was driven on. :func:`inverse_forces` is the inverse model (3.36)/(3.37)
along the logged motion: ``prepare`` masks caster swivels with it and the inverse method's
residuals compare its drive forces with the measured ones. The numerical choices of the fit
are :class:`FitOptions`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

from ddmr_twin.calibration.bag import DriveLog
from ddmr_twin.config import RobotParameters
from ddmr_twin.errors import CalibrationError
from ddmr_twin.model import kernels as k
from ddmr_twin.model.motor import motor_current, wheel_torque
from ddmr_twin.model.parameters import pack
import numpy as np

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


def robot_for(dataset: Dataset, robot: RobotParameters) -> RobotParameters:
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
    robot = robot_for(dataset, robot)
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
