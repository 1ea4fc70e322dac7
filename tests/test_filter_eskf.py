"""Discretization, Joseph update and closed-loop feedback of navfusion.filter.eskf."""

import numpy as np
import pytest
from filterpy.common import van_loan_discretization

from navfusion.filter.error_model import noise_density, system_matrix
from navfusion.filter.eskf import (
    consider,
    discretize,
    discretize_blocks,
    downdate_factor,
    inject,
    innovation_covariance,
    joseph_update,
    normalized_innovation_squared,
    propagate_blocks,
    transition_product,
)
from navfusion.ins import state_from
from navfusion.linalg import compress_measurement
from navfusion.rotation import quat_to_dcm
from navfusion.states import StateLayout

TAU = np.array([3600.0, 3600.0, 900.0, np.inf])


def _model(layout, v_n=(1.5, -0.5, 0.1)):
    aug = layout.augmented
    x = state_from(np.radians(-41.2), 2.56, -30.0, np.array(v_n), 0.05, -0.1, 0.8)
    F = np.zeros((layout.n, layout.n))
    system_matrix(F, x, np.array([0.2, 0.1, -9.8]), np.array([0.01, 0.0, 0.05]), aug, TAU)
    q = noise_density(layout.n, 5.8e-7, 3.3e-4, 2.0e-4, 1.6e-8, 0.05, aug, TAU)
    return F, q


@pytest.mark.parametrize("dt", [0.005, 0.1, 1.0, 3.7])
def test_series_discretization_equals_van_loan(dt):
    layout = StateLayout.build(dvl_scale=True, dvl_misalignment=True, current=True)
    F, q = _model(layout)
    Phi, Qd = discretize(F, q, dt)
    Phi_ref, Qd_ref = van_loan_discretization(F, np.diag(np.sqrt(q)), dt)
    np.testing.assert_allclose(Phi, Phi_ref, rtol=1e-9, atol=1e-13)
    # Qd spans 1e-22 (gyro bias) to 1e-7 (velocity): compare on each entry's scale
    scale = np.sqrt(np.outer(np.diag(Qd_ref), np.diag(Qd_ref)))
    np.testing.assert_array_less(np.abs(Qd - Qd_ref), 1e-8 * scale + 1e-30)


def test_joseph_update_keeps_covariance_spd():
    rng = np.random.default_rng(3)
    n = 19
    A = rng.normal(size=(n, n))
    scales = np.logspace(-8, 1, n)
    P = (A @ A.T + n * np.eye(n)) * np.outer(scales, scales)
    for _ in range(200):
        H = rng.normal(size=(3, n)) * (1.0 / scales)
        R = np.diag(rng.uniform(1e-6, 1e-2, 3))
        nu = rng.normal(size=3) * 1e-2
        S, HP = innovation_covariance(P, H, R)
        before = np.trace(P / np.outer(scales, scales))
        joseph_update(P, H, R, nu, S, HP)
        assert np.array_equal(P, P.T)
        assert np.linalg.eigvalsh(P / np.outer(scales, scales)).min() > 0.0
        assert np.trace(P / np.outer(scales, scales)) <= before + 1e-9


def test_downdate_factor_gives_the_joseph_posterior():
    """P(+) = P(-) - U U^T with U from S and P H^T alone: the covariance log's record of
    an update is the update."""
    rng = np.random.default_rng(5)
    n = 17
    A = rng.normal(size=(n, n))
    scales = np.logspace(-6, 1, n)
    P = (A @ A.T + n * np.eye(n)) * np.outer(scales, scales)
    H = rng.normal(size=(4, n)) / scales
    R = np.diag(rng.uniform(1e-4, 1e-2, 4))
    S, HP = innovation_covariance(P, H, R)
    U = downdate_factor(S, HP)
    joseph = P.copy()
    joseph_update(joseph, H, R, np.zeros(4), S, HP)
    scale = np.outer(scales, scales)
    np.testing.assert_allclose((P - U @ U.T) / scale, joseph / scale, atol=1e-12)
    assert np.isnan(downdate_factor(-S, HP)).all()  # not positive definite: no number


def test_joseph_update_matches_textbook_kalman_update():
    rng = np.random.default_rng(7)
    n = 15
    A = rng.normal(size=(n, n))
    P = A @ A.T + np.eye(n)
    H = rng.normal(size=(2, n))
    R = np.diag([0.3, 0.7])
    nu = np.array([0.4, -1.2])
    S, HP = innovation_covariance(P, H, R)
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    expected = (np.eye(n) - K @ H) @ P
    P_work = P.copy()
    dx = joseph_update(P_work, H, R, nu, S, HP)
    np.testing.assert_allclose(dx, K @ nu, rtol=1e-10)
    np.testing.assert_allclose(P_work, 0.5 * (expected + expected.T), rtol=1e-8, atol=1e-10)
    nis = normalized_innovation_squared(nu, S)
    assert nis == pytest.approx(nu @ np.linalg.solve(H @ P @ H.T + R, nu))


def test_consider_gives_the_schmidt_kalman_update_but_its_cross_covariance():
    """With no covariance between free and considered states, joseph_update on
    consider()'s (H_f, R_f) matches the Schmidt-Kalman update computed by hand (Simon,
    Optimal State Estimation, section 7.5): gain K = P H^T S^-1 with its considered rows
    zeroed, P+ = (I - K H) P (I - K H)^T + K R K^T, on the free states' estimate and
    covariance and the NIS; the considered states keep theirs; the cross covariance
    stays zero where Schmidt's is -P_cc H_c^T K_f^T (what consider drops)."""
    rng = np.random.default_rng(11)
    n, free_idx = 12, np.arange(8, 12)
    free = np.zeros(n)
    free[free_idx] = 1.0
    P = np.zeros((n, n))
    for block in (np.arange(8), free_idx):  # uncorrelated blocks
        A = rng.normal(size=(block.size, block.size))
        P[np.ix_(block, block)] = A @ A.T + np.eye(block.size)
    H = rng.normal(size=(5, n))
    R = np.diag(rng.uniform(0.2, 1.0, 5))
    nu = rng.normal(size=5)
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    K[free == 0.0] = 0.0
    IKH = np.eye(n) - K @ H
    expected = IKH @ P @ IKH.T + K @ R @ K.T
    H_f, R_f = consider(P, H, R, free)
    S_f, HP_f = innovation_covariance(P, H_f, R_f)
    np.testing.assert_allclose(S_f, S, rtol=1e-10)
    P_work = P.copy()
    dx = joseph_update(P_work, H_f, R_f, nu, S_f, HP_f)
    np.testing.assert_allclose(dx, K @ nu, atol=1e-12)
    f, c = free_idx, np.arange(8)
    np.testing.assert_allclose(P_work[np.ix_(f, f)], expected[np.ix_(f, f)], rtol=1e-9)
    np.testing.assert_array_equal(P_work[:8, :8], P[:8, :8])
    np.testing.assert_allclose(expected[:8, :8], P[:8, :8], rtol=1e-12)
    np.testing.assert_allclose(P_work[np.ix_(c, f)], 0.0, atol=1e-12)
    H_c = H * (1.0 - free)
    schmidt_cross = -P @ H_c.T @ K.T
    np.testing.assert_allclose(expected[np.ix_(c, f)], schmidt_cross[np.ix_(c, f)], atol=1e-10)
    assert normalized_innovation_squared(nu, S_f) == pytest.approx(nu @ np.linalg.solve(S, nu))


def test_inject_applies_the_correction_form_errors():
    x = state_from(np.radians(45.0), 0.1, -10.0, np.array([1.0, 2.0, 0.0]), 0.0, 0.0, 0.3)
    nominal = np.zeros(21)
    dx = np.zeros(21)
    dx[0], dx[1], dx[2] = 100.0, -50.0, 3.0
    dx[3:6] = [0.1, 0.2, -0.3]
    dx[8] = 0.01  # heading error about down
    dx[9:] = 1e-3
    x_new = x.copy()
    inject(x_new, nominal, dx)
    assert (x_new[0] - x[0]) * 6.37e6 == pytest.approx(100.0, rel=5e-3)
    assert x_new[2] == pytest.approx(x[2] - 3.0)
    np.testing.assert_allclose(x_new[3:6], x[3:6] + dx[3:6])
    C_old, C_new = quat_to_dcm(x[6:10]), quat_to_dcm(x_new[6:10])
    yaw = lambda C: np.arctan2(C[1, 0], C[0, 0])  # noqa: E731
    assert yaw(C_new) - yaw(C_old) == pytest.approx(0.01, rel=1e-6)
    np.testing.assert_allclose(nominal[9:], 1e-3)


def _full_layout():
    return StateLayout.build(dvl_scale=True, dvl_misalignment=True, current=True,
                             depth_bias=True, n_layers=4, dvl_bias=True)  # fmt: skip


@pytest.mark.parametrize("tau_layers", [np.inf, 5400.0])
def test_blockwise_propagation_equals_dense_van_loan(tau_layers):
    layout = _full_layout()
    tau = np.r_[TAU[:3], tau_layers]
    F, q = _model(layout)
    F[:, :] = 0.0
    x = state_from(np.radians(-41.2), 2.56, -30.0, np.array([1.5, -0.5, 0.1]), 0.05, -0.1, 0.8)
    system_matrix(F, x, np.array([0.2, 0.1, -9.8]), np.array([0.01, 0.0, 0.05]), layout.augmented,
                  tau)  # fmt: skip
    assert not np.any(F[15:, :] - np.diag(np.diag(F))[15:, :])  # augmented: diagonal only
    assert not np.any(F[:15, 15:])
    layers = slice(layout.current_profile, layout.n)
    q[layers] = 1e-5
    rng = np.random.default_rng(1)
    A = rng.normal(size=(layout.n, layout.n))
    P = A @ A.T + np.eye(layout.n)
    dt = 0.3
    Phi, Qd = van_loan_discretization(F, np.diag(np.sqrt(q)), dt)
    expected = Phi @ P @ Phi.T + Qd
    Phi_c, Qd_c, d, qd = discretize_blocks(F, q, dt)
    P_blocks = P.copy()
    propagate_blocks(P_blocks, Phi_c, Qd_c, d, qd)
    assert np.array_equal(P_blocks, P_blocks.T)
    np.testing.assert_allclose(P_blocks, expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(transition_product(Phi_c, d, P), Phi @ P, rtol=1e-9, atol=1e-12)
    if np.isfinite(tau_layers):
        np.testing.assert_allclose(d[layers.start - 15 :], np.exp(-dt / tau_layers))


def _compressed_rows(rng, H):
    """Rows of the compressed measurement for a random P, R and nu, after checking that
    its update and NIS are those of the full measurement."""
    n, m = H.shape[1], H.shape[0]
    A = rng.normal(size=(n, n))
    P = A @ A.T + np.eye(n)
    R = np.diag(rng.uniform(0.01, 0.05, m))
    nu = rng.normal(size=m)
    S, HP = innovation_covariance(P, H, R)
    nis = normalized_innovation_squared(nu, S)
    P_full = P.copy()
    dx = joseph_update(P_full, H, R, nu, S, HP)
    nu_c, H_c, R_c, residual = compress_measurement(nu, H, np.diag(R).copy())
    S_c, HP_c = innovation_covariance(P, H_c, R_c)
    assert normalized_innovation_squared(nu_c, S_c) + residual == pytest.approx(nis, rel=1e-9)
    P_c = P.copy()
    np.testing.assert_allclose(joseph_update(P_c, H_c, R_c, nu_c, S_c, HP_c), dx, atol=1e-10)
    np.testing.assert_allclose(P_c, P_full, atol=1e-10)
    return len(nu_c)


def test_compressed_measurement_gives_the_same_update_and_nis():
    rng = np.random.default_rng(5)
    H = np.zeros((45, 30))
    H[:, [3, 4, 5, 6, 7, 8, 20, 21, 22]] = rng.normal(size=(45, 9))  # 9 live columns
    assert _compressed_rows(rng, H) == 9
    H[:, :20] = 1.0  # as many live columns as rows: nothing to gain, left alone
    nu, variance = rng.normal(size=20), np.full(20, 0.01)
    assert len(compress_measurement(nu, H[:20], variance)[0]) == 20


def test_compression_drops_dependent_columns_and_keeps_the_update():
    """Columns in a fixed combination of others (the ADCP's velocity against the
    current's) give no row; the update and the NIS are those of the full measurement."""
    rng = np.random.default_rng(8)
    H = np.zeros((60, 24))
    H[:, [3, 4, 5, 9, 10, 17]] = rng.normal(size=(60, 6))
    H[:, [18, 19, 20]] = -H[:, [3, 4, 5]]  # dependent: 9 live columns, rank 6
    assert _compressed_rows(rng, H) == 6
