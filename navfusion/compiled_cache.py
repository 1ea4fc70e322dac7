"""numba's on-disk cache of navfusion's compiled functions: warmed at install, packed to
ship elsewhere.

Compiling the filter's loops takes about a minute on 2 cores; numba caches the machine
code beside each module (``__pycache__``, or NUMBA_CACHE_DIR) and later runs load it in
about a second. Two places would otherwise pay that minute on a user's first run:

- a fresh install: the wheel build (``hatch_build.py``) runs ``warm`` (every catalogue
  filter, forward and smoothed, on a cut of a bundled scenario) and ``export``, and the
  wheel carries the cache files where the installed package's numba looks for them;
- a dask worker on another machine: ``pack`` reads the cache files of every imported
  navfusion module with cached dispatchers, ``install`` writes them where the receiving
  process's numba looks for them.

numba (0.68 and later) keys each index on a hash of the source file's content, the
Python and numba versions and the CPU, so a process with another install, numba or
processor ignores the files it was given and compiles.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from numba.core.registry import CPUDispatcher

CACHE_SUFFIXES = (".nbi", ".nbc")
# The bundled scenario each catalogue filter is warmed on: one that carries its aids (the
# compass of mems-dvl-compass for the attitude aid).
WARM_PASSES = {
    "ins-dvl": "dvl-survey",
    "dvl-ahrs": "tamar-runs",  # its ensembles before the first lock run the water profile
    "ins-dvl-usbl": "mems-dvl-compass",
    "ins-usbl": "usbl-survey",
    "ins-depth": "midwater-dvl-loss",
    "model-aided": "midwater-dvl-loss",
    "full": "remus600-descent",
    "full-estuary": "tamar-runs",
}
# Each warm mission's length: every compiled path runs, and the passes stay short.
WARM_SECONDS = 300.0


def _cache_dirs() -> dict[str, tuple[Path, str]]:
    """Module name -> (the folder numba caches its dispatchers in, the prefix of their file
    names: the source file's stem) for every imported navfusion module defining a
    dispatcher with cache=True."""
    dirs = {}
    for name, module in list(sys.modules.items()):
        if not name.startswith("navfusion") or module is None:
            continue
        for value in vars(module).values():
            cache = getattr(value, "_cache", None)
            if (
                isinstance(value, CPUDispatcher)
                and value.py_func.__module__ == name
                and hasattr(cache, "_cache_path")
            ):
                stem = Path(value.py_func.__code__.co_filename).stem
                dirs[name] = (Path(cache._cache_path), stem + ".")
                break
    return dirs


def pack() -> dict[str, dict[str, bytes]]:
    """Module name -> {cache file name: contents} of the cache files present now."""
    packed = {}
    for name, (folder, prefix) in _cache_dirs().items():
        if folder.is_dir():
            files = {
                p.name: p.read_bytes()
                for p in folder.iterdir()
                if p.suffix in CACHE_SUFFIXES and p.name.startswith(prefix)
            }
            if files:
                packed[name] = files
    return packed


def _write(target: Path, data: bytes) -> None:
    """Write to a temporary name and rename: a process compiling at the same moment never
    reads half a file."""
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".incoming-")
    with os.fdopen(fd, "wb") as out:
        out.write(data)
    os.replace(tmp, target)


def install(packed: dict[str, dict[str, bytes]]) -> int:
    """Write the packed entries of every function this process's cache has no index for;
    returns how many functions it wrote.

    A function's index (``.nbi``) names its data files (``.nbc``): where an index exists,
    this machine's own entries are kept whole; else the data files go first and the index
    last, so that no index ever names a data file of another version.
    """
    import importlib

    for name in packed:
        importlib.import_module(name)
    dirs = _cache_dirs()
    written = 0
    for name, files in packed.items():
        if name not in dirs:
            continue
        folder = dirs[name][0]
        folder.mkdir(parents=True, exist_ok=True)
        for index in [f for f in files if f.endswith(".nbi")]:
            if (folder / index).exists():
                continue
            base = index[: -len(".nbi")] + "."
            for data in [f for f in files if f.startswith(base) and f.endswith(".nbc")]:
                _write(folder / data, files[data])
            _write(folder / index, files[index])
            written += 1
    return written


def has_compiled_filter() -> bool:
    """Whether this process's cache already holds the compiled forward loop."""
    from navfusion.filter.loop import fuse

    return bool(fuse._cache._cache_file._load_index())


def warm(seconds: float = WARM_SECONDS) -> list[str]:
    """Compile (or load from the cache) every catalogue filter's code, forward and
    smoothed, and the simulator's, by processing the first ``seconds`` of the bundled
    scenario WARM_PASSES names for it.

    Parameters
    ----------
    seconds : float
        Length of each warm mission from its first IMU sample.

    Returns
    -------
    list of str
        The passes run, as "filter on scenario" and "filter smoothed on scenario".
    """
    from navfusion.io import Mission
    from navfusion.pipeline import process
    from navfusion.sim.scenario import simulate

    missions: dict[str, Mission] = {}
    done = []
    for filter_name, scenario in WARM_PASSES.items():
        if scenario not in missions:
            mission = simulate(scenario)
            t0 = float(mission.get("imu")["t"].iloc[0])
            streams = {name: df[df["t"] <= t0 + seconds].reset_index(drop=True)
                       for name, df in mission.streams.items()}  # fmt: skip
            missions[scenario] = Mission(settings=mission.settings, streams=streams)
        for smooth in (False, True):
            process(missions[scenario], filter=filter_name, smooth=smooth)
            done.append(f"{filter_name}{' smoothed' if smooth else ''} on {scenario}")
    return done


def export(target: str | Path) -> int:
    """Write this process's cache files under ``target`` in the package's own layout
    (``navfusion/filter/__pycache__/loop.fuse-....nbi``), where numba looks for them in
    an installed copy; returns how many files it wrote.

    Parameters
    ----------
    target : str or Path
        The folder that stands for site-packages (the wheel's root).

    Returns
    -------
    int
        The number of cache files written.
    """
    package_parent = Path(sys.modules["navfusion"].__file__).resolve().parent.parent
    written = 0
    for name, files in pack().items():
        source_dir = Path(sys.modules[name].__file__).resolve().parent
        folder = Path(target) / source_dir.relative_to(package_parent) / "__pycache__"
        folder.mkdir(parents=True, exist_ok=True)
        for file_name, data in files.items():
            (folder / file_name).write_bytes(data)
            written += 1
    return written
