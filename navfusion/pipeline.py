"""``navfusion.process``: a mission in, the filtered (optionally smoothed) trajectory out.

Load the mission and the filter configuration, initialise, run the forward pass
(navfusion.filter.forward), optionally the RTS backward pass (navfusion.filter.smoother),
and assemble the solution table and metrics.json of the contract (docs/mission-format.md).
"""

from __future__ import annotations

import logging
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import chi2
from threadpoolctl import threadpool_limits

from navfusion.aiding import BuildContext, CurrentFixAid, build_aids, derived_sources
from navfusion.backends.dvl_ahrs import is_dvl_ahrs, process_dvl_ahrs
from navfusion.earth import radii_of_curvature
from navfusion.errors import MissionError
from navfusion.filter.config import FilterConfig, load_filter
from navfusion.filter.forward import ForwardPass, Schedule
from navfusion.filter.gating import Gate, StreamAccount
from navfusion.filter.health import CovarianceMonitor, GapRestart, long_missing_runs
from navfusion.filter.initialization import initialize
from navfusion.filter.mission_fit import fit_to_mission
from navfusion.filter.noise import ProcessModel
from navfusion.filter.smoother import apply_corrections, rts_segments
from navfusion.io import Mission, load_mission
from navfusion.io.mission import prepare_mission
from navfusion.metrics import refuse_unfused, run_metrics, stream_accounts
from navfusion.rotation import wrap_degrees
from navfusion.solution import (
    VELOCITY_STREAMS,
    Solution,
    coasting_flags,
    finish_solution,
    output_interval,
    solution_frame,
    state_sigmas,
)
from navfusion.states import grid_args, vehicle_current
from navfusion.verdicts import NOISE_RAISED

CURRENTS_COLUMNS = ["t", "method", "current_n", "current_e", "current_d"]
# coarse heading search (_coarse_heading): the window judged, the refusals that trigger it,
# the hypotheses' spacing and the one-sigma each starts with
HEADING_WINDOW_S = 180.0
HEADING_REFUSED_TRIGGER = 0.2
HEADING_STEP_DEG = 30.0
HEADING_SIGMA_DEG = 15.0
# the declared heading's check (_heading_check): the declared sigma is widened when the
# disagreement exceeds 3 sigma of a normal and the widened run's capped NIS sum is lower
# by more than HEADING_FIT_GAIN (freeing one parameter saves about chi-square(1) where the
# declared figures hold: 9 at 3 sigma, doubled for the closed loop's correlated NIS);
# the floor of the disagreement's sigma: a difference too small to matter to navigation
HEADING_DISAGREEMENT_LIMIT = 3.0
HEADING_DISAGREEMENT_FLOOR_DEG = 0.1
HEADING_FIT_GAIN = 20.0
# The streams whose innovations judge a launch heading: velocity and position over ground
# and the heading itself. The others (depth; the ADCP, model velocity, WVAM and observer
# through the current states) say nothing of it in a window too short for the current to
# be known, and in turbulent water the ADCP's refusals would start a search by themselves.
HEADING_EVIDENCE = ("dvl", "usbl", "gnss", "attitude")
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
    refuse_unfused(accounts, fused)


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
    campaign workers already occupy every core they oversubscribe it.
    """
    # the folder loader's checks, also for a Mission built in Python (MissionError)
    mission = prepare_mission(mission_or_path if isinstance(mission_or_path, Mission)
                              else load_mission(mission_or_path))  # fmt: skip
    with threadpool_limits(limits=1, user_api="blas"), _each_message_once():
        solution = _process(mission, filter, smooth, rate_hz, progress, debug, threads)
        solution = _from_learned_scales(solution, mission, filter, smooth, rate_hz, progress,
                                        debug, threads)  # fmt: skip
    config = None if not isinstance(filter, FilterConfig) and is_dvl_ahrs(filter) else filter
    return finish_solution(solution, mission, config)


class _FirstOfEach(logging.Filter):
    """Passes each distinct record (logger, level, message) once."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: set[tuple[str, int, str]] = set()

    def filter(self, record: logging.LogRecord) -> bool:
        key = (record.name, record.levelno, record.getMessage())
        if key in self.seen:
            return False
        self.seen.add(key)
        return True


@contextmanager
def _each_message_once():
    """Within one ``process`` call, navfusion's loggers say each distinct message once: a
    mission's aids are built for every pass over it (the heading window's runs, the force
    balance's first pass, the run itself), and what a build finds (which vehicle model,
    a model made for another vehicle) is the same each time."""
    once = _FirstOfEach()
    loggers = [logging.getLogger(name) for name in list(logging.root.manager.loggerDict)
               if name == "navfusion" or name.startswith("navfusion.")]  # fmt: skip
    for logger in loggers:
        logger.addFilter(once)
    try:
        yield
    finally:
        for logger in loggers:
            logger.removeFilter(once)


def _process(mission_or_path, filter, smooth, rate_hz, progress, debug, threads) -> Solution:
    started = time.perf_counter()
    interval = output_interval(rate_hz)
    if threads is not None and not (isinstance(threads, int) and threads >= 1):
        raise ValueError(f"threads must be a whole number of at least 1, not {threads!r}")
    if not isinstance(mission_or_path, Mission):
        mission_or_path = load_mission(mission_or_path)
    mission = mission_or_path
    if not isinstance(filter, FilterConfig) and is_dvl_ahrs(filter):
        # no raw IMU: dead reckoning from DVL, attitude and depth (docs/dead-reckoning.md)
        return process_dvl_ahrs(mission, filter, smooth, rate_hz)
    config = filter if isinstance(filter, FilterConfig) else load_filter(filter)
    config = fit_to_mission(config, mission)
    mission, heading_search = _coarse_heading(mission, config)
    layout = config.layout()
    t, gyro, accel, imu_missing = imu_arrays(mission)
    init = initialize(mission, config, t, accel)
    model = ProcessModel.for_mission(mission.settings, config, layout, mission.get("navlog"))

    aids = build_aids(mission, config.aiding, _build_context(mission, config, layout))
    gates = []
    for aid in aids:
        g = getattr(config.aiding, aid.stream).gate
        gates.append(Gate(g.probability, aid.dof, g.reacquire_after, g.reacquire_outage,
                          g.adapt_step, g.soft_limit))  # fmt: skip
    accounts = stream_accounts(mission)
    for aid in aids:  # model-derived aids (model velocity, WVAM, observer) count their samples
        accounts.setdefault(aid.stream, StreamAccount(len(aid.t)))
    schedule = Schedule.build(t, init.k0, aids, accounts, config.covariance_interval, interval)
    monitor = CovarianceMonitor(layout.names, debug)
    fwd = ForwardPass(t, gyro, accel, init, model, layout.n, schedule, store_covariance=smooth,
                      monitor=monitor, restart=GapRestart(mission, config, t, accel),
                      imu_step=config.imu.adapt_step)  # fmt: skip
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
    forward_ned = None
    if smooth:  # the forward pass's positions and variances, for _consistency
        forward_ned = (fwd.X_e[out_epochs, :3].copy(), fwd.variances[out_epochs].copy())
        dxs, var_s = rts_segments(
            schedule.restarts, fwd.X_e, fwd.means, t, schedule.epoch_index, fwd.store,
            fwd.corrections, model.q, fwd.q_scale_e, model.augmented, model.tau, threads,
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
    innovations = fwd.innovations(aids, gates)
    velocity = innovations[innovations["stream"].isin(VELOCITY_STREAMS) & innovations["accepted"]]
    table["coasting"] = coasting_flags(table["t"].to_numpy(), velocity["t"].to_numpy())
    metrics = run_metrics(
        mission, table, filter_name=config.name, smoothed=smooth, started=started,
        initialization={**init.source, **heading_search}, accounts=accounts,
        events={
            "reacquisitions": reacquisitions,
            "softened": fwd.softened_counts(aids),
            "discontinuities": discontinuities,
        },
        adaptation=_adaptation(innovations, fwd.q_scale_e),
        consistency=_consistency(innovations, forward_ned, x_out, var_out, t[rows]),
        states=layout.names, epochs={"covariance": len(schedule.epoch_index),
                                     "output": len(out_epochs)},
        currents=currents,
    )  # fmt: skip
    factor = metrics["adaptation"].get("model_velocity", {}).get("sigma_factor_median")
    if factor is not None and factor >= MODEL_INCONSISTENT_FACTOR:
        return _without_model(mission, config, metrics, factor, smooth, rate_hz, progress,
                              debug, threads)  # fmt: skip
    return Solution(table, metrics, currents, state_sigmas(t[rows], var_out, layout.names),
                    innovations)  # fmt: skip


MODEL_AIDS = ("model_velocity", "wvam", "observer")  # the aids that read the vehicle model
# the model's innovations say its sigma is this many times what it claims: the model is
# not this vehicle's (another class, a wrong entry), and the run is redone without it
MODEL_INCONSISTENT_FACTOR = 3.0


def _build_context(mission: Mission, config: FilterConfig, layout) -> BuildContext:
    """What the aids are built with (navfusion.aiding.BuildContext). With the model
    velocity's ``surge = "force_balance"`` that includes a first forward pass of the same
    filter with the calm-water surge, whose roll, pitch and position the force balance
    reads (navfusion.aiding.vehicle_model.inertial_kinematics): a run costs one forward
    pass more."""
    model = config.aiding.model_velocity
    first_pass = None
    if model is not None and model.surge == "force_balance":
        calm = config.with_aid("model_velocity", surge="calm_water", heave="calm_water")
        first_pass = process(mission, calm).solution
    return BuildContext(layout, config.profile_grid(), f"{config.name or 'filter'}.toml", model,
                        first_pass)  # fmt: skip


def _without_model(mission, config, metrics, factor, smooth, rate_hz, progress, debug,
                   threads) -> Solution:  # fmt: skip
    """The run again without the vehicle model's aids, which are refused whole as
    ``model_inconsistent``.

    The model-velocity stream's online noise scale (filter.loop.fuse) settles where its
    innovations are consistent: a true model's factor on its sigma stays near 1 (1.0 on
    remus100-descent with its own model), another class's climbs to the cap (10 with
    Gavia's model on the REMUS 100). Past MODEL_INCONSISTENT_FACTOR the model is not the
    vehicle's, and a filter that kept it would be worse than one without it; WVAM and the
    observer, which read the same model, go with it.
    """
    aiding = config.aiding.model_copy(update=dict.fromkeys(MODEL_AIDS))
    states = config.states.model_copy(update={"model_bias": None})
    stripped = config.model_copy(update={"aiding": aiding, "states": states})
    solution = _process(mission, stripped, smooth, rate_hz, progress, debug, threads)
    for name in MODEL_AIDS:
        if name in metrics["streams"]:
            rows = metrics["streams"][name]["rows"]
            solution.metrics["streams"][name] = {
                "rows": rows, "used": 0, "refused": {"model_inconsistent": rows},
                "outside_span": 0,
            }  # fmt: skip
    solution.metrics["model_integrity"] = {
        "verdict": "refused",
        "model_sigma_factor": factor,
        "threshold": MODEL_INCONSISTENT_FACTOR,
        "message": (
            f"the vehicle model's velocities disagree with the DVL and ADCP: its innovations "
            f"are {factor:.1f}x what its sigma allows, so the model is not this vehicle's; "
            "the run was redone without model aiding, WVAM and the observer"
        ),
    }
    return solution


def _from_learned_scales(solution: Solution, mission: Mission, filter, smooth, rate_hz,
                         progress, debug, threads) -> Solution:  # fmt: skip
    """The run again from the noise scales the first pass learnt, where the mission's
    figures were too small for its data.

    The online scales (filter.loop.fuse) start at the stated figures and take a few
    minutes of samples to reach what the data say: a mission whose sigmas are all three
    times too small is overconfident over those minutes (3-sigma coverage 0.5-0.6 in the
    first five on benchmarks/robustness.py's imu1-noise3 point, 0.91 over the run), and
    the errors made then stay. Where a sensor's or the IMU's median factor reached
    verdicts.NOISE_RAISED, the whole run is repeated with every stated sigma times its
    factor (``sigma_scale``, the IMU's ``noise_scale``) as the start, online adaptation on
    (it may still raise them, never lower them). The model's aids (MODEL_AIDS) keep their
    sigmas: a model the first pass refused is refused again. The ADCP's factor also holds
    the water's turbulence, which the current states cannot follow (2.7 on tamar-runs with
    its sigma right), so it does not call for a repeat by itself. metrics.json's
    ``adaptation`` stays relative to the stated figures (first factor times second), and
    ``learned_scales`` says what was done.
    """
    if not isinstance(filter, FilterConfig) and is_dvl_ahrs(filter):
        return solution
    adaptation = solution.metrics["adaptation"]
    factors = {stream: entry["sigma_factor_median"] for stream, entry in adaptation.items()
               if stream != "imu" and stream not in MODEL_AIDS}  # fmt: skip
    imu_factor = adaptation.get("imu", {}).get("noise_factor_median", 1.0)
    judged = [imu_factor, *(f for stream, f in factors.items() if stream != "adcp")]
    if max(judged) < NOISE_RAISED:
        return solution
    config = filter if isinstance(filter, FilterConfig) else load_filter(filter)
    for stream, factor in factors.items():
        aid = getattr(config.aiding, stream, None)
        if aid is not None:
            config = config.with_aid(stream, sigma_scale=aid.sigma_scale * factor)
    noise_scale = config.imu.noise_scale * imu_factor
    config = config.model_copy(update={"imu": config.imu.model_copy(
        update={"noise_scale": noise_scale})})  # fmt: skip
    again = _process(mission, config, smooth, rate_hz, progress, debug, threads)
    start = {**factors, "imu": imu_factor}
    for stream, entry in again.metrics["adaptation"].items():
        first = start.get(stream, 1.0)
        for key in entry:
            entry[key] = round(entry[key] * first, 3)
    again.metrics["learned_scales"] = {
        "threshold": NOISE_RAISED,
        "start_factors": {k: round(v, 3) for k, v in start.items()},
        "first_pass_run_time_s": solution.metrics["run_time_s"],
    }
    return again


def _adaptation(inn: pd.DataFrame, q_scale_e: np.ndarray) -> dict:
    """What the online noise scales (filter.loop.fuse) did: per stream the median and
    largest factor on its stated sigma (the square root of the variance scale), and the
    same for the IMU's noise; 1 means the stated figures held."""
    out = {}
    for stream, rows in inn.groupby("stream"):
        sigma_factor = np.sqrt(rows["noise_scale"].to_numpy())
        out[stream] = {"sigma_factor_median": round(float(np.median(sigma_factor)), 3),
                       "sigma_factor_max": round(float(sigma_factor.max()), 3)}  # fmt: skip
    imu = np.sqrt(q_scale_e)
    out["imu"] = {"noise_factor_median": round(float(np.median(imu)), 3),
                  "noise_factor_max": round(float(imu.max()), 3)}  # fmt: skip
    return out


NIS_WINDOW = 50  # gated samples per window of the windowed NIS check
NIS_WINDOW_PROBABILITY = 0.999  # the two-sided band each window's mean is held to
DISAGREEMENT_SIGMAS = 4.0  # forward - smoothed beyond this many sigmas is inconsistent
DISAGREEMENT_FLOOR_M = 0.05  # ... and beyond this (the two passes' rounding and interpolation)


def _consistency(inn, forward, x_out, var_out, t_out) -> dict:
    """The filter's own consistency, judged on its innovations and its two passes.

    Windowed NIS: each stream's gated samples in windows of NIS_WINDOW; a window whose
    mean NIS lies outside the two-sided NIS_WINDOW_PROBABILITY band of a chi-square mean
    (chi2(N dof)/N) says the filter's S was wrong there (Bar-Shalom et al. 2001,
    section 5.4). Forward vs smoothed: the smoothed estimate refines the forward one, so
    their difference has covariance P_f - P_s (Rauch, Tung & Striebel 1965); a horizontal
    difference beyond DISAGREEMENT_SIGMAS of sqrt(P_f - P_s) (and DISAGREEMENT_FLOOR_M)
    means the data contradict the model between them (a clock jump, fixes jumping back, a
    wrong model), and the smoothed sigma there is not to be trusted.
    """
    out: dict = {"nis_windows": {}}
    for stream, rows in inn.groupby("stream"):
        nis, dof = rows["nis"].to_numpy(), rows["dof"].to_numpy()
        n = len(nis) // NIS_WINDOW
        if n == 0:
            continue
        k = n * NIS_WINDOW
        mean = (nis[:k] / dof[:k]).reshape(n, NIS_WINDOW).mean(axis=1)
        d = int(np.median(dof))
        lo, hi = chi2.ppf([(1 - NIS_WINDOW_PROBABILITY) / 2, (1 + NIS_WINDOW_PROBABILITY) / 2],
                          NIS_WINDOW * d) / (NIS_WINDOW * d)  # fmt: skip
        out["nis_windows"][stream] = {
            "windows": int(n),
            "above_band": int((mean > hi).sum()),
            "below_band": int((mean < lo).sum()),
        }
    if forward is not None:
        x_f, var_f = forward
        r_n, r_e = radii_of_curvature(x_out[:, 0])
        d_n = (x_out[:, 0] - x_f[:, 0]) * (r_n + x_out[:, 2])
        d_e = (x_out[:, 1] - x_f[:, 1]) * (r_e + x_out[:, 2]) * np.cos(x_out[:, 0])
        allowed = [DISAGREEMENT_SIGMAS * np.sqrt(np.maximum(var_f[:, i] - var_out[:, i], 0.0))
                   + DISAGREEMENT_FLOOR_M for i in (0, 1)]  # fmt: skip
        bad = (np.abs(d_n) > allowed[0]) | (np.abs(d_e) > allowed[1])
        gap = np.hypot(d_n, d_e)
        worst = int(np.argmax(gap)) if len(gap) else 0
        out["forward_vs_smoothed"] = {
            "epochs": int(len(gap)),
            "outside_fraction": round(float(bad.mean()) if len(gap) else 0.0, 4),
            "max_disagreement_m": round(float(gap[worst]) if len(gap) else 0.0, 3),
            "at_t": float(t_out[worst]) if len(gap) else None,
        }
    return out


def _window(mission: Mission, t_end: float) -> Mission:
    """The mission's rows up to ``t_end``."""
    streams = {k: df[df["t"] <= t_end] for k, df in mission.streams.items() if k != "truth"}
    return Mission(mission.settings, streams, None)


def _capped_nis(solution: Solution) -> tuple[pd.DataFrame, pd.Series]:
    """A window's gated innovations of the HEADING_EVIDENCE streams, and their NIS each
    capped at its gate threshold, so that one outlier cannot decide."""
    inn = solution.innovations
    inn = inn[inn["stream"].isin(HEADING_EVIDENCE)]
    return inn, np.minimum(inn["nis"], inn["threshold"])


def _heading_score(solution: Solution) -> tuple[float, float]:
    """(refused fraction of the worst stream, mean capped NIS/dof) of a window's gated
    HEADING_EVIDENCE measurements: a heading far off shows as innovations the gate
    refuses; capping each NIS at its threshold keeps one outlier from deciding."""
    inn, capped = _capped_nis(solution)
    if not len(inn):
        return 0.0, 0.0
    capped = capped / inn["dof"]
    refused = 1.0 - inn.groupby("stream")["accepted"].mean()  # the worst stream decides
    return float(refused.max()), float(capped.mean())


def _heading_check(declared: Solution, widened: Solution) -> dict:
    """How the run from the declared [initial] heading and sigma and the run from the same
    heading with its sigma widened to HEADING_SIGMA_DEG disagree over the window.

    ``disagreement_deg``, ``disagreement_normalised``: the heading at the window's end,
    differenced and divided by its sigma under the declared figures, a Hausman (1978)
    specification test. Where the declared sigma is right both runs estimate the same
    heading, and the wider run differs from the tighter by a variance of
    sigma_widened^2 - sigma_declared^2 (the information the declared sigma adds); where the
    heading is off by more than its sigma allows, the widened run follows the data and the
    declared run stays near what was declared. ``fit_gain``: the sum of capped NIS (of the
    HEADING_EVIDENCE streams) the widened run saves. Both must speak: where the heading is
    not observable on its own (DVL only: the DVL's misalignment state takes the same
    rotation) the two runs' headings can part with neither fitting the data better.
    """
    a, b = declared.solution["yaw"].iloc[-1], widened.solution["yaw"].iloc[-1]
    difference = float(wrap_degrees(b - a))
    s_declared = np.degrees(declared.sigmas["sigma_att_d"].iloc[-1])
    s_widened = np.degrees(widened.sigmas["sigma_att_d"].iloc[-1])
    variance = max(s_widened**2 - s_declared**2, HEADING_DISAGREEMENT_FLOOR_DEG**2)
    gain = float(_capped_nis(declared)[1].sum() - _capped_nis(widened)[1].sum())
    return {
        "disagreement_deg": round(difference, 3),
        "disagreement_normalised": round(abs(difference) / float(np.sqrt(variance)), 2),
        "fit_gain": round(gain, 1),
    }


def _coarse_heading(mission: Mission, config: FilterConfig) -> tuple[Mission, dict]:
    """The mission with its declared launch heading, or a better one found in the data.

    A declared heading far off (a compass 90 deg wrong, a yaw in the wrong convention)
    puts the filter outside the small-angle error model, and the gate then refuses the
    very measurements that would correct it. The first HEADING_WINDOW_S of the mission
    (or up to HEADING_WINDOW_S after the DVL's first bottom lock) are filtered with the
    declared [initial] heading; when more than
    HEADING_REFUSED_TRIGGER of the window's measurements are refused, a multiple-model
    search (Magill 1965; Groves section 14.4.3 on wide-angle alignment) runs the window
    from headings every HEADING_STEP_DEG, each with a one-sigma of HEADING_SIGMA_DEG so
    the filter can converge from the nearest one, and keeps the heading whose innovations
    fit best (fewest refusals, then the smallest mean capped NIS/dof). A heading off by a
    few degrees with a sigma of a fraction of one leaves the gate content but the filter
    slow to correct it: the window is then run again with the sigma widened to
    HEADING_SIGMA_DEG, and when the two runs' headings at its end disagree by more than
    HEADING_DISAGREEMENT_LIMIT of what the declared sigma allows and the widened run fits
    the innovations better by HEADING_FIT_GAIN (_heading_check), the whole mission runs
    with the widened sigma. What was declared, what was chosen and
    every hypothesis's score go into metrics.json's ``initialization.heading_search``.
    """
    initial = mission.settings.initial
    imu = mission.get("imu")
    aided = [k for k in config.aiding.enabled if k in mission.streams]
    if initial is None or imu is None or not aided:
        return mission, {}
    t_end = float(imu["t"].iloc[0]) + HEADING_WINDOW_S
    dvl = mission.get("dvl")
    if dvl is not None and "dvl" in aided:  # the window runs to 3 minutes of bottom lock
        locked = dvl["t"][dvl[["vx", "vy", "vz"]].notna().all(axis=1)]
        if len(locked):
            t_end = max(t_end, float(locked.iloc[0]) + HEADING_WINDOW_S)
    if t_end >= float(imu["t"].iloc[-1]):
        return mission, {}
    window = _window(mission, t_end)

    def with_heading(m: Mission, yaw: float) -> Mission:
        sigma = list(initial.sigma_attitude)
        sigma[2] = max(sigma[2], HEADING_SIGMA_DEG)
        update = {"yaw": float(wrap_degrees(yaw)), "sigma_attitude": tuple(sigma)}
        start = initial.model_copy(update=update)
        settings = m.settings.model_copy(update={"initial": start})
        return Mission(settings, m.streams, m.path)

    def run(m: Mission) -> Solution:
        return _process(m, config, False, None, False, False, None)

    def found(chosen: float, **details) -> dict:
        return {"heading_search": {"declared_yaw_deg": initial.yaw,
                                   "declared_refused_fraction": round(refused, 3),
                                   "chosen_yaw_deg": chosen, "sigma_yaw_deg": HEADING_SIGMA_DEG,
                                   **details}}  # fmt: skip

    declared = run(window)
    refused, _ = _heading_score(declared)
    if refused <= HEADING_REFUSED_TRIGGER:
        if initial.sigma_attitude[2] >= HEADING_SIGMA_DEG:
            return mission, {}
        check = _heading_check(declared, run(with_heading(window, initial.yaw)))
        if (check["disagreement_normalised"] <= HEADING_DISAGREEMENT_LIMIT
                or check["fit_gain"] <= HEADING_FIT_GAIN):  # fmt: skip
            return mission, {}
        report = found(initial.yaw, declared_sigma_yaw_deg=initial.sigma_attitude[2], **check)
        return with_heading(mission, initial.yaw), report

    scores = {}
    for offset in np.arange(0.0, 360.0, HEADING_STEP_DEG):
        yaw = initial.yaw + float(offset)
        scores[round(float(wrap_degrees(yaw)), 3)] = _heading_score(run(with_heading(window, yaw)))
    best = min(scores, key=lambda yaw: scores[yaw])
    report = found(best, hypotheses={str(k): [round(v[0], 3), round(v[1], 3)]
                                     for k, v in scores.items()})  # fmt: skip
    return with_heading(mission, best), report
