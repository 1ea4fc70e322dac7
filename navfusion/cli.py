"""The ``navfusion`` command line: thin wrappers over the library, no logic of its own.

Exit status: 0 done; 2 an error the input or the options caused (one line on stderr:
a MissionError, an unreadable or unwritable path, a filter that diverged); 3 ``process
--strict`` with a verdict (navfusion.verdicts); 1 an internal error (a bug: one line, and
``navfusion --debug ...`` shows its traceback). Console text is never read as markup, so
``[deg]`` and paths with brackets print as they are.
"""

from __future__ import annotations

import functools
import math
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table
from rich.text import Text

from navfusion.errors import MissionError

app = typer.Typer(
    help="AUV navigation: simulate missions, validate logs, process them with an error-state EKF.",
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode=None,
)
# markup=False: brackets in messages, help and paths ([deg], [dvl], /data/[x]) are text
console = Console(markup=False, highlight=False)
err_console = Console(stderr=True, markup=False, highlight=False)
EXIT_USAGE = 2  # an error the user can fix
EXIT_VERDICT = 3  # process --strict and a verdict
_state = {"debug": False}


@app.callback()
def _main(
    debug: Annotated[
        bool, typer.Option("--debug", help="Show the traceback of an error (before the command).")
    ] = False,
) -> None:
    """AUV navigation: simulate missions, validate logs, process them with an error-state EKF."""
    _state["debug"] = debug


def _error_line(message: str) -> None:
    err_console.print(Text.assemble(("error: ", "bold red"), message), soft_wrap=True)


def _user_error(exc: BaseException) -> str | None:
    """The one line for an error the input or options caused, else None (a bug)."""
    import numpy as np

    from navfusion.filter.health import CovarianceError

    if isinstance(exc, MissionError):
        return str(exc)
    if isinstance(exc, CovarianceError):
        return f"the filter diverged: {exc}"
    if isinstance(exc, np.linalg.LinAlgError):
        return (f"the filter diverged: a covariance matrix is not positive definite "
                f"({exc}); run `navfusion --debug process --debug` to find the epoch and "
                f"the update")  # fmt: skip
    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename else ""
        return f"{where}{exc.strerror or exc}"
    return None


def _reports_errors(fn):
    """Turn an error the user caused into one line on stderr and exit status 2, any other
    into one line and exit status 1; ``navfusion --debug`` re-raises (the traceback)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (typer.Exit, typer.Abort, KeyboardInterrupt):
            raise
        except Exception as exc:
            if _state["debug"]:
                raise
            line = _user_error(exc)
            if line is None:
                _error_line(f"internal error {type(exc).__name__}: {exc} (a bug; "
                            f"`navfusion --debug ...` shows the traceback)")  # fmt: skip
                raise typer.Exit(code=1) from None
            _error_line(line)
            raise typer.Exit(code=EXIT_USAGE) from None

    return wrapper


def _check_rate(rate: float | None) -> None:
    if rate is not None and not (math.isfinite(rate) and 0 < rate <= 10_000):
        raise MissionError("--rate", f"expected an output rate in Hz above 0 and at most "
                           f"10000, got {rate!r}")  # fmt: skip


def _check_choice(option: str, value: str, allowed) -> None:
    if value not in allowed:
        raise MissionError(option, f"expected one of {', '.join(allowed)}, got {value!r}")


def _print_table(df, title: str) -> None:
    table = Table(title=title)
    for col in df.columns:
        table.add_column(str(col), justify="right")
    for _, row in df.iterrows():
        table.add_row(*[f"{v:.6g}" if isinstance(v, float) else str(v) for v in row])
    console.print(table)


@app.command()
@_reports_errors
def simulate(
    scenario: Annotated[str, typer.Argument(help="Scenario name from scenarios/ or a TOML path.")],
    out: Annotated[Path, typer.Option("--out", help="Mission folder to write.")],
    seed: Annotated[int | None, typer.Option(help="Override the scenario's seed.")] = None,
    format: Annotated[str, typer.Option(help="Stream file format: csv or parquet.")] = "csv",
) -> None:
    """Simulate a scenario and write it as a mission folder (with truth.csv)."""
    from navfusion.io import save_mission, summarize
    from navfusion.io.output import check_output_path
    from navfusion.io.streams import FORMATS
    from navfusion.sim.scenario import simulate as run_simulation

    _check_choice("--format", format, FORMATS)
    check_output_path(out)
    t0 = time.perf_counter()
    mission = run_simulation(scenario, seed=seed, progress=True)
    save_mission(mission, out, format=format)
    _print_table(summarize(mission), f"{out} ({time.perf_counter() - t0:.1f} s)")


@app.command()
@_reports_errors
def validate(
    mission: Annotated[Path, typer.Argument(help="Mission folder.")],
) -> None:
    """Check a mission folder against the format and print a summary per stream."""
    from navfusion.io import load_mission, summarize
    from navfusion.io.mission import prepare_mission

    loaded = prepare_mission(load_mission(mission))
    _print_table(summarize(loaded), f"{mission}: valid")
    for line in loaded.intake.lines():
        console.print(line, soft_wrap=True)
    _print_span_warnings(loaded.streams)


@app.command()
@_reports_errors
def process(
    mission: Annotated[Path, typer.Argument(help="Mission folder.")],
    out: Annotated[Path, typer.Option("--out", help="Output folder.")],
    filter: Annotated[
        str, typer.Option("--filter", help="Filter from filters/ or a TOML path.")
    ] = "ins-dvl",
    smooth: Annotated[bool, typer.Option("--smooth", help="Add the RTS backward pass.")] = False,
    rate: Annotated[float | None, typer.Option("--rate", help="Output rate [Hz].")] = None,
    format: Annotated[str, typer.Option(help="solution file format: csv or parquet.")] = "csv",
    debug: Annotated[
        bool, typer.Option("--debug", help="Check P symmetric positive definite every step.")
    ] = False,
    threads: Annotated[
        int | None,
        typer.Option(min=1, help="Threads for the smoother's replay (default: one per CPU)."),
    ] = None,
    tune: Annotated[
        bool, typer.Option("--tune", help="Tune the filter on this mission first (see tune).")
    ] = False,
    time_offset: Annotated[
        list[str] | None,
        typer.Option("--time-offset", help="STREAM=SECONDS added to that stream's t (repeat)."),
    ] = None,
    strict: Annotated[
        bool, typer.Option("--strict", help="Exit with status 3 when a stream has a verdict.")
    ] = False,
) -> None:
    """Run the navigation filter over a mission and write solution.csv and metrics.json.

    Prints a verdict line per stream that lost more than 10 % of its rows or whose
    innovations do not match its sigma (exit status 3 with --strict).
    """
    from navfusion.io import load_mission
    from navfusion.io.mission import prepare_mission
    from navfusion.io.output import check_output_path, output_lock
    from navfusion.pipeline import process as run_process
    from navfusion.solution import FORMATS

    _state["debug"] = _state["debug"] or debug
    _check_choice("--format", format, FORMATS)
    _check_rate(rate)
    check_output_path(out)
    with output_lock(out):
        loaded = prepare_mission(_shifted_mission(load_mission(mission), time_offset))
        _check_rate_against(rate, loaded)
        for line in loaded.intake.lines():
            console.print(line, soft_wrap=True)
        _print_span_warnings(loaded.streams)
        tuned_path = None
        if tune:  # the tuned filter, kept in the output folder, is the one processed
            scratch = out.parent / f".{out.name}.tuning"  # beside, until the run is in place
            scratch.mkdir(exist_ok=True)
            tuned_path = scratch / f"{Path(filter).stem}-tuned.toml"
            filter = str(_tune_and_print(loaded, filter, tuned_path))
        _note_first_compile()
        solution = run_process(
            loaded, filter=filter, smooth=smooth, rate_hz=rate, progress=True, debug=debug,
            threads=threads,
        )  # fmt: skip
        solution.write(out, format=format)
        if tuned_path is not None:  # kept beside the run it made
            tuned_path.replace(out / tuned_path.name)
            tuned_path.parent.rmdir()
    m = solution.metrics
    console.print(
        f"{filter}{' (smoothed)' if smooth else ''}: {len(solution.solution)} epochs "
        f"in {m['run_time_s']:.2f} s -> {out} (run {m['run_id']})",
        soft_wrap=True,
    )
    for name, acc in m.get("accuracy", {}).items():
        if isinstance(acc, dict) and "final_pct_dt" in acc:
            console.print(
                f"  {name}: final {acc['final_pct_dt']:.3f} %DT, "
                f"peak {acc['peak_pct_dt']:.3f} %DT over {acc['distance_m']:.0f} m"
            )
    _print_verdicts(m.get("verdicts", []))
    if strict and m.get("verdicts"):
        raise typer.Exit(code=EXIT_VERDICT)


def _note_first_compile() -> None:
    """Say that this run compiles when numba's cache holds no compiled filter for this
    install (installed with NAVFUSION_NO_WARM, numba upgraded since, another CPU): the
    otherwise silent minute is then explained (navfusion.compiled_cache)."""
    from navfusion.compiled_cache import has_compiled_filter

    if not has_compiled_filter():
        console.print("note: numba's cache holds no compiled filter for this install; this "
                      "run compiles it (about a minute on 2 cores) and later runs load it",
                      soft_wrap=True)  # fmt: skip


def _check_rate_against(rate: float | None, mission) -> None:
    """--rate must give at least two output epochs over the mission's IMU span."""
    imu = mission.get("imu")
    if rate is None or imu is None or len(imu) < 2:
        return
    span = float(imu["t"].iloc[-1] - imu["t"].iloc[0])
    if rate * span < 1.0:
        raise MissionError(
            "--rate",
            f"{rate!r} Hz gives fewer than two output epochs over the mission's {span:.6g} s; "
            f"choose at least {1 / span:.3g} Hz",
        )


def _print_verdicts(verdicts: list[dict]) -> None:
    if not verdicts:
        console.print("verdicts: none (no stream lost more than 10 % of its rows, every "
                      "mean NIS inside its band)")  # fmt: skip
        return
    console.print(Text(f"verdicts: {len(verdicts)} stream problem(s)", style="bold yellow"))
    for v in verdicts:
        console.print(Text(f"  {v['text']}", style="yellow"), soft_wrap=True)


def _print_span_warnings(streams_or_mission) -> None:
    """Warn (stderr, one line each) of streams mostly outside the mission's time span."""
    from navfusion.calibration import span_warnings
    from navfusion.io import load_mission

    streams = streams_or_mission
    if isinstance(streams, Path):
        streams = load_mission(streams).streams
    elif not isinstance(streams, dict):
        streams = streams.streams
    for line in span_warnings(streams):
        err_console.print(f"warning: {line}", highlight=False, markup=False, soft_wrap=True)


def _shifted_mission(loaded, items):
    """The loaded mission, with --time-offset applied (in memory) when given."""
    if not items:
        return loaded
    from navfusion.importers import parse_time_offsets
    from navfusion.io.mission import Mission

    offsets = parse_time_offsets(items)
    missing = sorted(set(offsets) - set(loaded.streams))
    if missing:
        raise MissionError("--time-offset", f"the mission has no stream {', '.join(missing)}")
    streams = dict(loaded.streams)
    for name, seconds in offsets.items():
        streams[name] = streams[name].assign(t=streams[name]["t"] + seconds)
    return Mission(loaded.settings, streams, loaded.path)


@app.command()
@_reports_errors
def run(
    scenario: Annotated[str, typer.Argument(help="Scenario name from scenarios/ or a TOML path.")],
    out: Annotated[Path, typer.Option("--out", help="Run folder to write.")],
    seed: Annotated[
        int | None, typer.Option(help="Seed (of the first run); default the scenario's.")
    ] = None,
    runs: Annotated[int, typer.Option(min=1, help="Monte Carlo runs, seeds SEED, SEED+1, ...")] = 1,
    scheduler: Annotated[
        str | None,
        typer.Option(help="dask.distributed scheduler address; default: a local process pool."),
    ] = None,
    workers: Annotated[
        int | None, typer.Option(min=1, help="Local pool processes (default: one per CPU).")
    ] = None,
    filter: Annotated[
        list[str] | None,
        typer.Option("--filter", help="Filter to process with (repeat); default: the scenario's."),
    ] = None,
    smooth: Annotated[
        bool, typer.Option("--smooth/--no-smooth", help="Also write the RTS-smoothed pass.")
    ] = True,
) -> None:
    """Simulate a scenario, process it with its filters (forward and smoothed), report."""
    from navfusion.io.output import check_output_path, output_lock
    from navfusion.runner import run_scenario

    check_output_path(out)
    _note_first_compile()
    with output_lock(out):
        report_path = run_scenario(
            scenario, out, seed=seed, smooth=smooth, filters=filter, runs=runs,
            scheduler=scheduler, workers=workers, progress=True,
        )  # fmt: skip
    console.print(f"report -> {report_path}", soft_wrap=True)


@app.command("tune")
@_reports_errors
def tune_filter(
    mission: Annotated[Path, typer.Argument(help="Mission folder.")],
    out: Annotated[Path, typer.Option("--out", help="Tuned filter TOML to write.")],
    filter: Annotated[
        str, typer.Option("--filter", help="Filter to start from: filters/ name or TOML path.")
    ] = "ins-dvl",
) -> None:
    """Estimate the filter's noise scales from the mission's own innovations (covariance
    matching, docs/filter.md "Self-tuning") and write them as a filter TOML."""
    _tune_and_print(mission, filter, out)


def _tune_and_print(mission, filter: str, toml_path: Path) -> Path:
    """Tune, write the TOML and print the before/after table per stream and the fixes'
    3-sigma coverage; the TOML's path."""
    import math

    from navfusion.tuning import tune, write_filter

    t0 = time.perf_counter()
    result = tune(mission, filter, log=lambda line: console.print(f"  {line}", style="dim"))
    path = write_filter(result, toml_path, filter)

    def pair(a, b, fmt="{:.3g}"):
        text = [("-" if math.isnan(v) else fmt.format(v)) for v in (a, b)]
        return text[1] if text[0] == text[1] else f"{text[0]} -> {text[1]}"

    table = Table(title=f"tune {filter} on {result.mission}: before -> after")
    for col in ("stream", "rows", "refused %", "median NIS/dof", "mean NIS/dof", "sigma_scale"):
        table.add_column(col, justify="left" if col == "stream" else "right")
    for r in result.table().itertuples():
        table.add_row(
            r.stream, str(r.rows), pair(r.refused_pct_before, r.refused_pct_after, "{:.1f}"),
            pair(r.median_nis_dof_before, r.median_nis_dof_after),
            pair(r.mean_nis_dof_before, r.mean_nis_dof_after),
            pair(r.scale_before, r.scale),
        )  # fmt: skip
    console.print(table)
    base, tuned = result.base.imu, result.tuned.imu
    c2_before, c2_after, n_ins = result.ins_c2
    console.print(
        f"imu: noise_scale {pair(base.noise_scale, tuned.noise_scale)}, bias_scale "
        f"{pair(base.bias_scale, tuned.bias_scale)} (judged on {n_ins} INS-dominated "
        f"samples, NIS scale {pair(c2_before, c2_after)})", highlight=False,
    )  # fmt: skip
    (share_b, n_fixes), (share_a, _) = result.coverage_before, result.coverage_after
    if n_fixes:
        console.print(
            f"position fixes inside 3 sigma: {pair(100 * share_b, 100 * share_a, '{:.1f}')} % "
            f"of {n_fixes}", highlight=False,
        )  # fmt: skip
    console.print(
        f"-> {path} ({result.passes} forward passes, {time.perf_counter() - t0:.1f} s)",
        highlight=False, soft_wrap=True,
    )  # fmt: skip
    return path


import_app = typer.Typer(
    help="Turn instrument files into a mission folder.", no_args_is_help=True, rich_markup_mode=None
)
app.add_typer(import_app, name="import")

DatumOption = Annotated[
    str | None, typer.Option("--datum", help="LAT,LON [deg] of the local frame's origin.")
]
OutMission = Annotated[Path, typer.Option("--out", help="Mission folder to write or extend.")]


def _existing_settings(out: Path):
    """mission.toml of a folder being extended, so datum and mounting agree."""
    from navfusion.io import load_settings

    path = out / "mission.toml"
    return load_settings(path) if path.is_file() else None


def _write_import(imported, out: Path) -> None:
    from navfusion.importers import write_imported

    write_imported(imported, out)
    for line in imported.report.lines():
        console.print(line, soft_wrap=True)
    console.print(f"-> {out}", soft_wrap=True)


TimeOffsetOption = Annotated[
    list[str] | None,
    typer.Option(
        "--time-offset", help="STREAM=SECONDS added to that stream's t (repeat for more)."
    ),
]


def _time_offsets(items):
    from navfusion.importers import parse_time_offsets

    return parse_time_offsets(items)


def _sound_speed(text: str):
    if text in ("auto", "file"):
        return text
    try:
        return float(text)
    except ValueError:
        raise MissionError("--sound-speed", f"expected auto, file or m/s, got {text!r}") from None


def _triple(text: str | None, option: str):
    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3:
        raise MissionError(option, f"expected three numbers R,P,Y in degrees, got {text!r}")
    return values


@import_app.command("pd0")
@_reports_errors
def import_pd0(
    file: Annotated[Path, typer.Argument(help="Teledyne RDI PD0 file.")],
    out: OutMission,
    datum: DatumOption = None,
    mounting: Annotated[
        str | None, typer.Option(help="R,P,Y [deg] of the DVL axes in the body.")
    ] = None,
    facing: Annotated[str, typer.Option(help="auto (from the data), down or up.")] = "auto",
    sound_speed: Annotated[
        str, typer.Option(help="auto, file, or the speed of sound [m/s] to rescale to.")
    ] = "auto",
    time_offset: TimeOffsetOption = None,
    heading_offset: Annotated[
        float, typer.Option(help="Added to the instrument's compass heading [deg].")
    ] = 0.0,
) -> None:
    """DVL bottom track, ADCP profiles, attitude, depth and in-file GNSS/navigation from a
    PD0 file."""
    from navfusion.importers import import_pd0 as run_import
    from navfusion.importers import parse_datum

    imported = run_import(
        file,
        parse_datum(datum) if datum else None,
        _triple(mounting, "--mounting"),
        settings=_existing_settings(out),
        facing=facing,
        sound_speed=_sound_speed(sound_speed),
        time_offsets=_time_offsets(time_offset),
        heading_offset=heading_offset,
    )
    _write_import(imported, out)


@import_app.command("nmea")
@_reports_errors
def import_nmea(
    file: Annotated[Path, typer.Argument(help="NMEA 0183 log.")],
    out: OutMission,
    datum: DatumOption = None,
    date: Annotated[str | None, typer.Option(help="YYYY-MM-DD, logs without RMC or ZDA.")] = None,
    gga_source: Annotated[str, typer.Option(help="GGA sentences are gnss or usbl.")] = "gnss",
    uere: Annotated[float | None, typer.Option(help="User range error [m] for HDOP.")] = None,
    time_offset: TimeOffsetOption = None,
) -> None:
    """GNSS, USBL, heading/attitude and INS navigation from an NMEA log."""
    import datetime as dt

    from navfusion.importers import import_nmea as run_import
    from navfusion.importers import parse_datum

    try:
        day = dt.date.fromisoformat(date) if date else None
    except ValueError:
        raise MissionError("--date", f"expected YYYY-MM-DD, got {date!r}") from None
    imported = run_import(
        file,
        parse_datum(datum) if datum else None,
        settings=_existing_settings(out),
        date=day,
        gga_source=gga_source,
        uere=uere,
        time_offsets=_time_offsets(time_offset),
    )
    _write_import(imported, out)


@import_app.command("csv")
@_reports_errors
def import_csv(
    file: Annotated[Path, typer.Argument(help="CSV log.")],
    mapping: Annotated[Path, typer.Option(help="Column-mapping TOML (docs/instruments.md).")],
    out: OutMission,
    datum: DatumOption = None,
    timezone: Annotated[
        str | None, typer.Option(help="Zone of ISO 8601 times without one: UTC, +02:00, ...")
    ] = None,
    time_offset: TimeOffsetOption = None,
) -> None:
    """One contract stream from a CSV log, through a column-mapping file."""
    from navfusion.importers import import_csv as run_import
    from navfusion.importers import parse_datum

    imported = run_import(
        file,
        mapping,
        parse_datum(datum) if datum else None,
        settings=_existing_settings(out),
        timezone=timezone,
        time_offsets=_time_offsets(time_offset),
    )
    _write_import(imported, out)


@import_app.command("rosbag")
@_reports_errors
def import_rosbag(
    bag: Annotated[Path, typer.Argument(help="ROS 1 .bag file or ROS 2 bag folder.")],
    out: OutMission,
    datum: DatumOption = None,
    topics: Annotated[
        Path | None, typer.Option(help="Topic map TOML: [topics] '/topic' = 'stream'.")
    ] = None,
    water_density: Annotated[
        float, typer.Option(help="Water density [kg/m^3] for depth from pressure.")
    ] = 1025.0,
    time_offset: TimeOffsetOption = None,
) -> None:
    """IMU, attitude, depth, GNSS, DVL twist and odometry from a ROS bag."""
    from navfusion.importers import import_rosbag as run_import
    from navfusion.importers import parse_datum

    imported = run_import(
        bag,
        parse_datum(datum) if datum else None,
        settings=_existing_settings(out),
        topic_map=topics,
        water_density=water_density,
        time_offsets=_time_offsets(time_offset),
    )
    _write_import(imported, out)


@app.command()
@_reports_errors
def export(
    out: Annotated[Path, typer.Argument(help="Output folder of navfusion process.")],
    format: Annotated[str, typer.Option(help="netcdf, geojson or kml.")] = "geojson",
    to: Annotated[Path | None, typer.Option(help="File to write (default OUT/track.EXT).")] = None,
) -> None:
    """Export a processed solution as netCDF (CF-1.8), GeoJSON or KML."""
    from navfusion.io.export import export_solution
    from navfusion.io.output import check_output_path, check_run_folder
    from navfusion.solution import read_solution

    suffix = {"netcdf": "nc", "geojson": "geojson", "kml": "kml"}
    _check_choice("--format", format, suffix)
    target = to or out / f"track.{suffix[format]}"
    if target.is_dir():
        raise MissionError(target, "--to is a folder; give the file to write")
    check_output_path(target.absolute().parent, "the folder of --to")
    table = read_solution(out)  # refuses a folder that mixes runs
    path = export_solution(table, target, format, run_id=check_run_folder(out))
    console.print(f"-> {path}", soft_wrap=True)


@app.command()
@_reports_errors
def report(
    run_or_out: Annotated[
        list[Path], typer.Argument(help="Processed run folders (OUT) or folders of them.")
    ],
    mission: Annotated[
        Path | None,
        typer.Option(help="Mission folder (default: metrics.json 'mission', else beside runs)."),
    ] = None,
    out: Annotated[Path | None, typer.Option(help="HTML file (default: RUN/report.html).")] = None,
) -> None:
    """Write the drift report: one self-contained HTML page plus its figures as PNG."""
    from navfusion.io.output import check_output_path
    from navfusion.report import build_report

    if out is not None:
        if out.is_dir():
            raise MissionError(out, "--out is a folder; give the HTML file to write")
        check_output_path(out.absolute().parent, "the folder of --out")
    console.print(
        f"report -> {build_report(run_or_out, out_html=out, mission=mission)}", soft_wrap=True
    )


@app.command()
@_reports_errors
def calibrate(
    mission: Annotated[Path, typer.Argument(help="Mission folder with dvl, attitude, gnss.")],
    reference: Annotated[
        str | None, typer.Option(help="gnss, usbl or navlog (default: the first present).")
    ] = None,
) -> None:
    """Estimate the DVL's heading misalignment and scale against GNSS, USBL or the navlog
    and write them to MISSION/dvl_calibration.toml."""
    from navfusion.calibration import calibrate_mission

    r = calibrate_mission(mission, reference)
    console.print(
        f"{r['reference']}: misalignment {r['alpha_deg']:+.3f} deg, scale {r['scale']:.5f} "
        f"({r['pairs']} displacement pairs, residual {r['residual_m']:.2f} m); clock "
        f"{r['reference']} - dvl {r['clock_offset_s']:+.2f} s",
        highlight=False,
        markup=False,
    )
    console.print(
        f"-> {r['file']}; apply by importing again with --heading-offset "
        f"{r['alpha_deg']:.3f} (heading from the DVL's own compass) or --mounting "
        f"0,0,{r['alpha_deg']:.3f} (heading from another sensor)",
        highlight=False,
        markup=False,
    )


@app.command()
def catalog(
    kind: Annotated[
        str, typer.Argument(help="filters, sensors, scenarios or vehicles.")
    ] = "scenarios",
) -> None:
    """List the entries of a shipped catalogue."""
    from navfusion.catalog import KINDS, catalog_dir, list_entries

    if kind not in KINDS:
        _error_line(f"unknown catalogue {kind!r}; choose from {', '.join(KINDS)}")
        raise typer.Exit(code=EXIT_USAGE)
    console.print(f"{kind} ({catalog_dir(kind)}):")
    for name in list_entries(kind):
        console.print(f"  {name}")


@app.command()
@_reports_errors
def identify(
    mission: Annotated[Path, typer.Argument(help="Mission folder with imu, dvl or adcp, rpm.")],
    out: Annotated[Path, typer.Option("--out", help="Vehicle entry to write (TOML).")],
    filter: Annotated[
        str, typer.Option("--filter", help="Filter whose model_velocity params is the prior.")
    ] = "model-aided",
    forgetting: Annotated[
        float, typer.Option(min=0.5, max=1.0, help="RLS forgetting factor (1: none).")
    ] = 1.0,
) -> None:
    """Identify the vehicle's 3-DOF model from the mission's DVL-locked spans and its
    mid-water ADCP water track by RLS regularised by its prior (the vehicles/ entry or
    the geometry prior of mission.toml [vehicle]) and write it with its provenance and
    standard errors."""
    import numpy as np

    from navfusion.aiding import require_damping, vehicle_params
    from navfusion.aiding.vehicle_model import model_inputs, rls_params
    from navfusion.filter.config import load_filter
    from navfusion.io.mission import load_mission
    from navfusion.model import save_params
    from navfusion.spans import valid_spans

    loaded = load_mission(mission)
    config = load_filter(filter)
    imu, dvl, adcp = loaded.get("imu"), loaded.get("dvl"), loaded.get("adcp")
    if imu is None or all(df is None or not len(df) for df in (dvl, adcp)):
        raise MissionError(mission, "identification needs the imu and the dvl or adcp stream")
    if not any(df is not None and "rpm" in df and df["rpm"].notna().any()
               for df in (loaded.get("control"), loaded.get("navlog"))):  # fmt: skip
        raise MissionError(mission, "identification needs rpm in control or navlog")
    inputs = model_inputs(loaded)[0]
    prior = vehicle_params(loaded, config.aiding.model_velocity)
    params, result, data = rls_params(prior, inputs, dvl, adcp, forgetting)
    require_damping(params, str(out))
    spans = [[float(data.t[a]), float(data.t[b - 1])] for a, b in valid_spans(data.valid)]
    if not spans:
        raise MissionError(mission, "no DVL bottom lock or ADCP water track to identify from")
    v = loaded.settings.vehicle
    method = (
        "RLS (observer paper eq. 9) regularised by the prior (Bayesian, stabilised forgetting)"
        if prior.covariance is not None
        else "RLS (observer paper eq. 9), P0 = 1e8 I (the prior has no covariance)"
    )
    identification = {
        "method": method,
        "mission": str(Path(mission).resolve()),
        "prior": prior.source or "vehicles/ entry",
        "forgetting": forgetting,
        "spans": spans,
        "samples": int(data.valid.sum()),
        "velocity_through_water": "DVL bottom track minus the ADCP's near-bin current; "
        "mid-water, the near bins' water track (surge only)"
        if adcp is not None
        else "DVL bottom track (calm water assumed: no ADCP)",
        "rms_error": [float(x) for x in result.rms_error()],
    }
    if result.noise_std is not None:
        identification["noise_std"] = [float(x) for x in result.noise_std]
    path = save_params(
        params, out, vehicle={"name": v.name, "length": v.length, "diameter": v.diameter,
                              "mass": v.mass},
        identification=identification,
    )  # fmt: skip
    console.print(
        f"identified {v.name} from {len(spans)} span(s) of bottom lock or water track, "
        f"{identification['samples']} samples, prior: {identification['prior']} -> {path}",
        highlight=False, soft_wrap=True, markup=False,
    )  # fmt: skip
    moved = np.abs(params.theta - prior.theta)
    if prior.sigma is not None:
        moved = moved / np.where(prior.sigma > 0, prior.sigma, np.inf)
        console.print(f"  largest change from the prior: {moved.max():.2f} sigma", highlight=False)


if __name__ == "__main__":
    app()
