"""The command line: help everywhere, errors as one line with exit status 2."""

import pytest
from typer.testing import CliRunner

from navfusion.cli import app

runner = CliRunner()

TINY = """
name = "tiny"
description = "two minutes at the surface and at 10 m"
seed = 1
[datum]
lat = 10.0
lon = 20.0
[rates]
imu = 50.0
[seabed]
depth = 30.0
[[plan]]
heading_deg = 30.0
depth = 0.0
rpm = 700
duration = 40
[[plan]]
heading_deg = 30.0
depth = 10.0
rpm = 700
duration = 80
"""


def command_names():
    return [c.name or c.callback.__name__ for c in app.registered_commands]


@pytest.mark.parametrize("name", command_names())
def test_every_subcommand_has_help(name):
    result = runner.invoke(app, [name, "--help"])
    assert result.exit_code == 0, result.output
    assert "Usage" in result.output


def test_catalog_lists_scenarios():
    result = runner.invoke(app, ["catalog", "scenarios"])
    assert result.exit_code == 0
    assert "midwater-dvl-loss" in result.output


def test_simulate_then_validate(tmp_path):
    scenario = tmp_path / "tiny.toml"
    scenario.write_text(TINY)
    out = tmp_path / "mission"
    result = runner.invoke(app, ["simulate", str(scenario), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert (out / "imu.csv").exists() and (out / "truth.csv").exists()
    result = runner.invoke(app, ["validate", str(out)])
    assert result.exit_code == 0, result.output
    assert "imu" in result.output and "valid" in result.output


def test_validate_reports_file_row_and_column(tmp_path):
    (tmp_path / "mission.toml").write_text("[datum]\nlat = 1.0\nlon = 2.0\n")
    (tmp_path / "depth.csv").write_text("t,depth\n0.0,1.0\n1.0,abc\n")
    result = runner.invoke(app, ["validate", str(tmp_path)])
    assert result.exit_code == 2
    assert "depth.csv" in result.output and "row 2" in result.output
    assert "'depth'" in result.output


def test_unknown_scenario_exits_2(tmp_path):
    result = runner.invoke(app, ["simulate", "no-such-scenario", "--out", str(tmp_path / "x")])
    assert result.exit_code == 2
    assert "no such scenarios entry" in result.output


def _remus_file():
    from pathlib import Path

    for root in (Path(__file__).resolve().parents[2] / "shared", Path("/work/shared")):
        path = root / "data" / "ooi-mi-dataset" / "remus600" / "adcp_auv_51.pd0"
        if path.is_file():
            return path
    pytest.skip("../shared/data/ooi-mi-dataset (the REMUS 600 PD0 files) is not beside the clone")


def test_import_pd0_needs_a_datum_and_names_the_option(tmp_path):
    glider = _remus_file().parents[1] / "slocum-glider" / "ND161646.PD0"  # no position inside
    args = ["import", "pd0", str(glider), "--out", str(tmp_path / "m")]
    result = runner.invoke(app, args)
    assert result.exit_code == 2
    assert "--datum" in result.output


def test_import_process_dead_reckoning_and_export(tmp_path):
    mission = tmp_path / "m"
    result = runner.invoke(
        app,
        [
            "import",
            "pd0",
            str(_remus_file()),
            "--out",
            str(mission),
            "--datum",
            "41.55,-70.70",
            "--facing",
            "down",
        ],
    )
    assert result.exit_code == 0, result.output
    assert (mission / "dvl.csv").exists() and (mission / "attitude.csv").exists()
    out = tmp_path / "out"
    result = runner.invoke(
        app, ["process", str(mission), "--out", str(out), "--filter", "dvl-ahrs"]
    )
    assert result.exit_code == 0, result.output
    result = runner.invoke(app, ["export", str(out), "--format", "geojson"])
    assert result.exit_code == 0, result.output
    import json

    track = json.loads((out / "track.geojson").read_text())
    assert track["type"] in ("Feature", "FeatureCollection")
