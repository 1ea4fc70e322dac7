"""The WGS-84 strapdown mechanization (navfusion.ins) on motions with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from navfusion import earth, ins
from navfusion.rotation import quat_multiply, quat_to_dcm, quat_to_euler, quat_to_rotvec


def _rest_imu(x):
    """omega_ib_b and f_ib_b of an IMU at rest in state x: Earth rate and gravity reaction."""
    C_bn = quat_to_dcm(x[ins.Q])
    return C_bn.T @ earth.omega_ie_n(x[ins.LAT]), -C_bn.T @ earth.gravity_n(x[ins.LAT], x[ins.H])


def _ned_offset(X, x0):
    """North, east, down displacement [m] of the states X from the state x0."""
    r_n, r_e = earth.radii_of_curvature(x0[ins.LAT])
    return np.stack(
        [
            (X[:, ins.LAT] - x0[ins.LAT]) * (r_n + x0[ins.H]),
            (X[:, ins.LON] - x0[ins.LON]) * (r_e + x0[ins.H]) * np.cos(x0[ins.LAT]),
            x0[ins.H] - X[:, ins.H],
        ],
        axis=-1,
    )


def _attitude_error(q_a, q_b):
    """Rotation angle [rad] between two unit quaternions."""
    conj_a = q_a * np.array([1.0, -1.0, -1.0, -1.0])
    w = conj_a[0] * q_b[0] - conj_a[1:] @ q_b[1:]
    vec = conj_a[0] * q_b[1:] + q_b[0] * conj_a[1:] + np.cross(conj_a[1:], q_b[1:])
    return 2.0 * np.arctan2(np.linalg.norm(vec), abs(w))


def _constant_imu(rate_hz, duration_s, gyro, accel):
    n = round(rate_hz * duration_s) + 1
    return np.arange(n) / rate_hz, np.tile(gyro, (n, 1)), np.tile(accel, (n, 1))


@pytest.mark.parametrize("lat_deg", [0.0, 45.0, -70.0, 85.0])
def test_perfect_imu_at_rest_stays_put_for_an_hour(lat_deg):
    x0 = ins.state_from(np.radians(lat_deg), 0.5, -30.0, np.zeros(3), 0.05, -0.1, 2.0)
    t, gyro, accel = _constant_imu(100.0, 3600.0, *_rest_imu(x0))
    X = ins.integrate(x0, t, gyro, accel)
    pos = np.max(np.linalg.norm(_ned_offset(X, x0), axis=1))
    vel = np.max(np.abs(X[:, ins.VN : ins.VD + 1]))
    att = _attitude_error(x0[ins.Q], X[-1, ins.Q])
    print(f"lat {lat_deg}: position {pos:.1e} m, velocity {vel:.1e} m/s, attitude {att:.1e} rad")
    assert pos < 0.01
    assert vel < 1e-5
    assert att < 1e-8


def test_accelerometer_bias_excites_the_schuler_oscillation():
    """A north accelerometer bias b: v_N error (b / w_s) sin(w_s t), w_s^2 = g / R (84.4 min).

    At the equator, where neither the Foucault rotation nor Coriolis coupling into the
    unstable (unaided) vertical channel disturbs the 4-hour run.
    """
    bias = 1e-4
    x0 = ins.state_from(0.0, 0.0, 0.0, np.zeros(3), 0.0, 0.0, 0.0)
    gyro, accel = _rest_imu(x0)
    t, gyro, accel = _constant_imu(10.0, 4 * 3600.0, gyro, accel + [bias, 0.0, 0.0])
    X = ins.integrate(x0, t, gyro, accel)
    v_north = X[:, ins.VN]
    sign_change = np.nonzero(np.sign(v_north[1:]) != np.sign(v_north[:-1]))[0][1:]
    crossings = t[sign_change] - v_north[sign_change] * (t[sign_change + 1] - t[sign_change]) / (
        v_north[sign_change + 1] - v_north[sign_change]
    )
    period_min = 2.0 * (crossings[-1] - crossings[0]) / (crossings.size - 1) / 60.0
    print(f"Schuler period {period_min:.2f} min from {crossings.size} crossings")
    assert crossings.size >= 4
    assert period_min == pytest.approx(84.4, rel=0.01)
    r_n, _ = earth.radii_of_curvature(0.0)
    peak = np.max(_ned_offset(X, x0)[:, 0])
    assert peak == pytest.approx(2.0 * bias * r_n / earth.gravity_n(0.0, 0.0)[2], rel=0.02)


@njit
def _turn_imu(t, speed, yaw_rate, lat0, h):
    """omega_ib_b, f_ib_b of a level constant-rate turn started heading north (Groves eq. 5.54)."""
    n = t.shape[0]
    gyro = np.empty((n, 3))
    accel = np.empty((n, 3))
    r_n, _ = earth.radii_of_curvature(lat0)
    radius = speed / yaw_rate
    for k in range(n):
        yaw = yaw_rate * t[k]
        lat = lat0 + radius * np.sin(yaw) / (r_n + h)
        c, s = np.cos(yaw), np.sin(yaw)
        C_nb = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        v_n = np.array([speed * c, speed * s, 0.0])
        a_n = np.array([-speed * yaw_rate * s, speed * yaw_rate * c, 0.0])
        w_ie = earth.omega_ie_n(lat)
        w_in = w_ie + earth.omega_en_n(lat, h, v_n)
        gyro[k] = np.array([0.0, 0.0, yaw_rate]) + C_nb @ w_in
        accel[k] = C_nb @ (a_n - earth.gravity_n(lat, h) + np.cross(w_in + w_ie, v_n))
    return gyro, accel


def test_constant_rate_turn_closes_its_circle():
    speed, yaw_rate, rate_hz, lat0, h = 2.0, np.radians(3.0), 200.0, np.radians(45.0), -10.0
    n = round(2.0 * np.pi / yaw_rate * rate_hz) + 1
    t = np.arange(n) / rate_hz
    # interval means by 3-point Gauss-Legendre quadrature
    nodes, weights = np.polynomial.legendre.leggauss(3)
    tq = (t[:-1, None] + (0.5 * (nodes + 1.0) / rate_hz)[None, :]).ravel()
    gyro_q, accel_q = _turn_imu(tq, speed, yaw_rate, lat0, h)
    w = 0.5 * weights[None, :, None]
    gyro = np.vstack([[[0.0, 0.0, 0.0]], np.sum(gyro_q.reshape(-1, 3, 3) * w, axis=1)])
    accel = np.vstack([[[0.0, 0.0, 0.0]], np.sum(accel_q.reshape(-1, 3, 3) * w, axis=1)])
    x0 = ins.state_from(lat0, 0.1, h, np.array([speed, 0.0, 0.0]), 0.0, 0.0, 0.0)
    X = ins.integrate(x0, t, gyro, accel)
    offset = _ned_offset(X, x0)
    radius = np.linalg.norm(offset[:, :2] - [0.0, speed / yaw_rate], axis=1)
    closure = np.linalg.norm(offset[-1])
    radius_error = np.max(np.abs(radius - speed / yaw_rate))
    print(f"turn: closure {closure:.1e} m, radius error {radius_error:.1e} m")
    assert closure < 0.01
    assert radius_error < 0.01
    assert np.max(np.abs(np.linalg.norm(X[:, ins.VN : ins.VD + 1], axis=1) - speed)) < 1e-4
    assert _attitude_error(x0[ins.Q], X[-1, ins.Q]) < 1e-6


def test_integrate_span_in_blocks_matches_integrate_and_step():
    x0 = ins.state_from(np.radians(-30.0), 2.0, -5.0, np.array([1.5, -0.5, 0.1]), 0.1, 0.2, -1.0)
    rng = np.random.default_rng(7)
    n = 401
    t = np.arange(n) * 0.005
    gyro = 0.05 * rng.standard_normal((n, 3))
    accel = np.array([0.0, 0.0, -9.8]) + 0.3 * rng.standard_normal((n, 3))
    X = ins.integrate(x0, t, gyro, accel)
    X_blocks = np.empty_like(X)
    X_blocks[0] = x0
    for k0 in range(0, n - 1, 40):
        ins.integrate_span(X_blocks, k0, min(k0 + 40, n - 1), t, gyro, accel)
    np.testing.assert_array_equal(X_blocks, X)
    x_before = X[100].copy()
    np.testing.assert_array_equal(
        ins.strapdown_step(X[100], gyro[101], accel[101], t[101] - t[100]), X[101]
    )
    np.testing.assert_array_equal(X[100], x_before)
    assert np.allclose(np.linalg.norm(X[:, ins.Q], axis=1), 1.0, atol=1e-14)
    assert not np.allclose(X[-1, ins.VN : ins.VD + 1], x0[ins.VN : ins.VD + 1])


def test_state_from_lays_out_the_state_vector():
    v_n = np.array([1.0, 2.0, 3.0])
    x = ins.state_from(0.7, -2.1, -40.0, v_n, 0.3, -0.4, 2.9)
    assert x.shape == (ins.N_STATE,)
    assert (x[ins.LAT], x[ins.LON], x[ins.H]) == (0.7, -2.1, -40.0)
    np.testing.assert_array_equal(x[ins.VN : ins.VD + 1], v_n)
    np.testing.assert_allclose(quat_to_euler(x[ins.Q]), [0.3, -0.4, 2.9], atol=1e-14)
    assert x[ins.QW] > 0.0


def test_body_rotation_turns_the_attitude_by_the_increment():
    """Away from Earth rate (zero frame rotation) q+ = q- * q(alpha) exactly."""
    q = ins.state_from(0.0, 0.0, 0.0, np.zeros(3), 0.2, 0.1, 0.3)[ins.Q]
    alpha = np.array([0.01, -0.02, 0.03])
    q_new = ins.attitude_update(q, alpha, np.zeros(3))
    conj = q * np.array([1.0, -1.0, -1.0, -1.0])
    np.testing.assert_allclose(quat_to_rotvec(quat_multiply(conj, q_new)), alpha, atol=1e-15)


def test_integrate_span_refuses_rows_outside_the_arrays():
    n = 5
    X = np.zeros((n, ins.N_STATE))
    with pytest.raises(IndexError):
        ins.integrate_span(X, 0, n, np.arange(n) * 0.01, np.zeros((n, 3)), np.zeros((n, 3)))


@pytest.mark.parametrize("d", [0.0, 1e-9, -3e-6, 2e-4, 9.99e-4, -1e-3, 0.3])
def test_shifted_latitude_sine_and_cosine_equal_the_functions(d):
    """The strapdown's angle-sum shift (series below 1e-3 rad, np.sin/np.cos beyond)."""
    lat = np.radians(-41.2)
    s, c = ins._sin_cos_shifted(np.sin(lat), np.cos(lat), d)
    assert abs(s - np.sin(lat + d)) < 4e-16
    assert abs(c - np.cos(lat + d)) < 4e-16


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-5, 5e-4, 9.99e-4, 1.001e-3, 0.0999, 0.1001, 0.5])
def test_small_angle_series_equal_the_closed_forms(angle):
    """rotvec_quat and mean_specific_force_n use series below 1e-3 and 0.1 rad: both sides
    of each switch give the closed forms to rounding."""
    from navfusion.rotation import rotvec_quat

    axis = np.array([0.48, -0.6, 0.64])
    rv = angle * axis
    q = np.array(rotvec_quat(rv))
    np.testing.assert_allclose(q, np.r_[np.cos(angle / 2), np.sin(angle / 2) * axis], atol=3e-16)
    # the body-turn coefficients through the map f -> C_bn_mean f with no frame rotation:
    # exact mean of R(alpha t) f over the interval, (I + c1 [a x] + c2 [a x]^2) f
    f = np.array([0.3, -0.2, -9.8])
    got = np.array(ins.mean_specific_force_n(np.eye(3), rv, np.zeros(3), f))
    a = angle
    # references free of cancellation: (1 - cos a) / a^2 = sinc(a/2)^2 / 2, and
    # (1 - sin(a)/a) / a^2 by five terms of its series below 0.1 rad
    c1 = 0.5 * np.sinc(a / 2 / np.pi) ** 2
    terms = [1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800]
    c2 = (
        sum(k * a ** (2 * i) for i, k in enumerate(terms))
        if a < 0.1
        else (1 - np.sin(a) / a) / a**2
    )
    axf = np.cross(rv, f)
    np.testing.assert_allclose(got, f + c1 * axf + c2 * np.cross(rv, axf), rtol=0, atol=1e-14)
