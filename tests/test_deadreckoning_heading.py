"""dvl-ahrs reads mission.toml [heading] as the inertial filters' attitude aid does: the
compass yaw turned by declination + offset, and its sigma where the mission states one."""

import numpy as np
import pytest
from test_deadreckoning import synthetic, truth

from navfusion.backends.dvl_ahrs import process_dvl_ahrs


def _max_error(sol) -> float:
    table = sol.solution
    expected = truth(table["t"].to_numpy())
    return float(np.hypot(table["north"] - expected[:, 0], table["east"] - expected[:, 1]).max())


def test_declination_and_offset_turn_the_compass_to_true():
    """A compass reading 12 deg low, declared as declination 9 + offset 3: the track is the
    truth's (within the 0.2 m of the untouched synthetic); undeclared, the whole track is
    the truth's turned by 12 deg about the start, so its largest error is
    2 sin(6 deg) x the largest distance from the start."""
    declared = synthetic(yaw_offset_deg=-12.0, settings={"heading": {"declination": 9.0,
                                                                    "offset": 3.0}})  # fmt: skip
    assert _max_error(process_dvl_ahrs(declared, "dvl-ahrs")) < 0.2
    undeclared = process_dvl_ahrs(synthetic(yaw_offset_deg=-12.0), "dvl-ahrs")
    p = truth(undeclared.solution["t"].to_numpy())
    turned = 2.0 * np.sin(np.radians(6.0)) * np.hypot(p[:, 0], p[:, 1]).max()
    assert _max_error(undeclared) == pytest.approx(turned, rel=0.02)


def test_the_missions_heading_sigma_is_the_attitude_noise():
    """A stated [heading] sigma of 5 deg against the filter's 1 deg: the position sigma
    grows faster (each ping's heading error turns its velocity; white, so it adds little
    beside the heading correction's prior, but it adds)."""
    stated = process_dvl_ahrs(synthetic(settings={"heading": {"sigma": 5.0}}), "dvl-ahrs")
    default = process_dvl_ahrs(synthetic(), "dvl-ahrs")

    def growth(sol):
        s = sol.solution[["sigma_north", "sigma_east"]].to_numpy()
        return float(np.hypot(*s[-1]) - np.hypot(*s[0]))

    assert growth(stated) > growth(default) + 0.05
