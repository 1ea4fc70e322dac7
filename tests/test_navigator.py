"""The stepwise API (navfusion.Navigator): fed a mission's rows in time order it gives the
batch forward solution; late samples are counted late; sigmas grow without aiding; bad
input is one MissionError naming the stream, row and column."""

from __future__ import annotations

import numpy as np
import pytest
from robust_mission import small_mission

import navfusion
from navfusion.errors import MissionError
from navfusion.filter.config import load_filter
from navfusion.filter.mission_fit import fit_to_mission
from navfusion.io import Mission

FILTER = "ins-dvl-usbl"
DURATION_S = 120.0  # of the small mission's 200 s
AIDS = ("dvl", "depth", "usbl", "navlog")  # navlog: a stream the filter does not fuse
IMU = ["gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"]
COMPARED = ["lat", "lon", "depth", "vn", "ve", "vd", "roll", "pitch", "yaw",
            "sigma_north", "sigma_east", "sigma_down"]  # fmt: skip


@pytest.fixture(scope="module")
def mission():
    m = small_mission()
    streams = {k: df[df["t"] <= DURATION_S].reset_index(drop=True) for k, df in m.streams.items()}
    return Mission(m.settings, streams)


@pytest.fixture(scope="module")
def config(mission):
    # the batch cuts the configuration to the mission (fit_to_mission); the Navigator,
    # which never sees the whole mission, is given the cut one
    return fit_to_mission(load_filter(FILTER), mission)


def samples(mission, name):
    """The stream's samples as Navigator.aid takes them: (t, values) per row, or per
    ensemble (its bins as lists) for the ADCP."""
    df = mission.get(name)
    if name != "adcp":
        return list(zip(df["t"], df.drop(columns="t").to_dict("records"), strict=True))
    return [(t, bins.drop(columns="t").to_dict("list")) for t, bins in df.groupby("t", sort=True)]


def feed(nav, mission, until=np.inf, skip=lambda name, t: False, probe=None, aids=AIDS,
         since=-np.inf):  # fmt: skip
    """Feed the IMU and the ``aids`` streams to ``nav`` in time order (an aid sample before
    the IMU sample of the same time), after ``since`` up to ``until``; ``probe(nav)``
    after each IMU sample."""
    imu = mission.get("imu")[IMU].to_numpy()
    queue = [(t, 1, "imu", i) for i, t in enumerate(mission.get("imu")["t"])]
    rows = {name: samples(mission, name) for name in aids}
    for name, values in rows.items():
        queue += [(t, 0, name, i) for i, (t, _) in enumerate(values) if not skip(name, t)]
    for t, _, name, i in sorted(queue):
        if t > until:
            break
        if t <= since:
            continue
        if name == "imu":
            nav.imu(t, imu[i, :3], imu[i, 3:])
            if probe is not None:
                probe(nav)
        else:
            nav.aid(name, t, rows[name][i][1])


@pytest.fixture(scope="module")
def fed(mission, config):
    nav = navfusion.Navigator(config, mission.settings, delay=0.5)
    feed(nav, mission)
    nav.flush()
    return nav


def test_time_ordered_rows_give_the_batch_forward_solution(mission, config, fed):
    batch = navfusion.process(mission, config)
    online = fed.solution()
    assert list(online.columns) == list(batch.solution.columns)
    assert np.array_equal(online["t"], batch.solution["t"])  # the same output epochs
    for column in COMPARED:
        difference = np.abs(online[column].to_numpy() - batch.solution[column].to_numpy())
        assert difference.max() <= 1e-9, column
    assert np.array_equal(online["coasting"], batch.solution["coasting"])
    accounts = fed.accounting()
    for name, account in batch.metrics["streams"].items():
        if name in accounts:  # control: not fed here
            assert {k: v for k, v in accounts[name].items() if k != "pending"} == account, name
    reacquired = batch.metrics["events"]["reacquisitions"]
    assert {k: v for k, v in fed.reacquisitions.items() if v} == {
        k: v for k, v in reacquired.items() if v
    }


def test_an_output_rate_gives_the_batch_epochs(mission, config):
    batch = navfusion.process(mission, config, rate_hz=0.5)
    nav = navfusion.Navigator(config, mission.settings, rate_hz=0.5)
    feed(nav, mission)
    nav.flush()
    online = nav.solution()
    assert np.array_equal(online["t"], batch.solution["t"])
    assert np.abs(online["lat"] - batch.solution["lat"]).max() <= 1e-9


def test_state_is_the_last_epoch_in_the_contract_conventions(mission, fed):
    state, last = fed.state(), fed.solution().iloc[-1]
    assert state.t == last["t"] == mission.get("imu")["t"].iloc[-1]
    for name in ("lat", "lon", "depth", "roll", "pitch", "yaw"):
        assert getattr(state, name) == pytest.approx(last[name], abs=1e-9)
    assert np.allclose(state.v_n, last[["vn", "ve", "vd"]].to_numpy(float), atol=1e-12)
    assert np.allclose(state.sigma_position, last[["sigma_north", "sigma_east", "sigma_down"]]
                       .to_numpy(float), atol=1e-12)  # fmt: skip
    assert -180.0 <= state.yaw < 180.0
    assert state.streams["usbl"]["rows"] == len(mission.get("usbl"))


def test_a_sample_behind_the_filter_is_refused_late(mission, config):
    nav = navfusion.Navigator(config, mission.settings, delay=0.5)
    feed(nav, mission, until=30.0)
    assert nav.horizon == mission.get("imu")["t"][lambda t: t <= 30.0].iloc[-1] - 0.5
    behind = nav.horizon - 0.05  # the filter may already stand past it
    ahead = nav.horizon + 0.05  # inside the delay: still fused in order
    before = nav.accounting()["dvl"]
    nav.aid("dvl", behind, {"vx": 1.5, "vy": 0.0, "vz": 0.0})
    nav.aid("dvl", ahead, {"vx": 1.5, "vy": 0.0, "vz": 0.0})
    dvl = nav.accounting()["dvl"]
    assert before["refused"] == {} and dvl["refused"] == {"late": 1}
    assert dvl["pending"] == before["pending"] + 1  # the one ahead waits to be fused
    assert dvl["rows"] == dvl["used"] + sum(dvl["refused"].values()) + dvl["pending"]


def test_sigmas_grow_while_no_aid_arrives(mission, config, fed):
    gap = (60.0, 90.0)
    in_gap = lambda name, t: name in ("dvl", "usbl") and gap[0] <= t < gap[1]  # noqa: E731
    horizontal = {}

    def probe(nav):
        state = nav.state()
        horizontal[state.t] = (np.hypot(*state.sigma_position[:2]),
                               np.hypot(*state.sigma_velocity[:2]))  # fmt: skip

    nav = navfusion.Navigator(config, mission.settings, delay=0.5)
    feed(nav, mission, until=gap[1], skip=in_gap, probe=probe)
    t = np.array(sorted(horizontal))
    position, velocity = np.array([horizontal[k] for k in t]).T
    coasting = (t > gap[0] + 1.0) & (t < gap[1] - 1.0)
    # dead reckoning on the INS alone: nothing bounds the horizontal error
    assert np.all(np.diff(position[coasting]) >= 0.0)
    assert np.all(np.diff(velocity[coasting]) >= 0.0)
    assert position[coasting][-1] > position[coasting][0]
    # against the run that kept its DVL and USBL through the same span
    aided = fed.solution()
    end = t[coasting][-1]
    sigma = np.hypot(*(np.interp(end, aided["t"], aided[c]) for c in ("sigma_north", "sigma_east")))
    assert position[coasting][-1] > 1.2 * sigma


def test_the_filter_starts_at_initial_and_waits_for_the_delay(mission, config):
    nav = navfusion.Navigator(config, mission.settings, delay=2.0)
    with pytest.raises(ValueError, match="no IMU sample"):
        nav.state()
    feed(nav, mission, until=10.0)
    state = nav.state()
    assert state.t <= 10.0 - 2.0  # the horizon trails the newest sample by the delay
    assert state.t > 10.0 - 2.0 - 0.2  # ... and the filter keeps up with it


def test_after_flush_no_more_samples(mission, config):
    nav = navfusion.Navigator(config, mission.settings)
    feed(nav, mission, until=3.0)
    nav.flush()
    with pytest.raises(ValueError, match="flushed"):
        nav.imu(4.0, np.zeros(3), np.array([0.0, 0.0, -9.8]))


def _error(call) -> MissionError:
    with pytest.raises(MissionError) as info:
        call()
    return info.value


def test_bad_samples_name_stream_row_and_column(mission, config):
    nav = navfusion.Navigator(config, mission.settings)
    nav.aid("dvl", 1.0, {"vx": 1.0, "vy": 0.0, "vz": 0.0})
    err = _error(lambda: nav.aid("dvl", 1.2, {"vx": "fast", "vy": 0.0, "vz": 0.0}))
    assert (err.file, err.row, err.column) == ("navigator/dvl", 2, "vx")
    assert "not a number: 'fast'" in err.message
    err = _error(lambda: nav.aid("usbl", 3.0, {"lat": 44.0}))
    assert (err.file, err.row, err.column) == ("navigator/usbl", 1, "lon")
    assert err.message == "required column missing"
    err = _error(lambda: nav.aid("depth", float("inf"), {"depth": 10.0}))
    assert err.column == "t" and "not finite" in err.message
    err = _error(lambda: nav.aid(
        "adcp", 5.0, {"direction": ["down", "sideways"], "bin": [1, 2], "range": [2.0, 4.0],
                      "vx": [0.1, 0.1], "vy": [0.0, 0.0], "vz": [0.0, 0.0]}))  # fmt: skip
    assert (err.file, err.row, err.column) == ("navigator/adcp", 2, "direction")
    assert _error(lambda: nav.aid("sonar", 1.0, {})).file == "navigator/sonar"
    nav.imu(0.0, [0.0, 0.0, 0.0], [0.0, 0.0, -9.8])
    err = _error(lambda: nav.imu(0.0, [0.0, 0.0, 0.0], [0.0, 0.0, -9.8]))
    assert (err.file, err.row, err.column) == ("navigator/imu", 2, "t")
    assert err.message == "t not increasing: 0.0 after 0.0"
    err = _error(lambda: nav.imu(0.01, [0.0, 0.0], [0.0, 0.0, -9.8]))
    assert (err.row, err.column) == (2, "gyro_x")


def test_a_missing_imu_value_holds_the_previous_sample(mission, config):
    nav = navfusion.Navigator(config, mission.settings)
    nav.imu(0.0, [0.0, 0.0, 0.0], [0.0, 0.0, -9.8])
    nav.imu(0.01, [np.nan, 0.0, 0.0], [0.0, 0.0, -9.8])
    assert nav.accounting()["imu"]["refused"] == {"missing_value": 1}


def test_bad_settings_and_filters_are_mission_errors(mission, config):
    settings = mission.settings.model_dump(exclude_unset=True)
    err = _error(lambda: navfusion.Navigator(config, {**settings, "dvl": {"sigma": -1.0}}))
    assert err.column.startswith("dvl")
    no_start = {k: v for k, v in settings.items() if k != "initial"}
    assert _error(lambda: navfusion.Navigator(config, no_start)).column == "initial"
    err = _error(lambda: navfusion.Navigator("model-aided", mission.settings))
    assert err.column == "aiding.model_velocity"
    with pytest.raises(ValueError, match="delay"):
        navfusion.Navigator(config, mission.settings, delay=-1.0)


def _short(scenario: str, seconds: float) -> Mission:
    """One straight leg of a bundled scenario at 100 Hz IMU, without its truth (not read)
    and its navlog: the batch reads the navlog's median speed into the current's
    correlation time, which the Navigator, never seeing the navlog, takes from the
    filter alone (docs/navigator.md)."""
    from navfusion.sim.scenario import load_scenario, simulate

    spec, _ = load_scenario(scenario)
    leg = {"heading_deg": 30.0, "altitude": 20.0, "rpm": 700, "duration": seconds}
    update = {"plan": [leg], "rates": spec.rates.model_copy(update={"imu": 100.0})}
    if spec.vehicle.initial_depth < 20.0:  # a plan that started at the surface
        update["vehicle"] = spec.vehicle.model_copy(update={"initial_depth": 100.0})
    m = simulate(spec.model_copy(update=update), seed=4)
    return Mission(m.settings, {k: v for k, v in m.streams.items() if k not in ("truth", "navlog")})


@pytest.mark.parametrize(
    ("scenario", "filter_name"),
    [("dvl-survey", "full"),  # ADCP ensembles, a 30-layer current profile, its columns
     ("mems-dvl-compass", "ins-dvl-usbl")],  # a compass and its heading-bias state
)  # fmt: skip
def test_adcp_profile_and_compass_filters_match_the_batch(scenario, filter_name):
    from navfusion.pipeline import MODEL_AIDS

    mission = _short(scenario, 90.0)
    config = load_filter(filter_name)
    aiding = config.aiding.model_copy(update=dict.fromkeys(MODEL_AIDS))  # batch only
    states = config.states.model_copy(update={"model_bias": None})
    config = fit_to_mission(config.model_copy(update={"aiding": aiding, "states": states}),
                            mission)  # fmt: skip
    batch = navfusion.process(mission, config)
    nav = navfusion.Navigator(config, mission.settings, delay=1.5)
    feed(nav, mission, aids=[k for k in mission.streams if k != "imu"])
    nav.flush()
    online = nav.solution()
    assert list(online.columns) == list(batch.solution.columns)
    assert np.array_equal(online["t"], batch.solution["t"])
    for column in online.columns[1:]:
        difference = np.abs(online[column].to_numpy(float) - batch.solution[column].to_numpy(float))
        assert difference.max() <= 1e-9, column
    for name, account in batch.metrics["streams"].items():
        assert {k: v for k, v in nav.accounting()[name].items() if k != "pending"} == account


def test_a_longer_step_changes_nothing_but_when_the_filter_runs(mission, config, fed):
    nav = navfusion.Navigator(config, mission.settings, delay=0.5, step=3.0)
    feed(nav, mission, until=60.0)
    assert nav.state().t > nav.horizon - 0.2  # state() runs the filter up to the horizon
    feed(nav, mission, since=60.0)
    nav.flush()
    online, reference = nav.solution(), fed.solution()
    assert np.array_equal(online["t"], reference["t"])
    for column in COMPARED:
        assert np.abs(online[column] - reference[column]).max() <= 1e-9, column


def test_an_imu_clock_gap_is_an_error_not_a_restart(mission, config):
    nav = navfusion.Navigator(config, mission.settings)
    for k in range(60):
        nav.imu(0.01 * k, [0.0, 0.0, 0.0], [0.0, 0.0, -9.8])
    err = _error(lambda: nav.imu(0.59 + 0.06, [0.0, 0.0, 0.0], [0.0, 0.0, -9.8]))
    assert (err.file, err.row, err.column) == ("navigator/imu", 61, "t")
    assert "IMU clock gap of 0.060 s" in err.message
    nav.imu(0.60, [0.0, 0.0, 0.0], [0.0, 0.0, -9.8])  # the refused sample left no trace
    assert nav.accounting()["imu"] == {"rows": 61, "used": 61, "refused": {},
                                       "outside_span": 0, "pending": 0}  # fmt: skip


def test_the_water_states_are_kept_only_where_mission_toml_declares_an_adcp(mission):
    """ins-dvl carries current and profile states for an ADCP; a Navigator, which cannot
    see the mission's streams, keeps them only where mission.toml has an [adcp] table, as
    the batch keeps them only with an adcp stream (filter.mission_fit)."""
    s = mission.settings
    assert "adcp" not in s.model_fields_set
    plain = navfusion.Navigator("ins-dvl", s)
    batch = fit_to_mission(load_filter("ins-dvl"), mission)
    assert not batch.layout().has_current and batch.aiding.adcp is None
    assert plain.config.aiding.adcp is None and not plain.config.layout().has_current
    declared = type(s).model_validate({**s.model_dump(exclude_unset=True),
                                       "adcp": s.adcp.model_dump()})  # fmt: skip
    with_adcp = navfusion.Navigator("ins-dvl", declared)
    assert with_adcp.config.aiding.adcp is not None and with_adcp.config.layout().has_current
