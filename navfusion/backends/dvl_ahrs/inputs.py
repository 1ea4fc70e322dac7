"""The dead reckoning's velocity inputs: the logged attitude, the DVL's bottom track and,
across bottom-lock gaps, the ADCP's water-profile track (profile).

Velocity over ground in NED is the bottom-track velocity rotated by the attitude the
vehicle logged (PD0 heading/pitch/roll, else the navlog's): v_n = C_bn(roll, pitch, yaw) v_b
(C_bn: Groves 2nd ed. eq. 2.22, Fossen eq. 2.18; Doppler dead reckoning: Groves section
6.5). docs/dead-reckoning.md gives the bottom-lock gap rule and the accounting.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from navfusion.backends.dvl_ahrs.config import DvlAhrsConfig
from navfusion.backends.dvl_ahrs.profile import NEAREST, PROFILE, UNKNOWN, profile_track
from navfusion.errors import MissionError
from navfusion.io import Mission
from navfusion.rotation import euler_to_dcm_rows

MAX_BIN_RANGE = 1000.0  # m; an ADCP bin farther (or a range not >= 0) is refused out_of_range
JOIN_FACTOR = 1.5  # consecutive valid pings closer than this x the median ping interval are joined
ATTITUDE = ("roll", "pitch", "yaw")
VELOCITY = ("vx", "vy", "vz")


class Attitude:
    """The attitude series (radians, yaw unwrapped) and its interpolation at other times."""

    def __init__(self, frame: pd.DataFrame, stream: str):
        self.stream = stream
        self.t_all = frame["t"].to_numpy(float)
        values = frame[list(ATTITUDE)].to_numpy(float)
        self.missing = ~np.isfinite(values).all(axis=1)
        self.t = self.t_all[~self.missing]
        rad = np.radians(values[~self.missing])
        self.roll, self.pitch = rad[:, 0], rad[:, 1]
        self.yaw = np.unwrap(rad[:, 2])  # across +-180 deg before any interpolation

    def covered(self, t: np.ndarray, max_gap: float) -> np.ndarray:
        """True where both neighbouring samples exist within max_gap of t."""
        if self.t.size == 0:
            return np.zeros(t.shape, bool)
        k = np.searchsorted(self.t, t, side="right")
        before = np.where(k > 0, t - self.t[np.maximum(k - 1, 0)], np.inf)
        after = np.where(k < self.t.size, self.t[np.minimum(k, self.t.size - 1)] - t, np.inf)
        exact = before == 0.0
        return exact | ((before <= max_gap) & (after <= max_gap))

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Roll, pitch and (unwrapped) yaw [rad] interpolated linearly at t."""
        return tuple(np.interp(t, self.t, a) for a in (self.roll, self.pitch, self.yaw))


def attitude_source(mission: Mission) -> Attitude:
    """The attitude stream, its yaw turned by mission.toml [heading] declination and offset
    (true = logged + declination + offset, as the inertial filters' attitude aid reads
    it), else the navlog's roll, pitch and yaw (the vehicle's own navigation: true)."""
    for name in ("attitude", "navlog"):
        frame = mission.get(name)
        if frame is not None and len(frame):
            att = Attitude(frame, name)
            if name == "attitude":
                h = mission.settings.heading
                att.yaw = att.yaw + np.radians(h.declination + h.offset)
            return att
    raise MissionError(
        mission.path or "mission", "the dvl-ahrs filter needs an attitude or a navlog stream"
    )


def depth_source(mission: Mission) -> tuple[str, pd.DataFrame] | None:
    """(name, table) of the depth stream, else the navlog; None without either."""
    for name in ("depth", "navlog"):
        frame = mission.get(name)
        if frame is not None and len(frame):
            return name, frame
    return None


def dvl_status(dvl: pd.DataFrame, att: Attitude, cfg: DvlAhrsConfig) -> np.ndarray:
    """Reason per DVL row, '' when usable (before the span is known)."""
    v_b = dvl[list(VELOCITY)].to_numpy(float)
    finite = np.isfinite(v_b)
    status = np.full(len(dvl), "", dtype=object)
    status[~finite.all(axis=1)] = "missing_value"
    status[~finite.any(axis=1)] = "no_lock"  # the contract: empty velocity is no bottom lock
    with np.errstate(invalid="ignore"):
        fast = np.linalg.norm(v_b, axis=1) > cfg.dvl.max_speed
    status[(status == "") & fast] = "out_of_range"
    covered = att.covered(dvl["t"].to_numpy(float), cfg.attitude.max_gap)
    status[(status == "") & ~covered] = "no_attitude"
    return status


def bottom_lock(dvl, status, att, cfg, t0, t_end, accounts):
    """Times and NED velocities (C_bn v_b at the interpolated attitude) of the pings used,
    which of them join the next linearly, the median ping interval; counts the dvl and
    attitude rows."""
    t_dvl = dvl["t"].to_numpy(float)
    inside = (t_dvl >= t0) & (t_dvl <= t_end)
    acc = accounts["dvl"]
    acc.outside_span = int((~inside).sum())
    for reason in ("no_lock", "missing_value", "out_of_range", "no_attitude"):
        acc.refuse(reason, int((inside & (status == reason)).sum()))
    lock = (status == "") & inside
    acc.used = int(lock.sum())
    t_lock = t_dvl[lock]
    roll, pitch, yaw = att.at(t_lock)
    v_b = dvl[list(VELOCITY)].to_numpy(float)[lock]
    v_lock_n = np.einsum("nij,nj->ni", euler_to_dcm_rows(roll, pitch, yaw), v_b)
    dt_ping = float(np.median(np.diff(t_dvl))) if len(t_dvl) > 1 else 1.0
    joined = np.r_[np.diff(t_lock) <= JOIN_FACTOR * dt_ping, False]

    a_acc = accounts[att.stream]
    slack = cfg.attitude.max_gap  # samples just outside still serve the first/last ping
    att_inside = (att.t_all >= t0 - slack) & (att.t_all <= t_end + slack)
    a_acc.refuse("missing_value", int((att.missing & att_inside).sum()))
    a_acc.outside_span = int((~att_inside).sum())
    a_acc.used = int((~att.missing & att_inside).sum())
    return t_lock, v_lock_n, joined, dt_ping


@dataclass
class WaterTrack:
    """Water-track pings across bottom-lock gaps: times, NED velocities over ground, the
    start of the gap each lies in (the last bottom-locked ensemble before it, or the run's
    start), the one-sigma per axis of each velocity's error from the current profile
    (profile.profile_track), the ADCP's median ensemble interval, and what the profile
    did: ensembles on the profile, on the nearest known layer and on an unknown current,
    and the layers chained into it across gaps."""

    t: np.ndarray
    v_n: np.ndarray
    t_current: np.ndarray
    sigma_current: np.ndarray
    dt: float
    counts: dict


def vehicle_depth(mission, t: np.ndarray) -> np.ndarray:
    """The vehicle's depth [m] at t, interpolated from the depth stream (else the navlog's
    depth); zeros without either (the profile then hangs from the vehicle)."""
    source = depth_source(mission)
    if source is not None:
        d = source[1][["t", "depth"]].dropna()
        if len(d):
            return np.interp(t, d["t"].to_numpy(float), d["depth"].to_numpy(float))
    return np.zeros(t.shape)


def water_track(mission, att, t_lock, v_lock_n, dt_ping, cfg, t0, t_end, accounts):
    """Velocity over ground from the ADCP's water profile where the DVL has no bottom lock.

    Every resolved bin of either head gives the water's velocity relative to the vehicle,
    w_b, rotated by the logged attitude to w_n = C_bn w_b, at the bin's depth
    d = d_vehicle + s r cos(roll) cos(pitch) (r the bin's range along the transducer's
    axis, s = +1 down, -1 up; d_vehicle from the depth stream), in layer floor(d / h),
    h = ``layer_thickness``. An ensemble within a bottom-track ping interval measures the
    current over ground c_n = v_bt_n + w_n in its layers; across a gap the layers already
    known give v_n = c_n - w_n, and the gap's bins extend the profile to new layers
    (water-profile navigation: Stanway 2010; Medagoda et al. 2016; the recursion and its
    sigmas in navfusion.backends.dvl_ahrs.profile). Bins above the surface (d < 0) are
    refused ``above_surface``, a range not within [0, MAX_BIN_RANGE] ``out_of_range``.
    Returns None, the adcp left not_fused, without an adcp stream, with the water track
    disabled, with fewer than two ensembles or where no ensemble lies outside bottom lock;
    else counts the adcp rows.
    """
    wt = cfg.water_track
    adcp = mission.get("adcp")
    if adcp is None or not len(adcp) or not wt.enabled:
        return None
    t_rows = adcp["t"].to_numpy(float)
    inside = (t_rows >= t0) & (t_rows <= t_end)
    w_b = adcp[list(VELOCITY)].to_numpy(float)
    resolved = inside & np.isfinite(w_b).all(axis=1)
    r = adcp["range"].to_numpy(float)
    with np.errstate(invalid="ignore"):
        valid = resolved & (r >= 0.0) & (r <= MAX_BIN_RANGE)
    covered = valid & att.covered(t_rows, cfg.attitude.max_gap)
    roll, pitch, yaw = att.at(t_rows[covered])
    down = np.where(adcp["direction"].to_numpy()[covered] == "down", 1.0, -1.0)
    tilt = np.cos(roll) * np.cos(pitch)
    d_bin = vehicle_depth(mission, t_rows[covered]) + down * r[covered] * tilt
    wet = d_bin >= 0.0
    rows = np.flatnonzero(covered)[wet]
    t_r = t_rows[rows]
    order = np.argsort(t_r, kind="stable")
    rows, t_r = rows[order], t_r[order]
    t_e, first = np.unique(t_r, return_index=True)
    if t_e.size < 2:  # no ensemble interval: the adcp stays not_fused
        return None
    dt = float(np.median(np.diff(t_e)))
    C_bn = euler_to_dcm_rows(roll[wet][order], pitch[wet][order], yaw[wet][order])
    w_n = np.einsum("nij,nj->ni", C_bn, w_b[rows])
    locked = np.zeros(t_e.size, bool)
    v_bt = np.zeros((t_e.size, 3))
    if t_lock.size:
        k = np.searchsorted(t_lock, t_e)
        gap_before = np.abs(t_e - t_lock[np.clip(k - 1, 0, t_lock.size - 1)])
        gap_after = np.abs(t_lock[np.clip(k, 0, t_lock.size - 1)] - t_e)
        locked = np.minimum(gap_before, gap_after) <= max(dt, JOIN_FACTOR * dt_ping)
        v_bt = np.column_stack([np.interp(t_e, t_lock, v_lock_n[:, c]) for c in range(3)])
    use = ~locked
    if not use.any():  # bottom lock throughout: nothing for the water track to carry
        return None
    h = wt.layer_thickness
    layer = np.floor(d_bin[wet][order] / h).astype(np.int64)
    layer -= layer.min()
    sigma_bin = mission.settings.adcp.sigma or wt.bin_sigma
    v_n, sigma, kind, chained = profile_track(
        t_e, np.r_[first, t_r.size].astype(np.int64), layer, w_n, locked, v_bt,
        int(layer.max()) + 1, mission.settings.dvl.sigma**2, sigma_bin**2,
        (wt.current_random_walk / 60.0) ** 2, wt.current_sigma**2, wt.shear_sigma**2, h,
        wt.unknown_current_sigma**2,
    )  # fmt: skip
    last = np.maximum.accumulate(np.where(locked, np.arange(t_e.size), -1))
    t_current = np.where(last >= 0, t_e[np.maximum(last, 0)], t0)
    acc = accounts["adcp"]
    acc.outside_span = int((~inside).sum())
    acc.refuse("missing_value", int((inside & ~resolved).sum()))
    acc.refuse("out_of_range", int((resolved & ~valid).sum()))
    acc.refuse("no_attitude", int((valid & ~covered).sum()))
    acc.refuse("above_surface", int((~wet).sum()))
    acc.used = int(rows.size)
    counts = {
        "profile": int((kind == PROFILE).sum()),
        "nearest_layer": int((kind == NEAREST).sum()),
        "unknown_current": int((kind[use] == UNKNOWN).sum()),
        "layers_chained": int(chained.sum()),
    }
    return WaterTrack(t_e[use], v_n[use], t_current[use], sigma[use], dt, counts)


@dataclass
class Pings:
    """The velocity pings the dead reckoning integrates, in time order: bottom track and,
    across bottom-lock gaps, water track. ``joined`` marks a ping whose velocity runs
    linearly into its successor's; ``water`` the water-track pings, which lie in the gap
    that began at ``t_current`` and carry a current error of one-sigma ``sigma_current``
    (NaN and 0 for bottom track); ``dt_ping`` is the DVL's median ping interval and
    ``profile`` WaterTrack.counts (empty without a water track)."""

    t: np.ndarray
    v_n: np.ndarray
    joined: np.ndarray
    water: np.ndarray
    t_current: np.ndarray
    sigma_current: np.ndarray
    dt_ping: float
    profile: dict


def velocity_pings(mission, dvl, status, att, cfg, t0, t_end, accounts) -> Pings:
    """The bottom-track pings (bottom_lock) with the water track's (water_track) between
    them; counts the dvl, attitude and adcp rows."""
    t_lock, v_lock_n, joined, dt_ping = bottom_lock(dvl, status, att, cfg, t0, t_end, accounts)
    n = t_lock.size
    water = water_track(mission, att, t_lock, v_lock_n, dt_ping, cfg, t0, t_end, accounts)
    if water is None:
        return Pings(t_lock, v_lock_n, joined, np.zeros(n, bool), np.full(n, np.nan),
                     np.zeros(n), dt_ping, {})  # fmt: skip
    # each ping joins its successor within JOIN_FACTOR of its own instrument's interval
    order = np.argsort(np.r_[t_lock, water.t], kind="stable")
    is_water = np.r_[np.zeros(n, bool), np.ones(water.t.size, bool)][order]
    t = np.r_[t_lock, water.t][order]
    interval = np.where(is_water[:-1] | is_water[1:], water.dt, dt_ping)
    return Pings(
        t, np.vstack([v_lock_n, water.v_n])[order],
        np.r_[np.diff(t) <= JOIN_FACTOR * interval, False], is_water,
        np.r_[np.full(n, np.nan), water.t_current][order],
        np.r_[np.zeros(n), water.sigma_current][order], dt_ping, water.counts,
    )  # fmt: skip
