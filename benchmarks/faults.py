"""Fault table: each fault of navfusion.sim.faults on a simulated mission, what happened.

    python benchmarks/faults.py [--minutes 30] [--filter ins-dvl-usbl] [--at 300]

The mission is the speed benchmark's (dvl-survey with a USBL, 200 Hz IMU, DVL 5 Hz,
depth 2 Hz, USBL 0.1 Hz). Each faulty mission is saved and loaded as a parquet folder
(so the reader's contract checks run), then processed forward and smoothed. Prints per
fault: the outcome (the reader's error, or what the filter counted: refusals,
re-acquisitions, discontinuities), the peak horizontal error of the forward pass over the
whole run, and the error after recovery: the forward pass's peak over the last ten
minutes and the smoothed pass's final error. The clean mission is the first row.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from speed import simulated  # noqa: E402

from navfusion.errors import MissionError  # noqa: E402
from navfusion.io import load_mission, save_mission  # noqa: E402
from navfusion.metrics import horizontal_error, truth_ned  # noqa: E402
from navfusion.pipeline import process  # noqa: E402
from navfusion.sim.faults import fault_suite  # noqa: E402

RECOVERY_WINDOW_S = 600.0


def outcome(solution) -> str:
    """What the filter counted: refusals other than the clean run's, events."""
    m = solution.metrics
    parts = []
    for name in ("imu", "dvl", "depth", "usbl"):
        refused = m["streams"].get(name, {}).get("refused", {})
        shown = {k: v for k, v in refused.items() if k != "not_fused"}
        if shown:
            parts.append(f"{name} " + ",".join(f"{k}={v}" for k, v in shown.items()))
    reacq = {k: v for k, v in m["events"]["reacquisitions"].items() if v}
    if reacq:
        parts.append("reacquired " + ",".join(f"{k}={v}" for k, v in reacq.items()))
    gaps = m["events"]["discontinuities"]
    if gaps:
        parts.append(f"{len(gaps)} discontinuity (restart at {gaps[0]['t_end']:.0f} s)")
    return "; ".join(parts) or "nothing refused"


def errors(solution, truth_n) -> tuple[float, float]:
    """(peak over the run, peak over the last RECOVERY_WINDOW_S) horizontal error [m]."""
    err = horizontal_error(solution.solution, truth_n)
    late = err["t"] >= err["t"].iloc[-1] - RECOVERY_WINDOW_S
    return float(err["err_horizontal"].max()), float(err.loc[late, "err_horizontal"].max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--filter", default="ins-dvl-usbl")
    parser.add_argument("--at", type=float, default=300.0, help="fault start [s]")
    args = parser.parse_args()
    clean = simulated(args.minutes)
    d = clean.settings.datum
    truth_n = truth_ned(clean.get("truth"), (d.lat, d.lon, d.height))
    t0 = float(clean.get("imu")["t"].iloc[0])
    cases = {"clean": ("no fault", clean), **fault_suite(clean, t0 + args.at)}
    print(
        "| fault | injected | outcome | peak fwd [m] "
        f"| last {RECOVERY_WINDOW_S / 60:g} min fwd [m] | final smoothed [m] |"
    )
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for name, (description, mission) in cases.items():
            folder = Path(tmp) / name
            try:
                save_mission(mission, folder, format="parquet")
                loaded = load_mission(folder)
            except MissionError as exc:
                message = str(exc).replace(str(folder) + "/", "")
                print(f"| {name} | {description} | refused by the reader: {message} | – | – | – |")
                continue
            forward = process(loaded, filter=args.filter)
            smoothed = process(loaded, filter=args.filter, smooth=True)
            peak, late = errors(forward, truth_n)
            final = float(horizontal_error(smoothed.solution, truth_n)["err_horizontal"].iloc[-1])
            print(
                f"| {name} | {description} | {outcome(forward)} | {peak:.2f} | {late:.2f} "
                f"| {final:.2f} |"
            )


if __name__ == "__main__":
    main()
