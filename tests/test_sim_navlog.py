"""The simulated navlog: an onboard INS/DVL whose errors follow bottom lock and the IMU grade."""

import numpy as np
import pandas as pd
import pymap3d
import pytest

from navfusion.rotation import euler_to_dcm
from navfusion.sensor_specs import load_sensor
from navfusion.sim.scenario import ScenarioSpec, simulate
from navfusion.sim.sensors import OnboardNav, dvl_bottom_track, navlog
from navfusion.sim.truth import Trajectory

DATUM = (np.radians(32.2), np.radians(-64.5), 0.0)
NO_LOCK = (600.0, 1800.0)  # s: the seabed is out of the DVL's range
DURATION = 2700.0
NAVLOG_COLUMNS = [
    *("t", "lat", "lon", "depth", "roll", "pitch", "yaw", "u", "v", "w"),
    *("p", "q", "r", "rpm"),
]


def survey_line(speed=1.5, depth=20.0, rate=2.0):
    """Heading north-east at constant speed and depth; the seabed drops away in NO_LOCK."""
    t = np.arange(0.0, DURATION, 1.0 / rate)
    n = len(t)
    yaw = np.radians(45.0)
    v_n = np.column_stack([np.full(n, speed * np.cos(yaw)), np.full(n, speed * np.sin(yaw))])
    lat, lon, _ = pymap3d.ned2geodetic(v_n[:, 0] * t, v_n[:, 1] * t, np.zeros(n), *DATUM, deg=False)
    seabed = np.where((t > NO_LOCK[0]) & (t < NO_LOCK[1]), 1000.0, depth + 15.0)
    q = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    return Trajectory(
        t=t,
        lat=np.asarray(lat),
        lon=np.asarray(lon),
        h=np.full(n, DATUM[2] - depth),
        v_n=np.column_stack([v_n, np.zeros(n)]),
        q_nb=np.tile(q, (n, 1)),
        omega_nb_b=np.zeros((n, 3)),
        v_r_b=np.zeros((n, 3)),
        current_n=np.zeros((n, 3)),
        seabed_depth=seabed,
        rpm=np.full(n, 700.0),
        rudder=np.zeros(n),
        elevator=np.zeros(n),
        leg=np.zeros(n, dtype=int),
        datum=DATUM,
    )


@pytest.fixture(scope="module")
def traj():
    return survey_line()


@pytest.fixture(scope="module")
def dvl(traj):
    return dvl_bottom_track(traj, load_sensor("dvl-1200khz"), np.random.default_rng(1))


def logged(traj, dvl, imu="imu-tactical", seed=3, **kwargs):
    """navlog without attitude noise, so that its velocity resolves exactly into NED."""
    return navlog(
        traj, np.random.default_rng(seed), dvl=dvl, imu=load_sensor(imu),
        sigma_attitude_deg=0.0, **kwargs,
    )  # fmt: skip


def errors(traj, nav):
    """(t, NED velocity error [m/s], horizontal NED position error [m]) of a navlog."""
    t = nav["t"].to_numpy()
    k = np.searchsorted(traj.t, t)
    att = np.radians(nav[["roll", "pitch", "yaw"]].to_numpy())
    uvw = nav[["u", "v", "w"]].to_numpy()
    v_log_n = np.array([euler_to_dcm(*a) @ b for a, b in zip(att, uvw, strict=True)])
    dv = v_log_n - traj.v_n[k]
    lat0, lon0, h0 = DATUM
    lat, lon = np.radians(nav["lat"].to_numpy()), np.radians(nav["lon"].to_numpy())
    est = pymap3d.geodetic2ned(lat, lon, h0, lat0, lon0, h0, deg=False)
    tru = pymap3d.geodetic2ned(traj.lat[k], traj.lon[k], h0, lat0, lon0, h0, deg=False)
    dp = np.column_stack([est[0] - tru[0], est[1] - tru[1]])
    return t, dv, dp


def span(t, a, b):
    return (t >= a) & (t <= b)


def test_locked_velocity_error_is_dvl_noise_plus_small_bias(traj, dvl):
    t, dv, _ = errors(traj, logged(traj, dvl))
    before = span(t, 0.0, NO_LOCK[0] - 5.0)
    std = dv[before, :2].std(axis=0)
    assert np.all((std > 0.007) & (std < 0.013))  # OnboardNav.velocity_noise = 0.01
    assert np.all(np.abs(dv[before].mean(axis=0)) < 0.015)  # scale, heading, offset: mm/s


def test_velocity_error_grows_without_lock_and_recovers_after(traj, dvl):
    t, dv, _ = errors(traj, logged(traj, dvl))
    speed_err = np.hypot(dv[:, 0], dv[:, 1])
    first = speed_err[span(t, NO_LOCK[0], NO_LOCK[0] + 60.0)].mean()
    last = speed_err[span(t, NO_LOCK[1] - 60.0, NO_LOCK[1])].mean()
    assert last > 10.0 * first
    assert last > 0.5  # tactical grade: 1 deg/h of gyro bias over 20 min of free inertial
    # the onboard filter re-converges within tens of seconds after re-lock
    relocked = speed_err[span(t, NO_LOCK[1] + 60.0, DURATION)]
    assert relocked.mean() < 0.03


def test_free_inertial_growth_follows_the_imu_grade(traj, dvl):
    end = NO_LOCK[1] - 30.0, NO_LOCK[1]
    growth = {}
    for imu in ("imu-navigation", "imu-tactical"):
        t, dv, _ = errors(traj, logged(traj, dvl, imu=imu))
        growth[imu] = np.hypot(dv[:, 0], dv[:, 1])[span(t, *end)].mean()
    assert growth["imu-navigation"] < 0.5  # Schuler-bounded: tenths of m/s after 20 min
    assert growth["imu-tactical"] > 20.0 * growth["imu-navigation"]


def test_position_error_is_the_integrated_velocity_error_and_stays(traj, dvl):
    t, dv, dp = errors(traj, logged(traj, dvl))
    steps = 0.5 * (dv[1:, :2] + dv[:-1, :2]) * np.diff(t)[:, None]
    integral = np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])
    assert np.allclose(dp, integral, atol=0.01 + 1e-6 * np.abs(integral).max())
    at_relock = np.hypot(*dp[np.searchsorted(t, NO_LOCK[1] + 30.0)])
    assert at_relock > 100.0  # km-scale drift of a free-inertial tactical INS
    # after re-lock only the DVL dead-reckoning drift adds: no position aiding on board
    assert abs(np.hypot(*dp[-1]) - at_relock) < 0.01 * at_relock


def test_locked_position_drift_comes_from_heading_and_scale_errors(traj):
    def drift_pct(**figures):
        _, _, dp = errors(traj, logged(traj, None, errors=OnboardNav(**figures)))
        return 100.0 * np.hypot(*dp[-1]) / (1.5 * DURATION)

    # white noise alone: a random walk of 0.01 m/s x sqrt(t dt), about 0.6 m
    assert drift_pct(heading_sigma_deg=0.0, dvl_scale_sigma=0.0, velocity_bias_sigma=0.0) < 0.05
    # seed 3 draws about 2 sigma of both: hypot(0.36 %, 0.77 %) of distance travelled
    assert 0.5 < drift_pct(heading_sigma_deg=0.1, dvl_scale_sigma=0.003) < 1.2


def test_navlog_is_reproducible_and_keeps_the_contract(traj, dvl):
    a, b = logged(traj, dvl, seed=11), logged(traj, dvl, seed=11)
    pd.testing.assert_frame_equal(a, b)
    assert not np.allclose(a["u"], logged(traj, dvl, seed=12)["u"])
    assert list(a.columns) == NAVLOG_COLUMNS
    assert a.notna().all().all()
    assert np.all(np.diff(a["t"]) > 0)


def test_lock_loss_needs_the_imu(traj, dvl):
    with pytest.raises(ValueError, match="IMU"):
        navlog(traj, np.random.default_rng(0), dvl=dvl)


SHORT = {
    "name": "navlog-gap",
    "description": "level flight with bottom lock and a scheduled DVL gap",
    "seed": 4,
    "datum": {"lat": 45.0, "lon": -60.0},
    "vehicle": {"initial_depth": 20.0, "initial_speed": 1.5},
    "sensors": {"imu": "imu-tactical", "gnss": None, "control": False},
    "rates": {"imu": 50.0, "dvl": 5.0, "truth": 1.0},
    "seabed": {"depth": 40.0},
    "plan": [{"heading_deg": 30.0, "depth": 20.0, "rpm": 700, "duration": 300}],
    "dropouts": {"gaps": {"dvl": [[60.0, 200.0]]}},
    "navlog": {"velocity_noise": 0.005, "heading_sigma_deg": 0.1},
}


def test_scenario_navlog_sees_the_dvl_dropouts():
    mission = simulate(ScenarioSpec.model_validate(SHORT))
    nav, truth = mission.get("navlog"), mission.get("truth")
    t = nav["t"].to_numpy()
    v_n = np.column_stack([np.interp(t, truth["t"], truth[c]) for c in ("vn", "ve", "vd")])
    att = np.radians(nav[["roll", "pitch", "yaw"]].to_numpy())
    uvw = nav[["u", "v", "w"]].to_numpy()
    dv = np.array([euler_to_dcm(*a) @ b for a, b in zip(att, uvw, strict=True)]) - v_n
    speed_err = np.hypot(dv[:, 0], dv[:, 1])
    locked = speed_err[span(t, 10.0, 55.0)]
    assert locked.std() < 0.02  # [navlog] velocity_noise, attitude noise and the truth's 1 Hz
    assert speed_err[span(t, 180.0, 200.0)].mean() > 5.0 * speed_err[span(t, 60.0, 80.0)].mean()
