"""``navfusion.process``: a mission in, the filtered (optionally smoothed) trajectory out.

Load the mission and the filter configuration, initialise, run the forward pass
(navfusion.filter.forward), optionally the RTS backward pass (navfusion.filter.smoother),
and assemble the solution table and metrics.json of the contract (docs/mission-format.md).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits

from navfusion.aiding import CurrentFixAid, build_aids, derived_sources
from navfusion.deadreckoning import is_dvl_ahrs, process_dvl_ahrs
from navfusion.errors import MissionError
from navfusion.filter.config import FilterConfig, load_filter
from navfusion.filter.forward import ForwardPass, Schedule
from navfusion.filter.gating import Gate, StreamAccount
from navfusion.filter.health import CovarianceMonitor, GapRestart, long_missing_runs
from navfusion.filter.initialization import initialize
from navfusion.filter.mission_fit import fit_to_mission
from navfusion.filter.noise import ProcessModel
from navfusion.filter.smoother import apply_corrections, rts_segments
from navfusion.filter.states import grid_args, vehicle_current
from navfusion.io import Mission, load_mission
from navfusion.io.mission import prepare_mission
from navfusion.metrics import accuracy_report, currents_report
from navfusion.solution import Solution, finish_solution, solution_frame

FORMAT_VERSION = 1
NOT_READ = ("truth",)  # never read by the estimator
DEFAULT_OUTPUT_RATE = 1.0  # Hz, the contract's "at least 1 Hz"
CURRENTS_COLUMNS = ["t", "method", "current_n", "current_e", "current_d"]
IMU_COLUMNS = ["gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"]


def imu_arrays(mission: Mission):
    """t, gyro (N, 3), accel (N, 3) and the mask of the stream's rows holding a missing value.

    Such rows are bridged whole by holding the previous sample (leading ones take the
    first valid sample), as the contract asks; runs longer than a few sample intervals are
    dropped instead, so that they become an IMU clock gap (navfusion.filter.health) and the
    mask is over the stream's rows, not the N returned.

    gyro and accel are read-only column views of one (N, 6) Fortran-ordered block, which
    is the stream's own memory when its table holds the columns as one float64 block (as
    read from parquet or CSV): four hours of 200 Hz samples are 150 MB not copied. One
    array type whatever the mission's origin keeps numba to one compiled specialization.
    """
    imu = mission.get("imu")
    where = mission.path or "mission"
    if imu is None or len(imu) < 2:
        raise MissionError(where, "an inertial filter needs an imu stream of two rows or more")
    values = imu[IMU_COLUMNS].to_numpy(float)
    missing = ~np.isfinite(values).all(axis=1)
    if missing.all():
        raise MissionError(where, "every imu row has a missing value")
    if missing.any():
        values = values.copy()
        values[missing] = np.nan
        values = pd.DataFrame(values).ffill().bfill().to_numpy(float)
    t = imu["t"].to_numpy(float)
    # a Mission built in memory has not been through the reader's checks
    bad = np.flatnonzero(~(np.diff(t) > 0))
    if bad.size:
        raise MissionError(f"{where}/imu", f"t not increasing: {t[bad[0] + 1]!r} after "
                           f"{t[bad[0]]!r}", row=int(bad[0]) + 2, column="t")  # fmt: skip
    kept = ~long_missing_runs(missing, t)
    if not kept.all():
        t, values = t[kept], values[kept]
    t, values = _read_only(np.ascontiguousarray(t)), _read_only(np.asfortranarray(values))
    return t, values[:, :3], values[:, 3:], missing


def _read_only(a: np.ndarray) -> np.ndarray:
    """A view of ``a`` that cannot be written (the mission's own table may lie beneath)."""
    view = a.view()
    view.flags.writeable = False
    return view


def _account_unfused(accounts: dict, fused: set, imu_missing: np.ndarray, k0: int) -> None:
    """IMU rows before the start are outside the span; streams the filter does not fuse
    are reported with every row refused ``not_fused``, so every stream balances."""
    imu = accounts["imu"]
    imu.outside_span = k0
    imu.refuse("missing_value", int(imu_missing[k0:].sum()))
    imu.used = imu.rows - k0 - int(imu_missing[k0:].sum())
    for name, acc in accounts.items():
        if name not in fused:
            acc.refuse("not_fused", acc.rows)


def process(
    mission_or_path: Mission | str | Path,
    filter: str | Path | FilterConfig = "ins-dvl",
    smooth: bool = False,
    rate_hz: float | None = None,
    progress: bool = False,
    debug: bool = False,
    threads: int | None = None,
) -> Solution:
    """Run the closed-loop error-state EKF (and, with ``smooth``, the RTS smoother).

    ``filter`` is a catalogue name, a TOML path or a FilterConfig. Output epochs: with
    ``rate_hz`` None, every IMU epoch that carried a used aiding update plus at least
    1 Hz; else ticks at ``rate_hz``. ``progress`` draws a rich progress bar on long runs.
    ``debug`` checks the covariance for symmetry and positive definiteness after every
    step (a NaN covariance stops every run): navfusion.filter.health.CovarianceError.
    ``threads``: how many threads the smoother replays the forward pass's covariances on
    (default one per core; navfusion.filter.smoother.rts_segments).

    BLAS runs single-threaded inside (the smoother's threads each replay whole blocks):
    the filter's matrices are small (20-90 states), so BLAS threads gain nothing, and when
    campaign workers already occupy every core they oversubscribe it (an 83x83 product
    was seen 230x slower on a loaded 2-core machine).
    """
    # the folder loader's checks, also for a Mission built in Python (MissionError)
    mission = prepare_mission(mission_or_path if isinstance(mission_or_path, Mission)
                              else load_mission(mission_or_path))  # fmt: skip
    with threadpool_limits(limits=1, user_api="blas"):
        solution = _process(mission, filter, smooth, rate_hz, progress, debug, threads)
    config = None if not isinstance(filter, FilterConfig) and is_dvl_ahrs(filter) else filter
    return finish_solution(solution, mission, config)


def _process(mission_or_path, filter, smooth, rate_hz, progress, debug, threads) -> Solution:
    started = time.perf_counter()
    if rate_hz is not None and not rate_hz > 0:
        raise ValueError(f"rate_hz must be positive, not {rate_hz!r}")
    if threads is not None and not (isinstance(threads, int) and threads >= 1):
        raise ValueError(f"threads must be a whole number of at least 1, not {threads!r}")
    if not isinstance(mission_or_path, Mission):
        mission_or_path = load_mission(mission_or_path)
    mission = mission_or_path
    if not isinstance(filter, FilterConfig) and is_dvl_ahrs(filter):
        # no raw IMU: dead reckoning from DVL, attitude and depth (docs/dead-reckoning.md)
        return process_dvl_ahrs(mission, filter, smooth, rate_hz, progress)
    config = filter if isinstance(filter, FilterConfig) else load_filter(filter)
    config = fit_to_mission(config, mission)
    layout = config.layout()
    t, gyro, accel, imu_missing = imu_arrays(mission)
    init = initialize(mission, config, t, accel)
    model = ProcessModel.for_mission(mission.settings, config, layout, mission.get("navlog"))

    aids = build_aids(mission, config, layout)
    gates = []
    for aid in aids:
        g = getattr(config.aiding, aid.stream).gate
        gates.append(Gate(g.probability, aid.dof, g.reacquire_after, g.reacquire_outage))
    accounts = {
        name: StreamAccount(len(df)) for name, df in mission.streams.items() if name not in NOT_READ
    }
    for aid in aids:  # model-derived aids (model velocity, WVAM, observer) count their samples
        accounts.setdefault(aid.stream, StreamAccount(len(aid.t)))
    output_interval = 1.0 / (rate_hz or DEFAULT_OUTPUT_RATE)
    schedule = Schedule.build(
        t, init.k0, aids, accounts, config.covariance_interval, output_interval
    )
    monitor = CovarianceMonitor(layout.names, debug)
    fwd = ForwardPass(t, gyro, accel, init, model, layout.n, schedule, store_covariance=smooth,
                      monitor=monitor, restart=GapRestart(mission, config, t, accel))  # fmt: skip
    reacquisitions = fwd.run(aids, gates, accounts, progress, grid_args(config.profile_grid()))
    fwd.release_imu()
    del gyro, accel  # the smoother and the outputs read only the per-epoch records
    for name in derived_sources(aids) & accounts.keys():  # read whole by the vehicle model
        accounts[name].used = accounts[name].rows
    k0_row = int(np.searchsorted(mission.get("imu")["t"].to_numpy(float), t[init.k0]))
    _account_unfused(
        accounts, {"imu", *(a.stream for a in aids), *derived_sources(aids)}, imu_missing, k0_row
    )

    output = schedule.output | (fwd.updated if rate_hz is None else False)
    out_epochs = np.flatnonzero(output)
    rows = schedule.epoch_index[out_epochs]
    if smooth:
        dxs, var_s = rts_segments(
            schedule.restarts, fwd.X_e, fwd.means, t, schedule.epoch_index, fwd.store,
            fwd.corrections, model.q, model.augmented, model.tau, threads,
        )  # fmt: skip
        fwd.store.release()
        monitor.check_variances(var_s, t[schedule.epoch_index[fwd.kept]], "smoother")
        x_out, nominal_out = apply_corrections(
            fwd.X_e, out_epochs, fwd.nominal_store, dxs, fwd.slot
        )
        var_out = var_s[fwd.slot[out_epochs]]
    else:
        x_out = fwd.X_e[out_epochs]
        nominal_out = fwd.nominal_store[out_epochs]
        var_out = fwd.variances[out_epochs]

    datum = mission.settings.datum
    current = sigma_current = currents = None
    if layout.has_current:
        current, sigma_current = vehicle_current(
            layout, config.profile_grid(), nominal_out, var_out, datum.height - x_out[:, 2]
        )
        currents = pd.DataFrame({
            "t": t[rows], "method": "filter",
            "current_n": current[:, 0], "current_e": current[:, 1], "current_d": current[:, 2],
        })  # fmt: skip
    motion = [a.table for a in aids if isinstance(a, CurrentFixAid)]
    if motion:
        currents = pd.concat([*motion, currents], ignore_index=True)[CURRENTS_COLUMNS]
    table = solution_frame(
        t[rows], x_out, np.sqrt(var_out[:, :3]), (datum.lat, datum.lon, datum.height),
        current, sigma_current,
    )  # fmt: skip
    if len(schedule.restarts):  # flag the first output row after each IMU gap restart
        after_gap = np.searchsorted(out_epochs, schedule.restarts)
        table["discontinuity"] = np.isin(np.arange(len(out_epochs)), after_gap).astype(np.int64)
    discontinuities = [
        {"t_start": float(t[k - 1]), "t_end": float(t[k]), "reason": "imu_gap"}
        for k in schedule.epoch_index[schedule.restarts]
    ]
    sigmas = pd.DataFrame(np.sqrt(var_out), columns=[f"sigma_{s}" for s in layout.names])
    sigmas.insert(0, "t", t[rows])
    metrics = {
        "format_version": FORMAT_VERSION,
        "filter": config.name,
        "smoothed": bool(smooth),
        "run_time_s": round(time.perf_counter() - started, 3),
        "initialization": init.source,
        "streams": {name: acc.as_dict() for name, acc in accounts.items()},
        "events": {"reacquisitions": reacquisitions, "discontinuities": discontinuities},
        "states": layout.names,
        "epochs": {"covariance": len(schedule.epoch_index), "output": len(out_epochs)},
        "accuracy": accuracy_report(mission, table),
    }
    if currents is not None:
        metrics["accuracy"]["currents"] = currents_report(mission, table, currents)
    if mission.path is not None:
        metrics["mission"] = str(Path(mission.path).resolve())
    return Solution(table, metrics, currents, sigmas, fwd.innovations(aids, gates))
