"""Wrong input that is well formed: impossible samples refused and counted, unit mistakes
and foreign clocks refused with the file, the column and the likely unit (issue 24)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
from robust_mission import FILTER, small_mission

from navfusion.errors import MissionError
from navfusion.io import load_mission
from navfusion.io.mission import prepare_mission
from navfusion.io.plausibility import GRADE_RANGES, imu_ranges
from navfusion.pipeline import process


def edited(stream: str, edit) -> object:
    """A copy of the small mission with ``edit(frame)`` applied to a copy of one stream."""
    mission = small_mission()
    frame = mission.streams[stream].copy()
    edit(frame)
    return dataclasses.replace(mission, streams={**mission.streams, stream: frame})


def scaled(stream, columns, factor):
    def edit(frame):
        for c in columns:
            frame[c] = frame[c] * factor

    return edited(stream, edit)


def refusal(mission) -> MissionError:
    with pytest.raises(MissionError) as info:
        prepare_mission(mission)
    return info.value


@pytest.fixture(scope="module")
def clean():
    return process(small_mission(), filter=FILTER)


def peak(solution) -> float:
    return solution.metrics["accuracy"]["whole_run"]["peak_pct_dt"]


def test_the_clean_mission_passes_untouched():
    checked = prepare_mission(small_mission())
    assert checked.intake.counts() == {} and checked.intake.warnings == []
    for name, frame in small_mission().streams.items():  # extra int columns become float
        pd.testing.assert_frame_equal(checked.streams[name], frame, check_dtype=False)


def test_grade_ranges_are_the_datasheets_and_mission_toml_overrides_them():
    settings = small_mission().settings  # navigation grade
    gyro, accel = imu_ranges(settings)
    assert gyro == pytest.approx(np.radians(750.0)) and accel == pytest.approx(15 * 9.80665)
    imu = settings.imu.model_copy(update={"gyro_range": 100.0, "accel_range": 2.0})
    gyro, accel = imu_ranges(settings.model_copy(update={"imu": imu}))
    assert gyro == pytest.approx(np.radians(100.0)) and accel == pytest.approx(2 * 9.80665)
    assert GRADE_RANGES["mems"] == (2000.0, 16.0)


@pytest.mark.parametrize(
    ("column", "value"), [("gyro_x", 1000.0), ("gyro_y", 1e308), ("accel_z", -np.inf)]
)
def test_an_impossible_imu_sample_is_refused_counted_and_bridged(clean, column, value):
    def edit(frame):
        frame.loc[5000, column] = value

    solution = process(edited("imu", edit), filter=FILTER)
    imu = solution.metrics["streams"]["imu"]
    assert imu["refused"] == {"out_of_range": 1}
    assert imu["rows"] == imu["used"] + 1 + imu["outside_span"]
    assert peak(solution) <= 1.5 * peak(clean)


def test_an_impossible_dvl_depth_and_fix_sample_are_refused(clean):
    mission = small_mission()
    dvl, depth, usbl = (mission.streams[n].copy() for n in ("dvl", "depth", "usbl"))
    dvl.loc[100, "vx"] = 40.0  # beyond the 10 m/s rating
    depth.loc[50, "depth"] = -30.0  # 30 m above the surface
    usbl.loc[3, "lat"] = usbl.loc[3, "lat"] + 5.0  # 550 km north
    usbl.loc[4, "sigma_h"] = 0.0
    usbl.loc[5, "sigma_h"] = np.inf
    streams = {**mission.streams, "dvl": dvl, "depth": depth, "usbl": usbl}
    solution = process(dataclasses.replace(mission, streams=streams), filter=FILTER)
    streams = solution.metrics["streams"]
    assert streams["dvl"]["refused"].get("out_of_range") == 1
    assert streams["depth"]["refused"].get("out_of_range") == 1
    assert streams["usbl"]["refused"].get("out_of_range") == 3
    for entry in streams.values():
        assert (
            entry["rows"] == entry["used"] + sum(entry["refused"].values()) + entry["outside_span"]
        )
    assert peak(solution) <= 1.5 * peak(clean)


def test_nan_sigma_h_keeps_the_mission_default():
    def edit(frame):
        frame.loc[3, "sigma_h"] = np.nan

    assert prepare_mission(edited("usbl", edit)).intake.counts() == {}


def test_gyro_in_degrees_per_second():
    err = refusal(scaled("imu", ["gyro_x", "gyro_y", "gyro_z"], 180 / np.pi))
    assert (err.file, err.column) == ("mission/imu", "gyro_z") and "deg/s" in err.message


def test_gyro_in_degrees_per_second_without_a_heading_stream():
    mission = scaled("imu", ["gyro_x", "gyro_y", "gyro_z"], 180 / np.pi * 60)  # a hard turner
    streams = {k: v for k, v in mission.streams.items() if k not in ("navlog",)}
    err = refusal(dataclasses.replace(mission, streams=streams))
    assert err.column.startswith("gyro") and "deg/s" in err.message


def test_accel_in_g():
    err = refusal(scaled("imu", ["accel_x", "accel_y", "accel_z"], 1 / 9.80665))
    assert err.column.startswith("accel") and "likely g" in err.message


def test_depth_positive_up():
    err = refusal(scaled("depth", ["depth"], -1.0))
    assert (err.file, err.column) == ("mission/depth", "depth")
    assert "positive up" in err.message


def test_dvl_in_centimetres_per_second():
    err = refusal(scaled("dvl", ["vx", "vy", "vz"], 100.0))
    assert (err.file, err.column) == ("mission/dvl", "vx") and "cm/s" in err.message


def test_usbl_lat_lon_swapped():
    def edit(frame):
        frame["lat"], frame["lon"] = frame["lon"].copy(), frame["lat"].copy()

    err = refusal(edited("usbl", edit))
    assert (err.file, err.column) == ("mission/usbl", "lat") and "swapped" in err.message


def test_usbl_in_radians():
    err = refusal(scaled("usbl", ["lat", "lon"], np.pi / 180))
    assert err.column == "lat" and "radians" in err.message


def test_a_stream_on_another_clock():
    def edit(frame):
        frame["t"] = frame["t"] + 1.7e9

    err = refusal(edited("usbl", edit))
    assert err.column == "t" and "another clock" in err.message
    assert "usbl spans 1.7e+09" in err.message and "imu spans 0 to 200 s" in err.message


def test_a_stream_in_milliseconds():
    err = refusal(scaled("dvl", ["t"], 1000.0))
    assert err.column == "t" and "milliseconds" in err.message


def test_an_imu_clock_in_milliseconds():
    err = refusal(scaled("imu", ["t"], 1000.0))
    assert (err.file, err.column) == ("mission/imu", "t") and "milliseconds" in err.message


def test_a_stream_mostly_outside_the_imu_span_is_flagged():
    def edit(frame):
        frame["t"] = frame["t"] + 150.0  # 15 of the 21 fixes after the IMU's last sample

    checked = prepare_mission(edited("usbl", edit))
    assert len(checked.intake.warnings) == 1
    assert "usbl: only 29% of its rows" in checked.intake.warnings[0]


def test_validate_and_process_of_a_folder_check_plausibility(tmp_path):
    from robust_mission import write_small_mission

    root = write_small_mission(tmp_path / "m")
    text = (root / "depth.csv").read_text().splitlines()
    header, rows = text[0], text[1:]
    flipped = [f"{r.split(',')[0]},{-float(r.split(',')[1])!r}" for r in rows]
    (root / "depth.csv").write_text("\n".join([header, *flipped]) + "\n")
    loaded = load_mission(root)  # the contract's checks alone: the form is right
    with pytest.raises(MissionError) as info:
        prepare_mission(loaded)
    assert info.value.file == str(root / "depth.csv")
    with pytest.raises(MissionError):
        process(root, filter=FILTER)


def test_absurd_depths_that_once_stopped_the_run_are_refused(clean):
    """40 depths of 1e200 m: finite, so once gated until re-acquisition squared them to
    an infinite variance (CovarianceError); now refused before the filter."""

    def edit(frame):
        frame.loc[frame.index[frame["t"] >= 100.0][:40], "depth"] = 1e200

    solution = process(edited("depth", edit), filter=FILTER)
    assert solution.metrics["streams"]["depth"]["refused"] == {"out_of_range": 40}
    assert peak(solution) <= 1.5 * peak(clean)


def test_a_duplicate_block_through_the_api_is_fused_once(clean):
    mission = small_mission()
    usbl = mission.streams["usbl"]
    doubled = pd.concat([usbl.iloc[:10], usbl.iloc[5:10], usbl.iloc[10:]], ignore_index=True)
    streams = {**mission.streams, "usbl": doubled}
    solution = process(dataclasses.replace(mission, streams=streams), filter=FILTER)
    entry = solution.metrics["streams"]["usbl"]
    assert entry["rows"] == len(usbl) + 5 and entry["refused"]["duplicate"] == 5
    fused = solution.innovations[solution.innovations["stream"] == "usbl"]
    assert len(fused) == len(usbl)  # each fix gated once, as in the clean run
    assert peak(solution) == pytest.approx(peak(clean))


def test_api_errors_are_mission_errors():
    mission = small_mission()
    with pytest.raises(MissionError, match="settings must be a MissionSettings"):
        process(dataclasses.replace(mission, settings={"datum": {}}), filter=FILTER)
    broken = {**mission.streams, "dvl": mission.streams["dvl"].drop(columns=["vy"])}
    with pytest.raises(MissionError, match="required column missing") as info:
        process(dataclasses.replace(mission, streams=broken), filter=FILTER)
    assert info.value.column == "vy"
    with pytest.raises(MissionError, match="must be a pandas DataFrame"):
        process(dataclasses.replace(mission, streams={**mission.streams, "imu": [1, 2]}))
    with pytest.raises(MissionError, match="not a stream of the mission format"):
        process(dataclasses.replace(mission, streams={**mission.streams, "sonar": usbl_like()}))


def usbl_like():
    return small_mission().streams["usbl"]


def test_a_loaded_mission_processed_twice_is_checked_both_times(tmp_path):
    from robust_mission import write_small_mission

    root = write_small_mission(tmp_path / "m")
    imu = pd.read_csv(root / "imu.csv")
    imu.loc[5000, "gyro_x"] = 1000.0
    imu.to_csv(root / "imu.csv", index=False)
    loaded = load_mission(root)
    for _ in range(2):
        solution = process(loaded, filter=FILTER)
        assert solution.metrics["streams"]["imu"]["refused"] == {"out_of_range": 1}
    assert loaded.streams["imu"].loc[5000, "gyro_x"] == 1000.0  # the caller's table kept
    assert not loaded.intake.plausible


def test_adcp_bins_are_checked_against_the_rating():
    mission = small_mission()
    t = mission.streams["dvl"]["t"].to_numpy()[:50]
    bins = {"bin": np.tile([0, 1], 50), "range": np.tile([1.0, 1.5], 50)}
    adcp = pd.DataFrame({"t": np.repeat(t, 2), "direction": "down", **bins, "vx": -1.5,
                         "vy": 0.0, "vz": 0.0})  # fmt: skip
    spiked = adcp.copy()
    spiked.loc[7, "vx"] = 80.0
    streams = {**mission.streams, "adcp": spiked}
    checked = prepare_mission(dataclasses.replace(mission, streams=streams))
    assert checked.intake.counts() == {"adcp": {"out_of_range": 1}}
    assert np.isnan(checked.streams["adcp"].loc[7, "vx"])
    adcp["vx"] = adcp["vx"] * 100.0
    err = refusal(dataclasses.replace(mission, streams={**mission.streams, "adcp": adcp}))
    assert (err.file, err.column) == ("mission/adcp", "vx") and "cm/s" in err.message


def test_tables_replaced_after_loading_or_checking_are_checked_again(tmp_path):
    from robust_mission import write_small_mission

    loaded = load_mission(write_small_mission(tmp_path / "m"))
    checked = prepare_mission(loaded)
    assert prepare_mission(checked) is checked  # nothing replaced: not checked twice
    dvl = loaded.streams["dvl"].iloc[::-1].reset_index(drop=True)  # t backwards
    for mission in (loaded, checked):
        replaced = dataclasses.replace(mission, streams={**mission.streams, "dvl": dvl})
        with pytest.raises(MissionError, match="t not sorted") as info:
            prepare_mission(replaced)
        assert info.value.column == "t"
    spiked = loaded.streams["dvl"].copy()
    spiked.loc[3, "vx"] = 99.0
    again = prepare_mission(dataclasses.replace(checked, streams={**checked.streams,
                                                                  "dvl": spiked}))  # fmt: skip
    assert again.intake.counts() == {"dvl": {"out_of_range": 1}}
