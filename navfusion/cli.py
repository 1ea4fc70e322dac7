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
        loaded = prepare_mission(load_mission(mission))
        _check_rate_against(rate, loaded)
        for line in loaded.intake.lines():
            console.print(line, soft_wrap=True)
        solution = run_process(
            loaded, filter=filter, smooth=smooth, rate_hz=rate, progress=True, debug=debug,
            threads=threads,
        )  # fmt: skip
        solution.write(out, format=format)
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
    with output_lock(out):
        report_path = run_scenario(
            scenario, out, seed=seed, smooth=smooth, filters=filter, runs=runs,
            scheduler=scheduler, workers=workers, progress=True,
        )  # fmt: skip
    console.print(f"report -> {report_path}", soft_wrap=True)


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
    facing: Annotated[str, typer.Option(help="auto, down or up.")] = "auto",
    sound_speed: Annotated[
        float | None, typer.Option(help="Speed of sound [m/s] to rescale to.")
    ] = None,
) -> None:
    """DVL bottom track, ADCP profile and attitude from a PD0 file."""
    from navfusion.importers import import_pd0 as run_import
    from navfusion.importers import parse_datum

    imported = run_import(
        file,
        parse_datum(datum) if datum else None,
        _triple(mounting, "--mounting"),
        settings=_existing_settings(out),
        facing=facing,
        sound_speed=sound_speed,
    )
    _write_import(imported, out)


@import_app.command("nmea")
@_reports_errors
def import_nmea(
    file: Annotated[Path, typer.Argument(help="NMEA 0183 log.")],
    out: OutMission,
    datum: DatumOption = None,
    date: Annotated[str | None, typer.Option(help="YYYY-MM-DD for logs without RMC.")] = None,
    gga_source: Annotated[str, typer.Option(help="GGA sentences are gnss or usbl.")] = "gnss",
    uere: Annotated[float | None, typer.Option(help="User range error [m] for HDOP.")] = None,
) -> None:
    """GNSS (GGA, RMC) and USBL position fixes from an NMEA log."""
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
    )
    _write_import(imported, out)


@import_app.command("csv")
@_reports_errors
def import_csv(
    file: Annotated[Path, typer.Argument(help="CSV log.")],
    mapping: Annotated[Path, typer.Option(help="Column-mapping TOML (docs/instruments.md).")],
    out: OutMission,
    datum: DatumOption = None,
) -> None:
    """One contract stream from a CSV log, through a column-mapping file."""
    from navfusion.importers import import_csv as run_import
    from navfusion.importers import parse_datum

    imported = run_import(
        file, mapping, parse_datum(datum) if datum else None, settings=_existing_settings(out)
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


if __name__ == "__main__":
    app()
