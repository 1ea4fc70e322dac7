"""DVL bottom-track aid: velocity over the seabed at the DVL, in body axes."""

from __future__ import annotations

import numpy as np
from numba import njit

from navfusion.aiding.base import DVL, Aid
from navfusion.earth import omega_ie_n
from navfusion.filter.states import VEL, StateLayout
from navfusion.rotation import quat_to_dcm, skew


class DvlAid(Aid):
    """z, the DVL reading in body axes, as the mission format defines the dvl stream.

    (Readers of instrument files apply ``[dvl] mounting`` when they write the stream; the
    filter never rotates it again.)

    Model (a Doppler log's body-frame velocity with its lever-arm term, plus the optional
    error states):
        z = (1 + k) (I - [mu x]) (C_bn^T v_n + omega_eb_b x l) + b,
        omega_eb_b = omega_ib_b - C_bn^T omega_ie_n,
    with k the scale-factor error, mu the small misalignment, b the velocity offset and l
    the lever arm from the centre of buoyancy to the DVL. Jacobians for dx = truth -
    estimate, u the bracket and G = (1 + k)(I - [mu x]):
        d/d dv_n = G C_bn^T,  d/d psi = G (C_bn^T [v_n x] + [l x] C_bn^T [omega_ie_n x]),
        d/d db_g = G [l x],  d/dk = (I - [mu x]) u,  d/d mu = (1 + k) [u x],  d/db = I.
    Readings faster than ``max_speed`` are refused as out_of_range.
    """

    stream = "dvl"
    dof = 3
    kind = DVL
    reacquire = VEL
    missing_reason = "no_lock"  # the contract: an empty velocity means no bottom lock

    def __init__(self, t, v_b, sigma: float, lever_arm, max_speed: float, layout: StateLayout):
        v_b = np.asarray(v_b, dtype=float)
        super().__init__(t, v_b, layout)
        self.pack(v_b, *np.asarray(lever_arm, dtype=float), sigma**2, max_speed)


def bottom_lock(dvl) -> np.ndarray:
    """The dvl stream's rows with bottom lock: a whole velocity (the contract's no-lock
    row is an empty one)."""
    return dvl[["vx", "vy", "vz"]].notna().all(axis=1).to_numpy()


@njit(cache=True)
def _bottom_track(z, x_nav, nominal, omega_ib_b, lever_b, lever_skew, n, i_scale, i_mis, i_bias):
    """Innovation and Jacobian of the bottom-track model of DvlAid (compiled: 5 Hz for hours)."""
    C_nb = quat_to_dcm(x_nav[6:10]).T.copy()
    v_n = x_nav[3:6].copy()
    w_ie = omega_ie_n(x_nav[0])
    omega_eb_b = omega_ib_b - C_nb @ w_ie
    u = C_nb @ v_n + np.cross(omega_eb_b, lever_b)
    scale = 1.0 + nominal[i_scale] if i_scale >= 0 else 1.0
    gain = np.eye(3)
    if i_mis >= 0:
        gain = gain - skew(nominal[i_mis : i_mis + 3].copy())
    gain = gain * scale
    H = np.zeros((3, n))
    H[:, 3:6] = gain @ C_nb
    H[:, 6:9] = gain @ (C_nb @ skew(v_n) + lever_skew @ C_nb @ skew(w_ie))
    H[:, 12:15] = gain @ lever_skew
    if i_scale >= 0:
        H[:, i_scale] = gain @ u / scale
    if i_mis >= 0:
        H[:, i_mis : i_mis + 3] = scale * skew(u)
    predicted = gain @ u
    if i_bias >= 0:
        predicted = predicted + nominal[i_bias : i_bias + 3]
        for a in range(3):
            H[a, i_bias + a] = 1.0
    return z - predicted, H
