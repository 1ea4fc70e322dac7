"""GNSS fixes and the submersion test: refused ``submerged`` only where a depth reading says
the vehicle is down (navfusion.aiding.gnss.surface_limit), with the mission's [gnss]
sigma_h as the fixes' noise in both backends."""

import numpy as np
import pandas as pd
import pymap3d
import pytest
from test_deadreckoning import DATUM, synthetic, truth

from navfusion.aiding import REGISTRY, BuildContext
from navfusion.aiding.gnss import GnssAidConfig
from navfusion.backends.dvl_ahrs import process_dvl_ahrs
from navfusion.ins import state_from
from navfusion.io.mission import Mission
from navfusion.states import StateLayout

T_FIX = np.arange(20.0, 300.0, 20.0)  # s
OFFSET_N = 3.0  # m north of the track: every fix's error


def _gnss(offset_n=0.0):
    ned = truth(T_FIX)
    lat, lon, _ = pymap3d.ned2geodetic(ned[:, 0] + offset_n, ned[:, 1], 0.0, *DATUM, 0.0)
    return pd.DataFrame({"t": T_FIX, "lat": lat, "lon": lon})


def _depth():
    t = np.arange(0.0, 300.0, 1.0)
    return pd.DataFrame({"t": t, "depth": truth(t)[:, 2]})


def test_without_a_depth_reading_no_fix_is_refused_submerged():
    """The synthetic vehicle's depth (the DVL's vertical velocity integrated) passes 1 m
    after a few seconds: with a depth stream saying so, the fixes from then on are refused
    submerged; with none, the drifting dead-reckoned depth is no reason to refuse them."""
    deep = truth(T_FIX)[:, 2] > 1.0  # closed form of the track
    assert deep.sum() >= 10
    with_depth = process_dvl_ahrs(synthetic(gnss=_gnss(), depth=_depth()), "dvl-ahrs")
    assert with_depth.metrics["streams"]["gnss"]["refused"] == {"submerged": int(deep.sum())}
    without = process_dvl_ahrs(synthetic(gnss=_gnss()), "dvl-ahrs")
    s = without.metrics["streams"]["gnss"]
    assert s["refused"] == {} and s["used"] == len(T_FIX)


def test_dvl_ahrs_fixes_carry_the_missions_gnss_sigma():
    """Fixes 3 m off the exact track, stated at sigma_h 10 m: each NIS is at most
    d^2 / sigma^2 = 0.09 whatever the filter's own position variance adds to S; at the
    catalogue's sigma (a few metres) the later ones, with the position known, would be
    near d^2 / sigma^2 of that, above 0.5."""
    sol = process_dvl_ahrs(
        synthetic(gnss=_gnss(OFFSET_N), settings={"gnss": {"sigma_h": 10.0}}), "dvl-ahrs"
    )
    inn = sol.innovations[sol.innovations["stream"] == "gnss"]
    assert len(inn) == len(T_FIX)
    assert inn["nis"].max() <= (OFFSET_N / 10.0) ** 2 * 1.05


@pytest.mark.parametrize("with_depth", [True, False])
def test_the_inertial_gnss_aid_tests_submersion_only_on_a_measured_depth(with_depth):
    streams = {"gnss": _gnss(), **({"depth": _depth()} if with_depth else {})}
    base = synthetic(**streams)
    mission = Mission(base.settings, streams)
    layout = StateLayout.build(False, False, False)
    aid = REGISTRY["gnss"].build(mission, GnssAidConfig(), BuildContext(layout))
    x = state_from(np.radians(DATUM[0]), np.radians(DATUM[1]), -5.0, np.zeros(3), 0.0, 0.0, 0.0)
    result = aid.compute(0, 0.0, x, np.zeros(15), np.zeros(3))
    assert (result == "submerged") is with_depth
