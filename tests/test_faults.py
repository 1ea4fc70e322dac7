"""Fault injection on a simulated mission: the filter bridges, restarts, or the reader refuses."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from navfusion.errors import MissionError
from navfusion.io import load_mission, save_mission
from navfusion.metrics import horizontal_error, truth_ned
from navfusion.pipeline import process
from navfusion.sim import faults
from navfusion.sim.scenario import ScenarioSpec, load_scenario, simulate

T_FAULT = 120.0  # s after the first IMU sample
GAP_S = 600.0


def fault_mission() -> object:
    """16 min of dvl-survey with a USBL at 100 Hz IMU: room for a 10-minute IMU gap."""
    spec, _ = load_scenario("dvl-survey")
    data = spec.model_dump()
    data["sensors"]["usbl"] = "usbl"
    data["rates"].update(dvl=5.0, depth=2.0, usbl_interval_s=10.0, imu=100.0)
    data["plan"][-1]["lawnmower"]["lines"] = 3
    return simulate(ScenarioSpec.model_validate(data))


@pytest.fixture(scope="module")
def clean():
    return fault_mission()


@pytest.fixture(scope="module")
def truth_n(clean):
    d = clean.settings.datum
    return truth_ned(clean.get("truth"), (d.lat, d.lon, d.height))


@pytest.fixture(scope="module")
def t0(clean):
    return float(clean.get("imu")["t"].iloc[0])


@pytest.fixture(scope="module")
def clean_error(clean, truth_n):
    return horizontal_error(process(clean, filter="ins-dvl-usbl").solution, truth_n)


def _final_error(solution, truth_n) -> float:
    return float(horizontal_error(solution.solution, truth_n)["err_horizontal"].iloc[-1])


def test_short_imu_nan_burst_is_bridged_and_counted(clean, truth_n, t0, clean_error):
    m = faults.nan_burst(clean, "imu", t0 + T_FAULT, 0.02)
    sol = process(m, filter="ins-dvl-usbl")
    assert sol.metrics["streams"]["imu"]["refused"] == {"missing_value": 2}
    assert sol.metrics["events"]["discontinuities"] == []
    assert _final_error(sol, truth_n) < clean_error["err_horizontal"].iloc[-1] + 0.1


def test_long_imu_nan_burst_becomes_a_restart(clean, truth_n, t0):
    m = faults.nan_burst(clean, "imu", t0 + T_FAULT, 2.0)
    sol = process(m, filter="ins-dvl-usbl")
    assert sol.metrics["streams"]["imu"]["refused"] == {"missing_value": 200}
    (event,) = sol.metrics["events"]["discontinuities"]
    assert event["reason"] == "imu_gap" and event["t_end"] - event["t_start"] > 1.9
    assert sol.solution["discontinuity"].sum() == 1
    assert _final_error(sol, truth_n) < 1.0


@pytest.mark.parametrize(
    "stream, reason", [("dvl", "no_lock"), ("depth", "missing_value"), ("usbl", "missing_value")]
)
def test_aiding_nan_burst_is_refused_and_bridged(clean, truth_n, t0, stream, reason):
    m = faults.nan_burst(clean, stream, t0 + T_FAULT, 60.0)
    burst = faults._window(m.get(stream), t0 + T_FAULT, 60.0).sum()
    sol = process(m, filter="ins-dvl-usbl")
    assert sol.metrics["streams"][stream]["refused"][reason] == burst
    assert sol.metrics["events"]["discontinuities"] == []
    assert _final_error(sol, truth_n) < 1.0


@pytest.mark.parametrize("stream", ["imu", "dvl"])
def test_backwards_clock_is_a_contract_error(clean, t0, tmp_path, stream):
    m = faults.clock_jump(clean, stream, t0 + T_FAULT, 5.0)
    folder = tmp_path / "m"
    save_mission(clean, folder, format="parquet")
    m.get(stream).to_parquet(folder / f"{stream}.parquet", index=False)
    with pytest.raises(MissionError) as err:
        load_mission(folder)
    assert err.value.column == "t" and err.value.row is not None
    assert err.value.file.endswith(f"{stream}.parquet") and "not sorted" in err.value.message
    if stream == "imu":  # a Mission built in memory is refused by the same check
        with pytest.raises(MissionError, match="t not sorted"):
            process(m, filter="ins-dvl-usbl")


@pytest.mark.parametrize("duration, message", [(60.0, "not sorted"), (1.0, "duplicate t")])
def test_duplicated_block_is_a_contract_error(clean, t0, tmp_path, duration, message):
    usbl = clean.get("usbl")
    t_fix = float(usbl["t"][usbl["t"] >= t0 + T_FAULT].iloc[0])
    m = faults.duplicate_block(clean, "usbl", t_fix, duration)  # one fix, or six
    with pytest.raises(MissionError) as err:
        save_mission(m, tmp_path / "m")
    assert err.value.column == "t" and err.value.row is not None
    assert message in err.value.message


def test_dvl_spikes_are_refused(clean, truth_n, clean_error):
    m = faults.dvl_spikes(clean, 40, 3.0, seed=1)
    sol = process(m, filter="ins-dvl-usbl")
    refused = sol.metrics["streams"]["dvl"]["refused"]
    assert refused.get("gate", 0) + refused.get("out_of_range", 0) >= 38
    err = horizontal_error(sol.solution, truth_n)["err_horizontal"]
    assert err.max() < clean_error["err_horizontal"].max() + 0.2


def test_a_dvl_false_lock_is_refused_not_followed(clean, truth_n, t0, clean_error):
    """30 s of zero readings right after good ones: the sensor is wrong, not the filter
    (reacquire_outage 60 s), so every reading is refused and the track stays clean."""
    m = faults.dvl_false_lock(clean, t0 + T_FAULT, 30.0)
    sol = process(m, filter="ins-dvl-usbl")
    assert sol.metrics["streams"]["dvl"]["refused"]["gate"] >= 149
    assert sol.metrics["events"]["reacquisitions"]["dvl"] == 0
    err = horizontal_error(sol.solution, truth_n)["err_horizontal"]
    assert err.max() < clean_error["err_horizontal"].max() + 0.5


def test_a_false_lock_longer_than_the_outage_is_reacquired_and_recovered(clean, truth_n, t0):
    m = faults.dvl_false_lock(clean, t0 + T_FAULT, 90.0)
    sol = process(m, filter="ins-dvl-usbl")
    assert sol.metrics["streams"]["dvl"]["refused"]["gate"] >= 299  # 60 s at 5 Hz
    assert sol.metrics["events"]["reacquisitions"]["dvl"] >= 1
    # the false readings agree with each other, so they re-acquire along their consensus
    # until the true ones return; the USBL (2 m sigma) then holds the track within about
    # a metre (the offset the false lock left is inside its noise, so the filter's sigma
    # does not grow with it: a known limit, docs/filter.md)
    assert _final_error(sol, truth_n) < 1.5


def test_usbl_multipath_is_refused(clean, truth_n, clean_error):
    m = faults.usbl_multipath(clean, 8, 60.0, seed=2)
    sol = process(m, filter="ins-dvl-usbl")
    assert sol.metrics["streams"]["usbl"]["refused"]["gate"] >= 8
    err = horizontal_error(sol.solution, truth_n)["err_horizontal"]
    assert err.max() < clean_error["err_horizontal"].max() + 0.2


@pytest.mark.parametrize("smooth", [False, True])
def test_ten_minute_imu_gap_restarts_from_aiding(clean, truth_n, t0, smooth, tmp_path):
    m = faults.imu_gap(clean, t0 + T_FAULT, GAP_S)
    sol = process(m, filter="ins-dvl-usbl", smooth=smooth)
    (event,) = sol.metrics["events"]["discontinuities"]
    assert event["t_end"] - event["t_start"] == pytest.approx(GAP_S, abs=0.02)
    table = sol.solution
    inside = (table["t"] > event["t_start"]) & (table["t"] < event["t_end"])
    assert not inside.any()  # nothing is integrated across the gap
    flagged = table.loc[table["discontinuity"] == 1, "t"].to_numpy()
    assert flagged.size == 1 and flagged[0] >= event["t_end"]
    dvl = sol.metrics["streams"]["dvl"]["refused"]
    in_gap = faults._window(clean.get("dvl"), t0 + T_FAULT, GAP_S)
    assert dvl["imu_gap"] == in_gap.sum()
    # restarted from aiding: within a minute of the restart the error is back to metres
    err = horizontal_error(table, truth_n)
    after = err.loc[err["t"] > event["t_end"] + 60.0, "err_horizontal"]
    assert after.max() < 2.0
    sol.write(tmp_path / "out")
    written = pd.read_csv(tmp_path / "out" / "solution.csv")
    assert written["discontinuity"].to_numpy().sum() == 1


def test_smoother_threads_give_one_pass_numbers_across_a_restart(clean, t0, monkeypatch):
    """Replayed on three threads in batches of a few epochs, each side of an IMU-gap
    restart on its own, the smoother gives exactly the numbers of one thread."""
    from navfusion.filter import smoother

    m = faults.imu_gap(clean, t0 + T_FAULT, GAP_S)
    monkeypatch.setattr(smoother, "BATCH_EPOCHS", 5)
    one = process(m, filter="ins-dvl-usbl", smooth=True, threads=1)
    three = process(m, filter="ins-dvl-usbl", smooth=True, threads=3)
    assert len(one.metrics["events"]["discontinuities"]) == 1
    pd.testing.assert_frame_equal(one.solution, three.solution, check_exact=True)
    pd.testing.assert_frame_equal(one.sigmas, three.sigmas, check_exact=True)


def test_faults_leave_the_input_mission_unchanged(clean, t0):
    before = {name: df.copy() for name, df in clean.streams.items()}
    suite = faults.fault_suite(clean, t0 + T_FAULT)
    assert set(faults.FAULTS) <= {f for f in faults.FAULTS for name in suite if name.startswith(f)}
    for name, df in before.items():
        pd.testing.assert_frame_equal(clean.get(name), df)


def test_a_short_imu_gap_keeps_what_the_filter_knew(clean, truth_n, t0, clean_error):
    m = faults.imu_gap(clean, t0 + T_FAULT, 0.1)  # 10 rows at 100 Hz: a gap, not a hiccup
    sol = process(m, filter="ins-dvl-usbl")
    (event,) = sol.metrics["events"]["discontinuities"]
    after = sol.sigmas["t"] >= event["t_end"]
    # the heading is held (its sigma grows by 0.2 rad/s x 0.1 s), not reset to the navlog's 2 deg
    assert np.degrees(sol.sigmas.loc[after, "sigma_att_d"].iloc[0]) < 1.5
    err = horizontal_error(sol.solution, truth_n)["err_horizontal"]
    assert err.max() < clean_error["err_horizontal"].max() + 0.5  # cross-covariances dropped
    assert err.iloc[-1] < clean_error["err_horizontal"].iloc[-1] + 0.1
