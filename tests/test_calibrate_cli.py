"""navfusion calibrate on a real file: the misalignment it writes, applied on import, leaves
none behind."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from navfusion.cli import app

RIVERPRO = Path(__file__).resolve().parents[2] / "shared/data/mhkit-dolfyn/RiverPro_test01.PD0"
runner = CliRunner()


def test_calibrate_writes_the_misalignment_and_it_applies(tmp_path):
    if not RIVERPRO.is_file():
        pytest.skip("../shared/data/mhkit-dolfyn/RiverPro_test01.PD0 not found")
    first = tmp_path / "a"
    assert runner.invoke(app, ["import", "pd0", str(RIVERPRO), "--out", str(first)]).exit_code == 0
    result = runner.invoke(app, ["calibrate", str(first)])
    assert result.exit_code == 0, result.output
    doc = tomllib.loads((first / "dvl_calibration.toml").read_text())
    alpha = doc["dvl"]["heading_offset"]
    assert doc["dvl"]["mounting"] == [0.0, 0.0, alpha]
    assert 2.0 < alpha < 10.0  # the compass reads a few degrees off the GPS track
    second = tmp_path / "b"
    args = ["import", "pd0", str(RIVERPRO), "--out", str(second), "--heading-offset", str(alpha)]
    assert runner.invoke(app, args).exit_code == 0
    assert runner.invoke(app, ["calibrate", str(second)]).exit_code == 0
    again = tomllib.loads((second / "dvl_calibration.toml").read_text())
    assert abs(again["dvl"]["heading_offset"]) < 0.01
    assert again["dvl"]["scale"] == pytest.approx(doc["dvl"]["scale"], abs=1e-6)


def test_calibrate_without_a_reference_is_one_clear_error(tmp_path):
    glider = RIVERPRO.parents[1] / "ooi-mi-dataset/slocum-glider/ND161646.PD0"
    if not glider.is_file():
        pytest.skip("glider file not found")
    out = tmp_path / "g"
    args = ["import", "pd0", str(glider), "--out", str(out), "--datum", "41,-70"]
    assert runner.invoke(app, args).exit_code == 0
    result = runner.invoke(app, ["calibrate", str(out)])
    assert result.exit_code == 2
    assert "position stream" in result.output


def test_process_time_offset_moves_a_stream(tmp_path):
    import json

    if not RIVERPRO.is_file():
        pytest.skip("../shared/data/mhkit-dolfyn/RiverPro_test01.PD0 not found")
    mission = tmp_path / "m"
    imported = runner.invoke(app, ["import", "pd0", str(RIVERPRO), "--out", str(mission)])
    assert imported.exit_code == 0
    base = ["process", str(mission), "--filter", "dvl-ahrs", "--out"]
    bad = runner.invoke(app, [*base, str(tmp_path / "x"), "--time-offset", "imu=1"])
    assert bad.exit_code == 2 and "no stream imu" in bad.output
    # an hour off: no fix inside the DVL's span, a stream on another clock (exit 2)
    off = runner.invoke(app, [*base, str(tmp_path / "off"), "--time-offset", "gnss=3600"])
    assert off.exit_code == 2 and "gnss" in off.output and "another clock" in off.output
    # ten seconds: the fixes move with it, those past the DVL's end fall outside the span
    out = tmp_path / "shifted"
    result = runner.invoke(app, [*base, str(out), "--time-offset", "gnss=10"])
    assert result.exit_code == 0, result.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["mission"] == str(mission.resolve())
    plain = runner.invoke(app, [*base, str(tmp_path / "plain")])
    before = json.loads((tmp_path / "plain" / "metrics.json").read_text())["streams"]["gnss"]
    gnss = metrics["streams"]["gnss"]
    assert gnss["rows"] == before["rows"] == 922 and plain.exit_code == 0
    assert gnss["outside_span"] > before["outside_span"]
