"""The ``kind = "dvl-ahrs"`` filter configuration (filters/dvl-ahrs.toml) and its loader."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field

from navfusion.aiding.base import AidConfig
from navfusion.aiding.gnss import GnssAidConfig
from navfusion.catalog import entry_path, read_toml
from navfusion.errors import MissionError
from navfusion.validation import FrozenModel, validate

KIND = "dvl-ahrs"

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]


class DvlInput(FrozenModel):
    """Bottom-track input: speed limit [m/s] and the bottom-lock gap rule
    (docs/dead-reckoning.md)."""

    max_speed: Positive = 5.0
    hold_time: NonNegative = 10.0  # s
    hold_acceleration_sigma: NonNegative = 0.05  # m/s^2
    coast_speed_sigma: tuple[NonNegative, NonNegative, NonNegative] = (1.0, 1.0, 0.3)  # m/s NED


class WaterTrackInput(FrozenModel):
    """ADCP water-profile track across bottom-lock gaps (inputs.water_track, profile): the
    current over ground in depth layers of ``layer_thickness`` [m], measured by every bin
    in bottom lock and chained into new layers by the bins across a gap. ``bin_sigma``
    [m/s] is one bin's velocity error per axis where mission.toml has no ``[adcp] sigma``;
    ``current_sigma`` [m/s] the error a layer measured in bottom lock keeps however many
    ensembles measured it; ``current_random_walk`` [m/s/sqrt(h)] how fast a layer's current
    moves; ``shear_sigma`` [1/s] the vertical shear allowed when the nearest known layer
    stands in for the vehicle's; ``unknown_current_sigma`` [m/s] the current's error
    before anything measured it (taken as zero)."""

    enabled: bool = True
    layer_thickness: Annotated[float, Field(ge=0.1)] = 1.0  # m
    bin_sigma: Positive = 0.05
    current_sigma: NonNegative = 0.05
    current_random_walk: NonNegative = 0.2
    shear_sigma: NonNegative = 0.01
    unknown_current_sigma: NonNegative = 0.5


class AttitudeInput(FrozenModel):
    """White noise of the logged attitude [deg] and the largest interpolation gap [s]."""

    sigma_roll_pitch: Positive = 0.5
    sigma_heading: Positive = 1.0
    max_gap: Positive = 5.0


class ScaleState(FrozenModel):
    sigma: Positive = 0.005


class HeadingBiasState(FrozenModel):
    sigma: Positive = 2.0  # deg
    random_walk: NonNegative = 0.5  # deg/sqrt(h)


class DrStates(FrozenModel):
    dvl_scale: ScaleState = ScaleState()
    heading_bias: HeadingBiasState = HeadingBiasState()


class DrAiding(FrozenModel):
    depth: AidConfig | None = AidConfig()
    usbl: AidConfig | None = AidConfig()
    gnss: GnssAidConfig | None = GnssAidConfig()


class DrInitialization(FrozenModel):
    sigma_position: Positive = 5.0  # m, starting at the datum
    sigma_depth: Positive = 1.0  # m, depth not measured at the start


class DvlAhrsConfig(FrozenModel):
    """A ``kind = "dvl-ahrs"`` filter TOML (filters/dvl-ahrs.toml)."""

    kind: Literal["dvl-ahrs"]
    name: str = ""
    description: Annotated[str, Field(min_length=1)]
    dvl: DvlInput = DvlInput()
    water_track: WaterTrackInput = WaterTrackInput()
    attitude: AttitudeInput = AttitudeInput()
    states: DrStates = DrStates()
    aiding: DrAiding = DrAiding()
    initialization: DrInitialization = DrInitialization()


def is_dvl_ahrs(filter_name_or_path) -> bool:
    """Whether a filter declares ``kind = "dvl-ahrs"``.

    Parameters
    ----------
    filter_name_or_path : str, path or configuration
        A catalogue name, a TOML path, or a configuration object.

    Returns
    -------
    bool
        True for a DvlAhrsConfig or a TOML with ``kind = "dvl-ahrs"``; False otherwise,
        also for an unknown or unreadable entry (the inertial loader then reports it).
    """
    if isinstance(filter_name_or_path, DvlAhrsConfig):
        return True
    if not isinstance(filter_name_or_path, str | Path):
        return False
    try:
        return read_toml(entry_path("filters", filter_name_or_path)).get("kind") == KIND
    except MissionError:  # unknown or unreadable: the inertial loader reports it
        return False


def load_dvl_ahrs(config: dict | str | Path | DvlAhrsConfig) -> DvlAhrsConfig:
    """The dvl-ahrs configuration, validated.

    Parameters
    ----------
    config : dict, str, path or DvlAhrsConfig
        A dict of the TOML's keys, a catalogue name or a TOML path.

    Returns
    -------
    DvlAhrsConfig
        The configuration; a MissionError names the file and key of a bad value.
    """
    if isinstance(config, DvlAhrsConfig):
        return config
    if isinstance(config, dict):
        data, where, name = config, "filter configuration", config.get("name", KIND)
    else:
        path = entry_path("filters", config)
        data, where, name = read_toml(path), path, path.stem
    return validate(DvlAhrsConfig, {**data, "name": data.get("name", name)}, where)
