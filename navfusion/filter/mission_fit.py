"""Fit a filter configuration to the mission it runs on, where that changes no estimate.

The current profile spans the water column the configuration allows (``full``: 0-1050 m).
Layers the mission never reaches (no vehicle depth and no ADCP bin inside their
interpolation span) are never observed and, starting uncorrelated, never become
correlated with anything: they cost a share of every covariance product and change
nothing. ``fit_to_mission`` keeps the layers between the shallowest and deepest depth the
mission can touch, widened by a margin for the filter's own depth error.
"""

from __future__ import annotations

import numpy as np

from navfusion.aiding import REGISTRY
from navfusion.filter.config import FilterConfig

DEPTH_MARGIN = 10.0  # m: the filter's depth may differ from the logged depth by this much


def _vehicle_depths(mission) -> np.ndarray | None:
    for name in ("depth", "navlog"):
        df = mission.get(name)
        if df is not None and "depth" in df:
            depth = df["depth"].to_numpy(float)
            depth = depth[np.isfinite(depth)]
            if depth.size:
                return depth
    return None


def _adcp_reach(mission, config: FilterConfig) -> tuple[float, float]:
    """How far the configured ADCP bins reach above and below the vehicle [m]."""
    adcp = mission.get("adcp")
    if config.aiding.adcp is None or adcp is None or not len(adcp):
        return 0.0, 0.0
    directions = adcp["direction"].to_numpy()
    ranges = adcp["range"].to_numpy(float)
    reach = {}
    for direction in ("up", "down"):
        r = ranges[(directions == direction) & np.isfinite(ranges)]
        use = direction in config.aiding.adcp.directions and r.size
        reach[direction] = float(r.max()) if use else 0.0
    return reach["up"], reach["down"]


def without_unobserved_water(config: FilterConfig, adcp_logged: bool) -> FilterConfig:
    """``config`` without its current states (and its adcp aid) when nothing would observe
    them: no model-based current aid, and no ADCP (``adcp_logged`` False) to map the water.

    Parameters
    ----------
    config : FilterConfig
        The filter.
    adcp_logged : bool
        Whether the mission logs an ADCP (fit_to_mission: an adcp stream with rows; the
        Navigator: an [adcp] table in mission.toml).

    Returns
    -------
    FilterConfig
        ``config`` itself, or a copy without ``states.current``, ``states.current_profile``
        and ``aiding.adcp``.
    """
    aiding = config.aiding
    if any(REGISTRY[name].derived_from for name in aiding.enabled):  # the model's aids
        return config
    if aiding.adcp is not None and adcp_logged:
        return config
    states = config.states.model_copy(update={"current": None, "current_profile": None})
    aiding = aiding.model_copy(update={"adcp": None})
    return config.model_copy(update={"states": states, "aiding": aiding})


def fit_to_mission(config: FilterConfig, mission) -> FilterConfig:
    """``config`` with its current profile cut to the layers the mission can touch
    (unchanged without a profile or without a logged vehicle depth), without current
    states nothing would observe (without_unobserved_water), and without the
    heading-bias state when the mission has no attitude stream for it to bias (it would
    be observed by nothing)."""
    if config.states.heading_bias is not None and (
        config.aiding.attitude is None or mission.get("attitude") is None
    ):
        states = config.states.model_copy(update={"heading_bias": None})
        config = config.model_copy(update={"states": states})
    adcp = mission.get("adcp")
    config = without_unobserved_water(config, adcp is not None and len(adcp) > 0)
    profile = config.states.current_profile
    depths = _vehicle_depths(mission) if profile is not None else None
    if depths is None:
        return config
    up, down = _adcp_reach(mission, config)
    shallowest = max(0.0, depths.min() - up - DEPTH_MARGIN)
    deepest = depths.max() + down + DEPTH_MARGIN
    states = config.states.model_copy(
        update={"current_profile": profile.covering(shallowest, deepest)}
    )
    return config.model_copy(update={"states": states})
