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
The thesis equations as compiled scalar kernels (numba, or plain Python without it).

Everything here works on flat float64 vectors so that numba can compile it:

* ``p``: the parameter vector, built by :func:`ddmr_twin.model.parameters.pack`; indices ``P_*``.
* ``x``: the state vector; indices ``X_*`` (pose in the plane frame, speeds, caster angles,
  wheel angles, drive energy).
* ``out``: a sample of every named quantity; indices ``C_*`` (see ``channels.py``).

Symbols are the thesis's (Chapter 3): vehicle frame x2 right, y2 forward, ``L1`` to the right.
"""

import math

from ddmr_twin.model._jit import njit
import numpy as np

# --- parameter vector -------------------------------------------------------------------
P_MASS = 0              # m_G [kg]
P_YAW_INERTIA = 1       # I_G [kg m^2]
P_D1 = 2                # d1 [m], COM ahead of A
P_L1 = 3                # L1 [m], COM right of A
P_H1 = 4                # h1 [m]
P_R1 = 5                # r1 [m]
P_L2 = 6                # L2 [m], half drive track
P_IW = 7                # I_W [kg m^2]
P_D3 = 8                # d3 [m]
P_L3 = 9                # L3 [m], half caster track
P_D4 = 10               # d4 [m]
P_CASTERS_ON = 11       # 1.0 or 0.0
P_K1_LEFT = 12          # k1 of W1
P_K1_RIGHT = 13         # k1 of W2
P_K2 = 14               # k2
P_MU_DRIVE = 15         # mu0 of the drive tires
P_MU_CASTER = 16        # mu0 of the caster tires
P_SCRUB_DRIVE = 17      # scale * 2 / (3 sqrt(pi p)) of the drive tires [Pa^-1/2]
P_SCRUB_CASTER = 18     # the same for the caster tires
P_THETA_F = 19          # theta_F11,12max [rad]; 0 disables (4.2)
P_SLOPE_P = 20          # theta_2p [rad]
P_SLOPE_S = 21          # theta_2s [rad]
P_G = 22                # g [m/s^2]
P_EPS = 23              # standstill speed [m/s] of the regularised sign
P_SPEED_FRICTION = 24   # 1.0: mu(v) of (3.50); 0.0: mu0
P_LOAD_PASSES = 25      # fixed-point passes loads <-> accelerations
P_SIN_SLOPE_P = 26      # sin(theta_2p), derived by pack()
P_SIN_SLOPE_S = 27      # sin(theta_2s), derived by pack()
N_PARAMS = 28

# --- state vector -----------------------------------------------------------------------
X_X = 0                 # [m] A in the plane frame
X_Y = 1                 # [m]
X_YAW = 2               # theta_1 [rad]
X_V = 3                 # v3 [m/s], forward speed of A
X_W = 4                 # theta_1 dot [rad/s]
X_CASTER_LEFT = 5       # theta_5 [rad]
X_CASTER_RIGHT = 6      # theta_6 [rad]
X_WHEEL_LEFT = 7        # theta_3 [rad]
X_WHEEL_RIGHT = 8       # theta_4 [rad]
X_ENERGY = 9            # integral of F1 v9 + F2 v10 [J]
N_STATE = 10

# --- output channels (the order of channels.CHANNELS) -------------------------------------
C_F1, C_F2, C_F3, C_F4, C_F5, C_F6, C_F7, C_F8 = 0, 1, 2, 3, 4, 5, 6, 7
C_F9, C_F10, C_F11, C_F12, C_F13, C_F14, C_F15, C_F16 = 8, 9, 10, 11, 12, 13, 14, 15
C_F17, C_F18 = 16, 17
C_N1, C_N2, C_N3, C_N4 = 18, 19, 20, 21
C_M1, C_M2, C_TAU3, C_TAU4 = 22, 23, 24, 25
C_ROLL_LEFT, C_ROLL_RIGHT = 26, 27
C_THETA7, C_THETA8, C_THETA9, C_THETA10 = 28, 29, 30, 31
C_V3DOT, C_WDOT = 32, 33
C_POWER = 34
C_MARGIN_LEFT, C_MARGIN_RIGHT = 35, 36
N_CHANNELS = 37

METHOD_EULER = 0
METHOD_HEUN = 1
METHOD_RK4 = 2

_F0 = 0.4511 + 0.2376   # f(0) of (3.50)


@njit(inline='always')
def sign_reg(value, eps):
    """Sign of ``value``, linear within +-eps (eps = 0: exact sign with sgn(0) = 0)."""
    if eps > 0.0:
        s = value / eps
        if s > 1.0:
            return 1.0
        if s < -1.0:
            return -1.0
        return s
    if value > 0.0:
        return 1.0
    if value < 0.0:
        return -1.0
    return 0.0


@njit(inline='always')
def friction_ratio(speed, enabled):
    """mu(v) / mu0 of (3.50): f(v) / f(0), v the running speed of the tire [m/s]."""
    if enabled == 0.0:
        return 1.0
    return (0.4511 * math.exp(-0.4603 * abs(speed) * 3.6) + 0.2376) / _F0


# --- load-independent geometry of one instant (computed once per model evaluation) -------
# motion_geometry returns (sin_yaw, cos_yaw, F7, F8, weight_pitch, weight_roll,
# roll_sign_left, roll_sign_right, yaw_sign, mu_left, mu_right, caster_left, caster_right),
# each caster a tuple (sin, cos, sin_mis, cos_mis, moving, mu, across, along). Tuples keep the
# values in registers; loads_and_forces reuses them for every fixed-point pass.


@njit(inline='always')
def _caster_geometry(v3, w, s_c, c_c, lateral_arm, p, eps):
    """
    Direction and speed of one king pin relative to its caster, (3.14)/(3.15), (3.45)/(3.49).

    ``lateral_arm`` is -L3 for the left caster (C1) and +L3 for the right (C2), so the king
    pin velocity is (x2, y2) = (-d3 w, v3 + lateral_arm w); its direction theta_7,8 is
    measured like theta_5,6: counter-clockwise from y2 (docs/MODEL.md, reading decisions).
    """
    along = v3 + lateral_arm * w          # y2 component of the king pin velocity
    across = p[P_D3] * w                  # towards the left (-x2)
    speed = math.sqrt(along * along + across * across)   # (3.14)/(3.15)
    if speed > 0.0:
        s_kp = across / speed
        c_kp = along / speed
    else:
        s_kp = 0.0
        c_kp = 1.0
    sin_mis = s_kp * c_c - c_kp * s_c     # sin(theta_9) = sin(theta_7 - theta_5)
    cos_mis = c_kp * c_c + s_kp * s_c
    moving = sign_reg(speed, eps)         # [0, 1]: no reaction at a standing king pin
    mu = p[P_MU_CASTER] * friction_ratio(speed * cos_mis, p[P_SPEED_FRICTION])   # (3.51)
    return (s_c, c_c, sin_mis, cos_mis, moving, mu, across, along)


@njit(inline='always')
def _caster_forces(geo, n_c, p, out, i_long, i_lat, i_roll, i_scrub, i_tau, i_kp, i_mis,
                   angles):
    """Reaction forces of one caster, (3.38)-(3.44) with the relaxation (4.2)."""
    s_c, c_c, sin_mis, cos_mis, moving, mu, across, along = geo
    n_eff = n_c if n_c > 0.0 else 0.0
    tau = p[P_SCRUB_CASTER] * mu * n_eff * math.sqrt(n_eff)      # (3.44)/(3.48)
    theta_f = p[P_THETA_F]
    relax = 1.0
    if theta_f > 0.0:
        relax = abs(sin_mis) / theta_f
        if relax > 1.0:
            relax = 1.0
    scrub = moving * (tau / p[P_D4]) * relax * sign_reg(sin_mis, 0.0)   # (3.42), (4.2)
    rolling = -moving * n_eff * p[P_K2] * sign_reg(cos_mis, 0.0)       # (3.43)
    out[i_long] = -scrub * s_c - rolling * c_c                         # (3.38)
    out[i_lat] = scrub * c_c - rolling * s_c                           # (3.39)
    out[i_roll] = rolling
    out[i_scrub] = scrub
    out[i_tau] = tau
    if angles:
        out[i_kp] = math.atan2(across, along)
        out[i_mis] = math.atan2(sin_mis, cos_mis)


@njit(inline='always')
def motion_geometry(yaw, v3, w, theta5, theta6, p, eps):
    """Everything of one instant that does not depend on the normal loads: slope, signs, mu."""
    mg = p[P_MASS] * p[P_G]
    s1 = math.sin(yaw)
    c1 = math.cos(yaw)
    slope_p = p[P_SLOPE_P]
    slope_s = p[P_SLOPE_S]
    sin_p = p[P_SIN_SLOPE_P]
    sin_s = p[P_SIN_SLOPE_S]
    f8 = mg * (sin_p * s1 + sin_s * c1)                        # (4.4)
    f7 = mg * (sin_p * c1 - sin_s * s1)                        # (4.5)
    if slope_p == 0.0 and slope_s == 0.0:
        weight_pitch = mg
        weight_roll = mg
    else:
        weight_pitch = mg * math.cos(slope_p * s1 + slope_s * c1)   # (3.63), two-angle
        weight_roll = mg * math.cos(slope_p * c1 - slope_s * s1)    # (3.67), two-angle
    l2 = p[P_L2]
    v9 = v3 - l2 * w                                           # (3.20)
    v10 = v3 + l2 * w                                          # (3.21)
    roll_sign_left = sign_reg(v9, eps)                         # sgn(theta_3 dot), (3.58)
    roll_sign_right = sign_reg(v10, eps)
    yaw_sign = sign_reg(w, eps / l2)                           # sgn(theta_1 dot), (3.60)
    mu_left = p[P_MU_DRIVE] * friction_ratio(v9, p[P_SPEED_FRICTION])
    mu_right = p[P_MU_DRIVE] * friction_ratio(v10, p[P_SPEED_FRICTION])
    l3 = p[P_L3]
    caster_left = _caster_geometry(v3, w, math.sin(theta5), math.cos(theta5), -l3, p, eps)
    caster_right = _caster_geometry(v3, w, math.sin(theta6), math.cos(theta6), l3, p, eps)
    return (s1, c1, f7, f8, weight_pitch, weight_roll, roll_sign_left, roll_sign_right,
            yaw_sign, mu_left, mu_right, caster_left, caster_right)


@njit(inline='always')
def loads_and_forces(geo, v3, w, v3dot, wdot, p, out, angles):
    """
    Compute the normal loads (3.63)-(3.73) for the accelerations, then every reaction force.

    Fills F7..F16, N1..N4, M1, M2, tau3, tau4, the rolling resistances and (with
    ``angles``) the caster directions of ``out``. The wheel-inertia part of F3, F4
    (3.56)/(3.57) is left to the caller.
    """
    (s1, c1, f7, f8, weight_pitch, weight_roll, roll_sign_left, roll_sign_right, yaw_sign,
     mu_left, mu_right, caster_left, caster_right) = geo
    m = p[P_MASS]
    d1 = p[P_D1]
    l1 = p[P_L1]
    h1 = p[P_H1]
    l2 = p[P_L2]
    a1 = v3dot + l1 * wdot - d1 * w * w                    # (3.10) with (3.12), (3.13)
    a2 = -d1 * wdot - v3 * w - l1 * w * w                  # (3.11)
    n6 = (weight_pitch * d1 - f8 * h1 - m * a1 * h1) / p[P_D3]            # (3.64)
    n5 = weight_pitch - n6                                                # (3.65)
    n8 = (weight_roll * (l2 - l1) - f7 * h1 + m * a2 * h1) / (2.0 * l2)   # (3.68), L4 = L2-L1
    n7 = weight_roll - n8                                                 # (3.69)
    quarter = 0.25 * m * p[P_G]
    n1 = 0.5 * (n5 + n8) - quarter                         # (3.70)
    n2 = 0.5 * (n5 + n7) - quarter                         # (3.71)
    n3 = 0.5 * (n6 + n8) - quarter                         # (3.72)
    n4 = 0.5 * (n6 + n7) - quarter                         # (3.73)
    out[C_F7] = f7
    out[C_F8] = f8
    out[C_N1] = n1
    out[C_N2] = n2
    out[C_N3] = n3
    out[C_N4] = n4
    # drive wheels: rolling resistance (3.58)/(3.59) and scrub torque (3.60)/(3.61);
    # a lifted wheel (N < 0) carries no load
    n1e = n1 if n1 > 0.0 else 0.0
    n2e = n2 if n2 > 0.0 else 0.0
    out[C_ROLL_LEFT] = n1e * p[P_K1_LEFT] * roll_sign_left
    out[C_ROLL_RIGHT] = n2e * p[P_K1_RIGHT] * roll_sign_right
    out[C_M1] = p[P_SCRUB_DRIVE] * mu_left * n1e * math.sqrt(n1e) * yaw_sign
    out[C_M2] = p[P_SCRUB_DRIVE] * mu_right * n2e * math.sqrt(n2e) * yaw_sign
    if p[P_CASTERS_ON] != 0.0:
        _caster_forces(caster_left, n3, p, out, C_F9, C_F11, C_F13, C_F14, C_TAU3, C_THETA7,
                       C_THETA9, angles)
        _caster_forces(caster_right, n4, p, out, C_F10, C_F12, C_F15, C_F16, C_TAU4, C_THETA8,
                       C_THETA10, angles)
    else:
        for i in (C_F9, C_F10, C_F11, C_F12, C_F13, C_F14, C_F15, C_F16, C_TAU3, C_TAU4,
                  C_THETA7, C_THETA8, C_THETA9, C_THETA10):
            out[i] = 0.0


@njit
def resistances(yaw, v3, w, theta5, theta6, v3dot, wdot, p, eps, out):
    """Slope forces, normal loads and every reaction force for a known motion (all angles)."""
    geo = motion_geometry(yaw, v3, w, theta5, theta6, p, eps)
    loads_and_forces(geo, v3, w, v3dot, wdot, p, out, True)


@njit(inline='always')
def finish_sample(v3, w, v3dot, wdot, p, out):
    """Fill the channels that follow from F1, F2 and the accelerations (F3..F6, F17, F18...)."""
    m = p[P_MASS]
    r1 = p[P_R1]
    l2 = p[P_L2]
    iw_r2 = p[P_IW] / (r1 * r1)
    out[C_V3DOT] = v3dot
    out[C_WDOT] = wdot
    out[C_F3] = iw_r2 * (v3dot - l2 * wdot) + out[C_ROLL_LEFT]     # (3.58) with (3.24)
    out[C_F4] = iw_r2 * (v3dot + l2 * wdot) + out[C_ROLL_RIGHT]    # (3.59) with (3.25)
    a2 = -p[P_D1] * wdot - v3 * w - p[P_L1] * w * w
    lateral = 0.5 * (m * a2 - out[C_F7] - out[C_F11] - out[C_F12])  # F5 = F6, Sec. 3.2.5
    out[C_F5] = lateral
    out[C_F6] = lateral
    out[C_F17] = 0.5 * ((out[C_F1] - out[C_F3] - out[C_F9])
                        - (out[C_F2] - out[C_F4] - out[C_F10]))    # (3.77)
    out[C_F18] = 0.5 * (out[C_F11] - out[C_F12])                  # (3.78)
    out[C_POWER] = out[C_F1] * (v3 - l2 * w) + out[C_F2] * (v3 + l2 * w)   # (3.79)
    mu = p[P_MU_DRIVE]
    limit_left = mu * out[C_N1]
    limit_right = mu * out[C_N2]
    out[C_MARGIN_LEFT] = 1.0 - abs(out[C_F1]) / limit_left if limit_left > 0.0 else -1.0
    out[C_MARGIN_RIGHT] = 1.0 - abs(out[C_F2]) / limit_right if limit_right > 0.0 else -1.0


@njit
def inverse_sample(yaw, v3, w, theta5, theta6, v3dot, wdot, p, eps, out):
    """
    Inverse dynamics: the drive forces F1, F2 for a prescribed motion, (3.36)/(3.37).

    Writes every channel of ``out``.
    """
    resistances(yaw, v3, w, theta5, theta6, v3dot, wdot, p, eps, out)
    m = p[P_MASS]
    d1 = p[P_D1]
    l1 = p[P_L1]
    l2 = p[P_L2]
    r1 = p[P_R1]
    iw_r2 = p[P_IW] / (r1 * r1)
    f3 = iw_r2 * (v3dot - l2 * wdot) + out[C_ROLL_LEFT]
    f4 = iw_r2 * (v3dot + l2 * wdot) + out[C_ROLL_RIGHT]
    inertia_a = p[P_YAW_INERTIA] + m * (l1 * l1 + d1 * d1)
    total = m * (v3dot + l1 * wdot - d1 * w * w) + f3 + f4 + out[C_F9] + out[C_F10] \
        + out[C_F8]                                                      # (3.36): F1 + F2
    moment = inertia_a * wdot + m * l1 * v3dot + m * v3 * d1 * w - (f3 - f4) * l2 \
        - (out[C_F9] - out[C_F10]) * p[P_L3] + out[C_F7] * d1 + out[C_F8] * l1 \
        + (out[C_F11] + out[C_F12]) * p[P_D3] + out[C_M1] + out[C_M2]   # (3.37): (F2-F1) L2
    difference = moment / l2
    out[C_F1] = 0.5 * (total - difference)
    out[C_F2] = 0.5 * (total + difference)
    finish_sample(v3, w, v3dot, wdot, p, out)


@njit(inline='always')
def forward_sample(x, torque_left, torque_right, p, out, angles):
    """
    Forward dynamics: accelerations for wheel torques, (3.29) and (3.35) solved together.

    The wheel-inertia terms of F3, F4 move to the mass matrix. The normal loads depend on
    the accelerations (3.64)/(3.68); the loop is resolved by ``p[P_LOAD_PASSES]`` fixed-point
    passes starting from zero accelerations (docs/MODEL.md). Writes every channel of ``out``
    and returns (v3dot, wdot, geometry).
    """
    m = p[P_MASS]
    d1 = p[P_D1]
    l1 = p[P_L1]
    l2 = p[P_L2]
    r1 = p[P_R1]
    v3 = x[X_V]
    w = x[X_W]
    iw_r2 = p[P_IW] / (r1 * r1)
    f1 = torque_left / r1
    f2 = torque_right / r1
    m11 = m + 2.0 * iw_r2
    m12 = m * l1
    m22 = p[P_YAW_INERTIA] + m * (l1 * l1 + d1 * d1) + 2.0 * iw_r2 * l2 * l2
    det = m11 * m22 - m12 * m12
    v3dot = 0.0
    wdot = 0.0
    passes = int(p[P_LOAD_PASSES])
    geo = motion_geometry(x[X_YAW], v3, w, x[X_CASTER_LEFT], x[X_CASTER_RIGHT], p,
                          p[P_EPS])
    for i in range(passes):
        loads_and_forces(geo, v3, w, v3dot, wdot, p, out, angles and i == passes - 1)
        b1 = f1 + f2 - out[C_ROLL_LEFT] - out[C_ROLL_RIGHT] - out[C_F9] - out[C_F10] \
            - out[C_F8] + m * d1 * w * w
        b2 = (f2 - f1) * l2 + (out[C_ROLL_LEFT] - out[C_ROLL_RIGHT]) * l2 \
            + (out[C_F9] - out[C_F10]) * p[P_L3] - out[C_F7] * d1 - out[C_F8] * l1 \
            - (out[C_F11] + out[C_F12]) * p[P_D3] - out[C_M1] - out[C_M2] - m * v3 * d1 * w
        v3dot = (m22 * b1 - m12 * b2) / det
        wdot = (m11 * b2 - m12 * b1) / det
    out[C_F1] = f1
    out[C_F2] = f2
    finish_sample(v3, w, v3dot, wdot, p, out)
    return v3dot, wdot, geo


@njit(inline='always')
def caster_rates_sc(v3, w, s5, c5, s6, c6, p):
    """Caster swivel rates (3.16)/(3.17) [rad/s] from sin and cos of theta_5, theta_6."""
    d3 = p[P_D3]
    l3 = p[P_L3]
    d4 = p[P_D4]
    rate5 = w / d4 * (d3 * c5 + l3 * s5 - d4) - v3 / d4 * s5
    rate6 = w / d4 * (d3 * c6 - l3 * s6 - d4) - v3 / d4 * s6
    return rate5, rate6


@njit
def caster_rates(v3, w, theta5, theta6, p):
    """Caster swivel rates (3.16)/(3.17) [rad/s]."""
    return caster_rates_sc(v3, w, math.sin(theta5), math.cos(theta5), math.sin(theta6),
                           math.cos(theta6), p)


@njit
def runtime_flag(value):
    """
    Return ``value`` as a plain boolean, not as numba's literal ``True`` / ``False`` type.

    Called from compiled code with a literal, :func:`forward_rhs` would be compiled once per
    value and once more for Python's calls (6 s each, cold); through this it is compiled
    once, for a boolean.
    """
    return bool(value)


@njit
def forward_rhs(x, torque_left, torque_right, p, out, xdot, angles):
    """
    Evaluate the forward model ``xdot = f(x, u, p)`` (time-invariant); fill ``out`` too.

    Without ``angles`` the caster directions theta_7..theta_10 of ``out`` are not updated
    (RK4's inner stages need no sample).
    """
    v3dot, wdot, geo = forward_sample(x, torque_left, torque_right, p, out, angles)
    s1, c1 = geo[0], geo[1]
    s5, c5 = geo[11][0], geo[11][1]
    s6, c6 = geo[12][0], geo[12][1]
    v3 = x[X_V]
    w = x[X_W]
    r1 = p[P_R1]
    l2 = p[P_L2]
    xdot[X_X] = v3 * c1
    xdot[X_Y] = v3 * s1
    xdot[X_YAW] = w
    xdot[X_V] = v3dot
    xdot[X_W] = wdot
    rate5, rate6 = caster_rates_sc(v3, w, s5, c5, s6, c6, p)
    xdot[X_CASTER_LEFT] = rate5
    xdot[X_CASTER_RIGHT] = rate6
    xdot[X_WHEEL_LEFT] = (v3 - l2 * w) / r1            # (3.18)
    xdot[X_WHEEL_RIGHT] = (v3 + l2 * w) / r1           # (3.19)
    xdot[X_ENERGY] = out[C_POWER]


@njit
def forward_step(x, tl0, tr0, tlm, trm, tl1, tr1, dt, method, p, work, out):
    """
    Advance ``x`` in place by one fixed step.

    The wheel torques are (tl0, tr0) at the start of the step, (tlm, trm) at its middle and
    (tl1, tr1) at its end. ``work`` is a (6, N_CHANNELS) scratch array (rows hold derivatives or
    samples). ``out`` holds the sample at the start of the step afterwards.
    """
    k1 = work[0]
    forward_rhs(x, tl0, tr0, p, out, k1, runtime_flag(True))
    if method == METHOD_EULER:
        for i in range(N_STATE):
            x[i] += dt * k1[i]
        return
    tmp = work[4]
    k2 = work[1]
    if method == METHOD_HEUN:
        for i in range(N_STATE):
            tmp[i] = x[i] + dt * k1[i]
        forward_rhs(tmp, tl1, tr1, p, work[5], k2, runtime_flag(False))
        for i in range(N_STATE):
            x[i] += 0.5 * dt * (k1[i] + k2[i])
        return
    k3 = work[2]
    k4 = work[3]
    scratch = work[5]
    for i in range(N_STATE):
        tmp[i] = x[i] + 0.5 * dt * k1[i]
    forward_rhs(tmp, tlm, trm, p, scratch, k2, runtime_flag(False))
    for i in range(N_STATE):
        tmp[i] = x[i] + 0.5 * dt * k2[i]
    forward_rhs(tmp, tlm, trm, p, scratch, k3, runtime_flag(False))
    for i in range(N_STATE):
        tmp[i] = x[i] + dt * k3[i]
    forward_rhs(tmp, tl1, tr1, p, scratch, k4, runtime_flag(False))
    for i in range(N_STATE):
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit
def simulate_forward_chunk(x, torques, dt, n_steps, k_start, k_end, method, p, record_every,
                           states, samples, rec, work, out):
    """
    Run steps ``k_start`` to ``k_end`` (exclusive) of an ``n_steps`` run, in place on ``x``.

    :func:`simulate_forward` is this over ``0..n_steps``; a caller that runs the steps in
    chunks (to stay interruptible and report progress) passes the same ``x``, ``work`` and
    ``out`` to every chunk and gets bit-identical results. ``rec`` is the number of records
    already written; the final record is written when ``k_end == n_steps``. Returns the
    number of records written so far.
    """
    n_in = torques.shape[0]
    for k in range(k_start, k_end):
        if n_in == 1:
            tl0 = torques[0, 0]
            tr0 = torques[0, 1]
            tl1 = tl0
            tr1 = tr0
            tlm = tl0
            trm = tr0
        elif n_in == n_steps + 1:
            tl0 = torques[k, 0]
            tr0 = torques[k, 1]
            tl1 = torques[k + 1, 0]
            tr1 = torques[k + 1, 1]
            tlm = 0.5 * (tl0 + tl1)
            trm = 0.5 * (tr0 + tr1)
        else:
            tl0 = torques[2 * k, 0]
            tr0 = torques[2 * k, 1]
            tlm = torques[2 * k + 1, 0]
            trm = torques[2 * k + 1, 1]
            tl1 = torques[2 * k + 2, 0]
            tr1 = torques[2 * k + 2, 1]
        record = record_every > 0 and k % record_every == 0
        if record:
            for i in range(N_STATE):
                states[rec, i] = x[i]
        forward_step(x, tl0, tr0, tlm, trm, tl1, tr1, dt, method, p, work, out)
        if record:
            # out holds the sample at the start of the step, i.e. at the recorded state
            for i in range(N_CHANNELS):
                samples[rec, i] = out[i]
            rec += 1
    if record_every > 0 and k_end == n_steps:
        tl = torques[n_in - 1, 0]
        tr = torques[n_in - 1, 1]
        forward_rhs(x, tl, tr, p, out, work[0], runtime_flag(True))
        for i in range(N_STATE):
            states[rec, i] = x[i]
        for i in range(N_CHANNELS):
            samples[rec, i] = out[i]
        rec += 1
    return rec


@njit
def simulate_forward(x0, torques, dt, n_steps, method, p, record_every, states, samples):
    """
    Integrate the forward model ``n_steps`` steps from ``x0``.

    ``torques`` is (n_in, 2) wheel torques [N m]: n_in = 1 holds them constant, n_in =
    n_steps + 1 interpolates linearly between step boundaries, n_in = 2 n_steps + 1 gives
    them every half step (RK4's stages then use exact values). Every ``record_every`` steps
    (and at the end) the state goes to ``states`` and the sample to ``samples``. Returns the
    number of records written.
    """
    x = x0.copy()
    work = np.empty((6, N_CHANNELS))
    out = np.empty(N_CHANNELS)
    rec = simulate_forward_chunk(x, torques, dt, n_steps, 0, n_steps, method, p, record_every,
                                 states, samples, 0, work, out)
    for i in range(N_STATE):
        x0[i] = x[i]
    return rec


@njit
def simulate_forward_batch(x0s, torques, dt, n_steps, method, ps, record_every, states,
                           samples):
    """
    :func:`simulate_forward` for many variants: row ``b`` of ``x0s``, ``torques`` and ``ps``.

    ``torques`` is (B, n_in, 2); ``states`` (B, R, N_STATE) and ``samples`` (B, R,
    N_CHANNELS) receive the records. The final states are written back into ``x0s``.
    """
    n_records = 0
    for b in range(x0s.shape[0]):
        n_records = simulate_forward(x0s[b], torques[b], dt, n_steps, method, ps[b],
                                     record_every, states[b], samples[b])
    return n_records


SUMMARY_PEAK_DRIVE = 0      # max |F1|, |F2| [N]
SUMMARY_ENERGY = 1          # integral of F1 v9 + F2 v10 [J] (3.79)
SUMMARY_PEAK_SHEAR = 2      # max |F17| [N]
SUMMARY_PEAK_SPLAY = 3      # max |F18| [N]
SUMMARY_MAX_SPLAY = 4       # max F18 [N] (compression)
SUMMARY_MIN_SPLAY = 5       # min F18 [N] (splay)
SUMMARY_MIN_MARGIN = 6      # min traction margin of both drive wheels [-]
SUMMARY_PEAK_LEFT = 7       # max |F1| [N]
SUMMARY_PEAK_RIGHT = 8      # max |F2| [N]
N_SUMMARY = 9


@njit
def _kinematic_rates(z, v3, w, p, zdot):
    yaw = z[2]
    zdot[0] = v3 * math.cos(yaw)
    zdot[1] = v3 * math.sin(yaw)
    zdot[2] = w
    rate5, rate6 = caster_rates(v3, w, z[3], z[4], p)
    zdot[3] = rate5
    zdot[4] = rate6


@njit
def simulate_inverse(z0, speed, yaw_rate, accel, yaw_accel, dt, n_steps, p, eps,
                     record_every, kinematics, samples, summary):
    """
    Inverse dynamics along a prescribed motion, integrating pose and casters with RK4.

    ``speed``, ``yaw_rate``, ``accel`` and ``yaw_accel`` are sampled every dt/2 (2 n + 1
    values), so RK4's midpoints use the prescribed values. ``z0`` is (x, y, theta_1,
    theta_5, theta_6). Every ``record_every`` steps the kinematic state goes to
    ``kinematics`` and the sample to ``samples``; ``summary`` (N_SUMMARY) receives the
    figures of merit of Chapter 5. Returns the number of records written.
    """
    z = z0.copy()
    tmp = np.empty(5)
    k1 = np.empty(5)
    k2 = np.empty(5)
    k3 = np.empty(5)
    k4 = np.empty(5)
    out = np.empty(N_CHANNELS)
    for i in range(N_SUMMARY):
        summary[i] = 0.0
    summary[SUMMARY_MAX_SPLAY] = -np.inf
    summary[SUMMARY_MIN_SPLAY] = np.inf
    summary[SUMMARY_MIN_MARGIN] = np.inf
    previous_power = 0.0
    rec = 0
    for k in range(n_steps + 1):
        j = 2 * k
        inverse_sample(z[2], speed[j], yaw_rate[j], z[3], z[4], accel[j], yaw_accel[j], p,
                       eps, out)
        a1 = abs(out[C_F1])
        a2 = abs(out[C_F2])
        if a1 > summary[SUMMARY_PEAK_LEFT]:
            summary[SUMMARY_PEAK_LEFT] = a1
        if a2 > summary[SUMMARY_PEAK_RIGHT]:
            summary[SUMMARY_PEAK_RIGHT] = a2
        shear = abs(out[C_F17])
        if shear > summary[SUMMARY_PEAK_SHEAR]:
            summary[SUMMARY_PEAK_SHEAR] = shear
        splay = out[C_F18]
        if abs(splay) > summary[SUMMARY_PEAK_SPLAY]:
            summary[SUMMARY_PEAK_SPLAY] = abs(splay)
        if splay > summary[SUMMARY_MAX_SPLAY]:
            summary[SUMMARY_MAX_SPLAY] = splay
        if splay < summary[SUMMARY_MIN_SPLAY]:
            summary[SUMMARY_MIN_SPLAY] = splay
        margin = min(out[C_MARGIN_LEFT], out[C_MARGIN_RIGHT])
        if margin < summary[SUMMARY_MIN_MARGIN]:
            summary[SUMMARY_MIN_MARGIN] = margin
        power = out[C_POWER]
        if k > 0:
            summary[SUMMARY_ENERGY] += 0.5 * dt * (power + previous_power)   # trapezoid
        previous_power = power
        if record_every > 0 and (k % record_every == 0 or k == n_steps):
            for i in range(5):
                kinematics[rec, i] = z[i]
            for i in range(N_CHANNELS):
                samples[rec, i] = out[i]
            rec += 1
        if k == n_steps:
            break
        _kinematic_rates(z, speed[j], yaw_rate[j], p, k1)
        for i in range(5):
            tmp[i] = z[i] + 0.5 * dt * k1[i]
        _kinematic_rates(tmp, speed[j + 1], yaw_rate[j + 1], p, k2)
        for i in range(5):
            tmp[i] = z[i] + 0.5 * dt * k2[i]
        _kinematic_rates(tmp, speed[j + 1], yaw_rate[j + 1], p, k3)
        for i in range(5):
            tmp[i] = z[i] + dt * k3[i]
        _kinematic_rates(tmp, speed[j + 2], yaw_rate[j + 2], p, k4)
        for i in range(5):
            z[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    summary[SUMMARY_PEAK_DRIVE] = max(summary[SUMMARY_PEAK_LEFT], summary[SUMMARY_PEAK_RIGHT])
    for i in range(5):
        z0[i] = z[i]
    return rec


@njit
def simulate_inverse_batch(z0s, speed, yaw_rate, accel, yaw_accel, dt, n_steps, ps, eps,
                           summaries):
    """:func:`simulate_inverse` for many variants (rows of ``z0s``, ``ps``), summaries only."""
    kinematics = np.empty((1, 5))
    samples = np.empty((1, N_CHANNELS))
    for b in range(z0s.shape[0]):
        simulate_inverse(z0s[b], speed, yaw_rate, accel, yaw_accel, dt, n_steps, ps[b], eps,
                         0, kinematics, samples, summaries[b])
