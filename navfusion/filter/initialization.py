"""The filter's initial state: from mission.toml [initial], or from what the streams give.

Without [initial] (mission format v1): position from the first GNSS fix, else the first
USBL fix, else the first navlog row, else the datum with a wide sigma; depth from the
depth stream (else the fix or navlog); roll and pitch by accelerometer levelling over the
configured time (Groves section 5.6.2: roll = atan2(-f_y, -f_z),
pitch = atan(f_x / sqrt(f_y^2 + f_z^2))); heading from the attitude stream, else the
navlog, else zero with a wide sigma; velocity from the navlog or the first DVL reading,
else zero. ``truth`` is never read.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navfusion.filter.config import FilterConfig
from navfusion.ins import state_from
from navfusion.rotation import euler_to_dcm
from navfusion.sensor_specs import load_sensor

NO_POSITION_SIGMA = 1000.0  # m: nothing in the mission says where the vehicle is


@dataclass
class InitialState:
    """Start epoch (IMU row k0), nominal state, one-sigma of position/velocity/attitude."""

    k0: int
    x_nav: np.ndarray
    sigma_position: np.ndarray  # (3,) m, NED
    sigma_velocity: np.ndarray  # (3,) m/s
    sigma_attitude: np.ndarray  # (3,) rad, about N, E, D
    source: dict  # what metrics.json reports

    @property
    def sigma(self) -> np.ndarray:
        return np.r_[self.sigma_position, self.sigma_velocity, self.sigma_attitude]


def levelling(accel: np.ndarray) -> tuple[float, float]:
    """Roll and pitch [rad] from the mean specific force of a stationary or steady vehicle."""
    f = accel.mean(axis=0)
    roll = np.arctan2(-f[1], -f[2])
    pitch = np.arctan2(f[0], np.hypot(f[1], f[2]))
    return float(roll), float(pitch)


def _first_valid(df, columns, t_min=-np.inf):
    """Index of the first row at or after t_min whose columns are all present, or None."""
    if df is None or not len(df):
        return None
    ok = np.isfinite(df[list(columns)].to_numpy(float)).all(axis=1) & (df["t"].to_numpy() >= t_min)
    hits = np.flatnonzero(ok)
    return int(hits[0]) if hits.size else None


def _nearest_valid(df, columns, t0):
    if df is None or not len(df):
        return None
    values = df[list(columns)].to_numpy(float)
    ok = np.isfinite(values).all(axis=1)
    if not ok.any():
        return None
    dist = np.where(ok, np.abs(df["t"].to_numpy() - t0), np.inf)
    return int(np.argmin(dist))


def from_initial(mission, t_imu: np.ndarray) -> InitialState:
    """The [initial] table of mission.toml, at the first IMU sample at or after its t."""
    ini = mission.settings.initial
    t0 = t_imu[0] if ini.t is None else ini.t
    k0 = min(int(np.searchsorted(t_imu, t0, side="left")), len(t_imu) - 1)
    h = mission.settings.datum.height - ini.depth
    x = state_from(
        np.radians(ini.lat),
        np.radians(ini.lon),
        h,
        np.asarray(ini.velocity, float),
        *np.radians([ini.roll, ini.pitch, ini.yaw]),
    )
    att = np.radians(np.asarray(ini.sigma_attitude, float))
    return InitialState(
        k0,
        x,
        np.full(3, ini.sigma_position),
        np.full(3, ini.sigma_velocity),
        att,
        {"source": "initial", "t": float(t_imu[k0])},
    )


def from_streams(
    mission, config: FilterConfig, t_imu: np.ndarray, accel: np.ndarray
) -> InitialState:
    """Initial state from the streams (see the module docstring for the order of sources)."""
    cfg = config.initialization
    settings = mission.settings
    datum_h = settings.datum.height
    position = None
    for name in ("gnss", "usbl", "navlog"):
        df = mission.get(name)
        i = _first_valid(df, ("t", "lat", "lon"), t_imu[0])
        if i is not None:
            row = df.iloc[i]
            if name == "navlog":
                sigma = cfg.sigma_position
            else:
                default = load_sensor("gnss").sigma_h_m if name == "gnss" else settings.usbl.sigma_h
                s = row.get("sigma_h", np.nan)
                sigma = float(s) if np.isfinite(s) and s > 0 else default
            position = (name, float(row["t"]), float(row["lat"]), float(row["lon"]), sigma)
            break
    if position is None:
        position = (
            "datum",
            float(t_imu[0]),
            settings.datum.lat,
            settings.datum.lon,
            NO_POSITION_SIGMA,
        )
    pos_source, t_fix, lat, lon, sigma_h = position
    k0 = min(int(np.searchsorted(t_imu, t_fix, side="left")), len(t_imu) - 1)
    t0 = float(t_imu[k0])

    depth_df = mission.get("depth")
    i = _nearest_valid(depth_df, ("depth",), t0)
    navlog = mission.get("navlog")
    if i is not None:
        depth, sigma_d, depth_source = (
            float(depth_df["depth"].iloc[i]),
            settings.depth.sigma,
            "depth",
        )
    elif pos_source == "navlog":
        depth, sigma_d, depth_source = float(navlog["depth"].iloc[0]), cfg.sigma_position, "navlog"
    else:
        depth, sigma_d, depth_source = 0.0, cfg.sigma_position, "surface"

    window = (t_imu >= t0) & (t_imu <= t0 + cfg.levelling_time)
    window[k0] = True
    roll, pitch = levelling(accel[window])

    yaw, sigma_yaw, heading_source = 0.0, np.radians(cfg.sigma_yaw_unknown), "none"
    for name in ("attitude", "navlog"):
        df = mission.get(name)
        i = _nearest_valid(df, ("yaw",), t0)
        if i is not None:
            yaw = float(df["yaw"].iloc[i])
            if name == "attitude":  # a compass: [heading] declination and offset apply
                yaw += mission.settings.heading.declination + mission.settings.heading.offset
            yaw, sigma_yaw, heading_source = np.radians(yaw), np.radians(cfg.sigma_yaw), name
            break

    C_bn = euler_to_dcm(roll, pitch, yaw)
    v_n, velocity_source = np.zeros(3), "none"
    sigma_v = cfg.sigma_velocity
    i = _nearest_valid(navlog, ("u", "v", "w"), t0)
    if i is not None:
        v_n, velocity_source = C_bn @ navlog[["u", "v", "w"]].iloc[i].to_numpy(float), "navlog"
    else:
        dvl = mission.get("dvl")
        i = _nearest_valid(dvl, ("vx", "vy", "vz"), t0)
        if i is not None and abs(dvl["t"].iloc[i] - t0) < 5.0:
            v_n, velocity_source = C_bn @ dvl[["vx", "vy", "vz"]].iloc[i].to_numpy(float), "dvl"

    x = state_from(np.radians(lat), np.radians(lon), datum_h - depth, v_n, roll, pitch, yaw)
    rp = np.radians(cfg.sigma_roll_pitch)
    source = {
        "source": "streams",
        "t": t0,
        "position": pos_source,
        "depth": depth_source,
        "roll_pitch": "levelling",
        "heading": heading_source,
        "velocity": velocity_source,
    }
    return InitialState(
        k0,
        x,
        np.array([sigma_h, sigma_h, sigma_d]),
        np.full(3, sigma_v),
        np.array([rp, rp, sigma_yaw]),
        source,
    )


def initialize(mission, config: FilterConfig, t_imu: np.ndarray, accel: np.ndarray) -> InitialState:
    """[initial] when mission.toml has it, else the streams."""
    if mission.settings.initial is not None:
        return from_initial(mission, t_imu)
    return from_streams(mission, config, t_imu, accel)
