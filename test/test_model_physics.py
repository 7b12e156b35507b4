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
The model against closed forms and the physics the thesis states (Chapters 3 and 4).

Tolerances: RK4 at the thesis's 1 ms step has a global error of order (dt * lambda)^4 for
the smooth parts of the dynamics (lambda <= 10 /s here), far below 1e-8 relative; where a
tolerance is looser, the comment beside it says which modelling choice sets it.
"""

import math

from ddmr_twin.config import load_robot
from ddmr_twin.model import constant_motion, forward, initial_state, inverse_dynamics, \
    kernels as k, Motion, simulate, simulate_batch, study_trajectory
from ddmr_twin.model.forward import ForwardModel
import numpy as np
from numpy.testing import assert_allclose
import pytest

ARCHIE = load_robot('archie_junior')
SOLIDWORKS = load_robot('solidworks_test_vehicle')


def smooth_motion(duration=40.0, dt=1e-3, peak_speed=0.13, yaw_amplitude=0.05):
    """Rest to rest, left then right turns; analytic derivatives on dt/2 samples."""
    n = int(round(duration / dt))
    t = np.arange(2 * n + 1) * dt / 2
    omega_v = 2 * math.pi / duration
    omega_w = 2 * math.pi / (duration / 2)
    speed = 0.5 * peak_speed * (1 - np.cos(omega_v * t))
    accel = 0.5 * peak_speed * omega_v * np.sin(omega_v * t)
    yaw_rate = yaw_amplitude * np.sin(omega_w * t) * np.sin(omega_v * t / 2) ** 2
    yaw_accel = yaw_amplitude * (
        omega_w * np.cos(omega_w * t) * np.sin(omega_v * t / 2) ** 2
        + np.sin(omega_w * t) * np.sin(omega_v * t / 2) * np.cos(omega_v * t / 2) * omega_v)
    return Motion(dt, speed, yaw_rate, accel, yaw_accel)


def _inverse_then_forward(robot, duration, heading, window, dt=1e-3):
    """
    Feed the inverse model's drive forces to the forward model, restarting every window.

    The inverse runs at dt/2 so that the forward model's RK4 stages get exact forces.
    """
    eps = robot.model.standstill_speed
    fine = smooth_motion(duration, dt / 2)
    inv = inverse_dynamics(robot, fine, heading, record_every=1, standstill_speed=eps)
    torques = np.column_stack([inv.samples.F1, inv.samples.F2]) * robot.drive_wheels.radius
    steps = int(round(window / dt))
    n = int(round(duration / dt))
    worst = np.zeros(7)
    for a_coarse in range(0, n, steps):
        b_coarse = min(a_coarse + steps, n)
        a, b = 2 * a_coarse, 2 * b_coarse
        x0 = initial_state(inv.yaw[a], inv.caster_angle_left[a], inv.caster_angle_right[a],
                           x=inv.x[a], y=inv.y[a], speed=inv.forward_speed[a],
                           yaw_rate=inv.yaw_rate[a])
        run = simulate(robot, torques[a:b + 1], (b_coarse - a_coarse) * dt, x0=x0,
                       record_every=b_coarse - a_coarse).states
        got = np.array([run.x[-1], run.y[-1], run.yaw[-1], run.forward_speed[-1],
                        run.yaw_rate[-1], run.caster_angle_left[-1], run.caster_angle_right[-1]])
        want = np.array([inv.x[b], inv.y[b], inv.yaw[b], inv.forward_speed[b], inv.yaw_rate[b],
                         inv.caster_angle_left[b], inv.caster_angle_right[b]])
        worst = np.maximum(worst, np.abs(got - want))
    return inv, worst


@pytest.mark.parametrize('slope_deg, heading', [(0.0, 0.0), (5.0, math.pi / 2), (5.0, 0.3)])
def test_inverse_then_forward_reproduces_the_trajectory(slope_deg, heading):
    # The inverse model uses the forward model's regularised sign, so that it is the exact
    # inverse of it at standstill too, and the loads loop is iterated to convergence.
    # With saturated caster scrub forces (|theta9| > theta_F) the open-loop forward model
    # is unstable (real eigenvalues up to about +4 /s on this motion; the casters
    # fishtail, Sec. 1.3), so the forward run restarts from the prescribed state every
    # 2 s (multiple shooting). The forces are given at RK4's stages (half steps), so what
    # remains is RK4's truncation error and the inverse's own integration at dt/2.
    robot = ARCHIE.replace(**{'terrain.slope_primary': math.radians(slope_deg),
                              'model.load_passes': 8})
    inv, worst = _inverse_then_forward(robot, 40.0, heading, window=2.0)
    # pose, speeds: 1e-6; caster angles 1e-4 rad: where theta9 crosses 90 deg the caster
    # rolling force F13 changes sign (3.43) inside a step and RK4 is locally first order
    assert np.all(worst[:5] < 1e-6), worst
    assert np.all(worst[5:] < 1e-4), worst
    # the casters swivel (the test exercises their reaction forces)
    assert np.ptp(inv.caster_angle_left) > 0.5
    assert np.max(np.abs(inv.samples.F11)) > 100.0


def test_inverse_then_forward_in_one_run_without_casters():
    # Without the casters nothing is unstable: one 40 s open-loop run reproduces the motion.
    robot = ARCHIE.replace(**{'casters.enabled': False, 'terrain.slope_primary': 0.05,
                              'model.load_passes': 8})
    _, worst = _inverse_then_forward(robot, 40.0, 0.4, window=40.0)
    assert np.all(worst < 1e-6), worst


def kinetic_energy(robot, v, w, wheel_left, wheel_right):
    """Body translation of G, yaw about G, both wheels (thesis frame: L1 to the right)."""
    m, ig = robot.body.mass, robot.body.yaw_inertia
    d1, l1 = robot.body.com_x, -robot.body.com_y
    v_g_sq = (v + l1 * w) ** 2 + (d1 * w) ** 2     # (3.12), (3.13)
    iw = robot.drive_wheels.inertia
    return 0.5 * m * v_g_sq + 0.5 * ig * w ** 2 + 0.5 * iw * (wheel_left ** 2 + wheel_right ** 2)


@pytest.mark.parametrize('torques', [(100.0, 100.0), (25.0, 250.0), (-100.0, 100.0),
                                     (300.0, -50.0)])
def test_drive_work_equals_kinetic_energy_without_friction(torques):
    # Table 4.3 vehicle: rolling resistance, contact patches and casters off (Sec. 4.2.1),
    # level ground, so all drive work goes into kinetic energy. Its large COM offsets
    # (d1 = 0.793 m, L1 = 0.395 m) exercise the coupling and centripetal terms.
    robot = SOLIDWORKS
    result = simulate(robot, torques, 8.0, record_every=100)
    s = result.states
    r1, l2 = robot.drive_wheels.radius, robot.drive_wheels.half_track
    wheel_left = (s.forward_speed - l2 * s.yaw_rate) / r1
    wheel_right = (s.forward_speed + l2 * s.yaw_rate) / r1
    ke = kinetic_energy(robot, s.forward_speed, s.yaw_rate, wheel_left, wheel_right)
    assert ke[-1] > 1000.0      # the vehicle really moves
    # RK4 at 1 ms: relative error ~1e-10; 1e-8 leaves room for round-off over 8000 steps
    assert_allclose(s.drive_energy, ke, rtol=1e-8, atol=1e-6)


def mirrored(state):
    """Mirror a state about the vehicle's x axis (left <-> right)."""
    m = state.copy()
    m[..., k.X_Y] = -state[..., k.X_Y]
    m[..., k.X_YAW] = -state[..., k.X_YAW]
    m[..., k.X_W] = -state[..., k.X_W]
    m[..., k.X_CASTER_LEFT] = -state[..., k.X_CASTER_RIGHT]
    m[..., k.X_CASTER_RIGHT] = -state[..., k.X_CASTER_LEFT]
    m[..., k.X_WHEEL_LEFT] = state[..., k.X_WHEEL_RIGHT]
    m[..., k.X_WHEEL_RIGHT] = state[..., k.X_WHEEL_LEFT]
    return m


@pytest.mark.parametrize('slope_deg, heading', [(0.0, 0.0), (5.0, math.pi / 2)])
def test_mirrored_commands_give_mirrored_motion_and_loads(slope_deg, heading):
    # Archie Junior is symmetric (L1 = 0). Uphill (heading 90 deg) the slope is symmetric
    # too, once the yaw is measured from the heading.
    robot = ARCHIE.replace(**{'terrain.slope_primary': math.radians(slope_deg)})
    x0 = initial_state(heading, 0.4, -0.1)
    x0m = mirrored(initial_state(0.0, 0.4, -0.1))
    x0m[k.X_YAW] = heading
    a = simulate(robot, (900.0, 500.0), 10.0, x0=x0, record_every=50)
    b = simulate(robot, (500.0, 900.0), 10.0, x0=x0m, record_every=50)
    sa = np.column_stack([getattr(a.states, f) for f in (
        'x', 'y', 'yaw', 'forward_speed', 'yaw_rate', 'caster_angle_left', 'caster_angle_right',
        'wheel_angle_left', 'wheel_angle_right', 'drive_energy')])
    sb = np.column_stack([getattr(b.states, f) for f in (
        'x', 'y', 'yaw', 'forward_speed', 'yaw_rate', 'caster_angle_left', 'caster_angle_right',
        'wheel_angle_left', 'wheel_angle_right', 'drive_energy')])
    sa[:, k.X_YAW] -= heading
    sb[:, k.X_YAW] -= heading
    # positions rotate with the heading: mirror in the start frame
    c, s = math.cos(heading), math.sin(heading)
    for arr in (sa, sb):
        x, y = arr[:, 0].copy(), arr[:, 1].copy()
        arr[:, 0], arr[:, 1] = c * x + s * y, -s * x + c * y
    assert np.max(np.abs(sa[:, k.X_YAW])) > 0.3         # it turns
    assert_allclose(mirrored(sa), sb, rtol=1e-9, atol=1e-9)
    loads_a, loads_b = a.normal_loads, b.normal_loads
    assert_allclose(loads_a[:, [1, 0, 3, 2]], loads_b, rtol=1e-9)
    assert_allclose(a.forces.F1, b.forces.F2, rtol=1e-12)
    assert_allclose(a.forces.F17, -b.forces.F17, atol=1e-6)
    # lateral forces swap and change sign, so splay (F11 - F12) / 2 is mirror-invariant
    assert_allclose(a.forces.F11, -b.forces.F12, atol=1e-6)
    assert_allclose(a.forces.F18, b.forces.F18, atol=1e-6)
    assert np.max(np.abs(a.forces.F18)) > 1.0


@pytest.mark.parametrize('slope_deg', [0.0, 2.0, 5.0, 10.0])
@pytest.mark.parametrize('heading', [0.0, 0.7, math.pi / 2, 2.5, 4.0])
def test_loads_sum_to_the_weight_normal_to_the_slope(slope_deg, heading):
    # (3.63)/(3.67) split the slope into cos(theta2 sin theta1) and cos(theta2 cos theta1);
    # their sum minus m g equals m g cos(theta2) to fourth order in theta2:
    # |error| <= m g theta2^4 / 32, 1.8e-6 m g at 10 deg. Accelerations only move load.
    robot = ARCHIE.replace(**{'terrain.slope_primary': math.radians(slope_deg)})
    p = forward.pack(robot)
    out = np.empty(k.N_CHANNELS)
    # floats only: an int argument would compile the kernel once more (4 s, cold cache)
    for v3, w, v3dot, wdot in [(0.0, 0.0, 0.0, 0.0), (0.13, 0.061, 0.1, 0.01),
                               (-1.0, 0.3, -0.5, 0.2)]:
        k.resistances(heading, v3, w, 0.2, -0.3, v3dot, wdot, p, 0.0, out)
        total = out[k.C_N1:k.C_N4 + 1].sum()
        mg = robot.body.mass * robot.terrain.gravity
        bound = mg * math.radians(slope_deg) ** 4 / 32 + 1e-9 * mg
        assert abs(total - mg * math.cos(math.radians(slope_deg))) <= bound


def test_static_loads_follow_the_lever_rule():
    # Level ground at rest: front share m g d1 / d3 split evenly (L1 = 0), (3.64)-(3.73).
    p = forward.pack(ARCHIE)
    out = np.empty(k.N_CHANNELS)
    k.resistances(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, p, 0.0, out)
    mg = ARCHIE.body.mass * ARCHIE.terrain.gravity
    front = mg * ARCHIE.body.com_x / ARCHIE.casters.wheel_base
    assert_allclose(out[[k.C_N3, k.C_N4]], [front / 2, front / 2], rtol=1e-12)
    assert_allclose(out[[k.C_N1, k.C_N2]], [(mg - front) / 2] * 2, rtol=1e-12)
    # accelerating forward moves load to the rear: Delta N6 = -m a h1 / d3
    k.resistances(0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, p, 0.0, out)
    shift = ARCHIE.body.mass * 0.5 * ARCHIE.body.com_height / ARCHIE.casters.wheel_base
    assert_allclose(out[k.C_N3] + out[k.C_N4], front - shift, rtol=1e-12)


@pytest.mark.parametrize('trail', [0.01, 0.13, 0.4])
@pytest.mark.parametrize('speed, yaw_rate', [(0.13, 0.0), (0.13, 0.05), (-0.2, 0.02),
                                             (0.0, 0.061)])
def test_caster_settles_at_its_king_pin_direction(trail, speed, yaw_rate):
    # Steady state of (3.16): w (d3 cos t5 + L3 sin t5 - d4) = v3 sin t5, i.e.
    # |v7| sin(theta7 - theta5) = w d4: the caster trails its king pin velocity by
    # asin(w d4 / |v7|), exactly aligned when driving straight.
    robot = ARCHIE.replace(**{'casters.trail': trail})
    start = 0.1 if speed >= 0 else math.pi - 0.1     # start near the stable branch
    inv = inverse_dynamics(robot, constant_motion(speed, yaw_rate, 120.0), 0.0,
                           caster_angles=(start, start), record_every=1000)
    d3, l3 = robot.casters.wheel_base, robot.casters.half_track
    for side, theta, mis in ((-1, inv.caster_angle_left, inv.samples.theta9),
                             (1, inv.caster_angle_right, inv.samples.theta10)):
        v7 = math.hypot(speed + side * l3 * yaw_rate, d3 * yaw_rate)
        expected = math.asin(yaw_rate * trail / v7)
        assert abs(math.remainder(mis[-1] - expected, 2 * math.pi)) < 1e-6
        kingpin = math.atan2(d3 * yaw_rate, speed + side * l3 * yaw_rate)
        assert abs(math.remainder(theta[-1] + expected - kingpin, 2 * math.pi)) < 1e-6


def test_forward_caster_reaction_turns_the_vehicle():
    # Sec. 5.4: casters reversed (175 deg) when driving forward swing round and push the
    # front sideways; with aligned casters equal forces drive straight.
    aligned = simulate(ARCHIE, (850.0 * 0.38, 850.0 * 0.38), 6.0, record_every=100)
    flipped = simulate(ARCHIE, (850.0 * 0.38, 850.0 * 0.38), 6.0,
                       caster_angles=(math.radians(175), math.radians(175)), record_every=100)
    assert np.max(np.abs(aligned.states.yaw)) < 1e-12
    assert np.max(np.abs(flipped.states.yaw)) > 1e-3
    assert np.max(np.abs(flipped.forces.F11)) > 100.0
    assert abs(flipped.states.caster_angle_left[-1]) < math.radians(5)   # swung round


def test_batch_equals_single_runs():
    variants = [ARCHIE.replace(**{'casters.trail': d4}) for d4 in (0.05, 0.13, 0.3)]
    x0s = np.stack([initial_state(0.0, 0.5, -0.5)] * 3)
    batch = simulate_batch(variants, np.array([[400.0, 300.0]] * 3), 5.0, x0s=x0s,
                           record_every=500)
    for i, robot in enumerate(variants):
        single = simulate(robot, (400.0, 300.0), 5.0, caster_angles=(0.5, -0.5),
                          record_every=500)
        assert_allclose(batch.states[i, :, k.X_X], single.states.x, rtol=0, atol=0)
        assert_allclose(batch.samples[i, :, k.C_F9], single.forces.F9, rtol=0, atol=0)


def test_stepper_matches_simulate():
    model = ForwardModel(ARCHIE, initial_heading=0.2, caster_angles=(0.3, 0.3))
    for _ in range(2000):
        model.step(500.0, 420.0)
    run = simulate(ARCHIE, (500.0, 420.0), 2.0, initial_heading=0.2,
                   caster_angles=(0.3, 0.3), record_every=2000)
    assert_allclose(model.state_vector, run.states.final().to_vector(), rtol=1e-12)
    assert model.sample().normal_loads.shape == (4,)


@pytest.mark.parametrize('method, order', [('euler', 1), ('heun', 2), ('rk4', 4)])
def test_integrators_converge_at_their_order(method, order):
    # Smooth case (no sign switches): Table 4.3 vehicle, unequal torques, 3 s.
    reference = simulate(SOLIDWORKS, (25.0, 250.0), 3.0, dt=1e-4, method='rk4',
                         record_every=30000).states.final().to_vector()
    errors = []
    for dt in (0.02, 0.01):
        final = simulate(SOLIDWORKS, (25.0, 250.0), 3.0, dt=dt, method=method,
                         record_every=10 ** 6).states.final().to_vector()
        errors.append(np.max(np.abs(final[:5] - reference[:5])))
    ratio = errors[0] / errors[1]
    assert 2 ** order * 0.7 < ratio < 2 ** order * 1.4


def test_study_trajectory_shapes():
    motion, slope, heading = study_trajectory(1)
    assert motion.duration == pytest.approx(160.0)
    assert motion.heading_change() == pytest.approx(0.0, abs=1e-9)   # pi left, pi right
    assert np.max(motion.speed) == pytest.approx(0.13)
    assert np.max(np.abs(motion.yaw_rate)) == pytest.approx(0.061)
    assert slope == 0.0 and heading == 0.0
    spin, slope7, _ = study_trajectory(7)
    assert spin.duration == pytest.approx(106.0)
    assert np.all(spin.speed == 0.0)
    assert slope7 == pytest.approx(math.radians(5))
    # ramp 0 -> 0.061 rad/s at 0.01 rad/s^2, then held: just under one full turn
    expected = 0.5 * 0.061 * 6.1 + 0.061 * (106.0 - 6.1)
    assert spin.heading_change() == pytest.approx(expected, rel=1e-9)
    # the inverse model integrates the U-turns to exactly pi each
    inv = inverse_dynamics(ARCHIE, motion, record_every=1000)
    assert np.max(inv.yaw) == pytest.approx(math.pi, abs=1e-6)
    # the pose integrates the prescribed motion: compare with an independent quadrature
    t = np.arange(2 * motion.n_steps + 1) * motion.dt / 2
    yaw = np.concatenate([[0.0], np.cumsum(0.5 * (motion.yaw_rate[1:] + motion.yaw_rate[:-1])
                                           * np.diff(t))])
    vy = motion.speed * np.sin(yaw)
    y_end = np.sum(0.5 * (vy[1:] + vy[:-1]) * np.diff(t))
    assert inv.y[-1] == pytest.approx(y_end, abs=1e-4)
    # the vineyard S: two U-turns of radius v/w = 2.13 m shift it about 4 r sideways (the
    # yaw-rate ramps widen each turn slightly)
    assert inv.y[-1] == pytest.approx(4 * 0.13 / 0.061, rel=0.02)


def test_thesis_constant_force_case_of_table_5_9():
    # Sec. 5.4: 447.3 N on each wheel for 14.14 s drives Archie Junior 10 m from rest.
    # The same model's inverse gives that force for 0.1 m/s^2 (rolling resistance of all
    # four wheels, wheel inertia and the vehicle's mass).
    # The standstill regularisation lets the first 10 ms see less rolling resistance
    # (about 4 cm over 14 s at 5 mm/s); a ten times smaller standstill speed gives 10 m.
    result = simulate(ARCHIE, (447.3 * 0.38, 447.3 * 0.38), 14.14, record_every=14140)
    assert result.states.x[-1] == pytest.approx(10.0, abs=0.05)
    sharper = ARCHIE.replace(**{'model.standstill_speed': 0.0005})
    result = simulate(sharper, (447.3 * 0.38, 447.3 * 0.38), 14.14, record_every=14140)
    assert result.states.x[-1] == pytest.approx(10.0, abs=0.01)
    motion = constant_motion(0.13, 0.0, 1.0)
    accel = Motion(motion.dt, motion.speed, motion.yaw_rate, motion.accel + 0.1,
                   motion.yaw_accel)
    inv = inverse_dynamics(ARCHIE, accel, record_every=1000)
    assert inv.samples.F1[0] == pytest.approx(447.3, abs=0.5)
