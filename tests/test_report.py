import base64
import io
import json
import re
import time

import numpy as np
import pandas as pd
import pymap3d
import pytest
from PIL import Image

from navfusion import __version__, metrics
from navfusion.errors import MissionError
from navfusion.io import Mission, save_mission
from navfusion.io.settings import MissionSettings
from navfusion.report import analysis, build_report, figures, load_run
from navfusion.report.runs import load_reference_mission

DATUM = (-41.2033, 146.8995, 0.0)
SPEED = 1.5  # m/s
DROPOUT = (300.0, 500.0)
CURRENT = (0.2, -0.1, 0.0)


def lawnmower(t: np.ndarray, leg=300.0, spacing=60.0) -> tuple[np.ndarray, np.ndarray]:
    """North/east of a constant-speed lawnmower: legs north and south, stepping east."""
    corners = [(0.0, 0.0)]
    for i in range(int(SPEED * t[-1] / (leg + spacing)) + 2):
        n = leg if i % 2 == 0 else 0.0
        corners += [(n, i * spacing), (n, (i + 1) * spacing)]
    corners = np.array(corners)
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(corners, axis=0).T))]
    along = SPEED * t
    return np.interp(along, s, corners[:, 0]), np.interp(along, s, corners[:, 1])


def geodetic(north, east):
    lat, lon, h = pymap3d.ned2geodetic(north, east, 0.0 * north + 10.0, *DATUM)
    return lat, lon, DATUM[2] - h


def truth_table(duration: float, rate=1.0) -> pd.DataFrame:
    t = np.arange(0.0, duration + 1e-9, 1.0 / rate)
    north, east = lawnmower(t)
    lat, lon, depth = geodetic(north, east)
    vn, ve = np.gradient(north, t), np.gradient(east, t)
    return pd.DataFrame({
        "t": t, "lat": lat, "lon": lon, "depth": depth, "roll": 0.0, "pitch": 0.0,
        "yaw": np.degrees(np.arctan2(ve, vn)), "vn": vn, "ve": ve, "vd": 0.0,
        "current_n": CURRENT[0], "current_e": CURRENT[1], "current_d": CURRENT[2],
    })  # fmt: skip


def write_mission(folder, duration=1200.0, truth=True, usbl_interval=20.0):
    truth_df = truth_table(duration)
    fix_rows = truth_df.iloc[:: int(usbl_interval)]
    streams = {
        "usbl": pd.DataFrame(
            {"t": fix_rows["t"], "lat": fix_rows["lat"], "lon": fix_rows["lon"], "sigma_h": 2.0}
        )  # fmt: skip
    }
    if truth:
        streams["truth"] = truth_df
    scenario = {"name": "synthetic-survey", "seed": 42, "imu": "imu-navigation",
                "dropouts": {"dvl_no_lock": [list(DROPOUT)], "dvl": [[700.0, 710.0]]}}  # fmt: skip
    settings = MissionSettings.model_validate({
        "datum": dict(zip(("lat", "lon", "height"), DATUM, strict=True)),
        "scenario": scenario if truth else None,
    })  # fmt: skip
    return save_mission(Mission(settings, streams), folder)


def write_run(folder, duration=1200.0, drift_rate=0.003, filter="ins-dvl", smoothed=False,
              rate=5.0, mission=None, currents=True, innovations=False):  # fmt: skip
    """A processed run whose east error grows at drift_rate m/s: drift_rate/SPEED*100 %DT."""
    t = np.arange(0.0, duration + 1e-9, 1.0 / rate)
    north, east = lawnmower(t)
    east = east + drift_rate * t
    lat, lon, depth = geodetic(north, east)
    sigma = 0.5 + 0.002 * t
    solution = pd.DataFrame({
        "t": t, "lat": lat, "lon": lon, "depth": depth, "north": north, "east": east,
        "down": depth, "vn": np.gradient(north, t), "ve": np.gradient(east, t), "vd": 0.0,
        "roll": 0.0, "pitch": 0.0, "yaw": 0.0, "sigma_north": sigma, "sigma_east": sigma,
        "sigma_down": 0.05,
        "current_n": CURRENT[0] + 0.01, "current_e": CURRENT[1], "current_d": 0.0,
        "sigma_current_n": 0.02, "sigma_current_e": 0.02, "sigma_current_d": 0.02,
    })  # fmt: skip
    folder.mkdir(parents=True)
    solution.to_csv(folder / "solution.csv", index=False)
    metrics = {
        "format_version": 1, "filter": filter, "smoothed": smoothed, "run_time_s": 1.5,
        "initialization": {"source": "initial", "t": 0.0},
        "streams": {
            "imu": {"rows": 1000, "used": 999, "refused": {"missing_value": 1}, "outside_span": 0},
            "dvl": {"rows": 500, "used": 440, "refused": {"gate": 7, "no_lock": 50},
                    "outside_span": 3},
            "usbl": {"rows": 60, "used": 0, "refused": {"not_fused": 60}, "outside_span": 0},
        },
        "accuracy": {},
    }  # fmt: skip
    if mission is not None:
        metrics["mission"] = str(mission)
    (folder / "metrics.json").write_text(json.dumps(metrics))
    if currents:
        pd.DataFrame({"t": t[::5], "method": "wvam", "current_n": CURRENT[0] - 0.03,
                      "current_e": CURRENT[1], "current_d": 0.0}).to_csv(
            folder / "currents.csv", index=False)  # fmt: skip
    if innovations:
        rng = np.random.default_rng(3)
        nis = rng.chisquare(3, len(t))
        nis[::100] = 40.0  # outliers, above the 0.9999 gate of 3 dof (21.1)
        pd.DataFrame(
            {
                "t": t,
                "stream": "dvl",
                "nis": nis,
                "dof": 3,  # fmt: skip
                "accepted": nis < 21.1,
            }
        ).to_csv(folder / "innovations.csv", index=False)
    return folder


@pytest.fixture
def scenario_run(tmp_path):
    """A scenario run: RUN/mission plus a forward and a smoothed ins-dvl output."""
    root = tmp_path / "run"
    write_mission(root / "mission")
    write_run(root / "ins-dvl", innovations=True)
    write_run(root / "ins-dvl-smoothed", drift_rate=0.0015, smoothed=True)
    return root


def embedded_images(page: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r'src="data:image/png;base64,([^"]+)"', page)]


def test_report_is_one_self_contained_page_with_its_figures_beside_it(scenario_run):
    out = build_report(scenario_run)
    assert out == scenario_run / "report.html"
    page = out.read_text()
    assert not re.search(r"https?://|<script|<link[^>]+href=\"(?!data:)", page)
    assert re.findall(r'src="([^"]{0,20})', page) == ["data:image/png;base6"] * 5
    images = embedded_images(page)
    files = sorted(scenario_run.glob("report-*.png"))
    assert {f.name for f in files} == {f"report-{n}.png" for n in
                                       ("track", "horizontal-error", "percent-dt", "currents",
                                        "nis-ins-dvl")}  # fmt: skip
    assert sorted(images) == sorted(f.read_bytes() for f in files)
    for data in images:
        img = np.asarray(Image.open(io.BytesIO(data)).convert("L"), float)
        assert img.shape[1] == figures.WIDTH_IN * figures.DPI and img.std() > 5.0


def test_report_names_settings_runs_and_refusals(scenario_run, tmp_path):
    out = build_report(
        [scenario_run / "ins-dvl", scenario_run / "ins-dvl-smoothed"],
        out_html=tmp_path / "r" / "drift.html",
        mission=scenario_run / "mission",
    )
    page = out.read_text()
    assert (tmp_path / "r" / "drift-track.png").is_file()
    for text in ("synthetic-survey", ">42<", f"navfusion {__version__}", "ins-dvl smoothed",
                 "no_lock", "not_fused", "dvl_no_lock 1", "DVL-aided INS: 0.1–0.2 %DT",
                 "model-aided INS: about 1.5 %DT", "ins-dvl smoothed: not recorded"):  # fmt: skip
        assert text in page, text


def test_summary_drift_matches_the_injected_error_growth(scenario_run):
    runs = [load_run(scenario_run / "ins-dvl"), load_run(scenario_run / "ins-dvl-smoothed")]
    ref = analysis.build_reference(load_reference_mission(scenario_run / "mission"), runs)
    table = analysis.summary_table(runs, ref)
    assert table["final %DT"].to_numpy() == pytest.approx([0.2, 0.1], rel=0.02)
    assert table["distance [m]"].iloc[0] == pytest.approx(SPEED * 1200.0, rel=0.01)
    assert list(table["published"]) == [analysis.PUBLISHED["dvl"].text] * 2
    windows = analysis.windows_table(runs, ref)
    inside = windows[windows["window"] == "dvl_no_lock 1"]
    # accumulated inside the window only: 0.003 m/s * 200 s over 1.5 m/s * 200 s
    assert inside["final %DT"].iloc[0] == pytest.approx(0.2, rel=0.02)
    assert inside["final error [m]"].iloc[0] == pytest.approx(0.6, rel=0.02)


def test_error_curve_bound_and_percent_dt(scenario_run):
    run = load_run(scenario_run / "ins-dvl")
    ref = analysis.build_reference(load_reference_mission(scenario_run / "mission"), [run])
    curve = analysis.error_curve(run, ref)
    t = curve["t"].to_numpy()
    assert curve["error"].to_numpy() == pytest.approx(0.003 * t, abs=1e-3)
    assert curve["bound"].to_numpy() == pytest.approx(3 * np.sqrt(2) * (0.5 + 0.002 * t))
    short = SPEED * t < analysis.MIN_DISTANCE_M
    assert curve["pct_dt"][short].isna().all()
    assert curve["pct_dt"][~short].to_numpy() == pytest.approx(0.2, rel=0.02)


def test_real_mission_is_compared_with_its_fixes(tmp_path):
    write_mission(tmp_path / "m", truth=False)
    write_run(tmp_path / "out", mission=tmp_path / "m", currents=False)
    run = load_run(tmp_path / "out")
    ref = analysis.build_reference(load_reference_mission(tmp_path / "m"), [run])
    assert not ref.has_truth and ref.dropouts == {}
    curve = analysis.error_curve(run, ref)
    assert len(curve) == 61
    assert curve["error"].to_numpy() == pytest.approx(0.003 * curve["t"].to_numpy(), abs=1e-3)
    page = build_report(tmp_path / "out").read_text()  # mission found from metrics.json
    assert "No truth in the mission" in page and "residuals to the USBL/GNSS fixes" in page
    assert "— (real mission)" in page
    assert len(embedded_images(page)) == 3  # track, error, filter current


def test_real_mission_currents_are_compared_with_the_adcp(tmp_path):
    write_mission(tmp_path / "m", truth=False)
    run = load_run(write_run(tmp_path / "out", mission=tmp_path / "m"))
    t = run.solution["t"].to_numpy()[::50]
    sol = run.solution.iloc[::50]
    # yaw 0: body axes are NED; the water moves at CURRENT relative to the ground
    adcp = pd.DataFrame({"t": t, "direction": "down", "bin": 0, "range": 1.0,
                         "vx": CURRENT[0] - sol["vn"].to_numpy(),
                         "vy": CURRENT[1] - sol["ve"].to_numpy(), "vz": 0.0})  # fmt: skip
    adcp.to_csv(tmp_path / "m" / "adcp.csv", index=False)
    ref = analysis.build_reference(load_reference_mission(tmp_path / "m"), [run])
    assert ref.current_label.startswith("ADCP")
    table = analysis.current_table([run], ref).set_index("method")
    assert table.loc["wvam", "RMS n [m/s]"] == pytest.approx(0.03, abs=1e-3)
    assert table.loc["filter", "RMS n [m/s]"] == pytest.approx(0.01, abs=1e-3)
    assert "Error against ADCP nearest bin" in build_report(tmp_path / "out").read_text()


def test_dropout_windows_of_at_least_a_minute_are_shaded(scenario_run):
    run = load_run(scenario_run / "ins-dvl")
    ref = analysis.build_reference(load_reference_mission(scenario_run / "mission"), [run])
    assert ref.dropouts == {"dvl_no_lock": [DROPOUT]}
    fig = figures.horizontal_error([run], [analysis.error_curve(run, ref)], ref)
    spans = [p for p in fig.axes[0].patches if p.get_label() == "dropout: dvl_no_lock"]
    assert len(spans) == 1
    assert spans[0].get_x() == DROPOUT[0] and spans[0].get_width() == DROPOUT[1] - DROPOUT[0]


def test_nis_table_counts_gate_exceedances_with_the_filter_gate(scenario_run):
    run = load_run(scenario_run / "ins-dvl")
    table = analysis.nis_table(run).set_index("stream")
    n = len(run.innovations)
    assert table.loc["dvl", "gate probability"] == 0.9999  # filters/ins-dvl.toml
    assert table.loc["dvl", "above gate"] == pytest.approx(np.ceil(n / 100) / n, abs=2e-4)
    assert table.loc["dvl", "mean NIS"] == pytest.approx(3.0 + 37.0 / 100, abs=0.15)
    assert table.loc["dvl", "accepted"] == n - int(np.ceil(n / 100))


def test_refused_table_balances_rows(scenario_run):
    table = analysis.refused_table([load_run(scenario_run / "ins-dvl")]).set_index("stream")
    assert table.loc["dvl", "gate"] == 7 and table.loc["dvl", "no_lock"] == 50
    assert table.loc["imu", "gate"] == 0
    assert list(table["balanced"]) == ["yes"] * 3


def test_current_errors_against_truth(scenario_run):
    runs = [load_run(scenario_run / "ins-dvl")]
    ref = analysis.build_reference(load_reference_mission(scenario_run / "mission"), runs)
    table = analysis.current_table(runs, ref).set_index("method")
    assert table.loc["wvam", "RMS n [m/s]"] == pytest.approx(0.03)
    assert table.loc["wvam", "RMS e [m/s]"] == pytest.approx(0.0, abs=1e-12)


def test_adcp_current_adds_the_rotated_water_velocity_to_the_ground_velocity():
    t = np.arange(10.0)
    solution = pd.DataFrame({"t": t, "vn": 0.0, "ve": 1.5, "vd": 0.0, "roll": 0.0,
                             "pitch": 0.0, "yaw": 90.0})  # fmt: skip
    # heading east: body x is east, body y (starboard) is south
    water_n = np.array(CURRENT) - [0.0, 1.5, 0.0]
    v_b = [water_n[1], -water_n[0], water_n[2]]
    adcp = pd.DataFrame({"t": np.repeat(t, 2), "direction": "down", "bin": np.tile([0, 1], 10),
                         "range": 1.0, "vx": np.nan, "vy": np.nan, "vz": np.nan})  # fmt: skip
    adcp.loc[adcp["bin"] == 1, ["vx", "vy", "vz"]] = v_b
    current = metrics.adcp_current(adcp, solution)
    assert len(current) == 10
    assert current[["current_n", "current_e", "current_d"]].to_numpy() == pytest.approx(
        np.tile(CURRENT, (10, 1)), abs=1e-12
    )


def test_decimate_bounds_points_and_keeps_the_end():
    table = pd.DataFrame({"t": np.arange(18_001.0)})
    small = figures.decimate(table)
    assert len(small) <= figures.MAX_POINTS and small["t"].iloc[-1] == 18_000.0
    assert figures.decimate(table.iloc[:10]) is not None and len(figures.decimate(table[:10])) == 10


def test_folder_without_runs_is_refused(tmp_path):
    with pytest.raises(MissionError, match="metrics.json"):
        build_report(tmp_path)


def test_one_hour_mission_three_filters_is_fast(tmp_path):
    write_mission(tmp_path / "run" / "mission", duration=3600.0)
    write_run(tmp_path / "run" / "fwd", duration=3600.0, innovations=True)
    write_run(tmp_path / "run" / "smooth", duration=3600.0, drift_rate=0.0015, smoothed=True)
    write_run(tmp_path / "run" / "depth", duration=3600.0, drift_rate=0.02, filter="ins-depth")
    assert len(pd.read_csv(tmp_path / "run" / "fwd" / "solution.csv")) == 18_001
    started = time.perf_counter()
    page = build_report(tmp_path / "run").read_text()
    elapsed = time.perf_counter() - started
    print(f"report of a 1 h mission, 3 runs: {elapsed:.2f} s")
    assert elapsed < 10.0
    assert "no published figure" in page  # ins-depth: neither DVL- nor model-aided


def test_run_without_a_mission_still_reports_track_and_tables(tmp_path):
    write_run(tmp_path / "out")
    page = build_report(tmp_path / "out").read_text()
    assert "No truth and no position fixes" in page and ">not found<" in page
    assert len(embedded_images(page)) == 2  # track and currents


def test_epoch_clock_is_shown_as_time_since_the_first_epoch(tmp_path):
    run = load_run(write_run(tmp_path / "out", duration=100.0))
    run.solution["t"] += 1.7e9
    ref = analysis.build_reference(None, [run])
    assert ref.t_origin == 1.7e9
    curve = pd.DataFrame({"t": run.solution["t"], "error": 1.0, "bound": 2.0, "pct_dt": np.nan})
    ax = figures.horizontal_error([run], [curve], ref).axes[0]
    assert ax.lines[0].get_xdata()[0] == 0.0 and ax.get_xlabel() == "t − 1700000000 [s]"


@pytest.mark.slow
def test_report_of_a_simulated_and_processed_scenario(tmp_path):
    from navfusion.io import load_mission
    from navfusion.metrics import accuracy_report
    from navfusion.pipeline import process
    from navfusion.sim.scenario import simulate

    root = tmp_path / "run"
    mission = load_mission(save_mission(simulate("usbl-survey"), root / "mission"))
    finals = []
    for smooth in (False, True):
        solution = process(mission, filter="ins-dvl-usbl", smooth=smooth)
        solution.metrics["accuracy"] = accuracy_report(mission, solution.solution)
        finals.append(solution.metrics["accuracy"]["whole_run"]["final_pct_dt"])
        solution.write(root / f"ins-dvl-usbl{'-smoothed' if smooth else ''}")
    page = build_report(root).read_text()
    assert "usbl-survey" in page and "ins-dvl-usbl smoothed" in page and "dvl_no_lock" in page
    # track, error, %DT, and the NIS of each run (the pipeline writes innovations.csv);
    # no currents: this filter estimates none
    runs_with_nis = sum(
        (root / r / "innovations.csv").is_file() for r in ("ins-dvl-usbl", "ins-dvl-usbl-smoothed")
    )
    assert runs_with_nis == 2
    assert len(embedded_images(page)) == 3 + runs_with_nis
    runs = [load_run(root / "ins-dvl-usbl"), load_run(root / "ins-dvl-usbl-smoothed")]
    ref = analysis.build_reference(load_reference_mission(root / "mission"), runs)
    assert list(analysis.summary_table(runs, ref)["final %DT"]) == finals


def test_error_axis_turns_logarithmic_when_filters_differ_by_orders_of_magnitude(tmp_path):
    write_mission(tmp_path / "m")
    good = load_run(write_run(tmp_path / "good", drift_rate=0.001))
    close = load_run(write_run(tmp_path / "close", drift_rate=0.01))
    bad = load_run(write_run(tmp_path / "bad", drift_rate=1.0))
    ref = analysis.build_reference(load_reference_mission(tmp_path / "m"), [good])
    g, c, b = (analysis.error_curve(r, ref) for r in (good, close, bad))
    pair = figures.horizontal_error([good, close], [g, c], ref)
    assert pair.axes[0].get_yscale() == "linear"
    spread = figures.horizontal_error([good, bad], [g, b], ref)
    assert spread.axes[0].get_yscale() == "log"
