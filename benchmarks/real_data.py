"""Dead-reckoning drift on the real PD0 files of ../shared/data, before and after calibration.

For each file with an independent position reference in it (the GPS in the RiverPro and
WinRiver files' vendor blocks; the REMUS 600's own aided navigation, block 0x2000):

1. import it with no option (``import_pd0``: sound speed, facing, gnss/navlog, clock check);
2. the clock offset between the DVL and the reference, by speed cross-correlation
   (``calibration.estimate_clock_offset``), and for the WinRiver files the instrument
   clock's offset from GPS time read from the GGA time tags;
3. dead reckoning from the bottom-track velocity and the instrument's heading
   (``calibration.dead_reckon``); heading misalignment and scale estimated by least squares
   on the first half (``calibration.calibrate_dvl``, Kinsey & Whitcomb 2004 style) and
   applied to the second half, where the drift is measured from the reference position at
   the half: final horizontal error / distance travelled (%DT), before and after (and,
   for comparison, after a calibration fitted on the whole track);
4. for the RiverPro, what limits the calibration: the best constant misalignment and
   scale (fitted on the second half itself), the receiver's magnetic variation (VTG true -
   magnetic course, ``pd0.magnetic_variation``) and, with it as the compass's correction,
   the bed's velocity under the bottom track along and across the water's flow per 10 s
   (``calibration.moving_bed``) on each half;
5. for the REMUS, the drift per 2 km segment (each restarted on the reference, none
   spanning a gap in the file), with the first half's calibration, and the number of
   jumps of its navigation (position resets from its acoustic or GPS fixes) in each; and
   the transducer depth against the depth in the vehicle's own log
   (``benchmarks/remus.py``'s ``vehicle_log``, message 1141) at the nearest ensemble;
6. for the REMUS, the dvl-ahrs filter (``navfusion.process``, the ADCP's water profile
   across bottom-lock gaps) against the vehicle's own navigation over each stretch of more
   than 60 s without bottom lock: how much the horizontal difference and the solution's
   sigma grow across it (``no_lock_drift``).

Run: ``python benchmarks/real_data.py`` (prints a table, a few seconds).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pymap3d

from navfusion.calibration import (
    aligned_tracks,
    calibrate_dvl,
    dead_reckon,
    estimate_clock_offset,
    moving_bed,
    water_over_bed,
)
from navfusion.importers import import_pd0
from navfusion.io.pd0 import gnss_fixes, magnetic_variation, read_pd0
from navfusion.pipeline import process

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
GPS_FILES = ("RiverPro_test01.PD0", "winriver02_transect.PD0", "winriver02.PD0")
SEGMENT_M = 2000.0
DEPTH_TOLERANCE_M = 0.5  # issue 23: the transducer depth against the vehicle's log


def _drift(t, v_b, yaw, ne, alpha=0.0, scale=1.0) -> tuple[float, float]:
    """(final error [m], distance [m]) of dead reckoning started on the reference."""
    dr = dead_reckon(t, v_b, yaw, misalignment_deg=alpha, scale=scale) + ne[0]
    distance = float(np.hypot(*np.diff(ne, axis=0).T).sum())
    return float(np.hypot(*(dr[-1] - ne[-1]))), distance


def evaluate(streams: dict, reference: str) -> dict:
    """Calibration on the first half, drift before/after on the second half."""
    t, v_b, yaw, ne = aligned_tracks(streams, reference)
    half = np.searchsorted(t, 0.5 * (t[0] + t[-1]))
    first = slice(0, half + 1)
    second = slice(half, None)
    dr_first = dead_reckon(t[first], v_b[first], yaw[first])
    cal = calibrate_dvl(t[first], dr_first, ne[first] - ne[0])
    before, distance = _drift(t[second], v_b[second], yaw[second], ne[second])
    after, _ = _drift(t[second], v_b[second], yaw[second], ne[second], cal.alpha, cal.scale)
    # the best a constant alpha and s could do: fitted on the whole track
    whole = calibrate_dvl(t, dead_reckon(t, v_b, yaw), ne - ne[0])
    best, _ = _drift(t[second], v_b[second], yaw[second], ne[second], whole.alpha, whole.scale)
    return {
        "whole_alpha_deg": whole.alpha,
        "whole_fit_pct_dt": 100.0 * best / distance,
        "alpha_deg": cal.alpha,
        "scale": cal.scale,
        "distance_m": distance,
        "before_pct_dt": 100.0 * before / distance,
        "after_pct_dt": 100.0 * after / distance,
        "t": t,
        "v_b": v_b,
        "yaw": yaw,
        "ne": ne,
        "half": half,
        "calibration": cal,
    }


def calibration_limits(streams: dict, result: dict, variation_deg: float) -> dict:
    """What bounds a first-half calibration of a river bottom track (``evaluate``'s result).

    Returns ``self_fit_pct_dt`` {window s: %DT}: the second half dead-reckoned with alpha
    and s fitted on the second half itself (the best a constant calibration does there);
    ``variation_pct_dt``: with the magnetic variation as the only heading correction; and
    per half (1, 2) the bed's velocity along the flow (mean, min, max [m/s]) and the RMS of
    its cross-flow part over 10 s windows (``calibration.moving_bed``, heading offset the
    magnetic variation).
    """
    t, v_b, yaw, ne, h = (result[k] for k in ("t", "v_b", "yaw", "ne", "half"))
    second = slice(h, None)
    self_fit = {}
    for window in (10.0, 30.0):
        fit = calibrate_dvl(t[second], dead_reckon(t[second], v_b[second], yaw[second]),
                            ne[second] - ne[h], window=window)  # fmt: skip
        error, distance = _drift(t[second], v_b[second], yaw[second], ne[second], fit.alpha,
                                 fit.scale)  # fmt: skip
        self_fit[window] = 100.0 * error / distance
    error, distance = _drift(t[second], v_b[second], yaw[second], ne[second], variation_deg)
    water = water_over_bed(streams["adcp"], t, v_b)
    bed = moving_bed(t, v_b, yaw, ne, water, heading_offset_deg=variation_deg)
    halves = {}
    for k, rows in ((1, bed["t_end"] <= t[h]), (2, bed["t_start"] >= t[h])):
        along = bed["along"][rows]
        halves[k] = (float(along.mean()), float(along.min()), float(along.max()),
                     float(np.sqrt(np.mean(bed["across"][rows] ** 2))))  # fmt: skip
    return {
        "self_fit_pct_dt": self_fit,
        "variation_pct_dt": 100.0 * error / distance,
        "moving_bed": halves,
    }


def remus_depth_check(streams: dict, log) -> tuple[int, float, float]:
    """(rows, largest |transducer depth - logged depth| [m], logged depth span [m]) over
    the vehicle log's rows, each against the depth row nearest in time."""
    t = streams["depth"]["t"].to_numpy(float)
    at = log["t"].to_numpy(float)
    i = np.clip(np.searchsorted(t, at), 1, len(t) - 1)
    nearest = np.where(np.abs(t[i - 1] - at) <= np.abs(t[i] - at), i - 1, i)
    difference = streams["depth"]["depth"].to_numpy(float)[nearest] - log["depth"].to_numpy()
    span = float(log["depth"].max() - log["depth"].min())
    return len(at), float(np.max(np.abs(difference))), span


def no_lock_drift(mission, min_duration: float = 60.0) -> list[tuple]:
    """Per stretch of more than ``min_duration`` s of DVL rows without bottom lock: (its
    duration [s], the growth of the horizontal difference between the dvl-ahrs solution and
    the navlog across it [m], the growth of the solution's horizontal sigma,
    sqrt(sigma_end^2 - sigma_start^2) per axis, as the larger [m], and the navlog's position
    jumps > 5 m inside it). Each end is the solution row and the navlog row nearest in time."""
    dvl, nav = mission.get("dvl"), mission.get("navlog")
    no_lock = ~np.isfinite(dvl[["vx", "vy", "vz"]].to_numpy(float)).any(axis=1)
    t = dvl["t"].to_numpy(float)
    k = np.flatnonzero(no_lock)
    runs = [r for r in np.split(k, np.flatnonzero(np.diff(k) > 1) + 1) if r.size]
    sol = process(mission, filter="dvl-ahrs").solution
    datum = mission.settings.datum
    n, e, _ = pymap3d.geodetic2ned(nav["lat"].to_numpy(), nav["lon"].to_numpy(), 0.0,
                                   datum.lat, datum.lon, 0.0)  # fmt: skip
    ne_nav, t_nav, t_sol = np.c_[n, e], nav["t"].to_numpy(float), sol["t"].to_numpy(float)
    ne_sol = sol[["north", "east"]].to_numpy()
    sig = sol[["sigma_north", "sigma_east"]].to_numpy()
    out = []
    for r in runs:
        a, b = t[r[0]], t[r[-1]]
        if b - a <= min_duration:
            continue
        i = [int(np.argmin(np.abs(t_sol - x))) for x in (a, b)]
        j = [int(np.argmin(np.abs(t_nav - x))) for x in (a, b)]
        diff = ne_sol[i] - ne_nav[j]
        growth = float(np.hypot(*(diff[1] - diff[0])))
        sigma = float(np.sqrt(np.max(sig[i[1]] ** 2 - sig[i[0]] ** 2)))
        jumps = int((np.hypot(*np.diff(ne_nav[j[0] : j[1] + 1], axis=0).T) > 5.0).sum())
        out.append((float(b - a), growth, sigma, jumps))
    return out


def _vehicle_log(path: Path):
    """benchmarks/remus.py's reader of the REMUS CSV log (one reader for both benchmarks)."""
    spec = importlib.util.spec_from_file_location(
        "remus_benchmark", Path(__file__).with_name("remus.py")
    )
    remus = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(remus)
    return remus.vehicle_log(path)


def segments(result: dict, length: float = SEGMENT_M, max_gap: float = 10.0):
    """Per ``length``-metre segment (reference distance) of the whole track, restarted on
    the reference; a segment never spans a gap of more than ``max_gap`` s (a new one starts
    after it). Returns (half 1 or 2 where it starts, distance, %DT before, %DT after,
    reference jumps > 5 m) per segment; the calibration is the first half's."""
    t, v_b, yaw, ne, h = (result[k] for k in ("t", "v_b", "yaw", "ne", "half"))
    cal = result["calibration"]
    out = []
    start = 0
    while start < len(t) - 1:
        steps = np.hypot(*np.diff(ne[start:], axis=0).T)
        gap = np.flatnonzero(np.diff(t[start:]) > max_gap)
        travelled = np.concatenate([[0.0], np.cumsum(steps)])
        end = start + int(np.searchsorted(travelled, length))
        if len(gap) and start + gap[0] < end:
            start = start + gap[0] + 1  # restart after the gap; the piece before is short
            continue
        if end >= len(t):
            break
        rows = slice(start, end + 1)
        before, d = _drift(t[rows], v_b[rows], yaw[rows], ne[rows])
        after, _ = _drift(t[rows], v_b[rows], yaw[rows], ne[rows], cal.alpha, cal.scale)
        jumps = int((steps[: end - start] > 5.0).sum())
        out.append((1 if start < h else 2, d, 100 * before / d, 100 * after / d, jumps))
        start = end
    return out


def main() -> int:
    folder = DATA / "mhkit-dolfyn"
    if not folder.is_dir():
        print(f"no real data at {DATA}", file=sys.stderr)
        return 1
    print("file | clock: instrument - GPS (tags) | gnss - dvl (speeds) | alpha | scale | "
          "distance | %DT before | %DT after | whole-file alpha, %DT")  # fmt: skip
    for name in GPS_FILES:
        path = folder / name
        streams = import_pd0(path).mission.streams
        fixes, _ = gnss_fixes(read_pd0(path))
        tags = float(np.median(fixes["t"] - fixes["utc"]))
        clock = estimate_clock_offset(streams["dvl"], streams["gnss"])
        r = evaluate(streams, "gnss")
        print(
            f"{name} | {tags:+.2f} s | {clock.offset:+.2f} s (r {clock.correlation:.2f}) | "
            f"{r['alpha_deg']:+.2f} deg | {r['scale']:.4f} | {r['distance_m']:.0f} m | "
            f"{r['before_pct_dt']:.2f} | {r['after_pct_dt']:.2f} | "
            f"{r['whole_alpha_deg']:+.2f} deg, {r['whole_fit_pct_dt']:.2f}"
        )
        if name == GPS_FILES[0]:
            variation, sentences = magnetic_variation(read_pd0(path))
            limits = calibration_limits(streams, r, variation)
            fits = ", ".join(
                f"{v:.2f} ({w:g} s windows)" for w, v in limits["self_fit_pct_dt"].items()
            )
            print(f"  second half, alpha and s fitted on the second half itself: {fits} %DT")
            print(
                f"  magnetic variation (VTG true - magnetic, {sentences} sentences): "
                f"{variation:+.2f} deg; as the only correction: "
                f"{limits['variation_pct_dt']:.2f} %DT on the second half"
            )
            for half, (mean, low, high, across) in limits["moving_bed"].items():
                print(
                    f"  half {half}: bed velocity under the bottom track along the flow "
                    f"{mean:.3f} m/s mean ({low:+.3f} to {high:+.3f} over 10 s), "
                    f"across it {across:.3f} m/s RMS"
                )
    remus = DATA / "ooi-mi-dataset" / "remus600" / "adcp.adc"
    if remus.is_file():
        mission = import_pd0(remus).mission
        streams = mission.streams
        r = evaluate(streams, "navlog")
        clock = estimate_clock_offset(streams["dvl"], streams["navlog"])
        print(
            f"REMUS 600 adcp.adc vs its own navigation | navlog - dvl {clock.offset:+.2f} s "
            f"(r {clock.correlation:.2f}) | alpha {r['alpha_deg']:+.2f} deg | "
            f"scale {r['scale']:.4f} ({r['calibration'].pairs} pairs of 30 s)"
        )
        for k, (half, d, before, after, jumps) in enumerate(segments(r), start=1):
            print(
                f"  segment {k} (half {half}): {d:.0f} m, {before:.2f} %DT before, "
                f"{after:.2f} %DT after ({jumps} navigation jumps > 5 m)"
            )
        log = _vehicle_log(remus.with_name("subset_reduced.csv"))
        rows, largest, span = remus_depth_check(streams, log)
        verdict = "within" if largest <= DEPTH_TOLERANCE_M else "NOT within"
        print(
            f"  depth: transducer vs the vehicle's log (message 1141, {rows} rows, logged "
            f"depth span {span:.2f} m): largest difference {largest:.2f} m, {verdict} "
            f"{DEPTH_TOLERANCE_M} m"
        )
        for duration, growth, sigma, jumps in no_lock_drift(mission):
            print(
                f"  dvl-ahrs across {duration:.0f} s without bottom lock (ADCP water profile): "
                f"difference to its navigation grows {growth:.1f} m, the sigma {sigma:.1f} m "
                f"({jumps} navigation jumps > 5 m)"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
