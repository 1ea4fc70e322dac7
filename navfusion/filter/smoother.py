"""Rauch-Tung-Striebel backward pass in error-state form (Rauch, Tung, Striebel 1965).

The forward pass keeps, at every covariance epoch, the nominal augmented states and the
summed closed-loop correction applied there, the nominal navigation state and the
interval-mean bias-corrected IMU rates (X_e, means). The backward pass stands only on the
epochs where something was fused or is output (Schedule.smoother_epochs), composing the
transitions between them, rebuilt from those records exactly as the forward pass ran
them, or read where the forward pass kept them (navfusion.filter.forward.
TRANSITION_STORE_MB): the same numbers, a third less time. The posterior covariances come
from the forward pass's covariance log (navfusion.filter.forward.SmootherStore): P at a
checkpoint every CHECKPOINT_EVERY epochs, and the updates' downdate factors in between,
from which each block's P(-) and P(+) are replayed (a DVL epoch logs 3 rows of n numbers
where P takes n (n + 1) / 2).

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
def _downdate(P: np.ndarray, U_store: np.ndarray, first: int, end: int) -> None:
    """P(+) = P(-) - sum u u^T over the logged rows first:end (eskf.downdate_factor), in
    place on the upper triangle, mirrored."""
    n = P.shape[0]
    for r in range(first, end):
        u = U_store[r]
        for i in range(n):
            ui = u[i]
            for j in range(i, n):
                P[i, j] -= ui * u[j]
    for i in range(n):
        for j in range(i):
            P[i, j] = P[j, i]


@njit(cache=True)
def rts_backward(X_e, means, t, epoch_index, kept, a, b, P_store, p_row, U_store, u_end,
                 T_store, corrections, q, augmented, tau, dxs, var):  # fmt: skip
    """Smoothed error estimates dxs[a:b] and variances var[a:b] = diag(P^s) at the smoother
    epochs kept[a:b], one segment, whose first epoch is a checkpoint.

    Block by block from the last checkpoint back, the posterior covariances between two
    checkpoints are replayed from the first (navfusion.filter.forward.SmootherStore):
    P(-) by the transition (T_store's, or rebuilt by _transition), P(+) by the logged
    downdates; then the recursion runs back over the block.
    """
    n = corrections.shape[1]
    if p_row[a] < 0:
        raise ValueError("rts_backward: a segment starts at an epoch without a checkpoint")
    starts = np.flatnonzero(p_row[a:b] >= 0) + a
    ends = np.append(starts[1:], b)
    longest = np.max(ends - starts)
    post = np.empty((longest + 1, n, n))  # P(+) at block epoch i
    prior = np.empty((longest + 1, n, n))  # P(-) at block epoch i
    phi_post = np.empty((longest + 1, n, n))  # Phi into block epoch i times P(+) before it
    F = np.zeros((n, n))
    Ps = np.empty((n, n))
    for blk in range(starts.shape[0] - 1, -1, -1):
        s0, s1 = starts[blk], ends[blk]
        post[0] = unpack_upper(P_store[p_row[s0]], n)
        for j in range(s0 + 1, min(s1, b - 1) + 1):  # up to the next checkpoint's P(-)
            i = j - s0
            if T_store.shape[0]:
                Phi_c, Qd_c, d, qd = read_transition(T_store[j], n)
            else:
                Phi_c, Qd_c, d, qd = _transition(X_e, means, t, epoch_index, kept[j - 1],
                                                 kept[j], q, augmented, tau, F)  # fmt: skip
            prior[i] = post[i - 1]
            propagate_blocks(prior[i], Phi_c, Qd_c, d, qd)
            phi_post[i] = transition_product(Phi_c, d, post[i - 1])
            if j < s1:
                post[i] = prior[i]
                _downdate(post[i], U_store, u_end[j - 1], u_end[j])
        last = s1 - 1
        if s1 == b:  # the segment's last epoch: smoothed is filtered
            Ps[:] = post[last - s0]
            for r in range(n):
                var[last, r] = Ps[r, r]
            dxs[last] = 0.0
            last -= 1
        for j in range(last, s0 - 1, -1):
            i = j - s0
            A = _gain(phi_post[i + 1], prior[i + 1])
            dxs[j] = A @ (dxs[j + 1] + corrections[kept[j + 1]])
            Ps = post[i] + A @ (Ps - prior[i + 1]) @ A.T
            Ps = 0.5 * (Ps + Ps.T)
            for r in range(n):
                var[j, r] = Ps[r, r]


def rts_segments(restarts, X_e, means, t, epoch_index, store, corrections, q, augmented, tau):
    """rts_backward over each run of smoother epochs between IMU-gap restarts.

    A restart re-initialises the covariance (navfusion.filter.health), so no transition
    links the epochs either side of it: each segment is smoothed on its own.
    ``store`` is the forward pass's navfusion.filter.forward.SmootherStore.
    """
    kept = store.kept
    K, n = len(kept), corrections.shape[1]
    dxs = np.empty((K, n))
    var = np.empty((K, n))
    bounds = np.r_[0, np.searchsorted(kept, restarts), K].astype(np.int64)
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        rts_backward(
            X_e, means, t, epoch_index, kept, a, b, store.P_store, store.p_row, store.U_store,
            store.u_end, store.T_store, corrections, q, augmented, tau, dxs, var,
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
