"""Water-profile dead reckoning across bottom-lock gaps: the current over ground in depth
layers, measured by every ADCP bin while the DVL has bottom lock and chained into new
layers by the bins of the ensembles without it (Stanway 2010, "Water profile navigation
with an acoustic Doppler current profiler", IEEE OCEANS; Medagoda et al. 2016, "Mid-water
current aided localization for autonomous underwater vehicles", Autonomous Robots 40).

The kernel (``profile_track``) runs once over the ensembles in time order. Layer l holds
the current c_l (NED, m/s), its variance P_l (per axis), the time it was last set t_l and
whether it was measured in bottom lock. At time t its variance is

    P_l(t) = P_l + q (t - t_l) + (sigma_floor^2 if measured in bottom lock)      (1)

(q the current's random walk; sigma_floor the error bottom lock cannot average away:
ADCP-DVL alignment and scale, the current's shear within a layer). An ensemble's bins are
grouped by layer: w_l, the mean water velocity relative to the vehicle (NED) of its n_l
bins in layer l.

- Bottom lock (v the bottom-track velocity, variance r_v): each layer is measured,
  z_l = v + w_l with variance r_l = r_v + r_b / n_l (r_b one bin's variance), and updated
  by a scalar Kalman filter with the random walk q (Groves 2nd ed. section 3.2):
  P = P_l + q (t - t_l), K = P / (P + r_l), c_l += K (z_l - c_l), P_l = (1 - K) P.   (2)
- Without bottom lock, the layers already known give the velocity over ground
  v = sum_l a_l (c_l - w_l) / sum_l a_l, a_l = 1 / (P_l(t) + r_b / n_l)            (3)
  with sigma_v^2 = (sum_l a_l sigma_l)^2 / (sum_l a_l)^2 + sum_l a_l^2 r_b / n_l / (sum_l a_l)^2,
  the layers' errors taken as fully correlated (they share the bottom-track pings that
  measured them: the bound of Minkowski's inequality) and the bins' noise independent.
  The ensemble's bins in unknown layers then extend the profile (Stanway 2010's chaining):
  c_l = v + w_l, P_l = sigma_v^2 + r_b / n_l, not measured.                         (4)
- Where no bin lies in a known layer, the known layer k nearest the ensemble's bins
  (the pair l, k with the least |l - k|) stands in: v = c_k - w_l with
  sigma_v^2 = P_k(t) + (s h |l - k|)^2 + r_b / n_l (s the shear sigma [1/s], h the layer
  thickness), and the bins extend the profile by (4).                               (5)
- With no known layer at all the current is unknown: v = -w (all bins), sigma_v the
  unknown current's sigma; the profile is not extended.

Layers measured in bottom lock are updated only by (2); chained layers keep their (4)
until bottom lock measures them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

LOCKED, PROFILE, NEAREST, UNKNOWN = 0, 1, 2, 3  # how an ensemble's velocity was found


@njit(cache=True)
def profile_track(t_e, start, layer, w_n, locked, v_bt, n_layers, r_v, r_b, q, floor2, shear2,
                  h, unknown2):  # fmt: skip
    """The profile recursion (1)-(5) of the module docstring over the ensembles.

    Parameters
    ----------
    t_e : (E,) float
        Ensemble times [s], increasing.
    start : (E + 1,) int
        The rows of ensemble e are start[e]:start[e + 1].
    layer : (R,) int
        Each row's layer, 0 .. n_layers - 1.
    w_n : (R, 3) float
        Each row's water velocity relative to the vehicle, NED [m/s].
    locked : (E,) bool
        Whether the DVL has bottom lock at the ensemble.
    v_bt : (E, 3) float
        The bottom-track velocity over ground there, NED [m/s] (read where locked).
    n_layers : int
        The number of layers.
    r_v, r_b : float
        Variance [m^2/s^2] per axis of the bottom-track velocity and of one bin.
    q : float
        The current's random-walk spectral density [m^2/s^3].
    floor2 : float
        Variance added to a layer measured in bottom lock (1).
    shear2 : float
        Variance of the current's vertical shear [1/s^2] (5).
    h : float
        Layer thickness [m].
    unknown2 : float
        Variance of the current where nothing is known of it.

    Returns
    -------
    v : (E, 3) float
        Velocity over ground, NED [m/s].
    sigma : (E,) float
        One-sigma per axis of v's error from the current (0 in bottom lock).
    kind : (E,) int
        LOCKED, PROFILE, NEAREST or UNKNOWN.
    chained : (E,) int
        The layers each ensemble added to the profile by (4).
    """
    E = t_e.size
    c = np.zeros((n_layers, 3))
    P = np.zeros(n_layers)
    t_set = np.zeros(n_layers)
    known = np.zeros(n_layers, np.bool_)
    measured = np.zeros(n_layers, np.bool_)
    acc = np.zeros((n_layers, 3))
    cnt = np.zeros(n_layers)
    v = np.zeros((E, 3))
    sigma = np.zeros(E)
    kind = np.zeros(E, np.int64)
    chained = np.zeros(E, np.int64)
    for e in range(E):
        a, b = start[e], start[e + 1]
        t = t_e[e]
        touched = np.empty(b - a, np.int64)  # the layers the ensemble's bins lie in
        m = 0
        for r in range(a, b):
            lr = layer[r]
            if cnt[lr] == 0.0:
                touched[m] = lr
                m += 1
            acc[lr] += w_n[r]
            cnt[lr] += 1.0
        touched = touched[:m]
        if m == 0:
            kind[e] = UNKNOWN
            sigma[e] = np.sqrt(unknown2)
            continue
        if locked[e]:
            for lr in touched:
                z = v_bt[e] + acc[lr] / cnt[lr]
                rz = r_v + r_b / cnt[lr]
                if known[lr]:
                    p = P[lr] + q * (t - t_set[lr])
                    k = p / (p + rz)
                    c[lr] += k * (z - c[lr])
                    P[lr] = (1.0 - k) * p
                else:
                    c[lr] = z
                    P[lr] = rz
                    known[lr] = True
                measured[lr] = True
                t_set[lr] = t
            v[e] = v_bt[e]
            kind[e] = LOCKED
        else:
            sw = 0.0
            s_sig = 0.0
            s_noise = 0.0
            vs = np.zeros(3)
            for lr in touched:
                if known[lr]:
                    p_l = P[lr] + q * (t - t_set[lr]) + (floor2 if measured[lr] else 0.0)
                    noise = r_b / cnt[lr]
                    wgt = 1.0 / (p_l + noise)
                    sw += wgt
                    vs += wgt * (c[lr] - acc[lr] / cnt[lr])
                    s_sig += wgt * np.sqrt(p_l)
                    s_noise += wgt * wgt * noise
            if sw > 0.0:
                v[e] = vs / sw
                var_v = (s_sig / sw) ** 2 + s_noise / (sw * sw)
                kind[e] = PROFILE
            else:
                best, kb, lb = -1, 0, 0
                for k in range(n_layers):
                    if known[k]:
                        for lr in touched:
                            d = abs(lr - k)
                            if best < 0 or d < best:
                                best, kb, lb = d, k, lr
                if best < 0:  # nothing known: the current taken as zero
                    ws = np.zeros(3)
                    n = 0.0
                    for lr in touched:
                        ws += acc[lr]
                        n += cnt[lr]
                    v[e] = -ws / n
                    sigma[e] = np.sqrt(unknown2)
                    kind[e] = UNKNOWN
                    for lr in touched:
                        acc[lr] = 0.0
                        cnt[lr] = 0.0
                    continue
                p_k = P[kb] + q * (t - t_set[kb]) + (floor2 if measured[kb] else 0.0)
                v[e] = c[kb] - acc[lb] / cnt[lb]
                var_v = p_k + shear2 * (h * best) ** 2 + r_b / cnt[lb]
                kind[e] = NEAREST
            sigma[e] = np.sqrt(var_v)
            for lr in touched:
                if not known[lr]:
                    c[lr] = v[e] + acc[lr] / cnt[lr]
                    P[lr] = var_v + r_b / cnt[lr]
                    t_set[lr] = t
                    known[lr] = True
                    measured[lr] = False
                    chained[e] += 1
        for lr in touched:
            acc[lr] = 0.0
            cnt[lr] = 0.0
    return v, sigma, kind, chained
