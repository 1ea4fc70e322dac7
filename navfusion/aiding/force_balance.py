"""Surge velocity through water from the force balance, with the water's acceleration.

A calm-water simulation of the 3-DOF model (observer paper eq. 6) cannot know that the
water accelerates: the vehicle feels that as Fossen's -M_RB nu_c_dot term (Fossen 2011
eq. 10.11 with a non-constant current, docs/vehicle-model.md), and in surge, where the
added mass is small, m_x du_r/dt + m du_c/dt = m_x f_u(nu_r) with f_u the right-hand side
of eq. (6). With du/dt = du_r/dt + du_c/dt the surge acceleration over ground that the IMU
measures, this is

    f_u(u_r, v_r, w_r; N, theta, q, qdot, r, rdot) = (m / m_x) du/dt + (X_udot / m_x) du_r/dt

and the last term is below a millimetre per second for a slender hull (X_udot / m_x is
about 0.01), so u_r is the root of f_u(u_r) = (m / m_x) du/dt: an algebraic balance, not a
simulation, which follows the water however fast it moves. The kinematic acceleration is
Fossen's eq. (3.19) surge row solved for du/dt with the accelerometer's specific force,

    du/dt = f_x + g_x^b - q w + r v,    g^b = C_bn^T g^n (Groves eq. 2.134 normal gravity)

with (u, v, w) the velocity over ground in body axes. g sin(theta) enters it whole, so the
pitch must be good to 0.01 deg (0.1 deg costs 0.03 m/s): attitude and velocity over
ground come from a forward pass of the same filter (ModelVelocityAid with ``surge =
"force_balance"``), not from the navlog's attitude.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from navfusion.model.three_dof import acceleration

NEWTON_STEPS = 6
NEWTON_DELTA = 1e-4  # m/s, step of the numerical derivative of f_u
U_MIN = 0.05  # m/s: below this speed through water the balance's drag term vanishes


@njit(cache=True)
def _surge_roots(kind, alpha, beta, gamma, thrust_gain, inputs, v_r, w_r, u0, du_dt, ratio):
    """Newton's root of f_u(u) = ratio * du_dt per sample, from the calm-water u0; where
    no root is found (df_u/du not negative, or a non-finite step) the sample is NaN."""
    n = inputs.shape[0]
    out = np.full(n, np.nan)
    pu = np.zeros(alpha.shape[0])
    pv = np.zeros(beta.shape[0])
    pw = np.zeros(gamma.shape[0])
    acc = np.zeros(3)
    vel = np.zeros(3)
    for k in range(n):
        vel[0], vel[1], vel[2] = u0[k], v_r[k], w_r[k]
        target = ratio * du_dt[k]
        ok = True
        for _ in range(NEWTON_STEPS):
            acceleration(kind, alpha, beta, gamma, thrust_gain, vel, inputs[k], pu, pv, pw, acc)
            f0 = acc[0] - target
            vel[0] += NEWTON_DELTA
            acceleration(kind, alpha, beta, gamma, thrust_gain, vel, inputs[k], pu, pv, pw, acc)
            vel[0] -= NEWTON_DELTA
            slope = (acc[0] - target - f0) / NEWTON_DELTA
            if not slope < 0.0:
                ok = False
                break
            vel[0] -= f0 / slope
            if not np.isfinite(vel[0]):
                ok = False
                break
        if ok and vel[0] > U_MIN:
            out[k] = vel[0]
    return out


def body_velocity(roll, pitch, yaw, v_n):
    """C_bn^T v_n for arrays of Euler angles [rad] (Groves eq. 2.22) and (n, 3) v_n."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    vn, ve, vd = v_n[:, 0], v_n[:, 1], v_n[:, 2]
    u = cp * cy * vn + cp * sy * ve - sp * vd
    v = (sr * sp * cy - cr * sy) * vn + (sr * sp * sy + cr * cy) * ve + sr * cp * vd
    w = (cr * sp * cy + sr * sy) * vn + (cr * sp * sy - sr * cy) * ve + cr * cp * vd
    return np.column_stack([u, v, w])


def surge_acceleration(f_x, pitch, g_down, v_b, q, r):
    """du/dt over ground in body axes [m/s^2] (Fossen eq. 3.19 surge row): f_x + g_x^b
    - q w + r v, with g_x^b = -g sin(theta) the x row of C_bn^T [0, 0, g] (roll does not
    enter it) and v_b the velocity over ground in body axes, (n, 3)."""
    return f_x - g_down * np.sin(pitch) - q * v_b[:, 2] + r * v_b[:, 1]


def force_balance_surge(params, inputs, u_calm, v_calm, w_calm, du_dt, mass_ratio):
    """Surge velocity through water [m/s] on the model-input grid from the force balance
    (module docstring): ``inputs`` as navfusion.model.three_dof.stack_inputs, the
    calm-water velocity as the Newton start and the sway and heave velocities, ``du_dt``
    the kinematic surge acceleration, ``mass_ratio`` m / m_x. NaN where no root exists."""
    alpha, beta, gamma = params.coefficients
    return _surge_roots(
        params.kind_code, alpha, beta, gamma, params.thrust_gain,
        np.ascontiguousarray(inputs, dtype=float), np.ascontiguousarray(v_calm, dtype=float),
        np.ascontiguousarray(w_calm, dtype=float), np.ascontiguousarray(u_calm, dtype=float),
        np.ascontiguousarray(du_dt, dtype=float), float(mass_ratio),
    )  # fmt: skip
