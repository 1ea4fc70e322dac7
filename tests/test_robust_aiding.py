"""Consistency on data the filter did not make: the mission's own sigmas, the online noise
scale, re-acquisition by agreement, and the coarse heading search."""

import numpy as np
import pytest
from scipy.stats import chi2

# the REMUS-100-class bottom-locked survey the geometry tests fly
from test_model_geometry_mission import SCENARIO as MODEL_SCENARIO

from navfusion.filter.gating import (
    NOISE_SCALE_MAX,
    agreement_needed,
    inflate_along,
    noise_scale_step,
    run_agreement,
)
from navfusion.io.mission import Mission
from navfusion.pipeline import process


def _spd(n, rng):
    A = rng.normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


def test_inflate_along_makes_the_innovation_a_one_sigma_event_along_it():
    rng = np.random.default_rng(1)
    P = _spd(6, rng) * 1e-2
    H = np.zeros((2, 6))
    H[0, 0], H[1, 1] = 1.0, 1.0
    R = np.eye(2) * 0.5
    nu = np.array([30.0, -12.0])
    q = nu @ np.linalg.solve(H @ P @ H.T + R, nu)
    P2 = P.copy()
    inflate_along(P2, 0, 3, H, nu)
    S2 = H @ P2 @ H.T + R
    # Sherman-Morrison: S + nu nu^T gives NIS q / (1 + q)
    np.testing.assert_allclose(S2, H @ P @ H.T + R + np.outer(nu, nu), rtol=1e-12)
    np.testing.assert_allclose(nu @ np.linalg.solve(S2, nu), q / (1 + q), rtol=1e-10)
    np.testing.assert_array_equal(P2[3:, :], P[3:, :])  # other states untouched
    assert np.all(np.linalg.eigvalsh(P2) > 0)


def test_run_agreement_follows_the_runs_trend_and_rejects_a_lone_outlier():
    """Three refused fixes 10 s apart drifting 0.1 m/s north-east (an INS with a velocity
    error): a fourth on the same trend agrees with all three, a multipath fix 80 m off
    agrees with none, and corrections fed back since are carried into the members."""
    n = 4
    H = np.zeros((2, n))
    H[0, 0] = H[1, 1] = 1.0
    R = np.eye(2) * 1.0
    run_nu, run_t = np.zeros((8, 3)), np.zeros(8)
    run_R, run_dx = np.zeros((8, 3, 3)), np.zeros((8, n))
    good = np.array([[10.0, 5.0], [11.1, 5.4], [11.9, 6.1]])
    for k, g in enumerate(good):
        run_nu[k, :2], run_t[k] = g, 10.0 * k
        run_R[k, :2, :2] = R
    cum = np.zeros(n)
    consensus = np.empty(2)
    threshold = chi2.ppf(0.999, 2)
    args = (cum, run_nu, run_t, run_R, run_dx, 3, threshold, consensus)
    assert run_agreement(np.array([13.1, 6.4]), 30.0, R, H, *args) == 3
    # the trend's value at 30 s: Theil-Sen slopes (median of pairwise) and median intercept
    slope = np.median([(good[j] - good[i]) / (10.0 * (j - i))
                       for i in range(3) for j in range(i + 1, 3)], axis=0)  # fmt: skip
    icept = np.median(good - slope * (10.0 * np.arange(3))[:, None], axis=0)
    np.testing.assert_allclose(consensus, icept + slope * 30.0)
    assert run_agreement(np.array([80.0, -40.0]), 30.0, R, H, *args) == 0
    # after the filter moved north by 10 m, a fix 10 m further south is on the same trend
    cum[0] = 10.0
    assert run_agreement(np.array([3.1, 6.4]), 30.0, R, H, *args) == 3
    assert agreement_needed(4) == 2 and agreement_needed(25) == 12 and agreement_needed(1) == 1


@pytest.mark.parametrize("dof", [1, 2, 3, 12])
def test_noise_scale_tracks_the_true_variance_ratio_and_ignores_outliers(dof):
    rng = np.random.default_rng(dof)
    true_ratio = 9.0  # noise 3x the stated sigma
    scale = 1.0
    trace = []
    for i in range(6000):
        nis = true_ratio / scale * rng.chisquare(dof)
        if i % 50 == 0:
            nis = 1e6  # multipath: one in fifty
        scale = noise_scale_step(scale, nis, dof, 0.02, 1.0)
        trace.append(scale)
    assert abs(np.median(trace[3000:]) / true_ratio - 1.0) < 0.25
    # stated right: the scale stays at its floor of 1 most of the time
    scale, trace = 1.0, []
    for _ in range(3000):
        scale = noise_scale_step(scale, rng.chisquare(dof) / scale, dof, 0.02, 1.0)
        trace.append(scale)
    assert np.median(trace) < 1.2 and min(trace) >= 1.0 and max(trace) <= NOISE_SCALE_MAX


def _locked(imu: str) -> Mission:
    """360 s DVL-locked at 100 m depth with USBL, from the simulator (sensor figures as
    the catalogue's)."""
    from navfusion.sim.scenario import load_scenario, simulate

    spec, _ = load_scenario("usbl-survey")
    leg = {"altitude": 20.0, "rpm": 700, "duration": 120}
    spec = spec.model_copy(
        update={
            "sensors": spec.sensors.model_copy(update={"imu": imu}),
            "plan": [
                {"heading_deg": 0.0, **leg},
                {"heading_deg": 90.0, **leg},
                {"heading_deg": 180.0, **leg},
            ],  # fmt: skip
            "rates": spec.rates.model_copy(update={"imu": 100.0}),
            "vehicle": spec.vehicle.model_copy(
                update={"initial_depth": 100.0, "initial_speed": 1.5}
            ),
            "usbl": spec.usbl.model_copy(update={"outlier_probability": 0.0}),
        }
    )
    return simulate(spec, seed=4)


@pytest.fixture(scope="module")
def locked_mission():
    return _locked("imu-navigation")


@pytest.fixture(scope="module")
def tactical_locked_mission():
    return _locked("imu-tactical")


def _restated(mission, rng, depth_sigma, dvl_sigma, usbl_sigma):
    """The mission with each aid's noise replaced by white noise of a stated sigma that
    is not the catalogue's, stated as such in mission.toml and per fix."""
    truth = mission.get("truth")
    streams = dict(mission.streams)
    depth = streams["depth"].copy()
    depth["depth"] = np.interp(depth["t"], truth["t"], truth["depth"])
    depth["depth"] += rng.normal(0.0, depth_sigma, len(depth))
    streams["depth"] = depth
    dvl = streams["dvl"].copy()
    dvl[["vx", "vy", "vz"]] += rng.normal(0.0, dvl_sigma, (len(dvl), 3))
    streams["dvl"] = dvl
    usbl = streams["usbl"].copy()
    lat0 = np.radians(mission.settings.datum.lat)
    lat = np.interp(usbl["t"], truth["t"], truth["lat"])
    lon = np.interp(usbl["t"], truth["t"], truth["lon"])
    usbl["lat"] = lat + np.degrees(rng.normal(0.0, usbl_sigma, len(usbl)) / 6.3674e6)
    usbl["lon"] = lon + np.degrees(
        rng.normal(0.0, usbl_sigma, len(usbl)) / (6.3781e6 * np.cos(lat0))
    )
    usbl["sigma_h"] = usbl_sigma
    streams["usbl"] = usbl
    s = mission.settings
    settings = s.model_copy(
        update={
            "depth": s.depth.model_copy(update={"sigma": depth_sigma, "offset_sigma": None}),
            "dvl": s.dvl.model_copy(update={"sigma": float(np.hypot(dvl_sigma, s.dvl.sigma))}),
        }
    )
    return Mission(settings, streams, None)


def test_the_missions_own_sigmas_are_the_measurement_noise(locked_mission):
    """Mean NIS per dof inside its chi-square band with the mission's sigmas, which the
    catalogue does not know (depth 0.05 m white where sensors/depth.toml says 0.005 m;
    DVL 0.02 m/s; USBL 3 m per fix), and the online scale left at its floor."""
    mission = _restated(locked_mission, np.random.default_rng(7), 0.05, 0.02, 3.0)
    sol = process(mission, filter="ins-dvl-usbl")
    inn = sol.innovations
    for stream in ("depth", "dvl", "usbl"):
        rows = inn[inn["stream"] == stream]
        n, dof = len(rows), int(rows["dof"].iloc[0])
        lo, hi = chi2.ppf([0.0005, 0.9995], n * dof) / n
        mean = rows["nis"].mean()
        # a closed-loop filter's NIS are correlated over the run: twice the band's width
        centre = dof
        assert centre - 2 * (centre - lo) <= mean <= centre + 2 * (hi - centre), stream
        assert rows["noise_scale"].median() < 1.3, stream
        assert rows["accepted"].mean() > 0.99, stream


def test_a_launch_heading_90_deg_off_is_found_from_the_data(locked_mission):
    s = locked_mission.settings
    truth_yaw = s.initial.yaw
    wrong = s.model_copy(update={"initial": s.initial.model_copy(update={"yaw": truth_yaw + 90})})
    sol = process(Mission(wrong, locked_mission.streams, None), filter="ins-dvl-usbl")
    search = sol.metrics["initialization"]["heading_search"]
    miss = (search["chosen_yaw_deg"] - truth_yaw + 180.0) % 360.0 - 180.0
    assert abs(miss) <= 15.0
    truth = locked_mission.get("truth")
    table = sol.solution
    late = table["t"] > table["t"].iloc[0] + 180.0  # within 3 minutes of DVL lock
    yaw_err = (table["yaw"][late] - np.interp(table["t"][late], truth["t"], truth["yaw"])
               + 180.0) % 360.0 - 180.0  # fmt: skip
    assert np.abs(yaw_err).max() < 2.0
    # the declared heading, when right, is kept without a search
    right = process(locked_mission, filter="ins-dvl-usbl")
    assert "heading_search" not in right.metrics["initialization"]


def test_fixes_that_jump_back_are_flagged_by_the_forward_smoothed_check(locked_mission):
    """A log tiled from two passes (the fixes jump 40 m at the seam): the forward pass
    follows the jump, the smoother blends across it, and their disagreement, beyond
    what sqrt(P_f - P_s) allows, is reported; a clean log shows none."""
    clean = process(locked_mission, filter="ins-dvl-usbl", smooth=True, rate_hz=1.0)
    check = clean.metrics["consistency"]["forward_vs_smoothed"]
    assert check["outside_fraction"] < 0.01 and check["max_disagreement_m"] < 5.0
    usbl = locked_mission.get("usbl").copy()
    seam = usbl["t"] > usbl["t"].median()
    usbl.loc[seam, "lat"] += np.degrees(40.0 / 6.3674e6)
    tiled = Mission(locked_mission.settings, {**locked_mission.streams, "usbl": usbl}, None)
    sol = process(tiled, filter="ins-dvl-usbl", smooth=True, rate_hz=1.0)
    check = sol.metrics["consistency"]["forward_vs_smoothed"]
    assert check["outside_fraction"] > 0.1 and check["max_disagreement_m"] > 20.0
    windows = sol.metrics["consistency"]["nis_windows"]
    assert set(windows) >= {"dvl", "depth"} and windows["depth"]["above_band"] == 0


def test_another_vehicles_model_is_refused_and_the_run_done_without_it(tmp_path):
    """Gavia's model on a REMUS 100: its velocities disagree with the DVL, its sigma
    factor climbs past MODEL_INCONSISTENT_FACTOR, the model's aids are refused whole
    (model_inconsistent) and the result equals the same filter without them; the
    vehicle's own model is kept."""
    from navfusion.filter.config import load_filter
    from navfusion.pipeline import MODEL_AIDS, MODEL_INCONSISTENT_FACTOR
    from navfusion.sim.scenario import simulate

    path = tmp_path / "model-integrity.toml"
    path.write_text(MODEL_SCENARIO)
    mission = simulate(path)
    full = load_filter("full")
    own = process(mission, filter=full.with_aid("model_velocity", params="remus100-3dof"))
    assert "model_integrity" not in own.metrics
    factor = own.metrics["adaptation"]["model_velocity"]["sigma_factor_median"]
    assert factor < MODEL_INCONSISTENT_FACTOR
    wrong = process(mission, filter=full.with_aid("model_velocity", params="gavia-3dof"))
    verdict = wrong.metrics["model_integrity"]
    assert verdict["verdict"] == "refused" and verdict["model_sigma_factor"] >= 3.0
    mv = wrong.metrics["streams"]["model_velocity"]
    assert mv["used"] == 0 and mv["refused"] == {"model_inconsistent": mv["rows"]}
    aiding = full.aiding.model_copy(update=dict.fromkeys(MODEL_AIDS))
    states = full.states.model_copy(update={"model_bias": None})
    without = process(mission, filter=full.model_copy(update={"aiding": aiding, "states": states}))
    np.testing.assert_allclose(wrong.solution["north"], without.solution["north"], atol=1e-9)


def test_a_launch_heading_5_deg_off_a_half_degree_sigma_is_widened_and_corrected(
    tactical_locked_mission,
):
    """A tactical IMU (a navigation-grade one finds its heading within the window anyway):
    10 declared sigmas off leaves the gate content (no search), but the window run with
    the sigma widened ends more than 3 sigma from the declared run and fits the fixes
    better: the mission then runs with the widened sigma and its heading comes right."""
    locked_mission = tactical_locked_mission
    s = locked_mission.settings
    truth_yaw = s.initial.yaw
    sigma = (*s.initial.sigma_attitude[:2], 0.5)
    start = s.initial.model_copy(update={"yaw": truth_yaw + 5.0, "sigma_attitude": sigma})
    sol = process(Mission(s.model_copy(update={"initial": start}), locked_mission.streams, None),
                  filter="ins-dvl-usbl")  # fmt: skip
    search = sol.metrics["initialization"]["heading_search"]
    assert search["chosen_yaw_deg"] == pytest.approx(truth_yaw + 5.0)
    assert search["sigma_yaw_deg"] == 15.0 and search["declared_sigma_yaw_deg"] == 0.5
    assert search["disagreement_normalised"] > 3.0 and search["fit_gain"] > 20.0
    texts = [v["text"] for v in sol.metrics["verdicts"] if v["stream"] == "initialization"]
    assert len(texts) == 1 and "disagrees by" in texts[0] and "widened to 15 deg" in texts[0]
    truth = locked_mission.get("truth")
    table = sol.solution
    late = table["t"] > table["t"].iloc[0] + 180.0
    yaw_err = (table["yaw"][late] - np.interp(table["t"][late], truth["t"], truth["yaw"])
               + 180.0) % 360.0 - 180.0  # fmt: skip
    # kept at its declared sigma the filter is still 0.5 deg off after 3 minutes
    assert np.abs(yaw_err).max() < 0.35
    # the same error declared with a sigma that covers it is left alone
    honest = start.model_copy(update={"sigma_attitude": (*sigma[:2], 5.0)})
    kept = process(Mission(s.model_copy(update={"initial": honest}), locked_mission.streams,
                           None), filter="ins-dvl-usbl")  # fmt: skip
    assert "heading_search" not in kept.metrics["initialization"]


def _coverage3(sol, mission) -> float:
    """Share of output epochs whose horizontal error lies within 3 sigma on both axes."""
    from navfusion import metrics

    truth_n = metrics.truth_ned(mission.get("truth"), metrics.mission_datum(mission))
    s = sol.solution
    ref = metrics.interpolate_to(s["t"].to_numpy(), truth_n, ["north", "east"])
    err = np.abs(s[["north", "east"]].to_numpy() - ref)
    return float(np.all(err <= 3.0 * s[["sigma_north", "sigma_east"]].to_numpy(), axis=1).mean())


def test_understated_sigmas_are_learnt_and_the_run_repeated_from_them(tactical_locked_mission):
    """Every aid's noise 3x what mission.toml states: the first pass's online scales reach
    about 3 (the truth's ratio, by construction), and the run repeated from them is
    consistent from its start (3-sigma coverage >= 0.95, where the single pass, which
    starts at the stated figures, is overconfident until its scales have grown), with
    metrics.json's factors still relative to the stated figures."""
    from navfusion.pipeline import _process

    truth_sigmas = {"depth": 0.05, "dvl": 0.02, "usbl": 3.0}
    mission = _restated(tactical_locked_mission, np.random.default_rng(5), **{
        f"{k}_sigma": v for k, v in truth_sigmas.items()})  # fmt: skip
    s = mission.settings
    stated = s.model_copy(update={
        "depth": s.depth.model_copy(update={"sigma": s.depth.sigma / 3.0}),
        "dvl": s.dvl.model_copy(update={"sigma": s.dvl.sigma / 3.0}),
    })  # fmt: skip
    streams = dict(mission.streams)
    streams["usbl"] = streams["usbl"].assign(sigma_h=truth_sigmas["usbl"] / 3.0)
    understated = Mission(stated, streams, None)
    sol = process(understated, filter="ins-dvl-usbl")
    learned = sol.metrics["learned_scales"]["start_factors"]
    for stream in truth_sigmas:
        assert 2.0 <= learned[stream] <= 4.5, stream
        assert 2.0 <= sol.metrics["adaptation"][stream]["sigma_factor_median"] <= 4.5, stream
    single = _process(understated, "ins-dvl-usbl", False, None, False, False, None)
    assert "learned_scales" not in single.metrics
    assert _coverage3(sol, understated) >= 0.95
    assert _coverage3(sol, understated) > _coverage3(single, understated)
    # with the sigmas stated right nothing is repeated
    right = process(mission, filter="ins-dvl-usbl")
    assert "learned_scales" not in right.metrics


def test_a_repeated_run_is_said_in_plain_words():
    from navfusion.verdicts import verdicts

    metrics = {"streams": {}, "learned_scales": {
        "threshold": 1.5, "start_factors": {"dvl": 3.0, "depth": 1.2, "imu": 2.2}}}  # fmt: skip
    (said,) = [v for v in verdicts(metrics) if v["problem"] == "learned_scales"]
    assert "dvl 3x" in said["text"] and "imu 2.2x" in said["text"]
    assert "depth" not in said["text"] and "repeated" in said["text"]
