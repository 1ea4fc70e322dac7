"""The RTS kernels against the textbook: the gain and the backward recursion."""

import numpy as np
from filterpy.kalman import KalmanFilter

from navfusion.filter.smoother import _gain, _recursion


def _spd(rng, n, scales):
    M = rng.standard_normal((n, n))
    C = M @ M.T / n + np.eye(n)
    return C * np.outer(scales, scales)


def test_gain_is_the_textbook_rts_gain_across_widely_spread_variances():
    rng = np.random.default_rng(3)
    n = 12
    scales = np.logspace(-8, 1, n)  # sigmas of 1e-8 (gyro bias) to 10 (position)
    P_post = _spd(rng, n, scales)
    Phi = np.eye(n) + 0.05 * rng.standard_normal((n, n)) * np.outer(scales, 1.0 / scales)
    P_prior = Phi @ P_post @ Phi.T + np.diag((1e-3 * scales) ** 2)
    A = _gain(Phi @ P_post, P_prior)
    expected = P_post @ Phi.T @ np.linalg.inv(P_prior)
    assert np.allclose(A, expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max())


def test_recursion_gives_filterpys_rts_smoother():
    """A random linear-Gaussian system filtered by filterpy, smoothed by filterpy's
    rts_smoother and by _recursion, which works on errors relative to each posterior
    with the corrections x(+) - x(-) fed back (closed loop)."""
    rng = np.random.default_rng(7)
    n, m, K = 5, 2, 60
    F = np.eye(n) + 0.1 * rng.standard_normal((n, n))
    F /= max(1.0, 1.01 * np.abs(np.linalg.eigvals(F)).max())
    Q = np.diag(rng.uniform(0.01, 0.1, n))
    H = rng.standard_normal((m, n))
    R = np.diag(rng.uniform(0.1, 0.5, m))
    kf = KalmanFilter(dim_x=n, dim_z=m)
    kf.F, kf.Q, kf.H, kf.R, kf.P = F, Q, H, R, np.eye(n)
    x, zs = np.zeros(n), []
    for _ in range(K):
        x = F @ x + rng.multivariate_normal(np.zeros(n), Q)
        zs.append((H @ x + rng.multivariate_normal(np.zeros(m), R)).reshape(m, 1))
    means, covs, means_p, covs_p = kf.batch_filter(zs)
    xs, Ps_ref, _, _ = kf.rts_smoother(means, covs)

    post = covs.copy()
    prior = np.empty_like(covs)
    gain = np.empty_like(covs)
    for k in range(K - 1):
        prior[k] = covs_p[k + 1]
        gain[k] = _gain(F @ covs[k], covs_p[k + 1])
    corrections = (means - means_p).reshape(K, n)
    dxs, var, Ps = np.empty((K, n)), np.empty((K, n)), np.empty((n, n))
    kept = np.arange(K)
    _recursion(0, K, K, post, prior, gain, kept, corrections, Ps, dxs, var)

    assert np.allclose(means.reshape(K, n) + dxs, xs.reshape(K, n), rtol=1e-10, atol=1e-12)
    assert np.allclose(var, np.diagonal(Ps_ref, axis1=1, axis2=2), rtol=1e-10, atol=1e-14)
    assert np.allclose(Ps, Ps_ref[0], rtol=1e-10, atol=1e-14)
    assert np.array_equal(Ps, Ps.T)
