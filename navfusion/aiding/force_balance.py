"""Velocity through water from the force balance, with the water's acceleration.

A calm-water simulation of the 3-DOF model (observer paper eqs. 6-8) cannot know that the
water accelerates. The vehicle feels it as Fossen's -M_RB nu_c_dot term (Fossen 2011
sec. 10.3 with a non-constant current, docs/vehicle-model.md): per axis
m_i dnu_r/dt + m dnu_c/dt = m_i f_i(nu_r), with f_i the right-hand side of eqs. (6)-(7),
m_i = m - X_udot (surge) or m - Y_vdot (sway). With dnu/dt = dnu_r/dt + dnu_c/dt the
acceleration over ground that the IMU measures and k_i = m / m_i:

- surge, where the added mass is about 1 % of m: f_u(u_r, v_r, w_r) = k_u du/dt +
  (1 - k_u) du_r/dt, and the last term is below a millimetre per second, so u_r is the
  root of f_u(u_r) = k_u du/dt. This is an algebraic balance, not a simulation, and it
  follows the water however fast the water moves.
- sway, where m_y is about 1.8 m: dv_r/dt = (f_v(nu_r) - k_v dv/dt) / (1 - k_v), a
  water-forced simulation, stable for a slender hull (k_v about 0.55).
- heave, by choice (``heave = "force_balance"``), the same with eq. (8) and
  k_w = m / (m - Z_wdot): dw_r/dt = (f_w(nu_r) - k_w dw/dt) / (1 - k_w). It follows the
  water's heave but amplifies the model's own error by 1 / (1 - k_w), about 2.2, and the
  water's rotation, which f_w does not see (it takes q over ground), errs slowly: in the
  Tamar runs it gains only beside the model-error state (states.model_bias) that the
  ADCP's ensembles correct.

The kinematic accelerations are Fossen's eq. (3.19) rows solved with the accelerometer's
specific force (kinematic_acceleration). There g sin(theta), g sin(phi) cos(theta) and
g cos(phi) cos(theta) enter whole, so roll and pitch must be good to 0.01 deg (0.1 deg
costs 0.03 m/s). Attitude and velocity over ground therefore come from a forward pass of
the same filter (ModelVelocityAid with ``surge = "force_balance"``), not from the
navlog's attitude.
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
def _balance(kind, alpha, beta, gamma, thrust_gain, t, inputs, u0, v0, w0, du_dt, dv_dt,
             dw_dt, surge_ratio, sway_ratio, heave_ratio, max_step):  # fmt: skip
    """Surge roots and, with sway_ratio (heave_ratio) > 0, the water-forced sway (heave)
    integrated by Euler steps of dv_r/dt = (f_v - k dv/dt) / (1 - k), k = m / m_y (and
    its heave row); restarted from the calm-water velocity across steps longer than
    max_step and after a non-finite input."""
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
        vel[0], vel[1], vel[2] = u0[k], v[k], w[k]
        u[k] = _surge_root(kind, alpha, beta, gamma, thrust_gain, vel, inputs[k],
                           surge_ratio * du_dt[k], pu, pv, pw, acc)  # fmt: skip
        if (sway_ratio > 0.0 or heave_ratio > 0.0) and k + 1 < n:
            step = t[k + 1] - t[k]
            if step > max_step:
                continue  # v[k + 1], w[k + 1] keep the calm-water velocity
            if np.isfinite(u[k]):
                vel[0] = u[k]
            acceleration(kind, alpha, beta, gamma, thrust_gain, vel, inputs[k], pu, pv, pw, acc)
            # a non-finite step keeps the calm-water velocity at k + 1: a restart
            if sway_ratio > 0.0:
                v_next = v[k] + step * (acc[1] - sway_ratio * dv_dt[k]) / (1.0 - sway_ratio)
                if np.isfinite(v_next):
                    v[k + 1] = v_next
            if heave_ratio > 0.0:
                w_next = w[k] + step * (acc[2] - heave_ratio * dw_dt[k]) / (1.0 - heave_ratio)
                if np.isfinite(w_next):
                    w[k + 1] = w_next
    return u, v, w


def kinematic_acceleration(f_b, roll, pitch, g_down, v_b, omega_b):
    """(du/dt, dv/dt, dw/dt) over ground in body axes [m/s^2], the translational rows of
    Fossen's eq. (3.19) solved with the accelerometer's specific force f_b (n, 3):
    du/dt = f_x + g_x^b - q w + r v, dv/dt = f_y + g_y^b - r u + p w and
    dw/dt = f_z + g_z^b - p v + q u, with g_x^b = -g sin(theta),
    g_y^b = g sin(phi) cos(theta) and g_z^b = g cos(phi) cos(theta) the rows of
    C_bn^T [0, 0, g], v_b the velocity over ground in body axes and omega_b = (p, q, r),
    both (n, 3)."""
    u, v, w = v_b[:, 0], v_b[:, 1], v_b[:, 2]
    p, q, r = omega_b[:, 0], omega_b[:, 1], omega_b[:, 2]
    du_dt = f_b[:, 0] - g_down * np.sin(pitch) - q * w + r * v
    dv_dt = f_b[:, 1] + g_down * np.sin(roll) * np.cos(pitch) - r * u + p * w
    dw_dt = f_b[:, 2] + g_down * np.cos(roll) * np.cos(pitch) - p * v + q * u
    return du_dt, dv_dt, dw_dt


def force_balance(params, t, inputs, u_calm, v_calm, w_calm, du_dt, dv_dt, dw_dt,
                  surge_ratio, sway_ratio=0.0, heave_ratio=0.0, max_step=1.0):  # fmt: skip
    """Velocity through water (u, v, w) [m/s] on the model-input grid with the water's
    acceleration (module docstring): the surge root of the balance, NaN where it has
    none, and with ``sway_ratio`` m / m_y > 0 the water-forced sway, with
    ``heave_ratio`` m / m_z > 0 the water-forced heave (else the calm-water ones).
    ``inputs`` as navfusion.model.three_dof.stack_inputs; the calm-water velocity starts
    the Newton steps and the forced integrations."""
    alpha, beta, gamma = params.coefficients
    f64 = [np.ascontiguousarray(x, dtype=float) for x in (t, inputs, u_calm, v_calm, w_calm,
                                                        du_dt, dv_dt, dw_dt)]  # fmt: skip
    return _balance(params.kind_code, alpha, beta, gamma, params.thrust_gain, *f64,
                    float(surge_ratio), float(sway_ratio), float(heave_ratio),
                    float(max_step))  # fmt: skip
