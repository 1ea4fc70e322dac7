"""What a report reads: processed run folders (``navfusion process --out OUT``) and the
mission they came from, as docs/mission-format.md ("What navfusion process writes")
defines them.

A path given to the report is either an OUT folder (it holds metrics.json) or a folder of
OUT folders (a scenario run: one OUT per filter). The mission is the one given, else the
``mission`` key of metrics.json, else a folder holding mission.toml at the given path or
in its ``mission`` subfolder (or that of its parent).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from navfusion.errors import MissionError
from navfusion.io.mission import SETTINGS_FILE, Mission, read_stream
from navfusion.io.output import check_run_folder
from navfusion.io.settings import load_settings
from navfusion.io.streams import FORMATS

# The mission streams a report uses: truth, the position fixes and the ADCP water track.
REFERENCE_STREAMS = ("truth", "usbl", "gnss", "adcp")
METRICS_FILE = "metrics.json"


@dataclass
class Run:
    """One processed run: the solution table, metrics.json and the optional tables.

    ``currents`` has t, method, current_n/e/d; ``innovations`` has t, stream, nis, dof,
    accepted (each None when the run did not write it).
    """

    path: Path
    label: str
    solution: pd.DataFrame
    metrics: dict
    currents: pd.DataFrame | None = None
    innovations: pd.DataFrame | None = None

    @property
    def filter(self) -> str:
        return str(self.metrics.get("filter", "?"))

    @property
    def smoothed(self) -> bool:
        return bool(self.metrics.get("smoothed", False))


def _table(folder: Path, name: str) -> pd.DataFrame | None:
    """NAME.csv or NAME.parquet of a run folder, or None when it has neither."""
    for fmt in FORMATS:
        file = folder / f"{name}.{fmt}"
        if file.is_file():
            return pd.read_csv(file) if fmt == "csv" else pd.read_parquet(file)
    return None


def load_run(folder: str | Path) -> Run:
    """Read one OUT folder, labelled 'FILTER' or 'FILTER smoothed'.

    The folder must hold one run's outputs (navfusion.io.output.check_run_folder).
    """
    folder = Path(folder)
    metrics_file = folder / METRICS_FILE
    if not metrics_file.is_file():
        raise MissionError(metrics_file, "not a processed run: metrics.json missing")
    check_run_folder(folder)
    try:
        metrics = json.loads(metrics_file.read_text())
    except ValueError as exc:
        raise MissionError(metrics_file, f"not valid JSON: {exc}") from None
    solution = _table(folder, "solution")
    if solution is None:
        raise MissionError(folder / "solution.csv", "not a processed run: solution missing")
    smoothed = " smoothed" if metrics.get("smoothed") else ""
    label = f"{metrics.get('filter', folder.name)}{smoothed}"
    return Run(
        folder, label, solution, metrics, _table(folder, "currents"), _table(folder, "innovations")
    )


def find_run_folders(paths: list[Path]) -> list[Path]:
    """OUT folders named by ``paths``: each path itself, or its subfolders that are runs."""
    found: list[Path] = []
    for path in paths:
        if (path / METRICS_FILE).is_file():
            found.append(path)
            continue
        inner = sorted(p for p in path.glob("*") if (p / METRICS_FILE).is_file())
        if not inner:
            raise MissionError(path, "no metrics.json here or in its subfolders")
        found.extend(inner)
    return found


def load_runs(paths: list[Path]) -> list[Run]:
    """Every run named by ``paths``; labels made unique with the folder name when needed."""
    runs = [load_run(p) for p in find_run_folders(paths)]
    labels = [r.label for r in runs]
    for run in runs:
        if labels.count(run.label) > 1:
            run.label = f"{run.label} ({run.path.name})"
    return runs


def find_mission(paths: list[Path], runs: list[Run], explicit: Path | None) -> Path | None:
    """The mission folder: explicit, else metrics.json's ``mission``, else a nearby folder."""
    if explicit is not None:
        return Path(explicit)
    for run in runs:
        named = run.metrics.get("mission")
        if named:
            candidate = Path(named)
            return candidate if candidate.is_absolute() else (run.path / candidate).resolve()
    for path in paths:
        for candidate in (path, path / "mission", path.parent / "mission"):
            if (candidate / SETTINGS_FILE).is_file():
                return candidate
    return None


def load_reference_mission(folder: Path) -> Mission:
    """mission.toml and only the streams a report uses (the IMU log is not read)."""
    folder = Path(folder)
    settings = load_settings(folder / SETTINGS_FILE)
    streams = {}
    for name in REFERENCE_STREAMS:
        files = [
            folder / f"{name}.{fmt}" for fmt in FORMATS if (folder / f"{name}.{fmt}").is_file()
        ]
        if len(files) > 1:
            raise MissionError(folder / name, f"both {name}.csv and {name}.parquet exist")
        if files:
            streams[name] = read_stream(files[0], name)
    return Mission(settings, streams, folder)
