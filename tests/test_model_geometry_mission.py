"""A vehicle with geometry and no vehicles/ entry: `full` runs on its geometry prior, and
`navfusion identify` writes a loadable entry with provenance and standard errors."""

import logging
import tomllib

import numpy as np
import pytest
from typer.testing import CliRunner

from navfusion.cli import app
from navfusion.errors import MissionError
from navfusion.io import load_mission, save_mission
from navfusion.model import load_params
from navfusion.sim.scenario import simulate

# about five minutes of a REMUS-100-class vehicle, bottom-locked, with two turns
SCENARIO = """
name = "geometry-only"
description = "short bottom-locked survey of a vehicle without a vehicles/ model entry"
seed = 5
[datum]
lat = 41.5
lon = -70.6
[vehicle]
name = "remus100"
initial_depth = 30.0
initial_speed = 1.5
[sensors]
imu = "imu-navigation"
dvl = "dvl-1200khz"
adcp = "dvl-1200khz"
depth = "depth"
gnss = ""
[rates]
dvl = 5.0
adcp = 1.0
depth = 2.0
[current]
speed = 0.2
direction_deg = 60.0
[seabed]
depth = 40.0
[[plan]]
heading_deg = 0.0
altitude = 10.0
rpm = 1500
duration = 60
[[plan]]
lawnmower = { origin = [100.0, 0.0], heading_deg = 90.0, lines = 2, spacing = 30.0, \
length = 120.0, altitude = 10.0, rpm = 1500 }
"""


@pytest.fixture(scope="module")
def mission_dir(tmp_path_factory):
    """The simulated mission saved with its vehicle renamed to one without an entry, its
    geometry (written by the simulator) completed with the design point a user knows."""
    root = tmp_path_factory.mktemp("geometry")
    scenario = root / "geometry-only.toml"
    scenario.write_text(SCENARIO)
    folder = save_mission(simulate(scenario), root / "mission", format="parquet")
    settings = folder / "mission.toml"
    text = settings.read_text()
    assert 'name = "remus100"' in text
    text = text.replace('name = "remus100"', 'name = "newauv"', 1)
    text = text.replace("mass = 37.0", "mass = 37.0\nnominal_rpm = 1500.0\nnominal_speed = 1.54", 1)
    settings.write_text(text)
    return folder


def test_full_runs_on_the_geometry_prior(mission_dir, caplog):
    from navfusion.pipeline import process

    mission = load_mission(mission_dir)
    assert mission.settings.vehicle.name == "newauv"
    assert mission.settings.vehicle.nominal_speed == 1.54
    with caplog.at_level(logging.WARNING, logger="navfusion.aiding"):
        sol = process(mission, "full")
    # said once, though the model velocity, WVAM and observer of every pass build it
    assert sum("geometry prior" in r.getMessage() for r in caplog.records) == 1
    assert sol.metrics["streams"]["model_velocity"]["used"] > 0
    acc = sol.metrics["accuracy"]["whole_run"]
    # measured 0.73 %DT (ins-dvl 0.29, the true model 0.30); a prior with the steady speed
    # wrong (no design point: 34 %DT) fails this
    assert np.isfinite(sol.solution["lat"]).all() and acc["final_pct_dt"] < 2.0


def test_without_geometry_the_missing_entry_is_reported(mission_dir, tmp_path):
    from navfusion.pipeline import process

    folder = tmp_path / "bare"
    mission = load_mission(mission_dir)
    save_mission(mission, folder, format="parquet")
    settings = folder / "mission.toml"
    doc = tomllib.loads(settings.read_text())
    lines = [
        line
        for line in settings.read_text().splitlines()
        if not line.startswith(("length", "diameter", "mass", "nominal"))
    ]
    assert doc["vehicle"]["mass"] == 37.0
    settings.write_text("\n".join(lines) + "\n")
    with pytest.raises(MissionError, match="no such vehicles entry.*length, diameter and mass"):
        process(load_mission(folder), "model-aided")


def test_identify_writes_a_loadable_entry_with_provenance(mission_dir, tmp_path):
    out = tmp_path / "newauv-3dof.toml"
    result = CliRunner().invoke(app, ["identify", str(mission_dir), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "geometry prior" in result.output
    params = load_params(out)
    doc = tomllib.loads(out.read_text())
    ident = doc["identification"]
    assert "regularised by the prior" in ident["method"]
    assert ident["mission"].endswith("mission") and ident["samples"] > 1000
    assert ident["spans"] and all(b > a for a, b in ident["spans"])
    assert doc["vehicle"]["name"] == "newauv"
    # standard errors written and read back; damping kept negative
    assert params.sigma is not None and np.all(params.sigma >= 0.0)
    assert params.alpha[2] < 0 and params.beta[1] < 0 and params.gamma[1] < 0
    # the surge, excited by every straight run, is identified: its doubt shrinks
    prior = load_params(out).sigma  # written posterior
    assert prior[2] < 0.5 * 0.0768  # the prior's a3 sigma (remus100-3dof alpha_sigma[2])


def test_an_entry_made_for_another_size_is_named(mission_dir, tmp_path, caplog):
    """The issue's user: a 1.33 m REMUS 100 named "remus100" gets the 1.6 m class's entry,
    and the log says the entry was made for another length and mass."""
    import shutil

    from navfusion.aiding import vehicle_params
    from navfusion.filter.config import load_filter

    folder = tmp_path / "short"
    shutil.copytree(mission_dir, folder)
    settings = folder / "mission.toml"
    text = settings.read_text().replace('name = "newauv"', 'name = "remus100"', 1)
    text = text.replace("length = 1.6", "length = 1.33", 1).replace("mass = 37.0", "mass = 30.48")
    settings.write_text(text)
    with caplog.at_level(logging.WARNING, logger="navfusion.aiding"):
        params = vehicle_params(
            load_mission(folder), load_filter("model-aided").aiding.model_velocity
        )
    assert params.source.endswith("remus100-3dof.toml")
    messages = " ".join(r.getMessage() for r in caplog.records)
    assert "length = 1.33 (the model's 1.6)" in messages and "another vehicle" in messages
    assert "mass = 30.48 (the model's 37)" in messages and "diameter" not in messages


def test_wvam_and_the_observer_read_the_model_identified_on_line(mission_dir):
    """With identify = "rls" the model velocity, WVAM and observer of one run read one
    identification: the WVAM aid's current is wvam_from_navlog with the identified model,
    not with the geometry prior it started from."""
    from navfusion.aiding import (
        REGISTRY,
        BuildContext,
        mission_model,
        motion_response_current,
        vehicle_params,
    )
    from navfusion.filter.config import load_filter

    mission = load_mission(mission_dir)
    config = load_filter("full").with_aid("model_velocity", params="geometry", identify="rls")
    model = config.aiding.model_velocity
    prior = vehicle_params(mission, model)
    identified = mission_model(mission, model)
    assert mission_model(mission, model) is identified  # identified once per mission
    assert "regularised by the prior" in identified.source
    assert np.abs(identified.theta - prior.theta).max() > 1e-3
    context = BuildContext(config.layout(), config.profile_grid(), model=model)
    aid = REGISTRY["wvam"].build(mission, config.aiding.wvam, context)
    cols = ["current_n", "current_e", "current_d"]
    expected = motion_response_current("wvam", mission, identified)
    from_prior = motion_response_current("wvam", mission, prior)
    np.testing.assert_allclose(aid.table[cols].to_numpy(), expected[cols].to_numpy())
    assert np.abs(aid.table[cols].to_numpy() - from_prior[cols].to_numpy()).max() > 1e-3
    observer = REGISTRY["observer"].build(mission, config.aiding.observer, context)
    expected = motion_response_current("observer", mission, identified)
    np.testing.assert_allclose(observer.table[cols].to_numpy(), expected[cols].to_numpy())
