"""Rauch-Tung-Striebel backward pass in error-state form (Rauch, Tung, Striebel 1965).

The forward pass stores, at every covariance epoch, the posterior P, the nominal
augmented states and the summed closed-loop correction applied there; the nominal
navigation state at each epoch and the interval-mean bias-corrected IMU rates are kept
per epoch too (X_e, means). The backward pass rebuilds Phi and Qd from those exactly as
the forward pass did (so P(-) need not be stored), and stands only on the epochs where
something was fused or is output (Schedule.smoother_epochs), composing the transitions
between them: the memory is one packed upper triangle of P per such epoch. Where the
forward pass kept those composed transitions (navfusion.filter.forward.SMOOTHER_STORE_MB)
the smoother reads them instead of rebuilding them: the same numbers, a third less time.

With closed-loop feedback the forward error estimates are zero after every reset, so
the RTS fixed-interval recursion

    A_k    = P_k(+) Phi_(k+1)^T P_(k+1)(-)^-1
    dx_k^s = A_k (dx_(k+1)^s + c_(k+1))
    P_k^s  = P_k(+) + A_k (P_(k+1)^s - P_(k+1)(-)) A_k^T

runs on errors relative to each epoch's corrected nominal; c_(k+1) is the correction fed
back at epoch k+1, which turns dx^s_(k+1) into an error relative to the predicted nominal.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from navfusion.filter.error_model import system_matrix
from navfusion.filter.eskf import (
    compose_transitions,
    discretize_blocks,
    inject,
    propagate_blocks,
    read_transition,
    transition_product,
    unpack_upper,
)


@njit(cache=True)
def _gain(B: np.ndarray, P_prior: np.ndarray) -> np.ndarray:
    """A = P(+) Phi^T P(-)^-1 = (P(-)^-1 B)^T for B = Phi P(+), by Cholesky on the
    correlation-scaled P(-).

    The variances span 1e-16 (gyro bias, rad^2/s^2) to 1e2 (position, m^2); scaling by
    the standard deviations keeps the factorization well conditioned.
    """
    n = P_prior.shape[0]
    d = np.sqrt(np.diag(P_prior))
    Pn = np.empty_like(P_prior)
    for i in range(n):
        for j in range(n):
            Pn[i, j] = P_prior[i, j] / (d[i] * d[j])
    L = np.linalg.cholesky(Pn)
    B = B.copy()
    for i in range(n):
        B[i, :] /= d[i]
    # forward then backward substitution: L L^T Y = B
    for i in range(n):
        for k in range(i):
            lik = L[i, k]
            for c in range(n):
                B[i, c] -= lik * B[k, c]
        inv = 1.0 / L[i, i]
        for c in range(n):
            B[i, c] *= inv
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            lki = L[k, i]
            for c in range(n):
                B[i, c] -= lki * B[k, c]
        inv = 1.0 / L[i, i]
        for c in range(n):
            B[i, c] *= inv
    for i in range(n):
        inv = 1.0 / d[i]
        for c in range(n):
            B[i, c] *= inv
    return B.T.copy()


@njit(cache=True)
def _transition(X_e, means, t, epoch_index, a, b, q, augmented, tau, F):
    """The blockwise transition and noise (discretize_blocks) from epoch a to epoch b,
    composed over the epochs between: Phi = Phi_s Phi, Qd = Phi_s Qd Phi_s^T + Qd_s, each
    sub-step rebuilt from the forward pass's state and IMU means exactly as it ran."""
    for e in range(a + 1, b + 1):
        system_matrix(F, X_e[e - 1], means[e, 3:], means[e, :3], augmented, tau)
        dt = t[epoch_index[e]] - t[epoch_index[e - 1]]
        Phi_s, Qd_s, d_s, qd_s = discretize_blocks(F, q, dt)
        if e == a + 1:
            Phi, Qd, d, qd = Phi_s, Qd_s, d_s, qd_s
        else:
            Phi, Qd, d, qd = compose_transitions(Phi, Qd, d, qd, Phi_s, Qd_s, d_s, qd_s)
    return Phi, Qd, d, qd


@njit(cache=True)
def rts_backward(
    X_e: np.ndarray,
    means: np.ndarray,
    t: np.ndarray,
    epoch_index: np.ndarray,
    kept: np.ndarray,
    P_store: np.ndarray,
    corrections: np.ndarray,
    q: np.ndarray,
    augmented: np.ndarray,
    tau: np.ndarray,
    T_store: np.ndarray,
):
    """Smoothed error estimates dx^s (K, n) and variances diag(P^s) (K, n) at the K
    smoother epochs ``kept`` (whose posterior covariances P_store holds, in order);
    T_store holds the transitions into them, or has no rows (rebuilt by _transition)."""
    K = kept.shape[0]
    n = corrections.shape[1]
    dxs = np.zeros((K, n))
    var = np.zeros((K, n))
    Ps = unpack_upper(P_store[K - 1], n)
    for i in range(n):
        var[K - 1, i] = Ps[i, i]
    F = np.zeros((n, n))
    for j in range(K - 2, -1, -1):
        if T_store.shape[0]:
            Phi_c, Qd_c, d, qd = read_transition(T_store[j + 1], n)
        else:
            Phi_c, Qd_c, d, qd = _transition(X_e, means, t, epoch_index, kept[j], kept[j + 1],
                                             q, augmented, tau, F)  # fmt: skip
        P_post = unpack_upper(P_store[j], n)
        P_prior = P_post.copy()
        propagate_blocks(P_prior, Phi_c, Qd_c, d, qd)
        A = _gain(transition_product(Phi_c, d, P_post), P_prior)
        dxs[j] = A @ (dxs[j + 1] + corrections[kept[j + 1]])
        Ps = P_post + A @ (Ps - P_prior) @ A.T
        Ps = 0.5 * (Ps + Ps.T)
        for i in range(n):
            var[j, i] = Ps[i, i]
    return dxs, var


def rts_segments(restarts, X_e, means, t, epoch_index, kept, P_store, corrections, q,
                 augmented, tau, T_store):  # fmt: skip
    """rts_backward over each run of smoother epochs between IMU-gap restarts.

    A restart re-initialises the covariance (navfusion.filter.health), so no transition
    links the epochs either side of it: each segment is smoothed on its own.
    """
    K, n = len(kept), corrections.shape[1]
    dxs = np.zeros((K, n))
    var = np.zeros((K, n))
    bounds = np.r_[0, np.searchsorted(kept, restarts), K].astype(np.int64)
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        dxs[a:b], var[a:b] = rts_backward(
            X_e, means, t, epoch_index, kept[a:b], P_store[a:b], corrections, q, augmented, tau,
            T_store[a:b],  # no rows stay no rows
        )  # fmt: skip
    return dxs, var


@njit(cache=True)
def apply_corrections(X_e: np.ndarray, epochs: np.ndarray, nominal_store: np.ndarray,
                      dxs: np.ndarray, slot: np.ndarray):  # fmt: skip
    """Smoothed navigation states (M, 10) and other states (M, n) at the chosen epochs
    (smoother epochs: dxs[slot[e]] is epoch e's smoothed error)."""
    m = epochs.shape[0]
    n = nominal_store.shape[1]
    x_out = np.empty((m, X_e.shape[1]))
    nominal_out = np.empty((m, n))
    for j in range(m):
        e = epochs[j]
        x = X_e[e].copy()
        nominal = nominal_store[e].copy()
        inject(x, nominal, dxs[slot[e]])
        x_out[j] = x
        nominal_out[j] = nominal
    return x_out, nominal_out
