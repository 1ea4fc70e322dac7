"""dvl-ahrs across a bottom-lock gap in which the vehicle descends through a sheared
current: the water profile (navfusion.backends.dvl_ahrs.profile) against the current
held at the old depth, whose error the test works out in closed form."""

import numpy as np
import pandas as pd
import pytest

from navfusion.backends.dvl_ahrs import load_dvl_ahrs, process_dvl_ahrs
from navfusion.io import Mission
from navfusion.io.settings import MissionSettings
from navfusion.rotation import euler_to_dcm_rows

DATUM = (41.5, -70.6)
Z0, DZ = 50.0, 40.0  # m: depth before the gap, descent in it
GAP = (200.0, 500.0)  # s without bottom lock
DESCENT = (220.0, 420.0)  # s: the descent, at DZ / 200 s = 0.2 m/s
END = 560.0
SHEAR = np.array([0.008, 0.004, 0.0])  # 1/s: dc_n/dz
C0 = np.array([0.10, -0.05, 0.0])  # m/s, the current at Z0
SPEED = 1.5  # m/s through the water
ROLL, PITCH = 2.0, -3.0  # deg
BINS, BIN_SIZE, BLANKING = 20, 1.0, 0.5  # 20 bins of 1 m each way: 1 .. 20 m from the vehicle


def depth(t):
    return Z0 + DZ * np.clip((t - DESCENT[0]) / (DESCENT[1] - DESCENT[0]), 0.0, 1.0)


def current(z):
    """The current over ground [m/s, NED] at depth z: linear shear."""
    return C0 + np.multiply.outer(np.asarray(z) - Z0, SHEAR)


def yaw(t):
    return 30.0 + 0.05 * t  # deg, a slow turn


def velocity(t):
    """Velocity over ground [m/s, NED]: SPEED through the water on the heading, the
    descent's rate, plus the current at the vehicle's depth."""
    psi = np.radians(yaw(t))
    vd = np.where((t > DESCENT[0]) & (t < DESCENT[1]), DZ / (DESCENT[1] - DESCENT[0]), 0.0)
    return np.c_[SPEED * np.cos(psi), SPEED * np.sin(psi), vd] + current(depth(t))


def truth_ne(t):
    """North and east [m] at t: the trapezoid integral of velocity on a 5 ms grid."""
    fine = np.arange(0.0, t + 1e-9, 0.005)
    v = velocity(fine)
    return 0.5 * ((v[1:] + v[:-1]) * 0.005).sum(axis=0)[:2]


def body(t, v_n):
    """v_n in body axes, C_nb v_n = C_bn^T v_n."""
    C_bn = euler_to_dcm_rows(*np.radians([np.full(t.size, ROLL), np.full(t.size, PITCH),
                                          yaw(t)]))  # fmt: skip
    return np.einsum("nji,nj->ni", C_bn, v_n)


def mission(rng, bins=BINS, adcp_dropout=None):
    """dvl (2 Hz, no lock in GAP), attitude (10 Hz), depth (2 Hz), adcp (1 Hz, BINS up and
    down, each bin the water at its own depth relative to the vehicle, 1 cm/s noise;
    empty velocities over ``adcp_dropout``)."""
    t_dvl = np.arange(0.0, END + 1e-9, 0.5)
    v_b = body(t_dvl, velocity(t_dvl)) + rng.normal(0.0, 0.01, (t_dvl.size, 3))
    v_b[(t_dvl > GAP[0]) & (t_dvl < GAP[1])] = np.nan
    t_att = np.arange(0.0, END + 1e-9, 0.1)
    attitude = pd.DataFrame({"t": t_att, "roll": ROLL, "pitch": PITCH,
                             "yaw": (yaw(t_att) + 180.0) % 360.0 - 180.0})  # fmt: skip
    t_e = np.arange(0.0, END + 1e-9, 1.0)
    tilt = np.cos(np.radians(ROLL)) * np.cos(np.radians(PITCH))
    frames = []
    for direction, sign in (("down", 1.0), ("up", -1.0)):
        for b in range(bins):
            r = BLANKING + (b + 0.5) * BIN_SIZE
            rel_n = current(depth(t_e) + sign * r * tilt) - velocity(t_e)
            w = body(t_e, rel_n) + rng.normal(0.0, 0.01, (t_e.size, 3))
            frames.append(pd.DataFrame({"t": t_e, "direction": direction, "bin": b, "range": r,
                                        "vx": w[:, 0], "vy": w[:, 1], "vz": w[:, 2]}))  # fmt: skip
    adcp = pd.concat(frames, ignore_index=True).sort_values(["t", "direction", "bin"])
    if adcp_dropout is not None:
        out = (adcp["t"] > adcp_dropout[0]) & (adcp["t"] < adcp_dropout[1])
        adcp.loc[out, ["vx", "vy", "vz"]] = np.nan
    streams = {
        "dvl": pd.DataFrame({"t": t_dvl, "vx": v_b[:, 0], "vy": v_b[:, 1], "vz": v_b[:, 2]}),
        "attitude": attitude,
        "depth": pd.DataFrame({"t": t_dvl,
                               "depth": depth(t_dvl) + rng.normal(0, 0.02, t_dvl.size)}),
        "adcp": adcp.reset_index(drop=True),
    }  # fmt: skip
    settings = {"datum": {"lat": DATUM[0], "lon": DATUM[1]}, "dvl": {"sigma": 0.01},
                "adcp": {"sigma": 0.01}, "depth": {"sigma": 0.02},
                "initial": {"t": 0.0, "depth": Z0, "sigma_position": 0.1}}  # fmt: skip
    return Mission(MissionSettings.model_validate(settings), streams)


def held_current_error():
    """The held current's position error at the gap's end in closed form: the current at
    the old depth Z0 misses SHEAR (z - Z0) over the gap, integral of (z - Z0) dt =
    DZ (descent / 2 + level time after it)."""
    return SHEAR[:2] * DZ * (0.5 * (DESCENT[1] - DESCENT[0]) + (GAP[1] - DESCENT[1]))


def error_at(sol, t):
    s = sol.solution
    k = int(np.argmin(np.abs(s["t"].to_numpy() - t)))
    err = s[["north", "east"]].to_numpy()[k] - truth_ne(float(s["t"].iloc[k]))
    return err, s[["sigma_north", "sigma_east"]].to_numpy()[k]


@pytest.fixture(scope="module")
def descent():
    return mission(np.random.default_rng(5))


def test_the_profile_carries_a_descent_through_shear_and_its_sigma_covers_the_error(descent):
    sol = process_dvl_ahrs(descent, "dvl-ahrs")
    err, sigma = error_at(sol, GAP[1] - 1.0)
    held = np.hypot(*held_current_error())  # 0.0089 /s x 40 m x 180 s = 64.4 m
    assert held > 60.0
    assert np.hypot(*err) < 0.1 * held
    assert (np.abs(err) < 3.0 * sigma).all()
    events = sol.metrics["events"]
    assert events["water_track_s"] == pytest.approx(GAP[1] - GAP[0], abs=2.0)
    profile = events["water_profile"]
    # every gap ensemble finds a known layer among its bins; the descent of DZ m below the
    # down-looking bins' reach chains about DZ / layer_thickness layers into the profile
    # (ensembles within an interval of a bottom-track ping are bottom-locked: 299 - 2)
    assert profile["profile"] == GAP[1] - GAP[0] - 3
    assert profile["nearest_layer"] == 0 and profile["unknown_current"] == 0
    assert profile["layers_chained"] == pytest.approx(DZ / 1.0, abs=2)
    adcp = sol.metrics["streams"]["adcp"]
    assert adcp["used"] == len(descent.get("adcp")) and not adcp["refused"]


def test_the_current_s_share_of_the_sigma_tells_the_profile_from_the_held_current(descent):
    """With the heading known (its prior's growth along track otherwise dominates), the
    sigma is what the current's error adds: it covers the profile's error and is well
    below the held current's."""
    cfg = load_dvl_ahrs("dvl-ahrs")
    heading = cfg.states.heading_bias.model_copy(update={"sigma": 0.05, "random_walk": 0.0})
    cfg = cfg.model_copy(update={"states": cfg.states.model_copy(update={"heading_bias": heading})})
    err, sigma = error_at(process_dvl_ahrs(descent, cfg), GAP[1] - 1.0)
    assert (np.abs(err) < 3.0 * sigma).all()
    assert (sigma < 0.4 * np.hypot(*held_current_error())).all()


def test_one_layer_for_the_whole_column_is_the_held_current(descent):
    """One layer as thick as the water column is the current at the vehicle's depth held
    (its bins lie symmetric about the vehicle): its error is the closed form's, short of
    the truth (the current grows with depth)."""
    cfg = load_dvl_ahrs("dvl-ahrs")
    one = cfg.water_track.model_copy(update={"layer_thickness": 1000.0})
    err, _ = error_at(process_dvl_ahrs(descent, cfg.model_copy(update={"water_track": one})),
                      GAP[1] - 1.0)  # fmt: skip
    held = held_current_error()
    # less the current's estimate at the gap's start (1 cm/s DVL noise, 3 m over 300 s)
    assert np.hypot(*(err + held)) < 0.15 * np.hypot(*held)


def test_without_bins_in_known_layers_the_nearest_layer_stands_in():
    """5 bins each way (1 .. 5 m), and the ADCP silent for 60 s of the descent (12 m):
    afterwards no bin lies in a layer the profile knows, and the nearest layer's current,
    its sigma grown by the shear allowed over the distance, carries the ensemble; the
    sigma still covers the error."""
    quiet = mission(np.random.default_rng(6), bins=5, adcp_dropout=(300.0, 360.0))
    sol = process_dvl_ahrs(quiet, "dvl-ahrs")
    err, sigma = error_at(sol, GAP[1] - 1.0)
    profile = sol.metrics["events"]["water_profile"]
    assert profile["nearest_layer"] == 1  # the first ensemble after the silence
    assert (np.abs(err) < 3.0 * sigma).all()
    adcp = sol.metrics["streams"]["adcp"]
    assert adcp["refused"]["missing_value"] == 59 * 10  # 59 silent ensembles of 10 bins
    assert adcp["rows"] == adcp["used"] + adcp["refused"]["missing_value"]


def test_bins_above_the_surface_and_impossible_ranges_are_refused(descent):
    """The vehicle 45.5 m shallower (4.5 m before the descent): the up-looking bins above
    the surface are refused above_surface, a negative range out_of_range."""
    streams = dict(descent.streams)
    streams["depth"] = streams["depth"].assign(depth=streams["depth"]["depth"] - 45.5)
    adcp = streams["adcp"].copy()
    adcp.loc[adcp.index[:7], "range"] = -1.0
    streams["adcp"] = adcp
    sol = process_dvl_ahrs(Mission(descent.settings, streams), "dvl-ahrs")
    up = adcp[(adcp["direction"] == "up") & (adcp["range"] >= 0)]
    tilt = np.cos(np.radians(ROLL)) * np.cos(np.radians(PITCH))
    above = int((depth(up["t"].to_numpy()) - 45.5 - up["range"].to_numpy() * tilt < 0).sum())
    account = sol.metrics["streams"]["adcp"]
    assert above > 1000
    assert account["refused"] == {"above_surface": above, "out_of_range": 7}
    assert account["used"] == len(adcp) - above - 7
