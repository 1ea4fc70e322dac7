"""Covariance health: NaN always stops a run; debug mode checks symmetry and definiteness."""

from __future__ import annotations

import numpy as np
import pytest

import navfusion.filter.forward as forward
from navfusion.filter.config import load_filter
from navfusion.filter.health import (
    ASYMMETRIC,
    NAN,
    NOT_POSITIVE,
    CovarianceError,
    CovarianceMonitor,
    diagnose,
    imu_gaps,
    long_missing_runs,
)
from navfusion.io import Mission
from navfusion.pipeline import process
from navfusion.sim.scenario import ScenarioSpec, load_scenario, simulate

NAMES = [f"s{i}" for i in range(6)]


def spd(seed=0):
    """A random SPD matrix with variances from 1e-16 to 1e2, as the filter's span."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((6, 6))
    C = A @ A.T + 6 * np.eye(6)
    d = np.sqrt(np.diag(C))
    corr = C / np.outer(d, d)
    s = np.logspace(-8, 1, 6)
    return corr * np.outer(s, s)


def test_a_well_scaled_covariance_is_healthy():
    assert diagnose(spd()) == (0, -1)


def test_nan_asymmetry_and_indefiniteness_are_found_at_their_state():
    P = spd()
    P[3, 2] = np.nan
    assert diagnose(P) == (NAN, 3)
    P = spd()
    P[1, 4] *= 1.0 + 1e-6
    assert diagnose(P) == (ASYMMETRIC, 1)
    P = spd()
    P[4, 4] = -1e-3
    assert diagnose(P) == (NOT_POSITIVE, 4)
    P = spd()
    c = 1.5 * np.sqrt(P[2, 2] * P[3, 3])  # correlation 1.5: positive diagonal, indefinite
    P[2, 3] = P[3, 2] = c
    problem, state = diagnose(P)
    assert problem == NOT_POSITIVE and state == 3
    assert np.linalg.eigvalsh(P).min() < 0


def test_the_monitor_stops_on_nan_always_and_on_the_rest_in_debug():
    P = spd()
    P[1, 4] *= 1.0 + 1e-6
    CovarianceMonitor(NAMES).check(P, 10.0, "propagation")  # normal mode: NaN only
    with pytest.raises(CovarianceError, match="not symmetric") as err:
        CovarianceMonitor(NAMES, debug=True).check(P, 10.0, "propagation")
    assert err.value.state == "s1" and err.value.t == 10.0
    P[5, 5] = np.inf
    with pytest.raises(CovarianceError, match="t = 12.500 s after the dvl update, state 's5'"):
        CovarianceMonitor(NAMES).check(P, 12.5, "dvl update")


def test_gaps_in_the_imu_clock():
    t = np.r_[np.arange(0, 10, 0.01), np.arange(10.5, 20, 0.01)]
    assert list(imu_gaps(t)) == [1000]
    missing = np.zeros(len(t), bool)
    missing[100:103] = True  # three samples: bridged
    missing[500:700] = True  # two seconds: a gap
    runs = long_missing_runs(missing, t)
    assert not runs[100:103].any() and runs[500:700].all() and runs.sum() == 200


@pytest.fixture(scope="module")
def mission():
    spec, _ = load_scenario("dvl-survey")
    data = spec.model_dump()
    data["sensors"]["usbl"] = "usbl"
    data["rates"].update(dvl=5.0, depth=2.0, usbl_interval_s=10.0, imu=50.0)
    data["plan"][-1]["lawnmower"]["lines"] = 1
    return simulate(ScenarioSpec.model_validate(data))


def test_debug_mode_gives_the_same_solution(mission):
    normal = process(mission, filter="ins-dvl-usbl", smooth=True)
    debug = process(mission, filter="ins-dvl-usbl", smooth=True, debug=True)
    assert normal.solution.equals(debug.solution)


def _absurd_depths(mission, t_bad, rows=40):
    """The mission with depth readings of 1e200 m from t_bad: finite, so read and queued,
    and squared past the float range by the filter."""
    depth = mission.get("depth").copy()
    bad = depth.index[depth["t"] >= t_bad][:rows]
    depth.loc[bad, "depth"] = 1e200
    return Mission(mission.settings, {**mission.streams, "depth": depth})


@pytest.mark.parametrize("debug", [False, True])
def test_a_covariance_gone_non_finite_stops_the_run_at_the_update(mission, debug, monkeypatch):
    """The gate refuses the absurd readings until re-acquisition inflates the depth
    variance by the innovation's square, an infinity: the update after it is the first
    non-finite covariance, and the run stops there with the stream and time named.

    The plausibility checks refuse such depths before the filter sees them
    (tests/test_plausibility.py); they are bypassed here to reach the filter's own check."""
    import navfusion.pipeline

    monkeypatch.setattr(navfusion.pipeline, "prepare_mission", lambda m: m)
    t_bad = float(mission.get("imu")["t"].iloc[0]) + 100.0
    reacquire_after = load_filter("ins-dvl-usbl").aiding.depth.gate.reacquire_after
    with pytest.raises(CovarianceError, match="not finite") as err:
        process(_absurd_depths(mission, t_bad), filter="ins-dvl-usbl", debug=debug)
    assert err.value.step == "depth update"
    assert t_bad <= err.value.t < t_bad + reacquire_after * 0.5 + 0.1  # depth at 2 Hz


def test_a_debug_run_stops_on_an_indefinite_covariance(mission, monkeypatch):
    """Debug mode checks definiteness: an initial covariance with a correlation of 1.5
    (positive variances, indefinite) is refused at the first check."""
    real_init = forward.ForwardPass.__init__

    def spoiled(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        c = 1.5 * np.sqrt(self.P[12, 12] * self.P[13, 13])  # gyro biases: no aid sees them
        self.P[12, 13] = self.P[13, 12] = c

    monkeypatch.setattr(forward.ForwardPass, "__init__", spoiled)
    with pytest.raises(CovarianceError, match="positive definite") as err:
        process(mission, filter="ins-dvl-usbl", debug=True)
    assert err.value.state == "bg_y"
    assert err.value.t < float(mission.get("imu")["t"].iloc[0]) + 1.0
