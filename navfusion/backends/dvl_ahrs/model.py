"""The dead reckoning's state model: states, the per-step displacement and gap growth
(compiled), the transition and prediction, the process noise.

x = [north, east, down, k, dpsi]: position from the datum, the DVL scale-factor error k
(v_true = (1 + k) v_b) and a heading correction dpsi (true yaw = logged yaw + dpsi). Over a
step the position moves by

    dp = (1 + k) R_z(dpsi) D,    D = integral of C_bn v_b dt over the step,

and the transition is its Jacobian at the estimate (extended Kalman filter, Groves 2nd ed.
section 3.4.1). docs/dead-reckoning.md gives the noise model and the bottom-lock gap rule.
"""

from __future__ import annotations

import numpy as np
from numba import njit

STATES = ("pos_n", "pos_e", "pos_d", "dvl_scale", "heading_bias")
N_STATES = 5


@njit(cache=True)
def gap_sigma(age, accel_sigma, hold_time, coast_sigma):
    """One-sigma position error [m] after ``age`` s without bottom lock: a held velocity
    whose error grows at accel_sigma (a t^2 / 2) for hold_time, then unknown motion at
    coast_sigma (linear). Differences of its square give step-size independent growth."""
    held = min(age, hold_time)
    return 0.5 * accel_sigma * held * held + coast_sigma * max(age - hold_time, 0.0)


@njit(cache=True)
def steps(grid, t_lock, v_lock_n, joined, t0, hold_time, accel_sigma, coast_sigma):
    """Per grid step (grid[i-1], grid[i]]: measured NED displacement D, moving duration,
    position variance growth from bottom-lock gaps; per grid time the measured velocity
    (NaN while coasting). Every lock time is a grid time, so a step lies in one interval."""
    S = grid.size
    D = np.zeros((S, 3))
    moving = np.zeros(S)
    gap_var = np.zeros((S, 3))
    v_at = np.full((S, 3), np.nan)
    j = -1  # last lock at or before grid[i]
    for i in range(S):
        ja = j  # last lock at or before the step's start grid[i - 1]
        while j + 1 < t_lock.size and t_lock[j + 1] <= grid[i]:
            j += 1
        if j >= 0:
            age = grid[i] - t_lock[j]
            if age == 0.0:
                v_at[i] = v_lock_n[j]
            elif joined[j]:
                w = age / (t_lock[j + 1] - t_lock[j])
                v_at[i] = (1.0 - w) * v_lock_n[j] + w * v_lock_n[j + 1]
            elif age <= hold_time:
                v_at[i] = v_lock_n[j]
        if i == 0:
            continue
        a, b = grid[i - 1], grid[i]
        if ja >= 0 and joined[ja]:
            w = (0.5 * (a + b) - t_lock[ja]) / (t_lock[ja + 1] - t_lock[ja])
            D[i] = (b - a) * ((1.0 - w) * v_lock_n[ja] + w * v_lock_n[ja + 1])
            moving[i] = b - a
            continue
        if ja >= 0:
            since, hold = t_lock[ja], hold_time
            end = min(b, since + hold_time)
            if end > a:
                D[i] = (end - a) * v_lock_n[ja]
                moving[i] = end - a
        else:
            since, hold = t0, 0.0  # before the first lock: unknown motion from the start
        for c in range(3):
            s_a = gap_sigma(a - since, accel_sigma, hold, coast_sigma[c])
            s_b = gap_sigma(b - since, accel_sigma, hold, coast_sigma[c])
            gap_var[i, c] = s_b * s_b - s_a * s_a
    return D, moving, gap_var, v_at


@njit(cache=True)
def transition(x, D):
    """Phi of dp = (1 + k) R_z(dpsi) D at the estimate x; returns (Phi, dp)."""
    c, s = np.cos(x[4]), np.sin(x[4])
    rd = np.array([c * D[0] - s * D[1], s * D[0] + c * D[1], D[2]])
    phi = np.eye(5)
    phi[0, 3], phi[1, 3], phi[2, 3] = rd[0], rd[1], rd[2]
    phi[0, 4] = -(1.0 + x[3]) * rd[1]  # d R_z / d psi = J R_z, J = [[0, -1], [1, 0]]
    phi[1, 4] = (1.0 + x[3]) * rd[0]
    return phi, (1.0 + x[3]) * rd


@njit(cache=True)
def propagate(x, P, i0, i1, D, Q, X_prior, P_prior, Phi, X_post, P_post):
    """Kalman prediction over grid steps i0+1 .. i1 (Groves section 3.2.2); x and P are
    updated in place and every prior is stored (posterior = prior until an update)."""
    for i in range(i0 + 1, i1 + 1):
        phi, dp = transition(x, D[i])
        x[:3] += dp
        P[:, :] = phi @ P @ phi.T + Q[i]
        P[:, :] = 0.5 * (P + P.T)
        Phi[i] = phi
        X_prior[i] = x
        P_prior[i] = P
        X_post[i] = x
        P_post[i] = P


def process_noise(D, moving, gap_var, grid, dt_ping, cfg, sigma_dvl):
    """Q per step: DVL and attitude white noise over the moving part (PSD = sigma^2 x ping
    interval), gap growth, heading-bias random walk."""
    S = len(grid)
    Q = np.zeros((S, N_STATES, N_STATES))
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(moving[:, None] > 0, D / moving[:, None], 0.0)
    var_att = np.radians([cfg.attitude.sigma_roll_pitch] * 2 + [cfg.attitude.sigma_heading]) ** 2
    ux = np.zeros((S, 3, 3))  # [u x]: dv_n = [v_n x] dtheta for a small attitude error
    ux[:, 0, 1], ux[:, 0, 2], ux[:, 1, 2] = -u[:, 2], u[:, 1], -u[:, 0]
    ux[:, 1, 0], ux[:, 2, 0], ux[:, 2, 1] = u[:, 2], -u[:, 1], u[:, 0]
    q_vel = sigma_dvl**2 * np.eye(3) + np.einsum("sij,j,skj->sik", ux, var_att, ux)
    Q[:, :3, :3] = (moving * dt_ping)[:, None, None] * q_vel
    Q[:, [0, 1, 2], [0, 1, 2]] += gap_var
    rw = np.radians(cfg.states.heading_bias.random_walk) / 60.0  # rad/sqrt(s)
    Q[1:, 4, 4] += rw**2 * np.diff(grid)
    return Q


def current_growth(grid, pings):
    """Which steps ride on a water-track ping, and the horizontal position variance [m^2]
    the current's error adds over each.

    A water-track ping's velocity error from the current, of one-sigma sigma_j
    (profile.profile_track), is correlated from ping to ping (the pings share the profile's
    layers), so across a gap the position error's sigma is bounded by the integral of the
    sigmas, S(t) = sum_j sigma_j dt_j from the gap's start (Minkowski's inequality:
    std(sum e_j) <= sum std(e_j)); a step (a, b] adds S(b)^2 - S(a)^2.

    Parameters
    ----------
    grid : (S,) float
        The grid times [s].
    pings : inputs.Pings
        The velocity pings.

    Returns
    -------
    on_water : (S - 1,) bool
        The steps (grid[i-1], grid[i]] on a water-track ping.
    variance : (S - 1,) float
        Their position variance growth per horizontal axis [m^2] (0 elsewhere).
    """
    on_water = np.zeros(grid.size - 1, bool)
    if not pings.water.any():
        return on_water, np.zeros(grid.size - 1)
    after = np.searchsorted(pings.t, grid[:-1], side="right")  # pings at or before each step
    j = np.maximum(after - 1, 0)
    on_water = (after > 0) & pings.water[j]
    step = np.where(on_water, pings.sigma_current[j] * np.diff(grid), 0.0)
    ref = np.where(on_water, pings.t_current[j], np.nan)
    new = on_water & ~np.r_[False, on_water[:-1] & (ref[1:] == ref[:-1])]
    total = np.cumsum(step)
    base = (total - step)[new][np.maximum(np.cumsum(new) - 1, 0)]  # S before each gap
    s_b = total - base
    return on_water, np.where(on_water, s_b**2 - (s_b - step) ** 2, 0.0)
