"""Water-profile navigation without a model (issue 22 item 4; Stanway 2010/2011, Medagoda
et al. 2016): on a descent without bottom lock the ADCP's profile states alone keep the
filter consistent, its 3-sigma bounds holding the position and current errors."""

import numpy as np
import pytest

from navfusion.filter.config import load_filter
from navfusion.io.mission import Mission
from navfusion.metrics import interpolate_to, mission_datum, truth_ned
from navfusion.pipeline import process
from navfusion.sim.scenario import simulate

MODEL_AIDS = ("model_velocity", "wvam", "observer")


@pytest.mark.slow
@pytest.mark.parametrize("smooth", [False, True])
def test_adcp_only_descent_keeps_three_sigma_coverage(smooth):
    mission = simulate("remus100-descent")
    base = load_filter("full")
    config = base.model_copy(
        update={"aiding": base.aiding.model_copy(update=dict.fromkeys(MODEL_AIDS))}
    )
    sol = process(mission, config, smooth=smooth)
    assert sol.metrics["streams"]["adcp"]["used"] > 100
    window = sol.metrics["accuracy"]["dropout_dvl_no_lock"][0]
    s = sol.solution
    s = s[(s["t"] >= window["t_start"]) & (s["t"] <= window["t_end"])]
    t = s["t"].to_numpy()
    truth = mission.get("truth")
    ref = interpolate_to(t, truth_ned(truth, mission_datum(mission)), ["north", "east"])
    err = s[["north", "east"]].to_numpy() - ref
    inside = np.all(np.abs(err) <= 3.0 * s[["sigma_north", "sigma_east"]].to_numpy(), axis=1)
    assert inside.mean() >= 0.95
    cur = ["current_n", "current_e"]
    err_c = s[cur].to_numpy() - interpolate_to(t, truth, cur)
    inside_c = np.all(np.abs(err_c) <= 3.0 * s[["sigma_" + c for c in cur]].to_numpy(), axis=1)
    assert inside_c.mean() >= 0.95
    # the bounds are not vacuous: the one-sigma at the window's end stays below 2 %DT
    assert np.hypot(*s[["sigma_north", "sigma_east"]].to_numpy()[-1]) < 0.02 * window["distance_m"]


def _window_coverage(sol, mission) -> float:
    """3-sigma coverage of the horizontal position over the no-lock window."""
    window = sol.metrics["accuracy"]["dropout_dvl_no_lock"][0]
    s = sol.solution
    s = s[(s["t"] >= window["t_start"]) & (s["t"] <= window["t_end"])]
    ref = interpolate_to(
        s["t"].to_numpy(),
        truth_ned(mission.get("truth"), mission_datum(mission)),
        ["north", "east"],
    )
    err = s[["north", "east"]].to_numpy() - ref
    return float(np.all(np.abs(err) <= 3.0 * s[["sigma_north", "sigma_east"]].to_numpy(),
                        axis=1).mean())  # fmt: skip


def _without_adcp(mission) -> Mission:
    return Mission(mission.settings, {k: v for k, v in mission.streams.items() if k != "adcp"})


@pytest.mark.slow
def test_ins_dvl_crosses_a_descent_on_the_water_track():
    """ins-dvl with the mission's ADCP maps the water and keeps the no-lock drift of a
    descent to a fraction of what the same filter without the ADCP drifts (a free INS on
    a tactical-to-navigation-grade IMU), consistently."""
    mission = simulate("remus100-descent")
    sol = process(mission, "ins-dvl")
    assert sol.metrics["streams"]["adcp"]["used"] > 100
    alone = process(_without_adcp(mission), "ins-dvl")
    drift = sol.metrics["accuracy"]["dropout_dvl_no_lock"][0]["final_pct_dt"]
    drift_alone = alone.metrics["accuracy"]["dropout_dvl_no_lock"][0]["final_pct_dt"]
    assert drift < 0.25 * drift_alone
    assert _window_coverage(sol, mission) >= 0.95


def test_in_bottom_lock_the_adcp_leaves_the_navigation_alone():
    """Within map_within_lock of a bottom-track sample an ensemble updates the water states
    only (eskf.consider): on a survey locked throughout, ins-dvl's navigation with the
    ADCP is the navigation without it, and without an adcp stream the water states are
    dropped (mission_fit)."""
    full = simulate("dvl-survey")
    mission = Mission(full.settings, {k: v[v["t"] <= 600.0] for k, v in full.streams.items()})
    with_adcp = process(mission, "ins-dvl")
    alone = process(_without_adcp(mission), "ins-dvl")
    assert with_adcp.metrics["streams"]["adcp"]["used"] > 500
    assert "current_n" in with_adcp.solution and "current_n" not in alone.solution
    a, b = with_adcp.solution, alone.solution
    assert len(a) == len(b)
    np.testing.assert_allclose(a[["north", "east", "depth"]], b[["north", "east", "depth"]],
                               atol=1e-6)  # fmt: skip
