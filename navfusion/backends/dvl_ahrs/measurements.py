"""The dead reckoning's measurements: depth readings fix ``down``, USBL and GNSS fixes the
horizontal position (and through it the DVL scale and the heading correction), each gated
by the chi-square gate of navfusion.filter.gating."""

from __future__ import annotations

import numpy as np
import pymap3d

from navfusion.aiding.gnss import surface_limit
from navfusion.backends.dvl_ahrs.model import N_STATES
from navfusion.filter.gating import Gate
from navfusion.sensor_specs import load_sensor


class Fixes:
    """Horizontal fixes of one stream as NED metres from the datum, with variances."""

    def __init__(self, name, frame, default_sigma, datum, max_depth=np.inf):
        self.stream = name
        self.t = frame["t"].to_numpy(float)
        lat, lon = frame["lat"].to_numpy(float), frame["lon"].to_numpy(float)
        self.missing = ~(np.isfinite(lat) & np.isfinite(lon))
        n, e, _ = pymap3d.geodetic2ned(lat, lon, datum[2], *datum)
        self.z = np.c_[n, e]
        sigma = frame["sigma_h"].to_numpy(float) if "sigma_h" in frame else np.full(len(frame), 0.0)
        sigma = np.where(np.isfinite(sigma) & (sigma > 0), sigma, default_sigma)
        self.variance = sigma**2
        self.max_depth = max_depth
        self.H = np.zeros((2, N_STATES))
        self.H[0, 0] = self.H[1, 1] = 1.0

    def measure(self, i, x):
        if x[2] > self.max_depth:
            return "submerged"
        return self.z[i] - x[:2], self.H, np.eye(2) * self.variance[i]


class Depths:
    def __init__(self, name, frame, sigma):
        self.stream = name
        self.t = frame["t"].to_numpy(float)
        self.z = frame["depth"].to_numpy(float)
        self.missing = ~np.isfinite(self.z)
        self.R = np.array([[sigma**2]])
        self.H = np.zeros((1, N_STATES))
        self.H[0, 2] = 1.0

    def measure(self, i, x):
        return np.array([self.z[i] - x[2]]), self.H, self.R


def aid_sources(mission, cfg, datum, depth_src):
    """The measurement sources (depth, USBL, GNSS) the configuration switches on, and
    their gates."""
    settings = mission.settings
    sources, gates = [], []
    if depth_src is not None and cfg.aiding.depth is not None:
        name, frame = depth_src
        g = cfg.aiding.depth.gate
        sources.append(Depths(name, frame, settings.depth.sigma))
        gates.append(Gate(g.probability, 1, g.reacquire_after, g.reacquire_outage))
    for name, aid_cfg in (("usbl", cfg.aiding.usbl), ("gnss", cfg.aiding.gnss)):
        frame = mission.get(name)
        if frame is None or not len(frame) or aid_cfg is None:
            continue
        if name == "usbl":
            fixes = Fixes(name, frame, settings.usbl.sigma_h, datum)
        else:
            stated = settings.gnss.sigma_h
            default = stated if stated is not None else load_sensor("gnss").sigma_h_m
            # without a depth reading the depth is the DVL's vertical velocity integrated,
            # which drifts (a boat's ADCP): not a reason to refuse a fix (gnss.surface_limit)
            limit = surface_limit(depth_src is not None, aid_cfg.max_depth)
            fixes = Fixes(name, frame, default, datum, limit)
        sources.append(fixes)
        gate = aid_cfg.gate
        gates.append(Gate(gate.probability, 2, gate.reacquire_after, gate.reacquire_outage))
    return sources, gates


def measurement_queue(sources, accounts, t0, t_end, shared) -> np.ndarray:
    """(t, source, row) of every usable measurement in the span, sorted by time; missing
    and out-of-span rows are counted (a navlog that is the attitude source is accounted
    by its attitude)."""
    parts = [np.empty((0, 3))]
    for s, src in enumerate(sources):
        inside = (src.t >= t0) & (src.t <= t_end)
        if src.stream != shared:
            accounts[src.stream].refuse("missing_value", int((src.missing & inside).sum()))
            accounts[src.stream].outside_span = int((~inside).sum())
        rows = np.flatnonzero(~src.missing & inside)
        parts.append(np.c_[src.t[rows], np.full(rows.size, s), rows])
    queue = np.concatenate(parts)
    return queue[np.lexsort((queue[:, 1], queue[:, 0]))]
