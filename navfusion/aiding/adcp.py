"""ADCP water-track aid: the resolved bins of one ensemble as one vector measurement."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from numba import njit
from pydantic import Field

from navfusion.aiding.base import OK, Aid, AidConfig, Positive, accepted
from navfusion.ins import Q
from navfusion.linalg import compress_measurement
from navfusion.rotation import quat_to_dcm
from navfusion.states import AUG_CURRENT, ProfileGrid, StateLayout, current_terms, grid_args

KIND = 3  # the kind code of this aid's model (navfusion.aiding.kernels.measure)


class AdcpAidConfig(AidConfig):
    """ADCP water track: the bins of one ensemble as one vector measurement.

    ``sigma`` [m/s] per bin and axis, used when mission.toml [adcp] gives none; bins
    nearer than ``min_range`` [m] (at least the mission's blanking distance) are not used;
    of the rest, every ``stride``-th bin up to ``max_bins`` per ensemble, from
    ``directions``. ``map_within_lock`` [s]: while the DVL had a bottom-track sample
    accepted within this time, an ensemble updates the current states only and leaves the
    navigation states as they are (a Schmidt consider update, navfusion.filter.eskf.
    consider): with bottom lock the velocity is the DVL's, and the ADCP's part is to map
    the water for when lock is lost; 0 lets every ensemble update everything.
    """

    sigma: Positive = 0.05
    map_within_lock: Annotated[float, Field(ge=0)] = 0.0
    min_range: Annotated[float, Field(ge=0)] = 0.0
    stride: Annotated[int, Field(ge=1)] = 1
    max_bins: Annotated[int, Field(ge=1)] = 30
    directions: tuple[Literal["down", "up"], ...] = ("down", "up")


@njit(cache=True, inline="always")  # inlined: kernels.measure compiles as one function
def measurement_model(start, count, items, params, layout_idx, augmented, top, thickness, dt,
                      x_nav, nominal, omega_ib_b, compress):  # fmt: skip
    """The water-track model of AdcpAid (its docstring) over the ensemble's ``count`` bins,
    with the signature of navfusion.aiding.kernels.measure. With ``compress`` the ensemble
    comes compressed (navfusion.linalg.compress_measurement) and ``residual`` is the NIS
    it set aside."""
    bins = items[start : start + count]
    nu, H = _water_track(bins[:, :3].copy(), bins[:, 3].copy(), x_nav, nominal, dt,
                         params[1], augmented, top, thickness)  # fmt: skip
    if not compress:
        return accepted(nu, H, np.eye(3 * count) * params[0])
    nu_c, H_c, R_c, residual = compress_measurement(nu, H, np.full(3 * count, params[0]))
    return OK, nu_c, H_c, R_c, residual, float(nu @ nu)


class AdcpAid(Aid):
    """z_k = water velocity relative to the vehicle in body axes, bin k of an ensemble.

    Model (the adcp stream of the mission format): z_k = C_bn^T (c(d_k) - v_n), bin depth
    d_k = d_vehicle +/- range_k (down/up), c(d) the current model of
    navfusion.states.current_at. With C_bn,true^T = C_bn^T (I - [psi x]) and
    u_k = c(d_k) - v_n the Jacobians for dx = truth - estimate are
        d/d dv_n = -C^T,  d/d psi = C^T [u_k x],  d/d(current, layers) = C^T dc/dx,
        d/d dD = C^T dc/dd (the bins move with the vehicle's depth).
    All resolved, selected bins of one ensemble form one update of 3 m rows, gated on the
    chi-square quantile of its own 3 m dof. One aid row is one
    ensemble; ``samples`` says how many stream rows (bins) it stands for.
    """

    stream = "adcp"
    kind = KIND
    model = staticmethod(measurement_model)

    def __init__(self, df, sigma: float, min_range: float, stride: int, max_bins: int,
                 directions, datum_height: float, layout: StateLayout,
                 grid: ProfileGrid | None, map_within_lock: float = 0.0):  # fmt: skip
        vel = df[["vx", "vy", "vz"]].to_numpy(float)
        t_bin = df["t"].to_numpy(float)
        # vectorized comparisons on the (arrow) string column; to_numpy(str) costs 50x more
        down = (df["direction"] == "down").to_numpy(bool)
        up = (df["direction"] == "up").to_numpy(bool)
        sign = np.select([down, up], [1.0, -1.0], np.nan)
        rng = df["range"].to_numpy(float)
        bin_no = df["bin"].to_numpy(np.int64)
        resolved = np.isfinite(vel).all(axis=1)
        wanted = df["direction"].isin(list(directions)).to_numpy(bool) & (rng >= min_range)
        wanted &= (bin_no - bin_no.min()) % stride == 0
        t, ensemble = np.unique(t_bin, return_inverse=True)
        use = resolved & wanted
        # at most max_bins per direction and ensemble, nearest first
        cand = np.flatnonzero(use)
        order = cand[np.lexsort((rng[cand], ensemble[cand]))]
        rank = np.arange(order.size) - np.searchsorted(ensemble[order], ensemble[order])
        use[order[rank >= max_bins * len(directions)]] = False
        idx = np.flatnonzero(use)
        starts = np.searchsorted(ensemble[idx], np.arange(len(t)))
        counts = np.diff(np.r_[starts, idx.size])
        values = np.where(counts > 0, 0.0, np.nan)[:, None]
        super().__init__(t, values, layout)
        # an ensemble without a used bin stands for its unresolved bins (missing_value)
        self.samples = np.where(counts > 0, counts, np.bincount(ensemble, ~resolved, len(t)))
        self.samples = self.samples.astype(np.int64)
        self.extra_refusals = {
            "missing_value": int((~resolved).sum() - self.samples[counts == 0].sum()),
            "not_selected": int((resolved & ~use).sum()),
        }
        bins = np.c_[vel[idx], (sign * rng)[idx]]
        self.pack(bins, sigma**2, datum_height, spans=np.c_[starts, counts])
        self.grid_args = grid_args(grid)
        self.reacquire = layout.profile if layout.current_profile >= 0 else slice(3, 6)
        self.dof = 3
        self.map_within_lock = map_within_lock

    def row_dof(self, rows: np.ndarray) -> np.ndarray:
        """3 per bin of each ensemble."""
        return 3 * self.spans[rows, 1]

    def compute(self, i, dt, x_nav, nominal, omega_ib_b):
        self.dof = int(self.row_dof(np.array([i]))[0])
        return super().compute(i, dt, x_nav, nominal, omega_ib_b)


def build(mission, config: AdcpAidConfig, context) -> AdcpAid:
    """Per-bin sigma from mission.toml [adcp] sigma, else the table's; bins from the
    blanking distance (or ``min_range`` beyond it) on."""
    s = mission.settings
    stated = s.adcp.sigma
    sigma = (stated if stated is not None else config.sigma) * config.sigma_scale
    return AdcpAid(
        mission.get("adcp"), sigma, max(config.min_range, s.adcp.blanking), config.stride,
        config.max_bins, config.directions, s.datum.height, context.layout, context.grid,
        config.map_within_lock,
    )  # fmt: skip


@njit(cache=True)
def _water_track(vel_b, offset, x_nav, nominal, dt, datum_height, augmented, top, thickness):
    """Innovations (3 m,) and Jacobian (3 m, n) of the AdcpAid model for m bins (compiled:
    an ensemble of 60 bins every second for hours). Written out element by element over
    the few columns each bin touches (navfusion.states.current_terms: the
    current's three, the layers' four): 3 x 3 temporaries, and sweeps over all n columns
    per bin, cost several times the arithmetic."""
    m = vel_b.shape[0]
    n = nominal.shape[0]
    C_bn = quat_to_dcm(x_nav[Q])  # rows of C_nb are its columns
    depth = datum_height - x_nav[2] + x_nav[5] * dt
    i_cur = augmented[AUG_CURRENT]
    nu = np.empty(3 * m)
    H = np.zeros((3 * m, n))
    for k in range(m):
        c_n, c_e, c_d, dn, de, k0, f = current_terms(nominal, augmented, top, thickness,
                                                     depth + offset[k])  # fmt: skip
        u0, u1, u2 = c_n - x_nav[3], c_e - x_nav[4], c_d - x_nav[5]
        for i in range(3):
            r = 3 * k + i
            c0, c1, c2 = C_bn[0, i], C_bn[1, i], C_bn[2, i]  # row i of C_nb
            nu[r] = vel_b[k, i] - (c0 * u0 + c1 * u1 + c2 * u2)
            if i_cur >= 0:
                H[r, i_cur] = c0
                H[r, i_cur + 1] = c1
                H[r, i_cur + 2] = c2
            if k0 >= 0:
                H[r, k0] = c0 * (1.0 - f)
                H[r, k0 + 1] = c1 * (1.0 - f)
                H[r, k0 + 2] = c0 * f
                H[r, k0 + 3] = c1 * f
            H[r, 3] = -c0
            H[r, 4] = -c1
            H[r, 5] = -c2
            # row i of C_nb [u x]
            H[r, 6] = c1 * u2 - c2 * u1
            H[r, 7] = c2 * u0 - c0 * u2
            H[r, 8] = c0 * u1 - c1 * u0
            H[r, 2] = c0 * dn + c1 * de
    return nu, H
