"""Speed benchmark: 15 min, 1 h and 4 h of 200 Hz IMU with DVL 5 Hz, ADCP 1 Hz, depth 2 Hz,
USBL 0.1 Hz, forward and forward + RTS smoothing, against a compiled floor.

    python benchmarks/speed.py [--minutes 15 60 240] [--filter full] [--repeats 3]
                               [--transition-store-mb MB]

The missions are the dvl-survey scenario with a USBL added, simulated once at the longest
length, cut to each length and cached as parquet in a temporary folder for the run. Each
pass runs in a fresh process (after a warm-up run that fills numba's cache) so that its
peak memory is its own. ``--repeats`` rounds each run every length's floor, forward and
forward + RTS pass in turn, so that a drift of the shared machine's speed reaches every
row alike; each row is the best wall time of the rounds (and the largest memory): the
machine's other load only ever adds time. Prints wall time,
real-time factor, microseconds per IMU sample, peak resident memory and the wall time as
a multiple of the floor (benchmarks/floor.py: the same strapdown and the same blockwise
Phi P Phi^T + Qd at the filter's covariance interval with its state count for the
mission), the time the process took to load numba's cached code on its first (30 s)
call, which the timing excludes, then the length scaling of the longest run against 1 h,
and last each of issue 6's speed targets with what this run measured and whether it holds.
``--transition-store-mb`` sets navfusion.filter.forward.TRANSITION_STORE_MB for the passes
(0: the smoother rebuilds every transition, at every length).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from floor import floor_seconds  # noqa: E402

from navfusion.filter.config import load_filter  # noqa: E402
from navfusion.filter.mission_fit import fit_to_mission  # noqa: E402
from navfusion.io import Mission, load_mission, save_mission  # noqa: E402
from navfusion.sim.scenario import ScenarioSpec, load_scenario, simulate  # noqa: E402

LINE_MINUTES = 5.0  # a lawnmower line of dvl-survey with its turn takes about 5.5 min


def speed_mission(minutes: float) -> ScenarioSpec:
    """dvl-survey with a USBL at the benchmark's rates, long enough for ``minutes``."""
    spec, _ = load_scenario("dvl-survey")
    data = spec.model_dump()
    data["sensors"]["usbl"] = "usbl"
    data["rates"].update(dvl=5.0, adcp=1.0, depth=2.0, usbl_interval_s=10.0, imu=200.0)
    data["plan"][-1]["lawnmower"]["lines"] = max(1, int(np.ceil(minutes / LINE_MINUTES)) + 1)
    return ScenarioSpec.model_validate(data)


def cut(mission: Mission, seconds: float) -> Mission:
    """The first ``seconds`` of every stream (from the first IMU sample)."""
    t0 = float(mission.get("imu")["t"].iloc[0])
    streams = {
        name: df[df["t"] <= t0 + seconds].reset_index(drop=True)
        for name, df in mission.streams.items()
    }
    return Mission(mission.settings, streams)


def simulated(minutes: float) -> Mission:
    """speed_mission simulated and cut to ``minutes`` (faults.py, speed_breakdown.py)."""
    return cut(simulate(speed_mission(minutes)), minutes * 60.0)


def _memory_mb(field: str) -> float:
    """VmRSS or VmHWM (peak) of this process [MB] (ru_maxrss would carry the parent's peak
    across the spawn's exec)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return float(line.split()[1]) / 1024.0
    raise RuntimeError(f"no {field} in /proc/self/status")


def _timed(folder: str, filter_name: str, smooth: bool, store_mb, queue) -> None:
    from navfusion.filter import forward
    from navfusion.pipeline import process

    if store_mb is not None:
        forward.TRANSITION_STORE_MB = store_mb

    mission = load_mission(folder)
    started = time.perf_counter()
    process(cut(mission, 30.0), filter=filter_name, smooth=smooth)  # load the compiled code
    load = time.perf_counter() - started
    Path("/proc/self/clear_refs").write_text("5")  # reset the peak to the current RSS
    base = _memory_mb("VmRSS")
    t0 = time.perf_counter()
    solution = process(mission, filter=filter_name, smooth=smooth)
    wall = time.perf_counter() - t0
    peak = _memory_mb("VmHWM")
    queue.put((wall, peak, peak - base, load, len(solution.solution)))


def run_pass(folder: str, filter_name: str, smooth: bool, store_mb=None):
    """(wall s, peak RSS MB, MB added by the run, s to load the compiled code, output rows)
    in a fresh process; the mission is in memory before the clock starts."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_timed, args=(folder, filter_name, smooth, store_mb, queue))
    proc.start()
    result = queue.get()
    proc.join()
    return result


def floor_of(folder: str, filter_name: str) -> tuple[float, int]:
    """Floor seconds for the mission in ``folder`` with the filter's states and interval,
    and that state count."""
    from navfusion.filter.initialization import initialize
    from navfusion.pipeline import imu_arrays

    mission = load_mission(folder)
    config = fit_to_mission(load_filter(filter_name), mission)
    t, gyro, accel, _ = imu_arrays(mission)
    x0 = initialize(mission, config, t, accel).x_nav
    n = config.layout().n
    return floor_seconds(t, gyro, accel, x0, n, config.covariance_interval), n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, nargs="+", default=[15.0, 60.0, 240.0])
    parser.add_argument("--filter", default="full")
    parser.add_argument("--repeats", type=int, default=3, help="rounds; each row is its best time")
    parser.add_argument("--transition-store-mb", type=float, default=None,
                        help="forward.TRANSITION_STORE_MB for the passes")  # fmt: skip
    args = parser.parse_args()
    lengths = sorted(args.minutes)
    started = time.perf_counter()
    full = simulate(speed_mission(lengths[-1]))
    print(f"simulated {lengths[-1]:.0f} min in {time.perf_counter() - started:.0f} s")
    results: dict = {}  # (minutes, pass) -> every round's figures
    with tempfile.TemporaryDirectory() as tmp:
        folders, info = {}, {}
        for minutes in lengths:
            mission = cut(full, minutes * 60.0)
            folders[minutes] = str(Path(tmp) / f"mission-{minutes:g}")
            save_mission(mission, folders[minutes], format="parquet")
            imu = mission.get("imu")
            duration = float(imu["t"].iloc[-1] - imu["t"].iloc[0])
            info[minutes] = (len(imu), duration)
            counts = ", ".join(
                f"{len(mission.get(s))} {s}" for s in ("dvl", "adcp", "depth", "usbl")
            )
            print(f"{duration / 60:.1f} min: {len(imu)} IMU samples, {counts} rows")
        run_pass(folders[lengths[0]], args.filter, True)  # warm numba's cache, smoother included
        # the rounds interleave the lengths and the floor: the shared machine's speed
        # drifts by tens of per cent over minutes, and a ratio of two figures is only
        # meaningful when both saw the same machine
        for _ in range(args.repeats):
            for minutes in lengths:
                floor, n_states = floor_of(folders[minutes], args.filter)
                results.setdefault((minutes, "floor"), []).append((floor,))
                for smooth in (False, True):
                    results.setdefault((minutes, smooth), []).append(
                        run_pass(folders[minutes], args.filter, smooth, args.transition_store_mb)
                    )
        print(f"\n{args.filter}: {n_states} states; each row the best of {args.repeats} rounds")
        print(
            f"{'length':>7} {'pass':20s} {'wall s':>7} {'RTF':>7} {'us/IMU':>7} "
            f"{'peak MB':>8} {'+MB':>6} {'x floor':>8} {'load s':>6}"
        )
        best = {key: min(p[0] for p in passes) for key, passes in results.items()}
        for minutes in lengths:
            n_imu, duration = info[minutes]
            floor = best[minutes, "floor"]
            print(f"{minutes:5.0f} m {'floor':20s} {floor:7.3f} {duration / floor:7.0f} "
                  f"{1e6 * floor / n_imu:7.2f}")  # fmt: skip
            for smooth in (False, True):
                passes = results[minutes, smooth]
                wall = best[minutes, smooth]
                peak_mb, added_mb, load = (max(p[i] for p in passes) for i in (1, 2, 3))
                label = "forward + smoothing" if smooth else "forward"
                print(
                    f"{minutes:5.0f} m {label:20s} {wall:7.2f} {duration / wall:7.0f} "
                    f"{1e6 * wall / n_imu:7.2f} {peak_mb:8.0f} {added_mb:6.0f} "
                    f"{wall / floor:8.2f} {load:6.2f}"
                )
    if 60.0 in lengths and lengths[-1] > 60.0:
        ratio = lengths[-1] / 60.0
        for smooth in (False, True):
            label = "forward + smoothing" if smooth else "forward"
            scale = best[lengths[-1], smooth] / best[60.0, smooth]
            print(f"{label}: {lengths[-1]:.0f} min / 60 min = {scale:.2f} (linear: {ratio:.2f})")
    print("\nissue 6's targets, forward + smoothing:")
    for target, measured, met in targets(best, results, info, lengths):
        print(f"  {target:44s} {measured:34s} {'met' if met else 'NOT MET'}")


def targets(best: dict, results: dict, info: dict, lengths: list[float]):
    """(target, measured, met) for issue 6's speed targets that the run's lengths measure:
    forward + smoothing within 2x the floor at every length, at 1,800x real time over the
    hour (else the longest length), 4 h within 4.4x the hour, and under 1 GB (1024 MB) of
    peak memory over four hours."""
    ratios = {m: best[m, True] / best[m, "floor"] for m in lengths}
    worst = max(ratios, key=ratios.get)
    hour = 60.0 if 60.0 in lengths else lengths[-1]
    rtf = info[hour][1] / best[hour, True]
    rows = [
        ("<= 2x the floor at every length", f"{ratios[worst]:.2f}x at {worst:g} min",
         ratios[worst] <= 2.0),
        (f">= 1800x real time at {hour:g} min", f"{rtf:,.0f}x ({best[hour, True]:.2f} s)",
         rtf >= 1800.0),
    ]  # fmt: skip
    if 60.0 in lengths and 240.0 in lengths:
        scale = best[240.0, True] / best[60.0, True]
        rows.append(("4 h <= 4.4 x 1 h", f"{scale:.2f}", scale <= 4.4))
    if 240.0 in lengths:
        peak = max(p[1] for p in results[240.0, True])
        rows.append(("peak memory <= 1 GB at 4 h", f"{peak:.0f} MB", peak <= 1024.0))
    return rows


if __name__ == "__main__":
    main()
