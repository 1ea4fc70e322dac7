"""Each rule of the mission contract: one MissionError naming file, row and column."""

import pandas as pd
import pytest

from navfusion.errors import MissionError
from navfusion.io import load_mission
from navfusion.io.mission import prepare_mission

TOML = "[datum]\nlat = -41.2\nlon = 146.9\n"
IMU_HEADER = "t,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n"
ADCP_HEADER = "t,direction,bin,range,vx,vy,vz\n"


def mission_with(tmp_path, **files):
    (tmp_path / "mission.toml").write_text(TOML)
    for name, text in files.items():
        (tmp_path / name.replace("_", ".")).write_text(text)
    return tmp_path


def imu_rows(*rows):
    return IMU_HEADER + "".join(r + "\n" for r in rows)


def load_error(root) -> MissionError:
    with pytest.raises(MissionError) as info:
        load_mission(root)
    return info.value


def assert_where(err, file, row, column):
    assert (err.file, err.row, err.column) == (str(file), row, column)
    where = str(file) + (f", row {row}" if row is not None else "") + f", column '{column}'"
    assert str(err).startswith(where + ": ")


def test_missing_mission_toml(tmp_path):
    (tmp_path / "imu.csv").write_text(imu_rows("0,0,0,0,0,0,-9.8"))
    err = load_error(tmp_path)
    assert (err.file, err.row, err.column) == (str(tmp_path / "mission.toml"), None, None)
    assert "mission.toml" in str(err) and "missing" in str(err)


def test_not_a_folder(tmp_path):
    err = load_error(tmp_path / "nowhere")
    assert err.file == str(tmp_path / "nowhere") and "no such directory" in err.message


def test_both_csv_and_parquet(tmp_path):
    root = mission_with(tmp_path, depth_csv="t,depth\n0,1\n")
    pd.DataFrame({"t": [0.0], "depth": [1.0]}).to_parquet(root / "depth.parquet")
    err = load_error(root)
    assert "depth.csv" in str(err) and "depth.parquet" in str(err)


def test_missing_required_column(tmp_path):
    root = mission_with(tmp_path, dvl_csv="t,vx,vz,altitude\n0,1,0,5\n")
    assert_where(load_error(root), root / "dvl.csv", None, "vy")


def test_non_numeric_cell_reports_the_first_bad_cell(tmp_path):
    rows = [f"{k},0,0,0,0,0,-9.8" for k in range(6)]
    rows[4] = "4,0,0,0,0,x,-9.8"
    rows[2] = "2,0,0,0,0,0,oops"
    root = mission_with(tmp_path, imu_csv=imu_rows(*rows))
    err = load_error(root)
    assert_where(err, root / "imu.csv", 3, "accel_z")
    assert "'oops'" in err.message


def test_non_numeric_cell_deep_in_a_large_file(tmp_path):
    rows = [f"{k * 0.005!r},0,0,0,0,0,-9.8" for k in range(300_000)]
    rows[271_828] = rows[271_828].replace(",0,0,0,0,0,", ",0,0,1.2.3,0,0,")
    root = mission_with(tmp_path, imu_csv=imu_rows(*rows))
    assert_where(load_error(root), root / "imu.csv", 271_829, "gyro_z")


def test_non_numeric_cell_in_parquet(tmp_path):
    root = mission_with(tmp_path)
    pd.DataFrame({"t": [0.0, 1.0, 2.0], "depth": ["1.0", "2.5", "deep"]}).to_parquet(
        root / "depth.parquet"
    )
    assert_where(load_error(root), root / "depth.parquet", 3, "depth")


@pytest.mark.parametrize("t", ["", "NaN", "inf", "-inf"])
def test_t_must_be_finite(tmp_path, t):
    root = mission_with(tmp_path, depth_csv=f"t,depth\n0,1\n{t},2\n2,3\n")
    assert_where(load_error(root), root / "depth.csv", 2, "t")


def test_t_must_be_sorted(tmp_path):
    root = mission_with(tmp_path, depth_csv="t,depth\n0,1\n1,1\n3,1\n2,1\n")
    err = load_error(root)
    assert_where(err, root / "depth.csv", 4, "t")
    assert "not sorted" in err.message


def test_duplicate_t(tmp_path):
    root = mission_with(tmp_path, usbl_csv="t,lat,lon\n0,1,1\n5,1,1\n5,1,2\n")
    err = load_error(root)
    assert_where(err, root / "usbl.csv", 3, "t")
    assert "duplicate" in err.message and "row 2" in err.message


def test_exact_duplicate_row_is_dropped_and_counted(tmp_path):
    root = mission_with(tmp_path, usbl_csv="t,lat,lon\n0,1,1\n5,1,1\n5,1,1\n")
    mission = load_mission(root)
    assert mission.get("usbl")["t"].tolist() == [0.0, 5.0]
    assert mission.intake.counts() == {"usbl": {"duplicate": 1}}


def test_adcp_key_is_t_direction_bin(tmp_path):
    ok = ADCP_HEADER + "0,up,0,1,0,0,0\n0,up,1,1.5,0,0,0\n0,down,0,1,0,0,0\n1,up,0,1,0,0,0\n"
    assert len(load_mission(mission_with(tmp_path, adcp_csv=ok)).get("adcp")) == 4
    (tmp_path / "adcp.csv").write_text(ok + "1,down,0,1,0,0,0\n1,up,0,1,,,\n")
    err = load_error(tmp_path)
    assert_where(err, tmp_path / "adcp.csv", 6, "t")
    assert "same as row 4" in err.message


@pytest.mark.parametrize("direction", ["sideways", "UP", ""])
def test_adcp_direction(tmp_path, direction):
    text = ADCP_HEADER + f"0,up,0,1,0,0,0\n0,{direction},1,1,0,0,0\n"
    root = mission_with(tmp_path, adcp_csv=text)
    assert_where(load_error(root), root / "adcp.csv", 2, "direction")


@pytest.mark.parametrize("bin_", ["-1", "1.5", "", "one"])
def test_adcp_bin_is_a_non_negative_integer(tmp_path, bin_):
    text = ADCP_HEADER + f"0,up,0,1,0,0,0\n0,up,{bin_},1,0,0,0\n"
    root = mission_with(tmp_path, adcp_csv=text)
    assert_where(load_error(root), root / "adcp.csv", 2, "bin")


def test_row_with_wrong_field_count(tmp_path):
    root = mission_with(tmp_path, depth_csv="t,depth\n0,1\n1,2,3\n")
    err = load_error(root)
    assert (err.file, err.row) == (str(root / "depth.csv"), 2)


def test_column_named_twice(tmp_path):
    root = mission_with(tmp_path, depth_csv="t,depth,depth\n0,1,1\n")
    assert_where(load_error(root), root / "depth.csv", None, "depth")


def test_empty_file(tmp_path):
    root = mission_with(tmp_path, imu_csv="")
    err = load_error(root)
    assert err.file == str(root / "imu.csv") and "no header" in err.message


def test_zero_byte_optional_stream_is_absent_with_a_note(tmp_path):
    mission = load_mission(mission_with(tmp_path, depth_csv=""))
    assert "depth" not in mission and mission.intake.empty == ["depth"]
    assert "warning: depth: no rows, treated as absent" in mission.intake.lines()
    (tmp_path / "depth.csv").write_text("t,depth\n")  # a header alone: read, then absent
    assert len(load_mission(tmp_path).get("depth")) == 0
    checked = prepare_mission(load_mission(tmp_path))
    assert "depth" not in checked and checked.intake.empty == ["depth"]


def test_bad_mission_toml_key_is_reported_by_load_mission(tmp_path):
    root = mission_with(tmp_path)
    (root / "mission.toml").write_text(TOML + "[usbl]\nsigma = 3.0\n")
    assert_where(load_error(root), root / "mission.toml", None, "usbl.sigma")


def test_missing_values_in_data_columns_are_not_errors(tmp_path):
    text = "t,vx,vy,vz,altitude\n0,,NaN,nan,\n1, 0.5 ,0,0,12\n"
    dvl = load_mission(mission_with(tmp_path, dvl_csv=text)).get("dvl")
    assert dvl.iloc[0].isna().sum() == 4 and dvl["vx"].iloc[1] == 0.5


@pytest.mark.parametrize("cut", ["5,1", "5,1,1.5e", "5,1,-"])
def test_a_cut_last_row_is_dropped_and_counted(tmp_path, cut):
    root = mission_with(tmp_path, usbl_csv="t,lat,lon\n0,1,1\n2,1,1\n" + cut)
    mission = load_mission(root)
    assert mission.get("usbl")["t"].tolist() == [0.0, 2.0]
    assert mission.intake.counts() == {"usbl": {"truncated": 1}}


def test_a_whole_last_row_without_newline_is_kept(tmp_path):
    root = mission_with(tmp_path, usbl_csv="t,lat,lon\n0,1,1\n2,1,1.5")
    assert load_mission(root).get("usbl")["lon"].tolist() == [1.0, 1.5]


def test_a_bad_last_cell_that_is_no_cut_number_is_still_an_error(tmp_path):
    err = load_error(mission_with(tmp_path, usbl_csv="t,lat,lon\n0,1,1\n2,1,abc"))
    assert_where(err, tmp_path / "usbl.csv", 2, "lon")
