"""A peer filter for navfusion's benchmarks: pyins on the same mission, side by side.

Usage::

    pip install "navfusion[bench]"          # python-ins, imported as pyins
    python benchmarks/peer_pyins.py MISSION_FOLDER [--bias-correlation-time 600]
        [--gate-probability 0.999] [--filter ins-dvl-usbl] [--out PEER_SOLUTION.csv]

It runs pyins's closed-loop error-state INS filter (``pyins.filters.run_feedback_filter``,
the modified phi-angle error model of Scherzinger and Reid) on a navfusion mission folder with
every aid the mission has: DVL bottom track with its lever arm, pressure depth, USBL and GNSS
fixes (per-row ``sigma_h`` where given, else mission.toml's figure), each with the sigma that
mission.toml states. Gyro and accelerometer biases are first-order Gauss-Markov processes
with the mission's [imu] bias figure as their steady-state sigma. Every aid passes a plain
chi-square gate on its normalised innovation squared. It then runs navfusion on the same
mission (``ins-dvl-usbl`` when it has USBL fixes, else ``ins-dvl``) and prints the figures of
``accuracy`` for both: horizontal RMS and peak error, final drift in %DT, yaw RMS and the
3-sigma coverage of the horizontal error, and, where usbl.csv carries the simulator's
``outlier`` labels, how many good fixes each filter refused and how many outliers it accepted
(``fix_outcomes``). A grid benchmark imports ``run_pyins``, ``accuracy`` and ``fix_outcomes``
to put the peer beside navfusion on the same missions.

The peer needs mission.toml [initial] (it has no alignment of its own). pyins steps through
its filter in Python with pandas objects, about 50 ms of CPU per step here, so by default it
propagates the covariance every second and uses at most one row of each aid a second (the
DVL's and the depth sensor's rows then share epochs): a 40-minute mission at 200 Hz takes
about 3 minutes of CPU. ``run_pyins(..., aid_interval=0, time_step=0.1)`` uses every row.

pyins 1.0 has a body-velocity measurement without a lever arm and a 3-D position measurement
with one sigma for all rows, no depth measurement and no gate; the measurement classes below
follow its ``Measurement.compute_matrices -> (z, H, R)`` interface, and the gate wraps
``pyins.kalman.correct`` for the duration of one run. Its sensor model
(``pyins.inertial_sensor.EstimationModel``) has random-constant biases with an optional random
walk; ``GaussMarkovSensor`` turns them into Gauss-Markov states.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import math
import sys
import time
import types
from pathlib import Path

import numpy as np
import pandas as pd
import pymap3d
from scipy.stats import chi2

import navfusion
from navfusion.errors import MissionError
from navfusion.io import load_mission
from navfusion.metrics import drift, horizontal_error, interpolate_to, mission_datum, truth_ned
from navfusion.rotation import wrap_degrees
from navfusion.sensor_specs import load_sensor

try:
    import pyins
    import pyins.filters
    import pyins.kalman
    from pyins import earth, transform
    from pyins.inertial_sensor import EstimationModel
    from pyins.measurements import Measurement
except ImportError as exc:  # pragma: no cover - the bench extra is not installed
    raise SystemExit(
        'benchmarks/peer_pyins.py needs pyins: pip install "navfusion[bench]" (python-ins)'
    ) from exc

GYRO = ["gyro_x", "gyro_y", "gyro_z"]
ACCEL = ["accel_x", "accel_y", "accel_z"]
SOLUTION_COLUMNS = [
    "t",
    "lat",
    "lon",
    "depth",
    "north",
    "east",
    "down",
    "vn",
    "ve",
    "vd",
    "roll",
    "pitch",
    "yaw",
    "sigma_north",
    "sigma_east",
    "sigma_down",
]


# ------------------------------------------------------------------ sensor error model


class GaussMarkovSensor(EstimationModel):
    """pyins sensor-triad model whose biases are first-order Gauss-Markov processes.

    db/dt = -b / tau + w with white w of PSD 2 sigma^2 / tau (the first-order Gauss-Markov
    process of Maybeck, "Stochastic Models, Estimation and Control", vol. 1), so the bias
    keeps its steady-state sigma. In pyins's closed loop the
    estimated bias lives in the model (``bias``) and the error state is reset after every
    update; the estimate is propagated with the process's mean, b(t + dt) = exp(-dt/tau) b(t),
    each time pyins corrects a batch of increments.

    Parameters
    ----------
    bias_sd : float
        Steady-state one-sigma of each axis's bias (rad/s or m/s^2).
    noise : float
        White-noise root PSD (ARW in rad/sqrt(s), VRW in m/s/sqrt(s)).
    correlation_time : float
        Correlation time tau [s].
    """

    def __init__(self, bias_sd: float, noise: float, correlation_time: float):
        if not correlation_time > 0:
            raise ValueError(f"correlation_time must be positive, not {correlation_time!r}")
        super().__init__(
            bias_sd=bias_sd, noise=noise, bias_walk=bias_sd * math.sqrt(2.0 / correlation_time)
        )
        self.F = -np.eye(self.n_states) / correlation_time
        self.correlation_time = correlation_time

    def correct_increments(self, dt, increments):
        # pyins corrects one increment (a Series) to predict at a measurement's time and each
        # batch it integrates (a DataFrame): only a batch advances the filter's clock.
        if isinstance(increments, pd.DataFrame):
            self.bias = self.bias * math.exp(-float(np.sum(dt)) / self.correlation_time)
        return super().correct_increments(dt, increments)


# ------------------------------------------------------------------ chi-square gate


class ChiSquareGate:
    """Refuse an update whose normalised innovation squared exceeds chi2.ppf(p, dof).

    NIS = nu^T S^-1 nu with S = H P H^T + R, chi-square with dof = len(nu) degrees of freedom
    for a consistent filter (Bar-Shalom, Li and Kirubarajan, "Estimation with Applications to
    Tracking and Navigation", filter consistency tests). Counts used and refused updates per
    stream and records (t, stream, nis, dof, accepted) of each; the measurement classes
    announce their stream and time in ``pending`` and ``pending_time``.

    Parameters
    ----------
    probability : float
        Probability mass of the chi-square distribution inside the gate.
    """

    def __init__(self, probability: float):
        if not 0.0 < probability < 1.0:
            raise ValueError(f"gate probability must be in (0, 1), not {probability!r}")
        self.probability = probability
        self.pending = "unknown"
        self.pending_time = float("nan")
        self.record: list[tuple[float, str, float, int, bool]] = []
        self.counts: dict[str, dict[str, int]] = {}
        self._threshold: dict[int, float] = {}

    def threshold(self, dof: int) -> float:
        """The gate's NIS threshold for ``dof`` degrees of freedom."""
        if dof not in self._threshold:
            self._threshold[dof] = float(chi2.ppf(self.probability, dof))
        return self._threshold[dof]

    def correct(self, x, P, z, H, R):
        """``pyins.kalman.correct`` behind the gate: same arguments and returns."""
        nu = z - H @ x
        S = H @ P @ H.T + R
        L = np.linalg.cholesky(S)
        w = np.linalg.solve(L, nu)
        nis = float(w @ w)
        stream = self.pending
        counts = self.counts.setdefault(stream, {"used": 0, "gate": 0})
        accepted = nis <= self.threshold(len(z))
        self.record.append((self.pending_time, stream, nis, len(z), accepted))
        if not accepted:
            counts["gate"] += 1
            return x, P, w
        counts["used"] += 1
        return _PYINS_CORRECT(x, P, z, H, R)


_PYINS_CORRECT = pyins.kalman.correct


@contextlib.contextmanager
def _gated(gate: ChiSquareGate):
    """Route pyins.filters' Kalman corrections through ``gate`` for the duration."""
    original = pyins.filters.kalman
    pyins.filters.kalman = types.SimpleNamespace(
        correct=gate.correct, compute_process_matrices=pyins.kalman.compute_process_matrices
    )
    try:
        yield gate
    finally:
        pyins.filters.kalman = original


# ------------------------------------------------------------------ measurements


class _Rows(Measurement):
    """A pyins Measurement holding its rows in a dict keyed by time (fast lookups)."""

    stream = "unknown"

    def __init__(self, data: pd.DataFrame, gate: ChiSquareGate):
        super().__init__(data)
        self._rows = dict(zip(data.index.to_numpy(float), data.to_numpy(float), strict=True))
        self._gate = gate

    def _row(self, time):
        row = self._rows.get(float(time))
        if row is not None:
            self._gate.pending = self.stream
            self._gate.pending_time = float(time)
        return row


class HorizontalFix(_Rows):
    """Horizontal position fix (lat, lon [deg], sigma_h [m] per row) at the vehicle.

    z = r_ins - r_fix in north/east metres (pyins.transform.compute_lla_difference), H the
    north and east rows of pyins's position Jacobian, R = diag(sigma_h^2, sigma_h^2).
    """

    def compute_matrices(self, time, pva, error_model):
        row = self._row(time)
        if row is None:
            return None
        lat, lon, sigma_h = row
        lla_ins = pva[["lat", "lon", "alt"]].to_numpy(float)
        z = transform.compute_lla_difference(lla_ins, [lat, lon, lla_ins[2]])[:2]
        H = error_model.position_error_jacobian(pva)[:2]
        return z, H, np.eye(2) * sigma_h**2


class UsblFix(HorizontalFix):
    """USBL fix (``HorizontalFix``)."""

    stream = "usbl"


class GnssFix(HorizontalFix):
    """GNSS fix at the surface (``HorizontalFix``)."""

    stream = "gnss"


class Depth(_Rows):
    """Pressure depth [m, positive down] with one sigma: z = depth_ins - depth, H the down
    row of pyins's position Jacobian (depth = datum height - altitude, as in
    navfusion.metrics.truth_ned)."""

    stream = "depth"

    def __init__(self, data: pd.DataFrame, gate: ChiSquareGate, sigma: float, height: float):
        super().__init__(data, gate)
        self.R = np.array([[sigma**2]])
        self.height = height

    def compute_matrices(self, time, pva, error_model):
        row = self._row(time)
        if row is None:
            return None
        z = np.array([self.height - float(pva["alt"]) - row[0]])
        H = error_model.position_error_jacobian(pva)[2:3]
        return z, H, self.R


class DvlBottomTrack(_Rows):
    """DVL bottom-track velocity over the seabed in body axes at the DVL's lever arm.

    Predicted v_b = C_nb^T v_n + omega_eb_b x l_b (the vehicle's velocity plus the lever arm's
    rotation, omega_eb_b = omega_ib_b - C_nb^T omega_ie_n); z = predicted - measured; H is
    pyins's body-velocity Jacobian (in the modified phi-angle model the body velocity does not
    depend on the attitude error); R = sigma^2 I.
    """

    stream = "dvl"

    def __init__(self, data: pd.DataFrame, gate: ChiSquareGate, sigma: float, lever_arm_b):
        super().__init__(data, gate)
        self.R = np.eye(3) * sigma**2
        self.lever_arm_b = np.asarray(lever_arm_b, dtype=float)

    def compute_matrices(self, time, pva, error_model):
        row = self._row(time)
        if row is None:
            return None
        C_nb = transform.mat_from_rph(pva[["roll", "pitch", "heading"]].to_numpy(float))
        v_n = pva[["VN", "VE", "VD"]].to_numpy(float)
        omega_ib_b = pva[["rate_x", "rate_y", "rate_z"]].to_numpy(float)
        omega_eb_b = omega_ib_b - C_nb.T @ earth.rate_n(float(pva["lat"]))
        z = C_nb.T @ v_n + np.cross(omega_eb_b, self.lever_arm_b) - row
        return z, error_model.body_velocity_error_jacobian(pva), self.R


# ------------------------------------------------------------------ running pyins


def _imu_increments(imu: pd.DataFrame, t0: float) -> tuple[pd.DataFrame, int]:
    """pyins increments from the mission's imu stream (means over the interval ending at t,
    so an increment is mean x interval: pyins's 'increment' sensor type). Rows before t0
    are left out but for the one before it, which pyins's coning and sculling terms use;
    a missing value is bridged with the previous row's (counted)."""
    imu = imu[imu["t"] >= t0 - 1e-9].reset_index(drop=True)
    if len(imu) < 2:
        raise MissionError("imu.csv", f"fewer than two samples at or after t = {t0}")
    values = imu[GYRO + ACCEL]
    missing = int(values.isna().any(axis=1).sum())
    values = values.ffill().bfill()
    t = imu["t"].to_numpy(float)
    dt = np.diff(t, prepend=t[0] - (t[1] - t[0]))
    raw = pd.DataFrame(values.to_numpy(float) * dt[:, None], index=t, columns=GYRO + ACCEL)
    return pyins.strapdown.compute_increments_from_imu(raw, "increment"), missing


def _fix_table(df: pd.DataFrame, default_sigma: float) -> pd.DataFrame:
    sigma = df["sigma_h"] if "sigma_h" in df else pd.Series(default_sigma, index=df.index)
    table = pd.DataFrame(
        {"lat": df["lat"], "lon": df["lon"], "sigma_h": sigma.fillna(default_sigma)}
    )
    table.index = df["t"].to_numpy(float)
    return table


def _thinned(table: pd.DataFrame, interval: float) -> pd.DataFrame:
    """The first row at or after each multiple of ``interval`` seconds (rows keyed by t)."""
    if not interval > 0 or table.empty:
        return table
    slot = np.floor(table.index.to_numpy(float) / interval + 1e-6)
    return table[np.r_[True, np.diff(slot) > 0]]


def _measurements(
    mission, gate: ChiSquareGate, aid_interval: float
) -> tuple[list[Measurement], dict[str, dict[str, int]]]:
    """The pyins measurements of every aid the mission has (thinned to ``aid_interval``),
    and per stream the rows left out for a missing value (no bottom lock, an empty cell) and
    by the thinning."""
    s = mission.settings
    out: list[Measurement] = []
    missing: dict[str, dict[str, int]] = {}

    def kept(name: str, table: pd.DataFrame, rows: int) -> pd.DataFrame:
        complete = table.dropna()
        thinned = _thinned(complete, aid_interval)
        missing[name] = {
            "missing_value": rows - len(complete),
            "thinned": len(complete) - len(thinned),
        }
        return thinned

    dvl = mission.get("dvl")
    if dvl is not None:
        table = dvl.set_index(dvl["t"].to_numpy(float))[["vx", "vy", "vz"]]
        table = kept("dvl", table, len(dvl))
        out.append(DvlBottomTrack(table, gate, s.dvl.sigma, s.dvl.lever_arm))
    depth = mission.get("depth")
    if depth is not None:
        table = kept("depth", depth.set_index(depth["t"].to_numpy(float))[["depth"]], len(depth))
        out.append(Depth(table, gate, s.depth.sigma, s.datum.height))
    usbl = mission.get("usbl")
    if usbl is not None:
        out.append(UsblFix(kept("usbl", _fix_table(usbl, s.usbl.sigma_h), len(usbl)), gate))
    gnss = mission.get("gnss")
    if gnss is not None:
        stated = s.gnss.sigma_h
        table = _fix_table(gnss, stated if stated is not None else load_sensor("gnss").sigma_h_m)
        out.append(GnssFix(kept("gnss", table, len(gnss)), gate))
    return out, missing


def run_pyins(
    mission,
    *,
    bias_correlation_time: float = 600.0,
    gate_probability: float = 0.999,
    time_step: float = 1.0,
    aid_interval: float = 1.0,
) -> pd.DataFrame:
    """Run pyins's closed-loop INS filter on a navfusion mission with every aid it has.

    Parameters
    ----------
    mission : navfusion.io.Mission
        The mission (navfusion.io.load_mission). Needs imu and mission.toml [initial].
    bias_correlation_time : float
        Correlation time [s] of the Gauss-Markov gyro and accelerometer biases, whose
        steady-state sigmas are the mission's [imu] bias figures.
    gate_probability : float
        Chi-square probability of every aid's innovation gate.
    time_step : float
        pyins's covariance propagation step [s] (its documentation: at most 1 s).
    aid_interval : float
        At most one row of each aid per ``aid_interval`` seconds (the first at or after each
        multiple), 0 for every row. pyins steps through every aiding epoch in Python with
        pandas objects (about 50 ms of CPU a step here); with the default 1 s the DVL's and
        the depth sensor's rows share epochs, which keeps a one-hour mission to minutes.

    Returns
    -------
    pandas.DataFrame
        t, lat, lon, depth, north, east, down (NED m from mission.settings.datum,
        pymap3d.geodetic2ned), vn, ve, vd, roll, pitch, yaw [deg] and sigma_north,
        sigma_east, sigma_down [m], at every epoch where pyins reports its covariance
        (every ``time_step`` and every measurement). ``attrs["pyins"]`` holds the run time,
        the used, gated, missing-value and thinned rows per stream, each stream's mean NIS
        over its accepted updates and ``innovations``, the gate's record as a dict of arrays
        t, stream, nis, dof, accepted (the columns of navfusion's innovations.csv that
        ``fix_outcomes`` reads).
    """
    started = time.perf_counter()
    s = mission.settings
    if s.initial is None:
        raise MissionError("mission.toml", "the pyins peer needs an [initial] table")
    imu = mission.get("imu")
    if imu is None:
        raise MissionError("imu.csv", "the pyins peer needs an imu stream")
    init = s.initial
    t0 = float(imu["t"].iloc[0]) if init.t is None else float(init.t)
    increments, imu_missing = _imu_increments(imu, t0)
    h0 = s.datum.height
    initial_pva = pd.Series(
        [init.lat, init.lon, h0 - init.depth, *init.velocity, init.roll, init.pitch, init.yaw],
        index=["lat", "lon", "alt", "VN", "VE", "VD", "roll", "pitch", "heading"],
        name=t0,
    )
    figures = s.imu.figures_si()
    gyro_model = GaussMarkovSensor(figures["gyro_bias"], figures["gyro_arw"], bias_correlation_time)
    accel_model = GaussMarkovSensor(
        figures["accel_bias"], figures["accel_vrw"], bias_correlation_time
    )
    gate = ChiSquareGate(gate_probability)
    measurements, missing = _measurements(mission, gate, aid_interval)
    sigma_att = init.sigma_attitude
    with _gated(gate):
        result = pyins.filters.run_feedback_filter(
            initial_pva,
            init.sigma_position,
            init.sigma_velocity,
            max(sigma_att[0], sigma_att[1]),
            sigma_att[2],
            increments,
            gyro_model=gyro_model,
            accel_model=accel_model,
            measurements=measurements,
            time_step=time_step,
            with_altitude=True,
        )
    sd = result.trajectory_sd
    traj = result.trajectory.loc[sd.index]
    traj = traj[~traj.index.duplicated(keep="last")]
    sd = sd[~sd.index.duplicated(keep="last")]
    lat0, lon0 = s.datum.lat, s.datum.lon
    north, east, down = pymap3d.geodetic2ned(
        traj["lat"].to_numpy(), traj["lon"].to_numpy(), traj["alt"].to_numpy(), lat0, lon0, h0
    )
    yaw = wrap_degrees(traj["heading"].to_numpy())
    out = pd.DataFrame(
        {
            "t": traj.index.to_numpy(float),
            "lat": traj["lat"].to_numpy(),
            "lon": traj["lon"].to_numpy(),
            "depth": h0 - traj["alt"].to_numpy(),
            "north": north,
            "east": east,
            "down": down,
            "vn": traj["VN"].to_numpy(),
            "ve": traj["VE"].to_numpy(),
            "vd": traj["VD"].to_numpy(),
            "roll": traj["roll"].to_numpy(),
            "pitch": traj["pitch"].to_numpy(),
            "yaw": yaw,
            "sigma_north": sd["north"].to_numpy(),
            "sigma_east": sd["east"].to_numpy(),
            "sigma_down": sd["down"].to_numpy(),
        },
        columns=SOLUTION_COLUMNS,
    )
    streams = {"imu": {"rows": len(increments), "missing_value": imu_missing}}
    for m in measurements:
        counts = gate.counts.get(m.stream, {"used": 0, "gate": 0})
        nis = [r[2] for r in gate.record if r[1] == m.stream and r[4]]
        streams[m.stream] = {
            **counts,
            **missing[m.stream],
            "mean_nis_accepted": float(np.mean(nis)) if nis else float("nan"),
        }
    out.attrs["pyins"] = {
        "version": importlib.metadata.version("python-ins"),
        "run_time_s": time.perf_counter() - started,
        "bias_correlation_time_s": bias_correlation_time,
        "gate_probability": gate_probability,
        "streams": streams,
        "innovations": {
            key: np.array([r[i] for r in gate.record])
            for i, key in enumerate(["t", "stream", "nis", "dof", "accepted"])
        },
    }
    return out


# ------------------------------------------------------------------ accuracy


def accuracy(solution_df: pd.DataFrame, mission) -> dict:
    """Accuracy of a solution (navfusion's or the peer's) against the mission's truth.

    Parameters
    ----------
    solution_df : pandas.DataFrame
        t, north, east, down, yaw [deg], sigma_north, sigma_east (solution.csv columns).
    mission : navfusion.io.Mission
        A simulated mission (with a truth stream).

    Returns
    -------
    dict
        ``rms_m`` and ``peak_m``: RMS and largest horizontal error over the solution's
        epochs (truth interpolated at them, navfusion.metrics.horizontal_error);
        ``final_pct_dt``: final horizontal error / truth path length x 100
        (navfusion.metrics.drift, docs/mission-format.md "Accuracy figures");
        ``yaw_rms_deg``: RMS of the yaw error wrapped to [-180, 180); ``coverage_3sigma``:
        fraction of epochs with |err_north| <= 3 sigma_north and |err_east| <= 3
        sigma_east; ``epochs``.
    """
    truth = mission.get("truth")
    if truth is None:
        raise MissionError("truth.csv", "accuracy needs a simulated mission's truth stream")
    truth_n = truth_ned(truth, mission_datum(mission))
    err = horizontal_error(solution_df, truth_n)
    e_h = err["err_horizontal"].to_numpy()
    t = solution_df["t"].to_numpy(float)
    unwrapped = truth.assign(yaw=np.rad2deg(np.unwrap(np.deg2rad(truth["yaw"].to_numpy()))))
    yaw_true = interpolate_to(t, unwrapped, ["yaw"])[:, 0]
    yaw_err = wrap_degrees(solution_df["yaw"].to_numpy(float) - yaw_true)
    inside = (
        np.abs(err["err_north"].to_numpy()) <= 3.0 * solution_df["sigma_north"].to_numpy()
    ) & (np.abs(err["err_east"].to_numpy()) <= 3.0 * solution_df["sigma_east"].to_numpy())
    return {
        "rms_m": float(np.sqrt(np.mean(e_h**2))),
        "peak_m": float(e_h.max()),
        "final_pct_dt": drift(solution_df, truth_n)["final_pct_dt"],
        "yaw_rms_deg": float(np.sqrt(np.mean(yaw_err**2))),
        "coverage_3sigma": float(np.mean(inside)),
        "epochs": len(e_h),
    }


def fix_outcomes(innovations, mission, stream: str = "usbl") -> dict:
    """Gate decisions on a simulated mission's position fixes against its outlier labels.

    Parameters
    ----------
    innovations : pandas.DataFrame or dict of arrays
        t, stream, accepted per gated measurement (navfusion's ``Solution.innovations``, or
        ``attrs["pyins"]["innovations"]`` of ``run_pyins``).
    mission : navfusion.io.Mission
        A simulated mission whose ``stream`` table has the simulator's ``outlier`` column
        (1 for a multipath outlier; the estimators never read it).
    stream : str
        The fix stream.

    Returns
    -------
    dict
        ``fixes``, ``outliers``; ``good_refused`` and ``outliers_accepted`` (counts) and
        their fractions ``good_refused_fraction`` (of the good fixes the filter saw) and
        ``outliers_accepted_fraction`` (of the outliers it saw); NaN fractions when none.
        A fix the filter never tested (outside its span) counts in neither.
    """
    fixes = mission.get(stream)
    if fixes is None or "outlier" not in fixes:
        raise MissionError(f"{stream}.csv", "fix_outcomes needs the simulator's outlier column")
    rec = pd.DataFrame({k: np.asarray(innovations[k]) for k in ("t", "stream", "accepted")})
    rec = rec[rec["stream"] == stream]
    outlier = dict(zip(fixes["t"].to_numpy(float), fixes["outlier"].to_numpy() > 0, strict=True))
    bad = np.array([outlier.get(float(t), False) for t in rec["t"]], dtype=bool)
    accepted = rec["accepted"].to_numpy(bool)
    n_good, n_bad = int((~bad).sum()), int(bad.sum())
    good_refused = int((~bad & ~accepted).sum())
    outliers_accepted = int((bad & accepted).sum())
    return {
        "fixes": len(rec),
        "outliers": n_bad,
        "good_refused": good_refused,
        "outliers_accepted": outliers_accepted,
        "good_refused_fraction": good_refused / n_good if n_good else float("nan"),
        "outliers_accepted_fraction": outliers_accepted / n_bad if n_bad else float("nan"),
    }


def navfusion_filter(mission) -> str:
    """navfusion's catalogue filter for the mission's streams: ins-dvl-usbl with USBL fixes,
    else ins-dvl."""
    return "ins-dvl-usbl" if mission.get("usbl") is not None else "ins-dvl"


def navfusion_solution(mission, filter: str | None = None) -> pd.DataFrame:
    """navfusion's forward solution of the mission, with the sigma_north and sigma_east that
    ``accuracy`` reads (solution.csv columns).

    Parameters
    ----------
    mission : navfusion.io.Mission
        The mission.
    filter : str or None
        Catalogue filter; None chooses with ``navfusion_filter``.

    Returns
    -------
    pandas.DataFrame
        solution.csv's table; ``attrs["navfusion"]`` holds the filter name, run time, the
        streams of metrics.json and the gate's record (``Solution.innovations`` as a
        dict of arrays).
    """
    name = filter or navfusion_filter(mission)
    started = time.perf_counter()
    sol = navfusion.process(mission, filter=name)
    df = sol.solution.copy()
    df.attrs["navfusion"] = {
        "filter": name,
        "run_time_s": time.perf_counter() - started,
        "streams": sol.metrics.get("streams", {}),
        "innovations": (
            None
            if sol.innovations is None
            else {k: sol.innovations[k].to_numpy() for k in sol.innovations.columns}
        ),
    }
    return df


# ------------------------------------------------------------------ command line

ROWS = [
    ("horizontal RMS [m]", "rms_m", "{:.2f}"),
    ("horizontal peak [m]", "peak_m", "{:.2f}"),
    ("final drift [%DT]", "final_pct_dt", "{:.3f}"),
    ("yaw RMS [deg]", "yaw_rms_deg", "{:.3f}"),
    ("3-sigma coverage", "coverage_3sigma", "{:.3f}"),
    ("epochs", "epochs", "{:d}"),
]


AIDS = ("dvl", "depth", "usbl", "gnss")


def _refused_line(streams: dict, innovations: dict | None, peer: bool) -> str:
    parts = []
    for name, s in streams.items():
        if name not in AIDS:
            continue
        used, gated = (
            (s["used"], s["gate"])
            if peer
            else (s.get("used", 0), s.get("refused", {}).get("gate", 0))
        )
        text = f"{name} {used} used / {gated} gated"
        if innovations is not None:
            mine = (np.asarray(innovations["stream"]) == name) & np.asarray(
                innovations["accepted"], dtype=bool
            )
            if mine.any():
                mean = float(np.mean(np.asarray(innovations["nis"], dtype=float)[mine]))
                text += f" (mean NIS {mean:.2f})"
        parts.append(text)
    return "; ".join(parts)


def main(argv: list[str] | None = None) -> int:
    """Print pyins's and navfusion's accuracy on one mission side by side."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mission", type=Path, help="navfusion mission folder (with truth)")
    parser.add_argument("--bias-correlation-time", type=float, default=600.0, metavar="S")
    parser.add_argument("--gate-probability", type=float, default=0.999, metavar="P")
    parser.add_argument("--filter", default=None, help="navfusion filter (default: by streams)")
    parser.add_argument("--out", type=Path, default=None, help="write pyins's solution here")
    args = parser.parse_args(argv)
    try:
        mission = load_mission(args.mission)
        peer = run_pyins(
            mission,
            bias_correlation_time=args.bias_correlation_time,
            gate_probability=args.gate_probability,
        )
        ours = navfusion_solution(mission, args.filter)
        figures = {"pyins": accuracy(peer, mission), "navfusion": accuracy(ours, mission)}
    except MissionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.out is not None:
        peer.to_csv(args.out, index=False)
    meta_p, meta_n = peer.attrs["pyins"], ours.attrs["navfusion"]
    label_p = f"pyins {meta_p['version']}"
    label_n = f"navfusion {meta_n['filter']}"
    width = max(len(label_p), len(label_n), 10)
    print(f"mission: {args.mission}")
    print(f"{'':22s}  {label_p:>{width}s}  {label_n:>{width}s}")
    for label, key, fmt in ROWS:
        a, b = fmt.format(figures["pyins"][key]), fmt.format(figures["navfusion"][key])
        print(f"{label:22s}  {a:>{width}s}  {b:>{width}s}")
    run_p, run_n = f"{meta_p['run_time_s']:.1f}", f"{meta_n['run_time_s']:.1f}"
    print(f"{'run time [s]':22s}  {run_p:>{width}s}  {run_n:>{width}s}")
    aids_p = _refused_line(meta_p["streams"], meta_p["innovations"], True)
    print(
        f"pyins: Gauss-Markov biases tau {meta_p['bias_correlation_time_s']:g} s, "
        f"gate p {meta_p['gate_probability']:g}; {aids_p}"
    )
    print(f"navfusion: {_refused_line(meta_n['streams'], meta_n['innovations'], False)}")
    usbl = mission.get("usbl")
    if usbl is not None and "outlier" in usbl and meta_n["innovations"] is not None:
        for label, record in (
            ("pyins", meta_p["innovations"]),
            ("navfusion", meta_n["innovations"]),
        ):
            f = fix_outcomes(record, mission)
            print(
                f"{label} usbl: {f['good_refused']} of {f['fixes'] - f['outliers']} good fixes "
                f"refused, {f['outliers_accepted']} of {f['outliers']} outliers accepted"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
