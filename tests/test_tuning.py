"""Self-tuning (navfusion.tuning): scales found against the truth the simulator was given.

A short DVL-locked USBL survey is simulated once; each test restates one of its sigmas in
mission.toml. The truth ratio is the simulator's own noise (the sensor catalogue entry it
draws from) over the sigma the test states, so it is known without the code under test.
"""

import copy
import math

import numpy as np
import pandas as pd
import pytest
from scipy.stats import beta, chi2
from typer.testing import CliRunner

from navfusion.cli import app
from navfusion.filter.config import load_filter
from navfusion.io import save_mission
from navfusion.sensor_specs import load_sensor
from navfusion.tuning import fix_coverage, nis_scale, tune

FILTER = "ins-dvl-usbl"


@pytest.fixture(scope="module")
def survey():
    from navfusion.sim.scenario import load_scenario, simulate

    spec, _ = load_scenario("usbl-survey")
    leg = {"altitude": 20.0, "rpm": 700, "duration": 100}
    spec = spec.model_copy(
        update={
            "plan": [{"heading_deg": h, **leg} for h in (0.0, 90.0, 180.0)],
            "rates": spec.rates.model_copy(update={"imu": 50.0}),
            "vehicle": spec.vehicle.model_copy(
                update={"initial_depth": 100.0, "initial_speed": 1.5}
            ),
        }
    )
    return simulate(spec, seed=2)


def _restated(mission, **sigmas):
    """The mission with mission.toml's [depth] / [dvl] sigma replaced."""
    m = copy.copy(mission)
    m.settings = mission.settings.model_copy(deep=True)
    for name, sigma in sigmas.items():
        getattr(m.settings, name).sigma = sigma
    return m


def _median_band(n: int, dof: int, probability: float = 0.99) -> tuple[float, float]:
    """Band of the sample median of n chi-square(dof) / dof: the median of n uniforms is
    Beta(k, n + 1 - k) with k = (n + 1) / 2 (order statistics), mapped by the quantile."""
    k = (n + 1) / 2
    lo, hi = beta.ppf([(1 - probability) / 2, (1 + probability) / 2], k, n + 1 - k)
    return chi2.ppf(lo, dof) / dof, chi2.ppf(hi, dof) / dof


def _tuned_median_inside_band(result, stream):
    inn = result.solution.innovations
    g = inn[inn["stream"] == stream]
    dof = int(g["dof"].iloc[0])
    lo, hi = _median_band(len(g), dof)
    median = float(np.median(g["nis"] / g["dof"]))
    assert lo <= median <= hi, (stream, median, lo, hi)


def test_depth_sigma_stated_four_times_too_small_is_found(survey):
    noise = load_sensor("depth").noise_m  # the white noise the simulator draws
    mission = _restated(survey, depth=noise / 4)
    result = tune(mission, FILTER)
    scale = result.tuned.aiding.depth.sigma_scale
    assert abs(scale / 4.0 - 1.0) < 0.25, scale
    _tuned_median_inside_band(result, "depth")
    assert result.before.loc["depth", "refused_pct"] > 10.0  # the misstatement did harm
    assert result.after.loc["depth", "refused_pct"] < 1.0


def test_dvl_sigma_stated_three_times_too_small_is_found(survey):
    dvl = load_sensor("dvl-1200khz")
    stated = survey.settings.dvl.sigma / 3
    # the ping noise is white; the offset is a run constant the dvl_bias state carries
    truth = dvl.ping_noise_m_per_s / stated
    result = tune(_restated(survey, dvl=stated), FILTER)
    scale = result.tuned.aiding.dvl.sigma_scale
    assert abs(scale / truth - 1.0) < 0.25, (scale, truth)
    _tuned_median_inside_band(result, "dvl")


def test_a_mission_stated_right_keeps_every_scale_near_one(survey):
    result = tune(survey, FILTER)
    for name, scale in result.scales().items():
        assert abs(scale - 1.0) < 0.2, (name, scale)
    for stream in ("dvl", "depth"):
        _tuned_median_inside_band(result, stream)


def test_an_imu_stated_five_times_too_good_inflates_the_imu_not_the_sensors():
    """Tactical IMU whose four mission.toml figures are a fifth of the simulator's, with
    two 100 s DVL gaps across turns: the fixes in and after the gaps judge the INS."""
    from navfusion.sim.scenario import load_scenario, simulate

    spec, _ = load_scenario("usbl-survey")
    leg = {"altitude": 20.0, "rpm": 700, "duration": 150}
    spec = spec.model_copy(
        update={
            "plan": [{"heading_deg": h, **leg} for h in (0.0, 90.0, 180.0)],
            "sensors": spec.sensors.model_copy(update={"imu": "imu-tactical"}),
            "rates": spec.rates.model_copy(update={"imu": 50.0}),
            "dropouts": spec.dropouts.model_copy(
                update={"gaps": {"dvl": [[100.0, 200.0], [250.0, 350.0]]}}
            ),
            "vehicle": spec.vehicle.model_copy(
                update={"initial_depth": 100.0, "initial_speed": 1.5}
            ),
        }
    )
    mission = simulate(spec, seed=0)
    figures = mission.settings.imu.figures()
    for key, value in figures.items():
        setattr(mission.settings.imu, key, value / 5)
    result = tune(mission, FILTER, imu_grid=(1.0, 3.0))
    assert result.tuned.imu.noise_scale == 3.0
    for name in ("dvl", "depth", "usbl"):  # stated right: not bent to absorb the INS
        assert abs(getattr(result.tuned.aiding, name).sigma_scale - 1.0) < 0.2, name
    c2_before, c2_after, n = result.ins_c2
    assert n >= 30 and c2_before > 3.0 and 0.6 < c2_after < 1.6
    assert result.coverage_after[0] > result.coverage_before[0]


def test_nis_scale_is_the_inflation_of_chi_square_samples_and_ignores_outliers():
    rng = np.random.default_rng(5)
    nis = 2.5 * rng.chisquare(3, 4000)
    assert nis_scale(nis, np.full(4000, 3)) == pytest.approx(2.5, rel=0.05)
    # one dof: median / chi2.median(1) by definition
    x = rng.chisquare(1, 101)
    assert nis_scale(x, np.ones(101)) == pytest.approx(np.median(x) / chi2.median(1))
    # mixed dofs, each inflated by the same factor
    dof = rng.choice([2, 5, 12], 6000)
    assert nis_scale(0.4 * rng.chisquare(dof), dof) == pytest.approx(0.4, rel=0.06)
    # 3 % of huge outliers move the estimate by about their share of ranks, not their size
    spoiled = nis.copy()
    spoiled[:120] = 1e6
    assert nis_scale(spoiled, np.full(4000, 3)) == pytest.approx(2.5, rel=0.1)


def test_fix_coverage_counts_the_fixes_inside_the_three_sigma_ellipse():
    # two dof: P(NIS <= x) = 1 - exp(-x/2), so the 99.73 % bound is -2 ln(0.0027)
    bound = -2.0 * math.log(1 - 0.9973)
    inn = pd.DataFrame({
        "t": np.arange(6.0),
        "stream": ["usbl", "usbl", "gnss", "usbl", "dvl", "depth"],
        "nis": [0.1, bound * 0.999, bound * 1.001, 50.0, 1e3, 1e3],
        "dof": [2, 2, 2, 2, 3, 1],
        "threshold": 13.8, "accepted": True,
    })  # fmt: skip
    share, n = fix_coverage(inn)
    assert n == 4 and share == pytest.approx(0.5)


def test_cli_tune_writes_a_loadable_filter_and_process_tune_uses_it(survey, tmp_path):
    noise = load_sensor("depth").noise_m
    save_mission(_restated(survey, depth=noise / 4), tmp_path / "m")
    out = tmp_path / "tuned.toml"
    runner = CliRunner()
    result = runner.invoke(app, ["tune", str(tmp_path / "m"), "--filter", FILTER,
                                 "--out", str(out)])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "median NIS/dof" in result.output and "inside 3 sigma" in result.output
    tuned, base = load_filter(out), load_filter(FILTER)
    assert abs(tuned.aiding.depth.sigma_scale / 4.0 - 1.0) < 0.25
    assert "tuned on m" in tuned.description
    # the base filter's other keys are kept
    assert tuned.aiding.dvl.gate == base.aiding.dvl.gate and tuned.states == base.states

    result = runner.invoke(app, ["process", str(tmp_path / "m"), "--filter", FILTER,
                                 "--out", str(tmp_path / "out"), "--tune"])  # fmt: skip
    assert result.exit_code == 0, result.output
    written = tmp_path / "out" / f"{FILTER}-tuned.toml"
    assert load_filter(written).aiding.depth.sigma_scale == tuned.aiding.depth.sigma_scale
    metrics = pd.read_json(tmp_path / "out" / "metrics.json", typ="series")
    assert metrics["filter"] == f"{FILTER}-tuned"
    assert metrics["streams"]["depth"]["refused"].get("gate", 0) < 0.01 * len(survey.get("depth"))


def test_tune_refuses_a_filter_without_innovations(survey):
    from navfusion.errors import MissionError

    with pytest.raises(MissionError, match="nothing to tune"):
        tune(survey, "dvl-ahrs")
