"""Model-aided velocity: the 3-DOF model's calm-water velocity through water as a measurement.

The observer paper's model (eqs. 6-8, navfusion.model) is driven by the logged rpm and by
the INS's own rates and pitch; its velocity through water nu_r is the measurement of
C_bn^T (v_n - c) (the water-relative velocity of Fossen's relative-velocity equations,
Fossen 2011 sec. 10.3). Parameters come from the vehicle's identified file, or are
identified first by RLS (observer paper eq. 9) over this mission's DVL-locked spans.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from navfusion.aiding.base import MODEL_VELOCITY, Aid
from navfusion.aiding.dvl import bottom_lock
from navfusion.aiding.force_balance import force_balance
from navfusion.filter.states import ProfileGrid, StateLayout, current_at, grid_args
from navfusion.model import (
    ThreeDofParams,
    regression_data,
    rls_identify,
    simulate_calm_water,
    time_derivative,
)
from navfusion.model.three_dof import stack_inputs
from navfusion.rotation import quat_to_dcm, skew

INPUT_RATE = 10.0  # Hz: model inputs are block means of the IMU at this rate
DERIVATIVE_WINDOW = 1.0  # s, Savitzky-Golay window of qdot, rdot and the RLS accelerations
CURRENT_WINDOW = 61  # ADCP ensembles averaged into the current that RLS subtracts
MAX_SPEED_THROUGH_WATER = 10.0  # m/s per body axis: beyond any AUV, a diverged model


def block_means(t_imu, values):
    """Block means of IMU columns on the model's 10 Hz grid: (t at each block's last
    sample, means); the grid imu_model_inputs returns."""
    step = max(1, int(round(1.0 / (INPUT_RATE * np.median(np.diff(t_imu))))))
    starts = np.arange(0, len(t_imu) - step + 1, step)
    means = np.add.reduceat(values, starts, axis=0)[: len(starts)] / step
    return t_imu[starts + step - 1], means


def imu_model_inputs(t_imu, gyro, accel, rpm_t, rpm, pitch_t=None, pitch_deg=None):
    """Model inputs on a 10 Hz grid: t, rpm, theta, q, qdot, r, rdot.

    q, r are the gyro's y, z rates (omega_ib_b; the Earth and transport rates, < 1e-4
    rad/s, are below what the model resolves); pitch from the logged attitude when given,
    else from the specific force, theta = atan2(f_x, sqrt(f_y^2 + f_z^2)) (Groves eq.
    5.101: levelling; the AUV's accelerations of a few cm/s^2 bias it by < 0.5 deg, and
    theta enters only the small hydrostatic terms a8 sin(theta), g8 cos(theta)).
    """
    t, w = block_means(t_imu, gyro)
    if pitch_t is not None:
        theta = np.radians(np.interp(t, pitch_t, pitch_deg))
    else:
        _, f = block_means(t_imu, accel)
        theta = np.arctan2(f[:, 0], np.hypot(f[:, 1], f[:, 2]))
    q, r = w[:, 1], w[:, 2]
    qdot = time_derivative(t, q, DERIVATIVE_WINDOW)
    rdot = time_derivative(t, r, DERIVATIVE_WINDOW)
    return t, np.interp(t, rpm_t, rpm), theta, q, qdot, r, rdot


def rls_params(template: ThreeDofParams, inputs, dvl, adcp, forgetting: float):
    """Coefficients identified by RLS over the DVL-locked spans (observer paper eq. 9).

    Velocity through water there is nu_r = v_dvl_b - c_b with c_b the current the ADCP's
    nearest bins see (c_b = adcp_b + v_b), averaged over CURRENT_WINDOW ensembles; without
    an ADCP the water is taken as calm (c = 0). Returns (params, RlsResult, data).
    """
    t = inputs[0]
    v_b = np.column_stack([np.interp(t, dvl["t"], dvl[c]) for c in ("vx", "vy", "vz")])
    locked = np.interp(t, dvl["t"], bottom_lock(dvl).astype(float)) > 0.999
    if adcp is not None and len(adcp):
        near = adcp[adcp["bin"] <= 2].dropna(subset=["vx", "vy", "vz"])
        water = near.groupby("t")[["vx", "vy", "vz"]].mean()
        tw = water.index.to_numpy(float)
        v_at = np.column_stack([np.interp(tw, dvl["t"], dvl[c]) for c in ("vx", "vy", "vz")])
        c_b = water.to_numpy(float) + v_at
        c_b = np.apply_along_axis(
            lambda x: np.convolve(x, np.ones(CURRENT_WINDOW) / CURRENT_WINDOW, "same"), 0, c_b
        )
        v_b = v_b - np.column_stack([np.interp(t, tw, c_b[:, a]) for a in range(3)])
    data = regression_data(
        t, *v_b.T, *inputs[1:], kind=template.kind, xn=template.xn,
        surge_mass=template.surge_mass, valid=locked, derivative_window_s=DERIVATIVE_WINDOW,
    )  # fmt: skip
    result = rls_identify(data, template, forgetting=forgetting)
    return result.params, result, data


class ModelVelocityAid(Aid):
    """z = nu_r, the model's velocity through water in body axes.

    Model: z = C_bn^T (v_n - c(d)), c(d) the current at the vehicle's depth
    (navfusion.filter.states.current_at). Jacobians for dx = truth - estimate, with
    w = v_n - c: d/d dv_n = C^T, d/d psi = C^T [w x], d/d(current, layers) = -C^T dc/dx,
    d/d dD = -C^T dc/dd. Samples are taken every 1/rate s of the calm-water run. The
    noise is sigma^2 per axis; ``surge_variance`` (per sample) replaces the surge row's
    where the surge comes from the force balance (navfusion.aiding.force_balance).
    """

    stream = "model_velocity"
    dof = 3
    kind = MODEL_VELOCITY
    reacquire = slice(3, 6)

    def __init__(self, t, nu_r_b, sigma: float, datum_height: float, layout: StateLayout,
                 grid: ProfileGrid | None, surge_variance=None):  # fmt: skip
        nu_r_b = np.asarray(nu_r_b, dtype=float)
        super().__init__(t, nu_r_b, layout)
        if surge_variance is None:
            surge_variance = np.full(len(nu_r_b), sigma**2)
        self.pack(np.column_stack([nu_r_b, surge_variance]), sigma**2, datum_height)
        self.grid_args = grid_args(grid)
        self.samples = np.ones(len(self.t), np.int64)

    @classmethod
    def from_inputs(cls, params: ThreeDofParams, inputs, rate: float, balance=None, **kwargs):
        """Run the calm-water model over the inputs and sample it at the multiples of
        1/rate s inside them. ``balance`` = (a_b, omega_b, surge_ratio, sway_ratio,
        heave_ratio, surge_sigma) takes the surge from the force balance and the sway and
        heave from the water-forced model (navfusion.aiding.force_balance; a ratio of 0
        keeps that axis calm-water) with the acceleration over ground in body axes and the
        body rate on the input grid, keeping the calm-water surge (and sigma) where the
        balance has no root."""
        u, v, w = simulate_calm_water(params, *inputs)
        t = inputs[0]
        # on whole multiples of 1/rate of the mission clock, where the other aids' samples
        # fall too: shared epochs, not one more covariance epoch per sample
        ts = np.arange(np.ceil(t[0] * rate), np.floor(t[-1] * rate) + 1) / rate
        nu = np.column_stack([np.interp(ts, t, x) for x in (u, v, w)])
        if balance is not None:
            *accelerations, surge_ratio, sway_ratio, heave_ratio, surge_sigma = balance
            stacked = stack_inputs(*inputs[1:])
            u_fb, v_fb, w_fb = force_balance(params, t, stacked, u, v, w, *accelerations,
                                             surge_ratio, sway_ratio, heave_ratio)  # fmt: skip
            u_fb = np.interp(ts, t, u_fb)
            solved = np.isfinite(u_fb)
            nu[solved, 0] = u_fb[solved]
            # an axis whose ratio is 0 stayed calm-water: nu already holds it
            if sway_ratio > 0.0:
                nu[:, 1] = np.interp(ts, t, v_fb)
            if heave_ratio > 0.0:
                nu[:, 2] = np.interp(ts, t, w_fb)
            sigma = kwargs["sigma"]
            kwargs["surge_variance"] = np.where(solved, surge_sigma**2, sigma**2)
        # a simulation that left any physical speed has diverged: those samples are
        # refused (missing_value), not fused as absurd readings
        nu[~(np.abs(nu) <= MAX_SPEED_THROUGH_WATER).all(axis=1)] = np.nan
        return cls(ts, nu, **kwargs)


@njit(cache=True)
def _through_water(nu_r_b, x_nav, nominal, depth, augmented, top, thickness):
    """Innovation and Jacobian of the ModelVelocityAid model (compiled), with the
    model's own error b (states.model_bias, when declared): z = C_bn^T (v_n - c) + b."""
    C_nb = quat_to_dcm(x_nav[6:10]).T.copy()
    J = np.zeros((3, nominal.shape[0]))
    c, dc_dd = current_at(nominal, augmented, top, thickness, depth, J)
    w_n = x_nav[3:6] - c
    H = -C_nb @ J
    H[:, 3:6] += C_nb
    H[:, 6:9] = C_nb @ skew(w_n)
    H[:, 2] -= C_nb @ dc_dd
    predicted = C_nb @ w_n
    i_model = augmented[5]
    if i_model >= 0:
        for i in range(3):
            predicted[i] += nominal[i_model + i]
            H[i, i_model + i] = 1.0
    return nu_r_b - predicted, H
