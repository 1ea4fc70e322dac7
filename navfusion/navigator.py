"""``navfusion.Navigator``: the forward filter fed one sample at a time (docs/navigator.md).

On board, from a ROS node or a UDP NMEA stream, measurements arrive as they are made and
after the IMU has moved on. The Navigator keeps the IMU rows in a buffer and advances the
filter only up to a fusion-time horizon, the newest IMU time less ``delay`` seconds (the
delayed-fusion horizon of PX4-ECL); an aid sample valid before the horizon, which the
filter may already stand past, is refused ``late``. Up to the horizon it lays the covariance epochs
exactly as navfusion.filter.forward.Schedule.build lays them for a whole mission (every
measurement's row, every covariance-interval and output tick counted from the start) and
runs the same compiled forward pass over them (ForwardPass resumed from its
FilterMemory, navfusion.filter.loop.fuse), so rows fed in time order give the batch
forward solution.

What needs the whole mission is off: the coarse heading search, ``fit_to_mission``
(pass a configuration already fitted), the aids derived from a vehicle model
(model_velocity, wvam, observer: refused), restarts after an IMU clock gap (a gap
raises MissionError), the smoother, the model-integrity rerun and the repeat from the
learnt noise scales (pipeline._from_learned_scales); the filter starts
from mission.toml [initial] and the current's correlation time reads no navlog.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from navfusion.aiding import REGISTRY, BuildContext
from navfusion.aiding.base import ITEM_WIDTH, PARAMS_WIDTH, Aid
from navfusion.errors import MissionError
from navfusion.filter.config import FilterConfig, load_filter
from navfusion.filter.forward import TICK_TOLERANCE, FilterMemory, ForwardPass, Schedule
from navfusion.filter.gating import Gate, StreamAccount
from navfusion.filter.health import GAP_INTERVALS, CovarianceMonitor
from navfusion.filter.initialization import from_initial
from navfusion.filter.loop import USED
from navfusion.filter.mission_fit import without_unobserved_water
from navfusion.filter.noise import ProcessModel
from navfusion.io import Mission
from navfusion.io.mission import MISSING_TEXT, check_table
from navfusion.io.settings import MissionSettings, load_settings, validate_settings
from navfusion.io.streams import STREAMS
from navfusion.metrics import NOT_READ
from navfusion.rotation import quat_to_euler_rows, wrap_degrees
from navfusion.solution import VELOCITY_STREAMS, coasting_flags, output_interval, solution_frame
from navfusion.states import grid_args, vehicle_current

DEFAULT_DELAY_S = 1.0  # s the horizon trails the newest IMU sample (a USBL fix's latency)
GAP_MEDIAN_INTERVALS = 50  # IMU intervals whose median the gap rule (GAP_INTERVALS) reads
WHERE = "navigator"  # the "file" a MissionError of a fed sample names
IMU_GYRO = ("gyro_x", "gyro_y", "gyro_z")
IMU_ACCEL = ("accel_x", "accel_y", "accel_z")


@dataclass(frozen=True)
class NavState:
    """The filter at its latest committed epoch (``Navigator.state``).

    ``t`` [s]; ``lat``, ``lon`` [deg], ``depth`` [m, positive down from the datum];
    ``v_n`` (3,) velocity NED [m/s]; ``roll``, ``pitch``, ``yaw`` [deg], yaw in
    [-180, 180); one-sigmas ``sigma_position`` (N, E, D m), ``sigma_velocity`` (NED m/s),
    ``sigma_attitude`` (about N, E, D, deg); ``streams``: per stream rows, used,
    refused (reason -> count; ``late`` among them), outside_span and pending (received,
    not yet behind the horizon).
    """

    t: float
    lat: float
    lon: float
    depth: float
    v_n: np.ndarray
    roll: float
    pitch: float
    yaw: float
    sigma_position: np.ndarray
    sigma_velocity: np.ndarray
    sigma_attitude: np.ndarray
    streams: dict = field(repr=False)


class _Ticks:
    """The ticks t0 + j * interval of navfusion.filter.forward.interval_ticks, taken in
    order: the same floating-point values (numpy's arange, whatever its stop)."""

    def __init__(self, t0: float, interval: float):
        self.t0, self.interval, self.next = t0, interval, 0
        self.times = np.arange(t0, t0 + 1024 * interval, interval)

    def rows(self, t: np.ndarray, last: int, final: bool = False) -> np.ndarray:
        """Rows of ``t`` (a window of the IMU record) of the ticks not taken yet whose row
        is at most ``last``: the first row at or just after each tick (``final``: ``last``
        is the record's end, and as in the batch only ticks before it count)."""
        limit = t[last] + TICK_TOLERANCE
        while self.times[-1] <= limit:
            span = self.times[-1] - self.t0
            self.times = np.arange(self.t0, self.t0 + 2 * span + self.interval, self.interval)
        end = int(np.searchsorted(self.times, t[last] if final else limit,
                                  side="left" if final else "right"))  # fmt: skip
        ticks = self.times[self.next : end] - TICK_TOLERANCE
        self.next = max(self.next, end)
        return np.searchsorted(t, ticks, side="left").astype(np.int64)

    def due(self) -> float:
        """The time the next tick becomes one."""
        return float(self.times[self.next] - TICK_TOLERANCE) if self.next < len(self.times) \
            else np.inf  # fmt: skip


def _settings(settings) -> MissionSettings:
    if isinstance(settings, MissionSettings):
        return validate_settings(settings.model_dump(exclude_unset=True), "mission.toml")
    if isinstance(settings, dict):
        return validate_settings(settings, "mission.toml")
    if isinstance(settings, str | Path):
        path = Path(settings)
        return load_settings(path / "mission.toml" if path.is_dir() else path)
    kind = type(settings).__name__
    raise MissionError("mission.toml", "settings must be a MissionSettings, a dict of "
                       f"mission.toml's tables or its path, not {kind}")  # fmt: skip


def _config(filter) -> FilterConfig:
    from navfusion.backends.dvl_ahrs import is_dvl_ahrs

    if not isinstance(filter, FilterConfig) and is_dvl_ahrs(filter):
        raise MissionError(str(filter), "the Navigator runs the inertial filter; dead "
                           "reckoning without an IMU is batch only")  # fmt: skip
    config = filter if isinstance(filter, FilterConfig) else load_filter(filter)
    derived = [name for name in config.aiding.enabled if REGISTRY[name].derived_from]
    if derived:
        raise MissionError(
            f"{config.name or 'filter'}.toml", f"{', '.join(derived)} need the whole mission "
            "(a vehicle model identified over it, a current from its navlog): the Navigator "
            "cannot fuse them; use a filter without them",
            column=f"aiding.{derived[0]}",
        )  # fmt: skip
    return config


def _read_only(a: np.ndarray) -> np.ndarray:
    view = a.view()
    view.flags.writeable = False
    return view


class Navigator:
    """The closed-loop error-state EKF of ``navfusion.process``, fed sample by sample.

    Parameters
    ----------
    filter : str, Path or FilterConfig
        A catalogue name, a TOML path or a parsed filter, as ``navfusion.process`` takes.
        No aid derived from the vehicle model (model_velocity, wvam, observer), and no
        ``dvl-ahrs``. Its current profile is used as given (``fit_to_mission`` needs
        the mission), and its current states and adcp aid are dropped where mission.toml
        has no [adcp] table (``without_unobserved_water``).
    settings : MissionSettings, dict or path
        What mission.toml holds (its path, its folder or its tables as a dict); it
        must have an [initial] table, the state the filter starts from.
    delay : float
        Seconds the fusion horizon trails the newest IMU sample: an aid sample may arrive
        up to this long after its time of validity and still be fused in order; one
        valid before the horizon is refused ``late``.
    step : float
        Seconds the horizon moves before ``imu`` runs the filter over the epochs it
        passed (0: at every epoch). A longer step runs the compiled pass over more epochs
        at once, for less Python per sample; ``state``, ``accounting`` and ``solution``
        first run it up to the horizon, so what they report does not lag.
    rate_hz : float, optional
        Output rate of ``solution`` [Hz]; None: every epoch with a used aiding update,
        and at least 1 Hz (as ``navfusion.process``).
    debug : bool
        Check the covariance for symmetry and definiteness after every step.

    Attributes
    ----------
    config : FilterConfig
        The filter configuration it runs.
    settings : MissionSettings
        The validated mission.toml settings.
    horizon : float
        The fusion horizon [s]: the newest IMU time less ``delay`` (-inf before any).
    streams : list of str
        The streams the filter fuses, in its configuration's order.
    reacquisitions : collections.Counter
        Per stream, the re-acquisitions of its gate so far (metrics.json's
        ``events.reacquisitions``).
    """

    def __init__(self, filter, settings, delay: float = DEFAULT_DELAY_S, step: float = 0.0,
                 rate_hz: float | None = None, debug: bool = False):  # fmt: skip
        for name, value in (("delay", delay), ("step", step)):
            if not (isinstance(value, int | float) and np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a number of seconds >= 0, not {value!r}")
        self.settings = _settings(settings)
        # ins-dvl's water states are for an ADCP: without one declared they would be
        # observed by nothing, and cost every propagation
        adcp_declared = "adcp" in self.settings.model_fields_set
        self.config = without_unobserved_water(_config(filter), adcp_declared)
        if self.settings.initial is None:
            raise MissionError("mission.toml", "the Navigator starts from mission.toml "
                               "[initial] (lat, lon, depth, yaw ...): add it",
                               column="initial")  # fmt: skip
        self.delay, self.step = float(delay), float(step)
        self._mission = Mission(self.settings, {}, None)  # what the aid builders read
        self._layout = self.config.layout()
        self._model = ProcessModel.for_mission(self.settings, self.config, self._layout, None)
        self.streams = list(self.config.aiding.enabled)
        self._gates = []
        for name in self.streams:
            g = getattr(self.config.aiding, name).gate
            # (the gate's own dof is not what the pass reads: that is each row's, row_dof;
            # an ADCP aid sets its dof per ensemble, 3 per bin)
            self._gates.append(Gate(g.probability, REGISTRY[name].aid.dof or 3,
                                    g.reacquire_after, g.reacquire_outage, g.adapt_step,
                                    g.soft_limit))  # fmt: skip
        self._grid = grid_args(self.config.profile_grid())
        self._monitor = CovarianceMonitor(self._layout.names, debug)
        self._output_interval = output_interval(rate_hz)
        self._updates_out = rate_hz is None
        self._accounts = {"imu": StreamAccount(0)}
        self._accounts.update({name: StreamAccount(0) for name in self.streams})
        # per fused stream the samples not yet behind the horizon: (t, column -> values)
        self._pending: dict[str, list[tuple[float, dict]]] = {name: [] for name in self.streams}
        self._pending_t: list[float] = []
        self._flushed = False
        self._t: list[float] = []  # IMU rows from the last committed epoch on
        self._imu: list[np.ndarray] = []
        self._held = None  # the last whole IMU sample, for a row with a missing value
        self._memory = self._init = self._ticks = None
        self._t_start = self._t_filter = None
        self.horizon = -np.inf  # newest IMU time - delay: aid samples before it are late
        self._committed = -np.inf  # the horizon of the last step that ran the filter
        self._last_imu_t = None
        self._first_dt: list[float] = []  # the first intervals, for the gap rule
        self._median_dt = None
        self._out: list[tuple] = []  # per window: t, x_nav, variances, nominal states
        self._t_velocity: list[np.ndarray] = []  # times of the used velocity samples
        self.reacquisitions = Counter()

    # ------------------------------------------------------------------ input

    def imu(self, t: float, gyro, accel) -> None:
        """Feed one IMU sample; the filter advances when the horizon passes an epoch.

        Parameters
        ----------
        t : float
            Time of the sample [s], later than the previous one.
        gyro : array_like
            (3,) angular rate [rad/s], body FRD, the mean over the interval ending at t.
        accel : array_like
            (3,) specific force [m/s^2], body FRD, the mean over the same interval.
        """
        acc = self._accounts["imu"]
        row = acc.rows + 1
        t = self._number(t, "imu", row, "t")
        self._open()
        values = np.concatenate([self._triple(gyro, IMU_GYRO, row),
                                 self._triple(accel, IMU_ACCEL, row)])  # fmt: skip
        if not np.isfinite(t):
            raise MissionError(f"{WHERE}/imu", f"t is not finite ({t!r})", row=row, column="t")
        previous = self._last_imu_t
        if previous is not None and not t > previous:
            raise MissionError(f"{WHERE}/imu", f"t not increasing: {t!r} after {previous!r}",
                               row=row, column="t")  # fmt: skip
        if self._memory is not None:
            self._check_gap(t, row)
        acc.rows = row
        self._last_imu_t = t
        ini_t = self.settings.initial.t
        if self._memory is None and ini_t is not None and t < ini_t:
            acc.outside_span += 1  # before the start of [initial]
            return
        if not np.isfinite(values).all():
            acc.refuse("missing_value")
            if self._held is None:  # nothing to hold yet: the start waits for a whole one
                return
            values = self._held
        else:
            acc.used += 1
            self._held = values
        if self._memory is None:
            self._start(t, values)
        self._t.append(t)
        self._imu.append(values)
        self.horizon = t - self.delay
        if self.horizon >= max(self._due(), self._committed + self.step):
            self._fuse_to(self.horizon)

    def aid(self, stream: str, t: float, values) -> None:
        """Feed one aid sample (one ADCP ensemble: its bins as sequences).

        Parameters
        ----------
        stream : str
            A stream of the mission format ("dvl", "depth", "usbl", "gnss", "adcp",
            "attitude"; another stream is counted ``not_fused``).
        t : float
            Its time of validity [s] (a USBL fix's ping time, not its arrival).
        values : mapping
            Column name -> value, the columns of the stream's file (docs/mission-format.md:
            dvl vx, vy, vz [m/s]; usbl lat, lon [deg], sigma_h [m]; ...); NaN or None for an
            empty cell. For adcp, direction, bin, range, vx, vy, vz as sequences, one per bin.
        """
        if stream not in STREAMS or stream == "imu":
            known = ", ".join(s for s in STREAMS if s != "imu")
            raise MissionError(f"{WHERE}/{stream}", f"not an aiding stream of the mission "
                               f"format ({known})")  # fmt: skip
        if stream in NOT_READ:
            return
        self._open()
        acc = self._accounts.setdefault(stream, StreamAccount(0))
        if STREAMS[stream].key == ("t",):
            t, columns = self._sample(stream, t, values, acc.rows + 1)
        else:
            t, columns = self._ensemble(stream, t, values, acc.rows)
        rows = len(columns["t"])
        acc.rows += rows
        if stream not in self._pending:
            acc.refuse("not_fused", rows)
        elif self._t_start is not None and t < self._t_start:
            acc.outside_span += rows
        elif t < self.horizon:
            acc.refuse("late", rows)  # the filter may already stand past its time
        else:
            self._pending[stream].append((t, columns))
            self._pending_t.append(t)

    def flush(self) -> None:
        """End the stream: fuse everything up to the last IMU sample, which becomes an
        epoch as the batch's last row does; samples valid after it are counted
        ``outside_span`` (as the batch counts them), and the Navigator takes no more."""
        self._open()
        if self._t:
            self._fuse_to(self._t[-1], final=True)
        for name, samples in self._pending.items():
            self._accounts[name].outside_span += sum(len(c["t"]) for _, c in samples)
            samples.clear()
        self._pending_t = []
        self._flushed = True

    def _open(self) -> None:
        if self._flushed:
            raise ValueError("the Navigator was flushed (the end of its stream): start another")

    # ------------------------------------------------------------------ output

    def state(self) -> NavState:
        """The filter at its latest committed epoch (the horizon's last epoch).

        Returns
        -------
        NavState
            Position, velocity, attitude, their one-sigmas and the per-stream counts.
        """
        if self._memory is None:
            raise ValueError("no IMU sample at or after the start ([initial] t) yet")
        self._catch_up()
        x, P = self._memory.x_nav, self._memory.P
        roll, pitch, yaw = np.degrees(quat_to_euler_rows(x[None, 6:10])[0])
        sigma = np.sqrt(np.diag(P)[:9])
        return NavState(
            t=float(self._t_filter), lat=float(np.degrees(x[0])), lon=float(np.degrees(x[1])),
            depth=float(self.settings.datum.height - x[2]), v_n=x[3:6].copy(),
            roll=float(roll), pitch=float(pitch), yaw=float(wrap_degrees(yaw)),
            sigma_position=sigma[:3], sigma_velocity=sigma[3:6],
            sigma_attitude=np.degrees(sigma[6:9]), streams=self.accounting(),
        )  # fmt: skip

    def accounting(self) -> dict:
        """Per stream what became of its rows so far: metrics.json's ``streams`` entries
        plus ``pending`` (received, not yet behind the horizon).

        Returns
        -------
        dict
            Stream -> rows, used, refused (reason -> count), outside_span, pending.
        """
        self._catch_up()
        out = {}
        for name, acc in self._accounts.items():
            pending = sum(len(c["t"]) for _, c in self._pending.get(name, ()))
            out[name] = {**acc.as_dict(), "pending": pending}
        return out

    def solution(self) -> pd.DataFrame:
        """The forward solution at the output epochs committed so far.

        Returns
        -------
        pandas.DataFrame
            The columns of the batch forward solution (solution.csv; the current's when
            the filter estimates one), ``coasting`` included.
        """
        self._catch_up()
        n = self._layout.n
        parts = list(zip(*self._out, strict=True)) if self._out else [[np.empty(0)],
                 [np.empty((0, 10))], [np.empty((0, n))], [np.empty((0, n))]]  # fmt: skip
        t, x, var, nominal = (np.concatenate(p) for p in parts)
        datum = self.settings.datum
        current = sigma_current = None
        if self._layout.has_current:
            current, sigma_current = vehicle_current(
                self._layout, self.config.profile_grid(), nominal, var, datum.height - x[:, 2]
            )
        table = solution_frame(t, x, np.sqrt(var[:, :3]), (datum.lat, datum.lon, datum.height),
                               current, sigma_current)  # fmt: skip
        used = np.concatenate(self._t_velocity) if self._t_velocity else np.empty(0)
        table["coasting"] = coasting_flags(t, used)
        return table

    # ------------------------------------------------------------------ inside

    def _number(self, value, stream: str, row: int, column: str) -> float:
        try:
            return float(value)
        except (TypeError, ValueError):
            raise MissionError(f"{WHERE}/{stream}", f"not a number: {value!r}", row=row,
                               column=column) from None  # fmt: skip

    def _triple(self, values, columns, row: int) -> np.ndarray:
        try:
            out = np.asarray(values, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise MissionError(f"{WHERE}/imu", f"not three numbers: {values!r}", row=row,
                               column=columns[0]) from None  # fmt: skip
        if out.shape != (3,):
            raise MissionError(f"{WHERE}/imu", f"{out.size} values, not 3 ({', '.join(columns)})",
                               row=row, column=columns[0])  # fmt: skip
        return out

    def _sample(self, stream: str, t, values, row: int) -> tuple[float, dict]:
        """One row of a stream keyed by t: (t, column -> (1,) float array), checked as the
        mission reader checks a row (navfusion.io.mission: a required column missing, a
        cell that is not a number, t missing or not finite; None or "" is an empty cell)."""
        where = f"{WHERE}/{stream}"
        if not hasattr(values, "keys"):
            raise MissionError(where, f"values must map column names to values, not "
                               f"{type(values).__name__}", row=row)  # fmt: skip
        schema = STREAMS[stream]
        for name in schema.required[1:]:
            if name not in values:
                raise MissionError(where, "required column missing", row=row, column=name)
        columns = {"t": self._cell(t, where, row, "t")}
        if not np.isfinite(columns["t"][0]):
            message = "t is missing (every row needs a finite t)" if np.isnan(columns["t"][0]) \
                else f"t is not finite ({columns['t'][0]!r})"  # fmt: skip
            raise MissionError(where, message, row=row, column="t")
        for name in schema.numeric[1:]:
            if name in values:
                columns[name] = self._cell(values[name], where, row, name)
        return float(columns["t"][0]), columns

    @staticmethod
    def _cell(value, where: str, row: int, column: str) -> np.ndarray:
        if value is None or (isinstance(value, str) and value.strip() in MISSING_TEXT):
            return np.full(1, np.nan)
        try:
            return np.full(1, float(value))
        except (TypeError, ValueError):
            raise MissionError(where, f"not a number: {value!r}", row=row,
                               column=column) from None  # fmt: skip

    def _ensemble(self, stream: str, t, values, rows_before: int) -> tuple[float, dict]:
        """An ADCP ensemble (its bins as sequences) as the stream's rows, checked by the
        mission reader's own functions; (t, column -> array)."""
        where = f"{WHERE}/{stream}"
        if not hasattr(values, "keys"):
            raise MissionError(where, f"values must map column names to values, not "
                               f"{type(values).__name__}", row=rows_before + 1)  # fmt: skip
        columns = {c: np.atleast_1d(np.asarray(v, dtype=object)) for c, v in values.items()}
        size = max((len(v) for v in columns.values()), default=1)
        columns = {"t": np.full(size, t, dtype=object), **columns}
        try:
            frame = pd.DataFrame(columns).infer_objects()
            for name in STREAMS[stream].numeric:  # None is an empty cell
                if name in frame and frame[name].dtype == object:
                    frame[name] = frame[name].where(frame[name].notna(), np.nan)
            table = pa.Table.from_pandas(frame, preserve_index=False)
        except (pa.ArrowException, TypeError, ValueError) as exc:
            raise MissionError(where, f"not a table of numbers and text: {exc}",
                               row=rows_before + 1) from None  # fmt: skip
        try:
            frame = check_table(table, stream, where)
        except MissionError as exc:
            row = rows_before + (exc.row or 1)
            raise MissionError(where, exc.message, row=row, column=exc.column) from None
        return float(frame["t"].iloc[0]), {c: frame[c].to_numpy() for c in frame.columns}

    def _start(self, t: float, values: np.ndarray) -> None:
        """The filter at its first IMU sample: [initial], biases zero (FilterMemory.start)."""
        self._init = from_initial(self._mission, np.array([t]))
        self._memory = FilterMemory.start(self._init, self._model, values[None, :3])
        self._t_start = self._t_filter = t
        self._ticks = [_Ticks(t, self.config.covariance_interval),
                       _Ticks(t, self._output_interval)]  # fmt: skip
        for name, samples in self._pending.items():  # received before the start
            early = [c for t_s, c in samples if t_s < t]
            self._accounts[name].outside_span += sum(len(c["t"]) for c in early)
            samples[:] = [(t_s, c) for t_s, c in samples if t_s >= t]
        self._pending_t = [t_s for samples in self._pending.values() for t_s, _ in samples]

    def _check_gap(self, t: float, row: int) -> None:
        """An IMU clock gap (navfusion.filter.health.imu_gaps' rule on the median of the
        first GAP_MEDIAN_INTERVALS intervals) raises: the Navigator does not restart."""
        if self._median_dt is None:
            self._first_dt.append(t - self._t[-1])
            if len(self._first_dt) >= GAP_MEDIAN_INTERVALS:
                self._median_dt = float(np.median(self._first_dt))
            return
        if t - self._t[-1] > GAP_INTERVALS * self._median_dt:
            raise MissionError(
                f"{WHERE}/imu", f"an IMU clock gap of {t - self._t[-1]:.3f} s after "
                f"t = {self._t[-1]!r}: the Navigator does not restart across gaps; start a new "
                "one from the last state() (navfusion.process restarts in the batch)",
                row=row, column="t",
            )  # fmt: skip

    def _catch_up(self) -> None:
        """Run the filter over every epoch the horizon has passed (``step`` may have let
        some wait)."""
        if not self._flushed and self.horizon >= self._due():
            self._fuse_to(self.horizon)

    def _due(self) -> float:
        """The earliest horizon at which an epoch may be committed."""
        if self._ticks is None:
            return np.inf
        return min(min(self._pending_t, default=np.inf), *(c.due() for c in self._ticks))

    def _fuse_to(self, horizon: float, final: bool = False) -> None:
        """Commit every epoch whose next IMU row lies at or before ``horizon`` (``final``:
        every row, the last one an epoch) and run the forward pass over them (one
        ForwardPass resumed from the carried FilterMemory)."""
        t_buf = np.asarray(self._t)
        K = len(t_buf) - 1 if final else int(np.searchsorted(t_buf, horizon, side="right")) - 1
        if K < 1:
            return
        # every measurement before ``closed`` lies at a committed row
        closed = float(np.nextafter(t_buf[K], np.inf)) if final else float(t_buf[K])
        last_row = K if final else K - 1
        tick_rows, out_rows = (c.rows(t_buf, last_row, final) for c in self._ticks)
        window = {name: [c for t_s, c in samples if t_s < closed]
                  for name, samples in self._pending.items()}  # fmt: skip
        if not (final or tick_rows.size or out_rows.size or any(window.values())):
            self._committed = horizon
            return
        aids = [self._aid(name, samples) for name, samples in window.items()]
        accounts = {name: StreamAccount(sum(len(c["t"]) for c in samples))
                    for name, samples in window.items()}  # fmt: skip
        t_w = _read_only(t_buf[: K + 1])
        # the layout of pipeline.imu_arrays' blocks: one compiled specialization for both
        block = _read_only(np.asfortranarray(np.array(self._imu[: K + 1])))
        queue = Schedule.queue(t_w, 0, np.empty(0, np.int64), aids, accounts)
        k = np.searchsorted(t_w, queue[:, 0], side="right") - 1
        ends = [0, K] if final else [0]  # the batch's first and last rows are epochs
        epoch_index = np.unique(np.r_[ends, k, tick_rows, out_rows]).astype(np.int64)
        output = np.isin(epoch_index, out_rows)
        schedule = Schedule.of_queue(queue, k, epoch_index, output, np.empty(0, np.int64))
        fwd = ForwardPass(t_w, block[:, :3], block[:, 3:], self._init, self._model,
                          self._layout.n, schedule, False, self._monitor, None,
                          self.config.imu.adapt_step, self._memory)  # fmt: skip
        self.reacquisitions.update(fwd.run(aids, self._gates, accounts, False, self._grid))
        for name, acc in accounts.items():
            total = self._accounts[name]
            total.used += acc.used
            total.refused.update(acc.refused)
            total.outside_span += acc.outside_span
        shown = output | fwd.updated if self._updates_out else output
        e = np.flatnonzero(shown)
        self._out.append((t_w[epoch_index[e]], fwd.X_e[e].copy(), fwd.variances[e].copy(),
                          fwd.nominal_store[e].copy()))  # fmt: skip
        velocity = np.isin(schedule.aid, [a for a, s in enumerate(self.streams)
                                          if s in VELOCITY_STREAMS])  # fmt: skip
        self._t_velocity.append(schedule.t[velocity & (fwd.code == USED)])
        last = int(epoch_index[-1])
        self._t_filter = float(t_w[last])
        del self._t[:last], self._imu[:last]
        for samples in self._pending.values():
            samples[:] = [(t_s, c) for t_s, c in samples if t_s >= closed]
        self._pending_t = [t for t in self._pending_t if t >= closed]
        self._committed = horizon

    def _aid(self, name: str, samples: list[dict]) -> Aid:
        """The stream's aid over the window's samples, in time order as a mission's file
        holds them (an empty one without any)."""
        if samples:
            names = dict.fromkeys(c for columns in samples for c in columns)
            table = {c: np.concatenate([columns.get(c, np.full(len(columns["t"]), np.nan))
                                        for columns in samples]) for c in names}  # fmt: skip
            order = np.argsort(table["t"], kind="stable")
            if STREAMS[name].text:  # the ADCP's direction column
                df = pd.DataFrame({c: v[order] for c, v in table.items()})
            else:  # one float block: a tenth of the cost of a frame from a dict
                block = np.column_stack([table[c][order] for c in names])
                df = pd.DataFrame(block, columns=pd.Index(list(names), dtype=object))
            window = replace(self._mission, streams={name: df})
            context = BuildContext(self._layout, self.config.profile_grid())
            return REGISTRY[name].build(window, getattr(self.config.aiding, name), context)
        empty = Aid(np.empty(0), np.empty((0, 1)), self._layout)
        empty.stream = name
        # pack's arrays without a row (its reshape cannot infer the width of none)
        empty.items, empty.params = np.zeros((0, ITEM_WIDTH)), np.zeros(PARAMS_WIDTH)
        empty.spans = np.zeros((0, 2), np.int64)
        return empty


__all__ = ["DEFAULT_DELAY_S", "NavState", "Navigator"]
