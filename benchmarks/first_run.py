"""First run on a fresh install: how long ``pip install .`` takes and how long the first
``navfusion process`` of a 30 min mission takes after it, against issue 25's 15 s target.

    python benchmarks/first_run.py [--filters ins-dvl-usbl full] [--baseline]

The committed tree (``git clone`` of this checkout's HEAD) is installed into a new venv,
as README.md's first command does; the wheel build compiles every catalogue filter for
numba's cache (hatch_build.py). The usbl-survey scenario (30 min) is simulated by this
interpreter into a mission folder, then each filter's first ``navfusion process`` runs in
a new process of the fresh venv, then a second one (the cache's load cost alone).
``--baseline`` repeats it all with ``NAVFUSION_NO_WARM=1``: the install without the
warm-up, whose first process compiles. Prints wall times (whole commands, imports
included) and whether the target holds.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from navfusion.io import save_mission
from navfusion.sim.scenario import simulate

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = "usbl-survey"
TARGET_S = 15.0


def _timed(command: list[str], env: dict, cwd: Path) -> float:
    t0 = time.perf_counter()
    subprocess.run(command, env=env, cwd=cwd, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    return time.perf_counter() - t0


def install_and_run(scratch: Path, mission: Path, filters: list[str], warm: bool) -> dict:
    """Clone, install into a new venv, run each filter's first and second process."""
    clone = scratch / ("clone" if warm else "clone-no-warm")
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "NUMBA_CACHE_DIR")}
    if not warm:
        env["NAVFUSION_NO_WARM"] = "1"
    subprocess.run([sys.executable, "-m", "venv", str(clone / ".venv")], check=True)
    pip = [str(clone / ".venv" / "bin" / "python"), "-m", "pip", "install", "-q", "."]
    figures = {"install": _timed(pip, env, clone)}
    navfusion = str(clone / ".venv" / "bin" / "navfusion")
    for name in filters:
        for attempt in ("first", "second"):
            out = scratch / f"out-{warm}-{name}-{attempt}"
            command = [navfusion, "process", str(mission), "--out", str(out), "--filter", name]
            figures[f"{name} {attempt}"] = _timed(command, env, scratch)
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--filters", nargs="+", default=["ins-dvl-usbl", "full"])
    parser.add_argument("--baseline", action="store_true",
                        help="also install without the warm-up (NAVFUSION_NO_WARM=1)")  # fmt: skip
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="navfusion-first-run-") as tmp:
        scratch = Path(tmp)
        mission_dir = scratch / "mission"
        mission = simulate(SCENARIO)
        save_mission(mission, mission_dir)
        minutes = float(mission.get("imu")["t"].iloc[-1] - mission.get("imu")["t"].iloc[0]) / 60
        print(f"mission: {SCENARIO}, {minutes:.0f} min, processed from {mission_dir.name}/")
        runs = {"warm-up at install": True}
        if args.baseline:
            runs["no warm-up (NAVFUSION_NO_WARM=1)"] = False
        results = {label: install_and_run(scratch, mission_dir, args.filters, warm)
                   for label, warm in runs.items()}  # fmt: skip
    print(f"{'':34s} {'install':>9s}" + "".join(f" {f + ' 1st':>18s} {'2nd':>6s}"
                                              for f in args.filters))  # fmt: skip
    for label, figures in results.items():
        row = f"{label:34s} {figures['install']:8.1f}s"
        for name in args.filters:
            row += f" {figures[f'{name} first']:17.1f}s {figures[f'{name} second']:5.1f}s"
        print(row)
    first = max(results["warm-up at install"][f"{name} first"] for name in args.filters)
    verdict = "holds" if first <= TARGET_S else "NOT met"
    print(
        f"target: first process <= {TARGET_S:.0f} s after a fresh install: {first:.1f} s, {verdict}"
    )
    print(f"cores: {os.cpu_count()}")


if __name__ == "__main__":
    main()
