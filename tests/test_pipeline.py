"""navfusion.process on small synthetic missions: accounting, contract columns, accuracy."""

import json

import numpy as np
import pandas as pd
import pymap3d
import pytest
from robust_mission import small_mission

from navfusion.earth import gravity_n, omega_en_n, omega_ie_n
from navfusion.filter.config import load_filter, parse_filter
from navfusion.ins import strapdown_step
from navfusion.io import Mission, load_mission, save_mission
from navfusion.io.settings import validate_settings
from navfusion.pipeline import process
from navfusion.rotation import quat_to_dcm, quat_to_euler
from navfusion.solution import SOLUTION_COLUMNS

LAT0, LON0 = -41.2033, 146.8995
DEPTH0 = 20.0
LEVER = np.array([0.5, 0.0, 0.2])


def synthetic_mission(
    duration=120.0,
    rate=100.0,
    speed=1.5,
    turn_rate=0.0,
    seed=0,
    usbl_outliers=(),
    dvl_gap=None,
    initial=True,
    streams=("dvl", "depth", "usbl"),
    accel_bias_g=25e-6,
    gyro_bias_deg_h=0.005,
):
    """A vehicle cruising level at constant speed (optionally turning) with a noisy IMU.

    The truth IMU keeps the vehicle in steady motion; the truth trajectory is, by
    construction, the strapdown integration of those samples, so it is exact for the
    mechanization. The logged IMU adds navigation-grade biases and white noise.
    """
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate
    t = np.round(np.arange(0.0, duration + dt / 2, dt), 9)
    n = len(t)
    yaw0 = np.radians(45.0)
    x = np.empty((n, 10))
    v0 = speed * np.array([np.cos(yaw0), np.sin(yaw0), 0.0])
    from navfusion.ins import state_from

    x[0] = state_from(np.radians(LAT0), np.radians(LON0), -DEPTH0, v0, 0.0, 0.0, yaw0)
    gyro_true = np.zeros((n, 3))
    accel_true = np.zeros((n, 3))
    for k in range(1, n):
        lat, h, v = x[k - 1, 0], x[k - 1, 2], x[k - 1, 3:6]
        C_nb = quat_to_dcm(x[k - 1, 6:10]).T
        w_in = omega_ie_n(lat) + omega_en_n(lat, h, v)
        gyro_true[k] = C_nb @ w_in + np.array([0.0, 0.0, turn_rate])
        coriolis = np.cross(omega_ie_n(lat) + w_in, v)
        accel_true[k] = C_nb @ (coriolis - gravity_n(lat, h)) + np.array([0, speed * turn_rate, 0])
        x[k] = strapdown_step(x[k - 1], gyro_true[k], accel_true[k], dt)
    b_g = np.radians(gyro_bias_deg_h / 3600) * np.array([1.0, -0.7, 0.5])
    b_a = accel_bias_g * 9.81 * np.array([1.0, 0.5, -0.8])
    gyro = gyro_true + b_g + rng.normal(0, np.radians(0.002 / 60) / np.sqrt(dt), (n, 3))
    accel = accel_true + b_a + rng.normal(0, 0.02 / 60 / np.sqrt(dt), (n, 3))
    imu = pd.DataFrame(
        np.c_[t, gyro, accel],
        columns=["t", "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"],
    )
    euler = np.degrees(np.array([quat_to_euler(q) for q in x[:, 6:10]]))
    truth = pd.DataFrame(
        {
            "t": t,
            "lat": np.degrees(x[:, 0]),
            "lon": np.degrees(x[:, 1]),
            "depth": -x[:, 2],
            "roll": euler[:, 0],
            "pitch": euler[:, 1],
            "yaw": euler[:, 2],
            "vn": x[:, 3],
            "ve": x[:, 4],
            "vd": x[:, 5],
            "current_n": 0.0,
            "current_e": 0.0,
            "current_d": 0.0,
        }
    )
    out = {"imu": imu, "truth": truth}
    step = int(round(rate / 5))
    kd = np.arange(step, n, step)
    if "dvl" in streams:
        v_b = np.array([quat_to_dcm(x[k, 6:10]).T @ x[k, 3:6] for k in kd])
        w_eb = gyro_true[kd] - np.array(
            [quat_to_dcm(x[k, 6:10]).T @ omega_ie_n(x[k, 0]) for k in kd]
        )
        v_b = v_b + np.cross(w_eb, LEVER) + rng.normal(0, 0.003, v_b.shape)
        if dvl_gap is not None:
            v_b[(t[kd] >= dvl_gap[0]) & (t[kd] < dvl_gap[1])] = np.nan
        out["dvl"] = pd.DataFrame({"t": t[kd], "vx": v_b[:, 0], "vy": v_b[:, 1], "vz": v_b[:, 2]})
    if "depth" in streams:
        kz = np.arange(0, n, int(round(rate / 2)))
        out["depth"] = pd.DataFrame({"t": t[kz], "depth": -x[kz, 2] + rng.normal(0, 0.01, kz.size)})
    if "usbl" in streams:
        ku = np.arange(int(rate * 5), n, int(rate * 10))
        north = rng.normal(0, 1.0, ku.size)
        east = rng.normal(0, 1.0, ku.size)
        for i, offset in usbl_outliers:
            north[i] += offset
        lat, lon, _ = pymap3d.ned2geodetic(
            north, east, 0.0, np.degrees(x[ku, 0]), np.degrees(x[ku, 1]), x[ku, 2]
        )
        out["usbl"] = pd.DataFrame(
            {"t": t[ku], "lat": lat, "lon": lon, "sigma_h": np.full(ku.size, 1.0)}
        )
    settings = {
        "datum": {"lat": LAT0, "lon": LON0, "height": 0.0},
        "imu": {"grade": "navigation"},
        "dvl": {"lever_arm": list(LEVER), "sigma": 0.003},
        "depth": {"sigma": 0.01},
        "usbl": {"sigma_h": 1.0},
    }
    if initial:
        settings["initial"] = {
            "t": 0.0,
            "lat": LAT0,
            "lon": LON0,
            "depth": DEPTH0,
            "yaw": 45.2,
            "velocity": list(v0),
            "sigma_position": 1.0,
            "sigma_velocity": 0.05,
            "sigma_attitude": [0.02, 0.02, 0.3],
        }
    return Mission(validate_settings(settings, "mission.toml"), out)


def _horizontal_error(sol, truth):
    tr = truth.set_index("t").reindex(sol["t"].to_numpy(), method="nearest")
    n, e, _ = pymap3d.geodetic2ned(
        sol["lat"], sol["lon"], 0.0, tr["lat"].to_numpy(), tr["lon"].to_numpy(), 0.0
    )
    return np.hypot(np.asarray(n), np.asarray(e))


@pytest.fixture(scope="module")
def turning_mission():
    return synthetic_mission(
        duration=120.0, turn_rate=np.radians(1.0), usbl_outliers=[(3, 40.0), (7, -35.0)]
    )


def test_metrics_accounting_and_solution_columns(turning_mission, tmp_path):
    save_mission(turning_mission, tmp_path / "m")
    sol = process(tmp_path / "m", filter="ins-dvl-usbl")
    sol.write(tmp_path / "out")
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    table = pd.read_csv(tmp_path / "out" / "solution.csv")
    assert tuple(table.columns) == (*SOLUTION_COLUMNS, "coasting")
    assert metrics["format_version"] == 1 and metrics["filter"] == "ins-dvl-usbl"
    assert metrics["smoothed"] is False
    # the mission has truth, so accuracy holds the whole run's drift against it
    assert metrics["accuracy"]["whole_run"]["distance_m"] > 0
    assert metrics["mission"] == str((tmp_path / "m").resolve())
    innovations = pd.read_csv(tmp_path / "out" / "innovations.csv")
    assert set(innovations["stream"]) <= {"dvl", "depth", "usbl", "gnss"}
    counted = innovations.groupby("stream")["accepted"].agg(["sum", "size"])
    for stream, row in counted.iterrows():
        refused_gate = metrics["streams"][stream]["refused"].get("gate", 0)
        assert row["size"] - row["sum"] == refused_gate
    assert metrics["initialization"] == {"source": "initial", "t": 0.0}
    assert "truth" not in metrics["streams"]
    for name, s in metrics["streams"].items():
        assert s["rows"] == s["used"] + sum(s["refused"].values()) + s["outside_span"], name
    assert metrics["streams"]["usbl"]["refused"] == {"gate": 2}
    assert metrics["streams"]["dvl"]["used"] == len(turning_mission.get("dvl"))
    # output: every aided epoch (DVL 5 Hz, depth 2 Hz) and at least 1 Hz
    assert np.diff(table["t"]).max() <= 1.0 + 1e-9
    assert len(table) >= 600
    err = _horizontal_error(table, turning_mission.get("truth"))
    assert err.max() < 1.5
    assert (err < 3 * np.hypot(table["sigma_north"], table["sigma_east"]) + 0.1).mean() > 0.95


def test_smoothing_improves_a_dvl_gap():
    mission = synthetic_mission(
        duration=240.0, rate=50.0, dvl_gap=(40.0, 200.0), streams=("dvl", "depth"), seed=2
    )
    fwd = process(mission, filter="ins-dvl")
    smo = process(mission, filter="ins-dvl", smooth=True)
    assert smo.metrics["smoothed"] is True
    assert list(smo.solution["t"]) == list(fwd.solution["t"])
    truth = mission.get("truth")
    gap = (fwd.solution["t"] > 40.0) & (fwd.solution["t"] < 200.0)
    e_fwd = _horizontal_error(fwd.solution, truth)[gap]
    e_smo = _horizontal_error(smo.solution, truth)[gap]
    assert e_smo.max() < e_fwd.max() / 2
    assert (smo.solution["sigma_north"] <= fwd.solution["sigma_north"] + 1e-9).all()
    # at the last epoch the smoother has nothing to add
    last_f, last_s = fwd.solution.iloc[-1], smo.solution.iloc[-1]
    for col in ("north", "east", "down", "vn", "sigma_north"):
        assert last_s[col] == pytest.approx(last_f[col], abs=1e-9), col
    assert fwd.metrics["streams"]["dvl"]["refused"]["no_lock"] == 800


def test_kept_transitions_give_the_smoother_it_would_rebuild(monkeypatch):
    """The forward pass's kept transitions (composed across the gap's unaided 0.1 s
    epochs) are the numbers the smoother rebuilds without them: the tracks are identical."""
    from navfusion.filter import forward

    mission = synthetic_mission(
        duration=120.0, rate=50.0, dvl_gap=(30.0, 90.0), streams=("dvl", "depth"), seed=3
    )
    kept = process(mission, filter="ins-dvl", smooth=True)
    monkeypatch.setattr(forward, "TRANSITION_STORE_MB", 0.0)
    rebuilt = process(mission, filter="ins-dvl", smooth=True)
    pd.testing.assert_frame_equal(kept.solution, rebuilt.solution, check_exact=True)
    pd.testing.assert_frame_equal(kept.sigmas, rebuilt.sigmas, check_exact=True)


@pytest.mark.parametrize("threads", [0, 1.5])
def test_smoother_threads_must_be_a_positive_whole_number(threads):
    with pytest.raises(ValueError, match="threads must be a whole number"):
        process(synthetic_mission(duration=5.0), filter="ins-dvl", smooth=True, threads=threads)


def test_a_failing_replay_thread_stops_the_smoother_with_its_error(monkeypatch):
    """An error in a batch replayed on a worker thread (here a P(-) that is not positive
    definite) reaches the caller; nothing waits for the batches still in flight."""
    from navfusion.filter import smoother

    calls = []

    def replay(*args):
        calls.append(args[3][0])  # the batch's first block (starts)
        if len(calls) == 3:
            raise np.linalg.LinAlgError("Matrix is not positive definite")
        return real(*args)

    real = smoother._replay
    monkeypatch.setattr(smoother, "_replay", replay)
    monkeypatch.setattr(smoother, "BATCH_EPOCHS", 20)
    mission = synthetic_mission(duration=60.0, rate=50.0, streams=("dvl", "depth"))
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        process(mission, filter="ins-dvl", smooth=True, threads=2)
    assert len(calls) >= 3


def test_imu_arrays_are_read_only_views_of_a_read_mission(tmp_path):
    """A mission read from disk lends the filter its IMU columns: nothing copied, and the
    filter cannot write into the user's table."""
    from navfusion.pipeline import imu_arrays

    save_mission(synthetic_mission(duration=20.0, streams=("depth",)), tmp_path / "m",
                 format="parquet")  # fmt: skip
    imu = load_mission(tmp_path / "m").get("imu")
    mission = Mission(load_mission(tmp_path / "m").settings, {"imu": imu})
    t, gyro, accel, missing = imu_arrays(mission)
    assert np.shares_memory(gyro, imu["gyro_x"].to_numpy())
    assert np.shares_memory(accel, imu["accel_z"].to_numpy())
    np.testing.assert_array_equal(accel[:, 2], imu["accel_z"].to_numpy())
    assert not missing.any()
    for a in (t, gyro, accel):
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 0.0


def test_covariance_log_replays_the_posteriors_it_replaces(monkeypatch):
    """Downdates logged between checkpoints give the smoother the posterior covariances a
    checkpoint at every epoch stores: the same track and sigmas to rounding, in a
    fraction of the memory."""
    from navfusion.filter import forward

    mission = synthetic_mission(
        duration=120.0, rate=50.0, dvl_gap=(30.0, 90.0), streams=("dvl", "depth", "usbl"),
        seed=3,
    )  # fmt: skip
    stores = []
    keep = forward.SmootherStore.release
    monkeypatch.setattr(forward.SmootherStore, "release", lambda self: stores.append(
        (self.cursor.copy(), len(self.kept), self.P_store.shape[1])) or keep(self))  # fmt: skip
    logged = process(mission, filter="ins-dvl", smooth=True)
    every = forward.CHECKPOINT_EVERY
    monkeypatch.setattr(forward, "CHECKPOINT_EVERY", 1)
    stored = process(mission, filter="ins-dvl", smooth=True)
    cols = ["north", "east", "down", "vn", "ve", "vd", "roll", "pitch", "yaw"]
    np.testing.assert_allclose(logged.solution[cols], stored.solution[cols], rtol=0, atol=1e-9)
    np.testing.assert_allclose(logged.sigmas.to_numpy(), stored.sigmas.to_numpy(), rtol=1e-9)
    (u_rows, p_rows), K, width = stores[0]
    n = int(np.sqrt(2 * width))  # width = n (n + 1) / 2
    assert p_rows == -(-K // every)  # the pinned ones only
    assert 0 < u_rows * n + p_rows * width < K * width / 3
    assert stores[1][0][1] == K  # every epoch a checkpoint


def test_reacquisition_after_outliers_and_missing_imu_rows():
    mission = synthetic_mission(duration=80.0, rate=50.0, streams=("depth", "usbl"), seed=4)
    usbl = mission.get("usbl").copy()
    # a systematic 60 m jump: after 3 refused fixes the filter re-acquires
    lat, lon, _ = pymap3d.ned2geodetic(60.0, 0.0, 0.0, usbl["lat"], usbl["lon"], 0.0)
    usbl.loc[2:, "lat"], usbl.loc[2:, "lon"] = lat[2:], lon[2:]
    mission.streams["usbl"] = usbl
    imu = mission.get("imu").copy()
    imu.loc[[100, 101, 2000], "gyro_y"] = np.nan
    mission.streams["imu"] = imu
    sol = process(mission, filter="ins-usbl")
    m = sol.metrics
    assert m["events"]["reacquisitions"]["usbl"] == 1
    assert m["streams"]["usbl"]["refused"] == {"gate": 2}
    assert m["streams"]["imu"]["refused"] == {"missing_value": 3}
    north_end = sol.solution["north"].iloc[-1]
    truth_north = pymap3d.geodetic2ned(
        mission.get("truth")["lat"].iloc[-1], mission.get("truth")["lon"].iloc[-1], 0, LAT0, LON0, 0
    )[0]
    assert north_end - truth_north == pytest.approx(60.0, abs=3.0)


def test_initialization_from_streams_and_unobserved_current_states(tmp_path):
    mission = synthetic_mission(duration=40.0, rate=50.0, initial=False, seed=5)
    attitude = mission.get("truth")[["t", "roll", "pitch", "yaw"]].iloc[::50].reset_index(drop=True)
    mission.streams["attitude"] = attitude
    base = load_filter("ins-dvl-usbl").model_dump(exclude={"name"})
    base["states"]["current"] = {"sigma": 0.2, "correlation_time": 600.0}
    config = parse_filter(base, "custom.toml", name="with-current")
    sol = process(mission, filter=config, rate_hz=2.0)
    init = sol.metrics["initialization"]
    assert init["source"] == "streams" and init["position"] == "usbl"
    assert init["heading"] == "attitude" and init["velocity"] == "dvl"
    assert init["t"] == pytest.approx(5.0)
    # the heading aid fuses the attitude stream from the initial epoch on
    before = int((attitude["t"] < init["t"]).sum())
    assert sol.metrics["streams"]["attitude"] == {
        "rows": len(attitude),
        "used": len(attitude) - before,
        "refused": {},
        "outside_span": before,
    }
    assert np.allclose(np.diff(sol.solution["t"]), 0.5)
    # nothing in this mission observes the declared current (no adcp stream, no model
    # aid): its states are dropped (filter.mission_fit), and no current is reported
    assert "current_n" not in sol.solution.columns and sol.currents is None
    out = sol.write(tmp_path / "out")
    assert not (out / "currents.csv").exists()
    err = _horizontal_error(sol.solution, mission.get("truth"))
    assert err[-1] < 3.0


def test_at_rest_filter_stays_bounded_and_consistent():
    mission = synthetic_mission(
        duration=300.0, rate=50.0, speed=0.0, streams=("dvl", "depth"), seed=6
    )
    sol = process(mission, filter="ins-dvl").solution
    truth = mission.get("truth").set_index("t").reindex(sol["t"].to_numpy(), method="nearest")
    n, e, d = pymap3d.geodetic2ned(
        sol["lat"].to_numpy(),
        sol["lon"].to_numpy(),
        -sol["depth"].to_numpy(),
        truth["lat"].to_numpy(),
        truth["lon"].to_numpy(),
        -truth["depth"].to_numpy(),
    )
    for err, sigma in ((n, "sigma_north"), (e, "sigma_east"), (d, "sigma_down")):
        assert (np.abs(err) < 3 * sol[sigma].to_numpy()).mean() > 0.95, sigma
    # zero-velocity aiding: the velocity and the horizontal uncertainty stay small
    v_err = sol[["vn", "ve", "vd"]].to_numpy() - truth[["vn", "ve", "vd"]].to_numpy()
    assert np.abs(v_err).max() < 0.01
    assert sol["sigma_north"].iloc[-1] < 1.5 and sol["sigma_down"].iloc[-1] < 0.02
    tilt = np.abs(sol[["roll", "pitch"]].to_numpy() - truth[["roll", "pitch"]].to_numpy())
    assert tilt.max() < 0.05  # deg


def test_sigmas_of_every_state_accompany_the_solution(turning_mission):
    sol = process(turning_mission, filter="ins-dvl")
    names = sol.metrics["states"]
    assert list(sol.sigmas.columns) == ["t"] + [f"sigma_{n}" for n in names]
    np.testing.assert_allclose(sol.sigmas["sigma_pos_n"], sol.solution["sigma_north"])
    assert (sol.sigmas["sigma_vel_n"].iloc[1:] < 0.02).all() and (
        sol.sigmas.iloc[:, 1:] > 0
    ).all().all()


def test_simulated_mission_round_trip_and_consistency(tmp_path):
    mission = small_mission()  # tests/robust_mission.py, simulated once per session
    save_mission(mission, tmp_path / "sim")
    sol = process(tmp_path / "sim", filter="ins-dvl-usbl", smooth=True)
    sol.write(tmp_path / "out", format="parquet")
    table = pd.read_parquet(tmp_path / "out" / "solution.parquet")
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert tuple(table.columns) == (*SOLUTION_COLUMNS, "coasting") and metrics["smoothed"]
    assert set(metrics["streams"]) == set(mission.streams) - {"truth"}
    for name, s in metrics["streams"].items():
        assert s["rows"] == s["used"] + sum(s["refused"].values()) + s["outside_span"], name
    truth = load_mission(tmp_path / "sim").get("truth")
    t = table["t"].to_numpy()
    n, e, d = pymap3d.geodetic2ned(
        table["lat"].to_numpy(), table["lon"].to_numpy(), -table["depth"].to_numpy(),
        np.interp(t, truth["t"], truth["lat"]), np.interp(t, truth["t"], truth["lon"]),
        -np.interp(t, truth["t"], truth["depth"]),
    )  # fmt: skip
    for err, sigma in ((n, "sigma_north"), (e, "sigma_east"), (d, "sigma_down")):
        assert (np.abs(err) < 3 * table[sigma].to_numpy()).mean() > 0.95, sigma
    assert np.hypot(n, e).max() < 3.0


@pytest.mark.slow
def test_usbl_survey_gate_refuses_outliers_and_keeps_good_fixes():
    from navfusion.sim.scenario import simulate

    mission = simulate("usbl-survey", seed=0)
    usbl, truth = mission.get("usbl"), mission.get("truth")
    n, e, _ = pymap3d.geodetic2ned(
        usbl["lat"].to_numpy(), usbl["lon"].to_numpy(), 0.0,
        np.interp(usbl["t"], truth["t"], truth["lat"]),
        np.interp(usbl["t"], truth["t"], truth["lon"]), 0.0,
    )  # fmt: skip
    outliers = int((np.hypot(n, e) > 30.0).sum())
    sol = process(mission, filter="ins-dvl-usbl")
    refused = sol.metrics["streams"]["usbl"]["refused"].get("gate", 0)
    assert outliers <= refused <= outliers + 0.01 * (len(usbl) - outliers) + 1


def _overconfident_case():
    """A 1 deg/h gyro bias the filter believes to be 0.00005 deg/h, and a gap of both DVL
    and USBL: the tilt drift moves the position by tens of metres while its sigma stays
    at a few metres, so the first fixes after the gap look like outliers."""
    mission = synthetic_mission(duration=320.0, rate=50.0, dvl_gap=(60.0, 200.0), seed=8,
                                gyro_bias_deg_h=1.0)  # fmt: skip
    usbl = mission.get("usbl").copy()
    usbl.loc[(usbl["t"] > 60.0) & (usbl["t"] < 200.0), ["lat", "lon"]] = np.nan
    mission.streams["usbl"] = usbl
    base = load_filter("ins-dvl-usbl").model_dump(exclude={"name"})
    base["imu"] = {"noise_scale": 0.1, "bias_scale": 0.01}
    return mission, parse_filter(base, "overconfident.toml", name="overconfident")


def test_covariance_log_checkpoints_a_reacquisition(monkeypatch):
    """The covariance inflation of a re-acquisition is no downdate: the log keeps that
    epoch's P, and the smoothed track across it is the one every-epoch P gives (to
    rounding, which this overconfident filter's near-singular P amplifies to 1e-9 m;
    without the checkpoint its replayed P(-) is not positive definite)."""
    from navfusion.filter import forward

    mission, config = _overconfident_case()
    logged = process(mission, filter=config, smooth=True)
    assert logged.metrics["events"]["reacquisitions"]["usbl"] >= 1
    monkeypatch.setattr(forward, "CHECKPOINT_EVERY", 1)
    stored = process(mission, filter=config, smooth=True)
    cols = ["north", "east", "down", "vn", "ve", "vd", "roll", "pitch", "yaw"]
    np.testing.assert_allclose(logged.solution[cols], stored.solution[cols], rtol=0, atol=1e-7)
    np.testing.assert_allclose(logged.sigmas.to_numpy(), stored.sigmas.to_numpy(), rtol=1e-6)


def test_overconfident_filter_reacquires_usbl_after_a_gap():
    mission, config = _overconfident_case()
    sol = process(mission, filter=config)
    m = sol.metrics
    assert m["events"]["reacquisitions"]["usbl"] >= 1
    assert m["streams"]["usbl"]["refused"]["gate"] >= 3
    t = sol.solution["t"].to_numpy()
    err = _horizontal_error(sol.solution, mission.get("truth"))
    i_gap_end = np.searchsorted(t, 200.0)
    assert err[i_gap_end] > 20.0 > 3 * sol.solution["sigma_north"].iloc[i_gap_end]
    assert err[-1] < 5.0  # re-acquired: the filter follows the fixes again
