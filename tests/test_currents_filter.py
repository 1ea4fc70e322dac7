"""Current states in the filter: catalogue entries, the distance-scaled correlation, the
current-profile layout, and a short simulated mission through `full` with currents.csv."""

import numpy as np
import pandas as pd
import pytest

import navfusion.pipeline as pipeline
from navfusion.errors import MissionError
from navfusion.filter.config import load_filter, parse_filter
from navfusion.filter.mission_fit import fit_to_mission
from navfusion.filter.noise import ProcessModel, current_correlation_time
from navfusion.io.settings import MissionSettings
from navfusion.pipeline import process
from navfusion.sim.scenario import ScenarioSpec, simulate

SHORT = {
    "name": "short-currents",
    "description": "5 min: surface, a descent to 40 m without bottom lock, level flight",
    "seed": 11,
    "datum": {"lat": 45.0, "lon": -60.0},
    "sensors": {"adcp": "dvl-1200khz"},
    "rates": {"imu": 100.0, "dvl": 5.0, "adcp": 1.0},
    "current": {"speed": 0.25, "direction_deg": 60.0, "profile": "linear", "scale_depth": 60.0,
                "deep_fraction": 0.2, "turbulence_sigma": 0.01},
    "seabed": {"depth": 80.0},
    "plan": [
        {"heading_deg": 0.0, "depth": 0.0, "rpm": 700, "duration": 40},
        {"heading_deg": 0.0, "depth": 40.0, "rpm": 700, "depth_tolerance": 1.0,
         "pitch_max_deg": 20.0},
        {"heading_deg": 90.0, "depth": 40.0, "rpm": 700, "duration": 120},
    ],
}  # fmt: skip


@pytest.fixture(scope="module")
def short_mission():
    return simulate(ScenarioSpec.model_validate(SHORT))


def test_catalogue_entries_and_layouts():
    full = load_filter("full")
    assert {"dvl", "depth", "usbl", "gnss", "adcp", "model_velocity", "wvam", "observer"} == set(
        full.aiding.enabled
    )
    layout = full.layout()
    assert layout.n_layers == 30 and layout.n == 15 + 1 + 3 + 3 + 1 + 3 + 60 == len(layout.names)
    assert layout.names[layout.current_profile] == "layer0_n"
    aided = load_filter("model-aided")
    assert "model_velocity" in aided.aiding.enabled and "adcp" not in aided.aiding.enabled
    assert aided.layout().current != -1 and aided.layout().current_profile == -1


def test_profile_limits_and_distance_correlation():
    with pytest.raises(MissionError, match="bottom"):
        parse_filter({"description": "x", "states": {"current_profile": {
            "top": 10.0, "bottom": 5.0, "thickness": 1.0}}}, "f.toml")  # fmt: skip
    cfg = parse_filter({"description": "x", "states": {"current": {
        "sigma": 0.1, "correlation_time": 600.0, "correlation_distance": 1200.0, "speed": 2.0}}},
        "f.toml")  # fmt: skip
    assert current_correlation_time(cfg.states.current) == pytest.approx(1 / (1 / 600 + 2 / 1200))
    navlog = pd.DataFrame({"u": [1.0, 1.0, 1.0], "v": [0.0] * 3, "w": [0.0] * 3})
    assert current_correlation_time(cfg.states.current, navlog) == pytest.approx(400.0)


def test_estuary_entry_declares_the_model_error(short_mission):
    """filters/full-estuary: full with the water-forced model at 5 Hz and the model's
    error as a Gauss-Markov state of 3 body axes, before the profile layers."""
    cfg = load_filter("full-estuary")
    mv = cfg.aiding.model_velocity
    assert (mv.surge, mv.heave, mv.rate) == ("force_balance", "force_balance", 5.0)
    layout = cfg.layout()
    assert layout.model_bias == 15 + 1 + 3 + 3 + 1 + 3 == layout.current_profile - 3
    model = ProcessModel.for_mission(short_mission.settings, cfg, layout)
    b = slice(layout.model_bias, layout.model_bias + 3)
    np.testing.assert_allclose(model.q[b], 2 * 0.05**2 / 3.0)
    np.testing.assert_allclose(model.sigma0[b], 0.05)
    assert model.tau[4] == 3.0


def test_process_noise_of_layers_is_a_random_walk(short_mission):
    cfg = load_filter("full")
    layout = cfg.layout()
    model = ProcessModel.for_mission(short_mission.settings, cfg, layout)
    k = layout.current_profile
    np.testing.assert_allclose(model.q[k:], 0.05**2 / 3600.0)
    np.testing.assert_allclose(model.sigma0[k:], 0.5)


def test_full_writes_every_current_and_its_accuracy(short_mission, tmp_path):
    sol = process(short_mission, "full")
    sol.write(tmp_path)
    currents = pd.read_csv(tmp_path / "currents.csv")
    assert list(currents.columns) == ["t", "method", "current_n", "current_e", "current_d"]
    assert set(currents["method"]) == {"wvam", "observer", "filter"}
    for name, acc in sol.metrics["streams"].items():
        assert acc["rows"] == acc["used"] + sum(acc["refused"].values()) + acc["outside_span"], name
    assert sol.metrics["streams"]["adcp"]["used"] > 0
    report = sol.metrics["accuracy"]["currents"]
    assert set(report) == {"wvam", "observer", "filter"}
    assert set(report["filter"]) == {"truth", "adcp"}
    for axis in "ne":
        truth = report["filter"]["truth"][axis]
        assert {"se", "std", "mean", "rms", "error_pct"} <= set(truth)
        assert truth["rms"] < 0.05  # m/s against the simulated current at the vehicle
    inn = sol.innovations
    adcp = inn[inn["stream"] == "adcp"]
    assert adcp["dof"].nunique() > 1 and (adcp["dof"] % 3 == 0).all()


def test_adcp_reference_and_eq17_error():
    from navfusion.metrics import adcp_current, current_accuracy

    t = np.arange(5.0)
    yaw = 90.0  # body x points east
    solution = pd.DataFrame({"t": t, "roll": 0.0, "pitch": 0.0, "yaw": yaw, "vn": 0.0,
                             "ve": 2.0, "vd": 0.0})  # fmt: skip
    # water at rest relative to NED 0.3 north: relative to the vehicle (-2, 0.3, 0) NED,
    # in body axes (x east, y south) -> (-2.0, -0.3, 0); the far bin is noise to ignore
    adcp = pd.DataFrame({"t": np.repeat(t, 2), "direction": "down", "bin": np.tile([0, 1], 5),
                         "range": np.tile([0.7, 1.2], 5), "vx": np.tile([-2.0, 9.0], 5),
                         "vy": np.tile([-0.3, 9.0], 5), "vz": 0.0})  # fmt: skip
    ref = adcp_current(adcp, solution)
    np.testing.assert_allclose(ref[["current_n", "current_e", "current_d"]].to_numpy(),
                               np.tile([0.3, 0.0, 0.0], (5, 1)), atol=1e-12)  # fmt: skip
    est = ref.assign(current_n=0.27)
    acc = current_accuracy(est, ref)
    assert acc["n"]["error_pct"] == pytest.approx(10.0) and acc["n"]["error_pct_n"] == 5
    assert acc["e"]["error_pct"] is None  # no reference fast enough to divide by


def test_layers_the_mission_never_reaches_change_nothing(short_mission, monkeypatch):
    """fit_to_mission keeps the layers between the shallowest and deepest depth a vehicle
    sample or ADCP bin can reach, on the configured centres; the others are never
    observed nor correlated, so the solution with all 30 equals the trimmed one."""
    full = load_filter("full")
    fitted = fit_to_mission(full, short_mission)
    profile = fitted.states.current_profile
    assert 2 <= profile.n_layers < full.states.current_profile.n_layers
    assert profile.top % 35.0 == 0.0  # the same layer boundaries
    adcp = short_mission.get("adcp")
    deepest = short_mission.get("depth")["depth"].max() + adcp["range"].max()
    assert profile.bottom >= deepest
    trimmed = process(short_mission, "full", smooth=True)
    monkeypatch.setattr(pipeline, "fit_to_mission", lambda config, mission: config)
    whole = process(short_mission, "full", smooth=True)
    assert len(whole.metrics["states"]) == 86 > len(trimmed.metrics["states"])
    cols = ["north", "east", "down", "vn", "ve", "vd", "current_n", "current_e", "sigma_north"]
    np.testing.assert_allclose(whole.solution[cols], trimmed.solution[cols], atol=1e-6)


def test_gauss_markov_layers():
    cfg = parse_filter({"description": "x", "states": {"current_profile": {
        "bottom": 100.0, "thickness": 50.0, "sigma": 0.2, "correlation_time": 3600.0}}},
        "f.toml")  # fmt: skip
    layout = cfg.layout()
    settings = MissionSettings.model_validate({"datum": {"lat": 0.0, "lon": 0.0}})
    model = ProcessModel.for_mission(settings, cfg, layout)
    np.testing.assert_allclose(model.q[layout.current_profile :], 2 * 0.2**2 / 3600.0)
    assert model.tau[3] == 3600.0


@pytest.mark.slow
def test_estuary_filter_meets_the_tamar_goals():
    """tamar-runs through filters/full-estuary: the forward filter's current within
    0.02 m/s std of the truth on every NED axis in the calm runs 1 and 6, and better
    than the calm-water model's there; within 0.05 m/s in run 2, whose yaw deviation
    passes 8 deg (20 deg in a cross-current), where the calm-water model errs by more
    (benchmarks/currents.py --part tamar prints all nine runs)."""
    from navfusion.metrics import current_errors

    mission = simulate("tamar-runs")
    truth = mission.get("truth")
    runs = mission.settings.scenario["runs"]
    calm = load_filter("full-estuary").with_aid(
        "model_velocity", surge="calm_water", heave="calm_water"
    )
    for name, config in (("estuary", "full-estuary"), ("calm", calm)):
        filt = process(mission, config).currents.query("method == 'filter'")
        for r, goal in ((0, 0.02), (5, 0.02), (1, 0.05)):
            a, b = runs[r]
            err = current_errors(filt[(filt["t"] >= a) & (filt["t"] <= b)], truth)
            std = [err[x]["std"] for x in "ned"]
            if name == "estuary":
                assert max(std) <= goal, (r + 1, std)
            else:
                assert max(std) > goal, (r + 1, std)
