"""Velocity through water from the force balance, with the water's acceleration.

A calm-water simulation of the 3-DOF model (observer paper eqs. 6-8) cannot know that the
water accelerates. In Fossen's equations of motion with a current (2011 sec. 10.3, here
with a current that varies) the rigid body moves with its velocity over ground,
nu = nu_r + nu_c, and the hydrodynamics with the velocity through water nu_r:

    M_RB (nu_dot + omega x nu) + M_A nu_r_dot + C_A(nu_r) nu_r + D(nu_r) nu_r + g = tau.

The model's right-hand side m_i f_i(nu_r) (eqs. 6-8 times m_i = m - X_udot, m - Y_vdot,
m - Z_wdot) holds the calm-water rigid-body term -m omega x nu_r, so per axis

    m_i f_i(nu_r) = m d_i + (m_i - m) dnu_r,i/dt,   d = a - omega x nu_r,

with a = nu_dot + omega x nu the acceleration over ground in body axes, which the
accelerometer measures (inertial_acceleration). Taking omega x nu over ground instead
of through water leaves m omega x nu_c in the balance: in a 0.5 m/s cross-current at the
Tamar runs' 0.07 rad/s of yaw rate that is 0.04 m/s^2, 0.06 m/s of surge. With
k_i = m / m_i:

- surge, where the added mass is about 1 % of m: the last term is below a millimetre per
  second, so u_r is the root of f_u(u_r, v_r, w_r) = k_u d_u. This is an algebraic
  balance, not a simulation, and it follows the water however fast the water moves.
- sway, where m_y is about 1.8 m: dv_r/dt = (f_v(nu_r) - k_v d_v) / (1 - k_v), a
  water-forced simulation, stable for a slender hull (k_v about 0.55).
- heave, by choice (``heave = "force_balance"``), the same with eq. (8) and
  k_w = m / (m - Z_wdot): dw_r/dt = (f_w(nu_r) - k_w d_w) / (1 - k_w). It follows the
  water's heave but amplifies the model's own error by 1 / (1 - k_w), about 2.2.

What the balance cannot see is the water's rotation: the hull's damping and lift feel
the body rate relative to the water's eddies, and f_i takes the rate over ground. In the
Tamar runs that error is slow, and the model-error state (states.model_bias) that the
ADCP's ensembles correct takes it.

The acceleration a = f + C_bn^T [0, 0, g] takes g sin(theta), g sin(phi) cos(theta) and
g cos(phi) cos(theta) whole, so roll and pitch must be good to 0.01 deg (0.1 deg costs
0.03 m/s). Attitude therefore comes from a forward pass of the same filter
(ModelVelocityAid with ``surge = "force_balance"``), not from the navlog's attitude.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from navfusion.model.three_dof import acceleration

NEWTON_STEPS = 6
NEWTON_DELTA = 1e-4  # m/s, step of the numerical derivative of f_u
U_MIN = 0.05  # m/s: below this speed through water the balance's drag term vanishes


@njit(cache=True)
def _surge_root(kind, alpha, beta, gamma, thrust_gain, vel, inp, target, pu, pv, pw, acc):
    """Newton's root u of f_u(u, vel[1], vel[2]) = target from vel[0]; NaN where there is
    none (df_u/du not negative, a non-finite step, or below U_MIN)."""
    u0 = vel[0]
    for _ in range(NEWTON_STEPS):
        acceleration(kind, alpha, beta, gamma, thrust_gain, vel, inp, pu, pv, pw, acc)
        f0 = acc[0] - target
        vel[0] += NEWTON_DELTA
        acceleration(kind, alpha, beta, gamma, thrust_gain, vel, inp, pu, pv, pw, acc)
        vel[0] -= NEWTON_DELTA
        slope = (acc[0] - target - f0) / NEWTON_DELTA
        if not slope < 0.0:
            vel[0] = u0
            return np.nan
        vel[0] -= f0 / slope
        if not np.isfinite(vel[0]):
            vel[0] = u0
            return np.nan
    root = vel[0]
    vel[0] = u0
    return root if root > U_MIN else np.nan


@njit(cache=True)
def _balance(kind, alpha, beta, gamma, thrust_gain, t, inputs, u0, v0, w0, a_b, omega_b,
             surge_ratio, sway_ratio, heave_ratio, max_step):  # fmt: skip
    """Surge roots and, with sway_ratio (heave_ratio) > 0, the water-forced sway (heave)
    integrated by Euler steps of dv_r/dt = (f_v - k d_v) / (1 - k), k = m / m_y (and
    its heave row), with d = a - omega x nu_r formed from the velocity through water at
    each step (module docstring); restarted from the calm-water velocity across steps
    longer than max_step and after a non-finite input."""
    n = inputs.shape[0]
    u = np.full(n, np.nan)
    v = v0.copy()
    w = w0.copy()
    pu = np.zeros(alpha.shape[0])
    pv = np.zeros(beta.shape[0])
    pw = np.zeros(gamma.shape[0])
    acc = np.zeros(3)
    vel = np.zeros(3)
    for k in range(n):
        p, q, r = omega_b[k, 0], omega_b[k, 1], omega_b[k, 2]
        vel[0], vel[1], vel[2] = u0[k], v[k], w[k]
        d_u = a_b[k, 0] - q * w[k] + r * v[k]
        u[k] = _surge_root(kind, alpha, beta, gamma, thrust_gain, vel, inputs[k],
                           surge_ratio * d_u, pu, pv, pw, acc)  # fmt: skip
        if (sway_ratio > 0.0 or heave_ratio > 0.0) and k + 1 < n:
            step = t[k + 1] - t[k]
            if step > max_step:
                continue  # v[k + 1], w[k + 1] keep the calm-water velocity
            if np.isfinite(u[k]):
                vel[0] = u[k]
            acceleration(kind, alpha, beta, gamma, thrust_gain, vel, inputs[k], pu, pv, pw, acc)
            # a non-finite step keeps the calm-water velocity at k + 1: a restart
            if sway_ratio > 0.0:
                d_v = a_b[k, 1] - r * vel[0] + p * w[k]
                v_next = v[k] + step * (acc[1] - sway_ratio * d_v) / (1.0 - sway_ratio)
                if np.isfinite(v_next):
                    v[k + 1] = v_next
            if heave_ratio > 0.0:
                d_w = a_b[k, 2] - p * v[k] + q * vel[0]
                w_next = w[k] + step * (acc[2] - heave_ratio * d_w) / (1.0 - heave_ratio)
                if np.isfinite(w_next):
                    w[k + 1] = w_next
    return u, v, w


def inertial_acceleration(f_b, roll, pitch, g_down):
    """a^b = f^b + C_bn^T [0, 0, g] [m/s^2], (n, 3): the acceleration over ground in body
    axes, resolved but not differentiated in them (the left-hand side of Fossen's eq.
    3.19 divided by m, nu_dot + omega x nu), from the accelerometer's specific force f_b
    (n, 3); the rows of C_bn^T [0, 0, g] are -g sin(theta), g sin(phi) cos(theta) and
    g cos(phi) cos(theta)."""
    g_b = np.column_stack([-g_down * np.sin(pitch), g_down * np.sin(roll) * np.cos(pitch),
                           g_down * np.cos(roll) * np.cos(pitch)])  # fmt: skip
    return np.asarray(f_b, dtype=float) + g_b


def force_balance(params, t, inputs, u_calm, v_calm, w_calm, a_b, omega_b, surge_ratio,
                  sway_ratio=0.0, heave_ratio=0.0, max_step=1.0):  # fmt: skip
    """Velocity through water (u, v, w) [m/s] on the model-input grid with the water's
    acceleration (module docstring): the surge root of the balance, NaN where it has
    none, and with ``sway_ratio`` m / m_y > 0 the water-forced sway, with
    ``heave_ratio`` m / m_z > 0 the water-forced heave (else the calm-water ones).
    ``inputs`` as navfusion.model.three_dof.stack_inputs, ``a_b`` the acceleration over
    ground in body axes (inertial_acceleration) and ``omega_b`` the body rate (p, q, r),
    both (n, 3); the calm-water velocity starts the Newton steps and the forced
    integrations."""
    alpha, beta, gamma = params.coefficients
    f64 = [np.ascontiguousarray(x, dtype=float) for x in (t, inputs, u_calm, v_calm, w_calm,
                                                        a_b, omega_b)]  # fmt: skip
    return _balance(params.kind_code, alpha, beta, gamma, params.thrust_gain, *f64,
                    float(surge_ratio), float(sway_ratio), float(heave_ratio),
                    float(max_step))  # fmt: skip
