"""WGS-84 Earth model: constants, radii of curvature, normal gravity, frame rates.

All functions are numba-compiled so the strapdown loop and the simulator can call
them from compiled code. Equation numbers refer to Groves, *Principles of GNSS,
Inertial, and Multisensor Integrated Navigation Systems*, 2nd ed. (2013).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# WGS-84 defining constants (Groves section 2.4.3, table 2.1)
A = 6378137.0  # equatorial radius R_0 [m]
F = 1.0 / 298.257223563  # flattening
B = A * (1.0 - F)  # polar radius R_P [m]
E2 = F * (2.0 - F)  # eccentricity squared
OMEGA_IE = 7.292115e-5  # Earth rotation rate [rad/s]
MU = 3.986004418e14  # gravitational constant [m^3/s^2]

# Somigliana normal gravity constants (Groves eq. 2.134)
G_EQUATOR = 9.7803253359  # [m/s^2]
SOMIGLIANA_K = 0.001931853


@njit(cache=True)
def radii_from_sin(s):
    """Meridian R_N and transverse R_E radii of curvature [m] from s = sin(lat) (Groves
    eqs. 2.105, 2.106), one square root for both."""
    den = 1.0 - E2 * s * s
    root = np.sqrt(den)
    return A * (1.0 - E2) / (den * root), A / root


@njit(cache=True)
def radii_of_curvature(lat: float) -> tuple[float, float]:
    """Meridian R_N and transverse R_E radii of curvature [m] (Groves eqs. 2.105, 2.106)."""
    return radii_from_sin(np.sin(lat))


@njit(cache=True)
def normal_gravity_sc(s, c, h):
    """normal_gravity from s = sin(lat) and c = cos(lat): the strapdown step has them."""
    s2 = s * s
    g0 = G_EQUATOR * (1.0 + SOMIGLIANA_K * s2) / np.sqrt(1.0 - E2 * s2)
    m = OMEGA_IE**2 * A**2 * B / MU
    g_down = g0 * (1.0 - 2.0 / A * (1.0 + F + m) * h + 3.0 * h * h / (A * A))
    g_north = -8.08e-9 * h * (2.0 * s * c)  # sin(2 lat)
    return (g_north, 0.0, g_down)


@njit(cache=True)
def normal_gravity(lat: float, h: float) -> tuple[float, float, float]:
    """Normal gravity g^n_b in NED [m/s^2] at latitude lat [rad], ellipsoidal height h [m].

    Somigliana surface gravity (Groves eq. 2.134) with the height correction
    of eq. 2.139, including its small north component. The tuple forms here
    (normal_gravity, earth_rate, transport_rate) allocate nothing; the strapdown step calls
    their ``_sc`` forms, which take sin and cos of the latitude it already has;
    gravity_n, omega_ie_n and omega_en_n are their array forms. Given arrays of lat and
    h, it returns arrays of g_north and g_down, element by element.
    """
    return normal_gravity_sc(np.sin(lat), np.cos(lat), h)


@njit(cache=True)
def gravity_n(lat: float, h: float) -> np.ndarray:
    """normal_gravity as an array."""
    return np.array(normal_gravity(lat, h))


@njit(cache=True)
def earth_rate_sc(s: float, c: float) -> tuple[float, float, float]:
    """earth_rate from s = sin(lat) and c = cos(lat)."""
    return (OMEGA_IE * c, 0.0, -OMEGA_IE * s)


@njit(cache=True)
def earth_rate(lat: float) -> tuple[float, float, float]:
    """Earth rotation rate resolved in NED, omega^n_ie [rad/s] (Groves eq. 5.41)."""
    return earth_rate_sc(np.sin(lat), np.cos(lat))


@njit(cache=True)
def omega_ie_n(lat: float) -> np.ndarray:
    """earth_rate as an array."""
    return np.array(earth_rate(lat))


@njit(cache=True)
def transport_rate_sc(s: float, c: float, h: float, v_n) -> tuple[float, float, float]:
    """transport_rate from s = sin(lat) and c = cos(lat)."""
    r_n, r_e = radii_from_sin(s)
    return (v_n[1] / (r_e + h), -v_n[0] / (r_n + h), -v_n[1] * (s / c) / (r_e + h))


@njit(cache=True)
def transport_rate(lat: float, h: float, v_n) -> tuple[float, float, float]:
    """Transport rate omega^n_en [rad/s] of the NED frame over the Earth (Groves eq. 5.44)."""
    return transport_rate_sc(np.sin(lat), np.cos(lat), h, v_n)


@njit(cache=True)
def omega_en_n(lat: float, h: float, v_n: np.ndarray) -> np.ndarray:
    """transport_rate as an array."""
    return np.array(transport_rate(lat, h, v_n))


@njit(cache=True)
def position_rates(lat: float, h: float, v_n: np.ndarray) -> tuple[float, float, float]:
    """Curvilinear position rates (dlat, dlon, dh)/dt from NED velocity (Groves eq. 2.111)."""
    r_n, r_e = radii_of_curvature(lat)
    dlat = v_n[0] / (r_n + h)
    dlon = v_n[1] / ((r_e + h) * np.cos(lat))
    dh = -v_n[2]
    return dlat, dlon, dh
