"""Hull physics shared by the estimator and the simulator: added mass of a slender body of
revolution and the hull profile the strip integrals run over.

The added mass is that of the prolate spheroid of the hull's length and diameter, from
Lamb's k-factors in closed form (Lamb 1932, Hydrodynamics sec. 373; Fossen 2011 ch. 6,
after Imlay 1961). The profile is an elliptical nose, a cylinder and a parabolic tail cone
(Prestero 2001's Myring-type REMUS profile in its simplest form).
"""

from __future__ import annotations

import numpy as np

RHO_SEA = 1025.0  # kg/m^3


def lamb_k_factors(length: float, diameter: float) -> tuple[float, float, float]:
    """Lamb's k-factors (k1 axial, k2 lateral, k' rotational) of the prolate spheroid with
    semi-axes a = L/2, b = D/2 (Lamb 1932 sec. 373; Fossen 2011 eqs. 6.90-6.96).

    With e = sqrt(1 - (b/a)^2):
    alpha0 = 2 (1 - e^2) / e^3 (ln((1+e)/(1-e)) / 2 - e),
    beta0 = 1 / e^2 - (1 - e^2) / (2 e^3) ln((1+e)/(1-e)),
    k1 = alpha0 / (2 - alpha0), k2 = beta0 / (2 - beta0),
    k' = e^4 (beta0 - alpha0) / ((2 - e^2) (2 e^2 - (2 - e^2)(beta0 - alpha0))).

    Parameters
    ----------
    length, diameter : float
        Hull length and maximum diameter [m], length > diameter.

    Returns
    -------
    (k1, k2, k_rot) : tuple of float
    """
    a, b = 0.5 * length, 0.5 * diameter
    if not a > b > 0.0:
        raise ValueError("a prolate spheroid needs length > diameter > 0")
    e = np.sqrt(1.0 - (b / a) ** 2)
    ln = np.log((1 + e) / (1 - e))
    alpha0 = 2 * (1 - e**2) / e**3 * (0.5 * ln - e)
    beta0 = 1 / e**2 - (1 - e**2) / (2 * e**3) * ln
    k1 = alpha0 / (2 - alpha0)
    k2 = beta0 / (2 - beta0)
    k_rot = e**4 * (beta0 - alpha0) / ((2 - e**2) * (2 * e**2 - (2 - e**2) * (beta0 - alpha0)))
    return float(k1), float(k2), float(k_rot)


def spheroid_added_mass(length: float, diameter: float, rho: float = RHO_SEA) -> dict[str, float]:
    """Added mass of the prolate spheroid a = L/2, b = D/2 (Fossen 2011 ch. 6, Imlay 1961).

    X_udot = -k1 m_s, Y_vdot = Z_wdot = -k2 m_s, M_qdot = N_rdot = -k' I_s with the
    displaced mass m_s = 4/3 pi rho a b^2 and its pitch inertia I_s = m_s (a^2 + b^2) / 5
    (``lamb_k_factors``); Fossen's sign convention (negative).

    Parameters
    ----------
    length, diameter : float
        [m]
    rho : float
        Water density [kg/m^3].

    Returns
    -------
    dict
        X_udot, Y_vdot, Z_wdot [kg], M_qdot, N_rdot [kg m^2].
    """
    a, b = 0.5 * length, 0.5 * diameter
    k1, k2, k_rot = lamb_k_factors(length, diameter)
    m_s = 4.0 / 3.0 * np.pi * rho * a * b**2
    i_s = m_s * (a**2 + b**2) / 5.0
    return {
        "X_udot": -k1 * m_s,
        "Y_vdot": -k2 * m_s,
        "Z_wdot": -k2 * m_s,
        "M_qdot": -k_rot * i_s,
        "N_rdot": -k_rot * i_s,
    }


def hull_radius(
    s,
    length: float,
    diameter: float,
    nose_length: float,
    tail_length: float,
    tail_end_diameter: float,
) -> np.ndarray:
    """Hull radius [m] at distance s [m] from the nose: ellipse, cylinder, parabolic tail.

    Parameters
    ----------
    s : array_like
        Stations [m] from the nose, 0..length.
    length, diameter, nose_length, tail_length, tail_end_diameter : float
        Profile dimensions [m].

    Returns
    -------
    numpy.ndarray
        Radius at each station.
    """
    s = np.asarray(s, dtype=float)
    r, r_end = 0.5 * diameter, 0.5 * tail_end_diameter
    out = np.full_like(s, r)
    nose = s < nose_length
    out[nose] = r * np.sqrt(np.clip(1 - ((nose_length - s[nose]) / nose_length) ** 2, 0, 1))
    s_t = length - tail_length
    tail = s > s_t
    out[tail] = r - (r - r_end) * ((s[tail] - s_t) / tail_length) ** 2
    return out


def helmbold_lift_slope(span: float, chord: float) -> float:
    """Lift slope [1/rad] of one fin on the hull: Helmbold's low-aspect-ratio formula
    2 pi A / (2 + sqrt(A^2 + 4)) with the effective aspect ratio A = 2 span / chord (the
    hull reflects the fin; Hoerner 1985, Prestero 2001).

    Parameters
    ----------
    span, chord : float
        Fin span root to tip and chord [m].

    Returns
    -------
    float
    """
    ar = 2.0 * span / chord
    return float(2 * np.pi * ar / (2.0 + np.sqrt(ar**2 + 4.0)))
