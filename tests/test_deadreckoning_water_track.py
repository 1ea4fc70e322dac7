"""dvl-ahrs across a bottom-lock gap at constant depth on the ADCP's water track: the
current profile measured before the gap carries it (navfusion.backends.dvl_ahrs.inputs
.water_track)."""

import numpy as np
import pandas as pd
import pytest
from robust_mission import small_mission

from navfusion import metrics
from navfusion.backends.dvl_ahrs import load_dvl_ahrs, process_dvl_ahrs
from navfusion.io.mission import Mission
from navfusion.pipeline import process
from navfusion.rotation import euler_to_dcm_rows

GAP = (80.0, 160.0)  # s after the start without bottom lock


def _with_adcp(mission, rng):
    """An ADCP stream from the truth: bins 0..3 up and down, the water relative to the
    vehicle in body axes, w_b = C_nb (c_n - v_n), with 1 cm/s white noise per bin."""
    truth = mission.get("truth")
    t = truth["t"].to_numpy()[::5]  # 1 Hz ensembles from the 5 Hz truth
    rows = truth.iloc[::5]
    C_bn = euler_to_dcm_rows(*np.radians(rows[["roll", "pitch", "yaw"]].to_numpy()).T)
    rel_n = rows[["current_n", "current_e", "current_d"]].to_numpy() - rows[
        ["vn", "ve", "vd"]].to_numpy()  # fmt: skip
    w_b = np.einsum("nji,nj->ni", C_bn, rel_n)  # C_nb = C_bn^T
    frames = []
    for direction in ("up", "down"):
        for b in range(4):
            noisy = w_b + rng.normal(0.0, 0.01, w_b.shape)
            frames.append(pd.DataFrame({"t": t, "direction": direction, "bin": b,
                                        "range": 0.69 + 0.5 * b, "vx": noisy[:, 0],
                                        "vy": noisy[:, 1], "vz": noisy[:, 2]}))  # fmt: skip
    return pd.concat(frames, ignore_index=True).sort_values(["t", "direction", "bin"])


@pytest.fixture(scope="module")
def missions():
    base = small_mission()
    t0 = float(base.get("imu")["t"].iloc[0])
    dvl = base.get("dvl")
    gap = (dvl["t"] > t0 + GAP[0]) & (dvl["t"] < t0 + GAP[1])
    streams = {k: v for k, v in base.streams.items() if k != "usbl"}  # no fixes to help
    streams["dvl"] = dvl[~gap].reset_index(drop=True)
    without = Mission(base.settings, streams, None)
    adcp = _with_adcp(base, np.random.default_rng(3))
    return without, Mission(base.settings, {**streams, "adcp": adcp}, None), t0


def _error_at(sol, mission, t):
    truth_n = metrics.truth_ned(mission.get("truth"), metrics.mission_datum(mission))
    s = sol.solution
    k = int(np.argmin(np.abs(s["t"].to_numpy() - t)))
    ref = metrics.interpolate_to(s["t"].to_numpy()[k : k + 1], truth_n, ["north", "east"])[0]
    err = s[["north", "east"]].to_numpy()[k] - ref
    return err, s[["sigma_north", "sigma_east"]].to_numpy()[k], int(s["coasting"].iloc[k])


def test_the_water_track_carries_the_gap_and_its_sigma_covers_the_error(missions):
    without, with_adcp, t0 = missions
    end = t0 + GAP[1] - 1.0
    coast = process(without, filter="dvl-ahrs")
    water = process(with_adcp, filter="dvl-ahrs")
    err_c, _, coasting_c = _error_at(coast, without, end)
    err_w, sig_w, coasting_w = _error_at(water, with_adcp, end)
    assert coasting_c == 1 and coasting_w == 0
    # 70 s past the hold at the coast's 1 m/s against a current known to a few cm/s
    assert np.hypot(*err_w) < 0.2 * np.hypot(*err_c)
    assert (np.abs(err_w) <= 3.0 * sig_w).all()
    m = water.metrics
    assert m["events"]["water_track_s"] == pytest.approx(GAP[1] - GAP[0], abs=3.0)
    adcp = m["streams"]["adcp"]
    assert adcp["rows"] == adcp["used"] + sum(adcp["refused"].values()) + adcp["outside_span"]
    # every bin of both heads serves the profile: at 100 m none is above the surface
    assert adcp["used"] == len(with_adcp.get("adcp")) and not adcp["refused"]


def test_the_water_track_can_be_switched_off(missions):
    _, with_adcp, t0 = missions
    cfg = load_dvl_ahrs("dvl-ahrs")
    disabled = cfg.water_track.model_copy(update={"enabled": False})
    sol = process_dvl_ahrs(with_adcp, cfg.model_copy(update={"water_track": disabled}))
    t = sol.solution["t"].to_numpy() - t0
    assert sol.solution["coasting"].to_numpy()[(t > GAP[0] + 12) & (t < GAP[1] - 2)].all()
    assert sol.metrics["streams"]["adcp"]["refused"]["not_fused"] == len(with_adcp.get("adcp"))
