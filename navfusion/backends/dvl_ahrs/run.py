"""The ``dvl-ahrs`` run: initial state, the forward pass, the RTS pass and the output.

A five-state extended Kalman filter (model) integrates the velocity pings (inputs) over a
grid of every ping, measurement and output tick; depth, USBL and GNSS updates
(measurements) are gated and applied in time order. The output is assembled by the
pipeline's shared code: navfusion.solution (table, sigmas, coasting flags),
navfusion.filter.gating.innovations_frame (innovations.csv), navfusion.metrics.run_metrics
(metrics.json), navfusion.filter.smoother.rts (the backward pass).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pymap3d

from navfusion.backends.dvl_ahrs.config import KIND, DvlAhrsConfig, load_dvl_ahrs
from navfusion.backends.dvl_ahrs.inputs import (
    attitude_source,
    depth_source,
    dvl_status,
    velocity_pings,
)
from navfusion.backends.dvl_ahrs.measurements import aid_sources, measurement_queue
from navfusion.backends.dvl_ahrs.model import (
    N_STATES,
    STATES,
    current_growth,
    process_noise,
    propagate,
    steps,
)
from navfusion.errors import MissionError
from navfusion.filter.eskf import (
    innovation_covariance,
    joseph_update,
    normalized_innovation_squared,
)
from navfusion.filter.gating import REACQUIRE, REFUSE, inflate, innovations_frame
from navfusion.filter.smoother import rts
from navfusion.io import Mission
from navfusion.metrics import refuse_unfused, run_metrics, stream_accounts
from navfusion.solution import (
    Solution,
    coasting_flags,
    output_interval,
    solution_table,
    state_sigmas,
)


def _initial_state(mission, cfg, att, depth_src, t_first):
    """x0, P0, t0 and the metrics' initialization record: [initial] or the datum."""
    datum = mission.settings.datum
    init = mission.settings.initial
    x0 = np.zeros(N_STATES)
    sig = np.zeros(N_STATES)
    sig[3] = cfg.states.dvl_scale.sigma
    sig[4] = np.radians(cfg.states.heading_bias.sigma)
    if init is not None:
        t0 = t_first if init.t is None else float(init.t)
        n, e, _ = pymap3d.geodetic2ned(init.lat, init.lon, datum.height, datum.lat, datum.lon,
                                       datum.height)  # fmt: skip
        x0[:3] = n, e, init.depth
        sig[:3] = init.sigma_position
        return x0, np.diag(sig**2), t0, {"source": "initial", "t": t0}
    t0 = t_first
    sig[:2] = cfg.initialization.sigma_position
    sig[2] = cfg.initialization.sigma_depth
    depth_from = "surface"
    if depth_src is not None:
        name, frame = depth_src
        d = frame[["t", "depth"]].dropna()
        d = d[d["t"] >= t0 - cfg.attitude.max_gap]
        if len(d):
            x0[2], depth_from = float(d["depth"].iloc[0]), name
    source = {"source": "datum", "t": t0, "position": "datum", "depth": depth_from,
              "heading": att.stream}  # fmt: skip
    return x0, np.diag(sig**2), t0, source


@dataclass
class _Pass:
    """What the forward pass keeps: priors, posteriors and Phi per grid time, the gate's
    record (t, source, nis, accepted) and counts."""

    X_prior: np.ndarray
    P_prior: np.ndarray
    X_post: np.ndarray
    P_post: np.ndarray
    Phi: np.ndarray
    updated: np.ndarray
    decisions: list
    reacquisitions: dict
    shared_refused: int = 0

    def innovations(self, sources, gates):
        """innovations.csv (navfusion.filter.gating.innovations_frame) of the gate's record."""
        rec = np.array(self.decisions, dtype=float).reshape(-1, 4)
        s = rec[:, 1].astype(np.int64)
        return innovations_frame(
            rec[:, 0], np.array([src.stream for src in sources], dtype=object)[s], rec[:, 2],
            np.array([g.dof for g in gates], dtype=np.int64)[s],
            np.array([g.threshold for g in gates])[s], rec[:, 3].astype(bool),
        )  # fmt: skip


def _forward(grid, D, Q, x0, P0, queue, sources, gates, accounts, shared) -> _Pass:
    """Predict between measurement times (compiled), gate and apply each measurement in
    time order (Joseph form), count what happened to it."""
    S = len(grid)
    run = _Pass(np.empty((S, N_STATES)), np.empty((S, N_STATES, N_STATES)),
                np.empty((S, N_STATES)), np.empty((S, N_STATES, N_STATES)),
                np.zeros((S, N_STATES, N_STATES)), np.zeros(S, bool), [],
                {src.stream: 0 for src in sources})  # fmt: skip
    x, P = x0.copy(), P0.copy()
    run.X_prior[0] = run.X_post[0] = x
    run.P_prior[0] = run.P_post[0] = P
    i_prev = 0
    for (t_meas, s, row), i in zip(queue, np.searchsorted(grid, queue[:, 0]), strict=True):
        s, row = int(s), int(row)
        propagate(x, P, i_prev, i, D, Q, run.X_prior, run.P_prior, run.Phi, run.X_post,
                  run.P_post)  # fmt: skip
        i_prev = i
        src, gate = sources[s], gates[s]
        account = None if src.stream == shared else accounts[src.stream]
        result = src.measure(row, x)
        if isinstance(result, str):
            if account is not None:
                account.refuse(result)
            continue
        nu, H, R = result
        S_nu, HP = innovation_covariance(P, H, R)
        nis = normalized_innovation_squared(nu, S_nu)
        others = max((g.last_refused for i, g in enumerate(gates) if i != s), default=-np.inf)
        verdict = gate.check(nis, t_meas, others)
        run.decisions.append((t_meas, s, nis, verdict != REFUSE))
        if verdict == REFUSE:
            if account is None:
                run.shared_refused += 1
            else:
                account.refuse("gate")
            continue
        if verdict == REACQUIRE:
            inflate(P, slice(0, 3), nu)
            S_nu, HP = innovation_covariance(P, H, R)
            run.reacquisitions[src.stream] += 1
        x += joseph_update(P, H, R, nu, S_nu, HP)
        run.X_post[i], run.P_post[i] = x, P
        run.updated[i] = True
        if account is not None:
            account.used += 1
    propagate(x, P, i_prev, S - 1, D, Q, run.X_prior, run.P_prior, run.Phi, run.X_post,
              run.P_post)  # fmt: skip
    return run


def process_dvl_ahrs(
    mission: Mission,
    config: dict | str | DvlAhrsConfig = KIND,
    smooth: bool = False,
    rate_hz: float | None = None,
) -> Solution:
    """Dead-reckon a mission from dvl + attitude (or navlog) + depth, fusing USBL/GNSS fixes.

    The backend navfusion.pipeline.process runs for a ``kind = "dvl-ahrs"`` filter, on the
    mission it has prepared; process adds the intake, verdicts and run id after.

    Parameters
    ----------
    mission : Mission
        The mission (navfusion.io.mission.prepare_mission's checks passed).
    config : dict, str, path or DvlAhrsConfig
        The filter configuration (config.load_dvl_ahrs).
    smooth : bool
        Add the RTS backward pass (navfusion.filter.smoother.rts).
    rate_hz : float, optional
        Output ticks at this rate; None outputs every used ping and fix plus at least
        1 Hz (navfusion.solution.DEFAULT_OUTPUT_RATE).

    Returns
    -------
    Solution
        The solution table, metrics, sigmas of the five states and innovations.
    """
    started = time.perf_counter()
    interval = output_interval(rate_hz)
    cfg = load_dvl_ahrs(config)
    if "sigma" in mission.settings.heading.model_fields_set:  # the mission's figure wins
        attitude = cfg.attitude.model_copy(update={"sigma_heading": mission.settings.heading.sigma})
        cfg = cfg.model_copy(update={"attitude": attitude})
    where = mission.path or "mission"
    dvl = mission.get("dvl")
    if dvl is None or len(dvl) == 0:
        raise MissionError(where, "the dvl-ahrs filter needs a dvl stream")
    att = attitude_source(mission)
    depth_src = depth_source(mission)
    settings = mission.settings
    datum = (settings.datum.lat, settings.datum.lon, settings.datum.height)

    t_dvl = dvl["t"].to_numpy(float)
    status = dvl_status(dvl, att, cfg)
    usable = status == ""
    if not usable.any():
        raise MissionError(where / "dvl" if mission.path else where,
                           "no DVL row with bottom lock and attitude")  # fmt: skip
    x0, P0, t0, init_source = _initial_state(mission, cfg, att, depth_src,
                                             float(t_dvl[usable][0]))  # fmt: skip
    t_end = float(t_dvl[-1])
    if not t_end > t0:
        raise MissionError(where, f"initial time {t0} is not before the last DVL row {t_end}")

    accounts = stream_accounts(mission)
    pings = velocity_pings(mission, dvl, status, att, cfg, t0, t_end, accounts)
    sources, gates = aid_sources(mission, cfg, datum, depth_src)
    shared = "navlog" if att.stream == "navlog" else None
    queue = measurement_queue(sources, accounts, t0, t_end, shared)

    ticks = np.arange(t0, t_end, interval)
    grid = np.unique(np.r_[t0, t_end, pings.t[pings.t >= t0], queue[:, 0], ticks])
    D, moving, gap_var, v_at = steps(grid, pings.t, pings.v_n, pings.joined, t0,
                                     cfg.dvl.hold_time, cfg.dvl.hold_acceleration_sigma,
                                     np.asarray(cfg.dvl.coast_speed_sigma, float))  # fmt: skip
    on_water, current_var = current_growth(grid, pings)
    gap_var[1:, :2] += current_var[:, None]
    Q = process_noise(D, moving, gap_var, grid, pings.dt_ping, cfg, settings.dvl.sigma)

    run = _forward(grid, D, Q, x0, P0, queue, sources, gates, accounts, shared)
    fused = {"dvl", att.stream, *(src.stream for src in sources)}
    if pings.water.any():
        fused.add("adcp")
    refuse_unfused(accounts, fused)

    if smooth:
        X_out, var_out = rts(run.X_prior, run.P_prior, run.X_post, run.P_post, run.Phi)
    else:
        X_out, var_out = run.X_post, np.diagonal(run.P_post, axis1=1, axis2=2)
    if rate_hz is None:
        keep = np.isin(grid, ticks) | np.isin(grid, pings.t) | run.updated
        keep[[0, -1]] = True
    else:
        keep = np.isin(grid, ticks)
    e = np.flatnonzero(keep)
    table = _table(grid[e], X_out[e], var_out[e], v_at[e], att, cfg, datum)
    # past the hold time without a ping the track is unknown motion (model.gap_sigma)
    table["coasting"] = coasting_flags(grid[e], pings.t, cfg.dvl.hold_time)
    events = {
        "reacquisitions": run.reacquisitions,
        "navlog_depth_gate": run.shared_refused,
        "dead_reckoned_s": round(float(moving.sum()), 3),
        "water_track_s": round(float(moving[1:][on_water].sum()), 3),
        "coasting_s": round(float(t_end - t0 - moving.sum()), 3),
        "water_profile": pings.profile,
    }
    estimates = {
        "dvl_scale": float(X_out[-1, 3]),
        "heading_bias_deg": float(np.degrees(X_out[-1, 4])),
    }
    metrics = run_metrics(
        mission, table, filter_name=cfg.name, kind=KIND, smoothed=smooth, started=started,
        initialization=init_source, accounts=accounts, events=events, estimates=estimates,
        states=STATES, epochs={"covariance": len(grid), "output": len(e)},
    )  # fmt: skip
    return Solution(table, metrics, None, state_sigmas(grid[e], var_out[e], STATES),
                    run.innovations(sources, gates))  # fmt: skip


def _table(t, X, var, v_meas_n, att, cfg, datum):
    """The contract's table (navfusion.solution.solution_table) from the states: position
    from the datum, velocity (1 + k) R_z(dpsi) v_meas (empty while coasting), attitude
    interpolated with the heading correction (empty where no attitude sample is within
    max_gap)."""
    lat0, lon0, h0 = datum
    lat, lon, _ = pymap3d.ned2geodetic(X[:, 0], X[:, 1], 0.0, lat0, lon0, h0)
    c, s = np.cos(X[:, 4]), np.sin(X[:, 4])
    scale = (1.0 + X[:, 3])[:, None]
    v_n = scale * np.c_[c * v_meas_n[:, 0] - s * v_meas_n[:, 1],
                        s * v_meas_n[:, 0] + c * v_meas_n[:, 1], v_meas_n[:, 2]]  # fmt: skip
    roll, pitch, yaw = att.at(t)
    euler = np.degrees(np.c_[roll, pitch, yaw + X[:, 4]])
    euler[~att.covered(t, cfg.attitude.max_gap)] = np.nan
    return solution_table(t, lat, lon, h0 - X[:, 2], v_n, euler, np.sqrt(var[:, :3]), datum)
