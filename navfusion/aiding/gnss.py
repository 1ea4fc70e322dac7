"""GNSS fix aid, used while the vehicle is at the surface."""

from __future__ import annotations

import numpy as np

from navfusion.aiding.base import AidConfig, Positive
from navfusion.aiding.position_fix import PositionFixAid, sigma_column
from navfusion.sensor_specs import load_sensor
from navfusion.states import StateLayout


class GnssAidConfig(AidConfig):
    """Surface GNSS; fixes while the estimated depth exceeds ``max_depth`` [m] are refused."""

    max_depth: Positive = 1.0


def surface_limit(depth_measured: bool, max_depth: float) -> float:
    """The depth [m] past which a GNSS fix is refused ``submerged``: ``max_depth`` where a
    depth stream measures the depth, else none (inf). A receiver has no fix under water,
    and without a depth reading the estimated depth is the DVL's (or the INS's) vertical
    velocity integrated, which drifts: on a boat-mounted ADCP it would refuse good fixes."""
    return max_depth if depth_measured else float("inf")


class GnssAid(PositionFixAid):
    """A surface GNSS fix; refused as ``submerged`` when the estimated depth exceeds max_depth."""

    stream = "gnss"

    def __init__(
        self,
        t,
        lat_deg,
        lon_deg,
        sigma_h,
        default_sigma: float,
        max_depth: float,
        datum_height: float,
        layout: StateLayout,
    ):
        super().__init__(t, lat_deg, lon_deg, sigma_h, default_sigma, layout, max_depth,
                         datum_height)  # fmt: skip


def _depth_measured(mission) -> bool:
    """The mission has depth readings for the depth aid (navfusion.aiding.depth)."""
    frame = mission.get("depth")
    return frame is not None and bool(np.isfinite(frame["depth"].to_numpy(float)).any())


def build(mission, config: GnssAidConfig, context) -> GnssAid:
    """Each fix's sigma_h, else mission.toml [gnss] sigma_h, else the catalogue's GNSS."""
    df, s = mission.get("gnss"), mission.settings
    stated = s.gnss.sigma_h
    default = stated if stated is not None else load_sensor("gnss").sigma_h_m
    return GnssAid(df["t"], df["lat"], df["lon"], sigma_column(df, config.sigma_scale),
                   default * config.sigma_scale, surface_limit(_depth_measured(mission),
                                                               config.max_depth), s.datum.height,
                   context.layout)  # fmt: skip
