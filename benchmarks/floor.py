"""The floor of the speed benchmark: the least compiled work any filter of this kind does.

One numba loop over the IMU record runs the same bias-corrected strapdown as navfusion
(``navfusion.ins.integrate_corrected``, Groves section 5.5) and, at every covariance tick
of the filter's interval (``navfusion.filter.forward.interval_ticks``), the same
blockwise covariance propagation P <- Phi P Phi^T + Qd
(``navfusion.filter.eskf.propagate_blocks``, Groves section 3.2.2) with the filter's state
count, but with a fixed Phi and Qd: no system matrix, no discretization, no measurement,
nothing stored. ``speed.py`` prints navfusion's wall time as a multiple of this floor.
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from navfusion.filter.eskf import N_CORE, propagate_blocks
from navfusion.filter.forward import interval_ticks
from navfusion.ins import integrate_corrected


@njit(cache=True)
def _floor_loop(x, t, gyro, accel, boundaries, Phi_c, Qd_c, d, qd, P):
    """Strapdown between consecutive boundaries, then the blockwise P propagation."""
    bias = np.zeros(3)
    for j in range(boundaries.shape[0] - 1):
        integrate_corrected(x, boundaries[j], boundaries[j + 1], t, gyro, accel, bias, bias)
        propagate_blocks(P, Phi_c, Qd_c, d, qd)
    return P


def floor_seconds(
    t: np.ndarray,
    gyro: np.ndarray,
    accel: np.ndarray,
    x0: np.ndarray,
    n_states: int,
    covariance_interval: float,
    repeats: int = 3,
) -> float:
    """Best-of-``repeats`` wall time of the floor loop over the IMU record (compile excluded)."""
    t = np.ascontiguousarray(t, dtype=float)
    gyro = np.ascontiguousarray(gyro, dtype=float)
    accel = np.ascontiguousarray(accel, dtype=float)
    boundaries = np.unique(np.r_[interval_ticks(t, 0, covariance_interval), len(t) - 1])
    rng = np.random.default_rng(0)
    # a transition close to identity keeps P bounded over 10^5 products
    Phi_c = np.eye(N_CORE) + 1e-3 * rng.standard_normal((N_CORE, N_CORE))
    Phi_c /= np.abs(np.linalg.eigvals(Phi_c)).max() * 1.0001
    Qd_c = np.eye(N_CORE) * 1e-6
    d = np.full(n_states - N_CORE, 0.9999)
    qd = np.full(n_states - N_CORE, 1e-6)
    args = (Phi_c, Qd_c, d, qd)
    _floor_loop(x0.copy(), t, gyro, accel, np.array([0, 2], np.int64), *args, np.eye(n_states))
    best = np.inf
    for _ in range(repeats):
        P = np.eye(n_states)
        start = time.perf_counter()
        _floor_loop(x0.copy(), t, gyro, accel, boundaries.astype(np.int64), *args, P)
        best = min(best, time.perf_counter() - start)
    if not np.isfinite(P).all():
        raise RuntimeError("floor loop diverged")
    return best
