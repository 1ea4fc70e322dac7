"""The forward pass: covariance epochs, the time-ordered measurement queue, the updates.

The filter stands on a grid of covariance epochs (IMU rows): every row at which a
measurement is valid, every row that starts a new covariance interval, every output tick.
Between epochs the strapdown and the covariance propagation run compiled
(navfusion.filter.loop.advance), and so does the fusion (navfusion.filter.loop.fuse). At
an epoch the aids' measurements are processed one by one strictly in order of their
time of validity: post-processing has every sample, so
sorting the queue by ``t`` is legitimate, and a late-arriving USBL fix is fused at its
ping time, never at its arrival. A measurement valid between IMU rows k and k+1 is taken
at row k with its prediction extrapolated over t - t_k (less than one IMU interval).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2

from navfusion.aiding.base import ITEM_WIDTH, PARAMS_WIDTH, REASONS
from navfusion.filter.covariance_log import store_epoch, transition_width
from navfusion.filter.gating import agreement_needed, gate_states, innovations_frame
from navfusion.filter.health import (
    PROBLEMS,
    CovarianceError,
    CovarianceMonitor,
    imu_gaps,
    in_imu_gap,
    restart_covariance,
)
from navfusion.filter.initialization import InitialState
from navfusion.filter.loop import (
    GATED,
    INCONSISTENT,
    NOT_RUN,
    PROPAGATION,
    RUN_DOF,
    RUN_MAX,
    USED,
    EpochLog,
    GateMemory,
    GateSettings,
    ImuSamples,
    KalmanState,
    MeasurementQueue,
    Outcomes,
    PackedAids,
    advance,
    fuse,
)
from navfusion.filter.noise import ProcessModel
from navfusion.states import BG

PROGRESS_MIN_GROUPS = 1000  # runs shorter than this finish before a bar is worth drawing
CHUNK_GROUPS = 5000  # groups per compiled call: the progress bar moves between calls


# The smoother rebuilds each transition (Phi, Qd) between its epochs unless the forward
# pass kept it; it keeps them when they fit in this many MB (2.8 kB per smoother epoch
# with 32 states: an hour of `full` needs 63 MB, four hours 243 MB, which a long mission
# saves by rebuilding them, about 15 us per smoother epoch; 0 keeps none, and the cost
# per hour is then the same at every length)
TRANSITION_STORE_MB = 128.0
# Smoother epochs between the covariance log's checkpoints: the RTS pass replays the
# posterior covariances between two of them into a buffer of this many n x n matrices
CHECKPOINT_EVERY = 64
TICK_TOLERANCE = 1e-6  # s: t[k0] + j * interval computed in floating point misses rows by ulps


def interval_ticks(t: np.ndarray, k0: int, interval: float) -> np.ndarray:
    """IMU rows at or just after t[k0] + j * interval, up to the end.

    A row within TICK_TOLERANCE before the tick counts as on it: without the tolerance a
    tick at 0.3 s whose row holds 0.30000000000000004 moved to the next row and added an
    epoch beside the DVL's at 0.3 s.
    """
    times = np.arange(t[k0], t[-1], interval) - TICK_TOLERANCE
    return np.minimum(np.searchsorted(t, times, side="left"), len(t) - 1)


@dataclass
class Schedule:
    """Covariance epochs (IMU rows) and the measurement queue sorted by time of validity."""

    epoch_index: np.ndarray  # (E,) IMU row of each epoch
    output: np.ndarray  # (E,) bool: epoch is an output tick
    t: np.ndarray  # (M,) time of validity of each queued measurement
    aid: np.ndarray  # (M,) index of its aid
    row: np.ndarray  # (M,) its row in the aid's stream
    epoch: np.ndarray  # (M,) the epoch it is processed at
    # epochs that start after an IMU clock gap (navfusion.filter.health): restarts
    restarts: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))

    @classmethod
    def build(cls, t_imu, k0, aids, accounts, covariance_interval, output_interval):
        """Queue the usable rows of every aid and lay the epochs.

        Rows with a missing value are refused with the aid's ``missing_reason``
        (``missing_value``; ``no_lock`` for the DVL), rows an aid's ``refused_rows``
        marks with that reason (``navlog_unaided``); rows before the initial
        epoch or after the last IMU sample are counted ``outside_span``; rows valid inside
        an IMU clock gap are refused ``imu_gap``.
        """
        gaps = imu_gaps(t_imu)
        gaps = gaps[gaps > k0]
        queue = cls.queue(t_imu, k0, gaps, aids, accounts)
        k = np.searchsorted(t_imu, queue[:, 0], side="right") - 1
        out_ticks = interval_ticks(t_imu, k0, output_interval)
        epoch_index = np.unique(
            np.concatenate(
                [
                    [k0, len(t_imu) - 1],
                    k,
                    interval_ticks(t_imu, k0, covariance_interval),
                    out_ticks,
                    gaps - 1,
                    gaps,
                ]
            )
        ).astype(np.int64)
        output = np.zeros(len(epoch_index), bool)
        output[np.searchsorted(epoch_index, out_ticks)] = True
        return cls.of_queue(queue, k, epoch_index, output, np.searchsorted(epoch_index, gaps))

    @classmethod
    def of_queue(cls, queue, k, epoch_index, output, restarts) -> Schedule:
        """The schedule of a sorted queue (rows t, aid, row) whose measurements lie at the
        IMU rows ``k``, each of them one of the epochs ``epoch_index``."""
        return cls(
            epoch_index,
            output,
            # contiguous whatever the queue's length: one compiled specialization of fuse
            np.ascontiguousarray(queue[:, 0]),
            queue[:, 1].astype(np.int64),
            queue[:, 2].astype(np.int64),
            np.searchsorted(epoch_index, k).astype(np.int64),
            np.asarray(restarts, np.int64),
        )

    @staticmethod
    def queue(t_imu, k0, gaps, aids, accounts) -> np.ndarray:
        """(M, 3) rows (t, aid, row) of every usable aid row, sorted by t then aid; counts
        the refused rows in ``accounts`` (see ``build``; ``gaps`` are imu_gaps' rows)."""
        parts = []
        for a, aid in enumerate(aids):
            if not len(aid.t):  # nothing to count or queue (a Navigator's empty window)
                continue
            acc = accounts[aid.stream]
            inside = (aid.t >= t_imu[k0]) & (aid.t <= t_imu[-1])
            # an aid row may stand for several stream rows (the bins of an ADCP ensemble)
            w = getattr(aid, "samples", np.ones(len(aid.t), np.int64))
            acc.refuse(aid.missing_reason, int(w[aid.missing].sum()))
            for reason, count in getattr(aid, "extra_refusals", {}).items():
                acc.refuse(reason, count)  # stream rows no aid row stands for
            acc.outside_span = int(w[~aid.missing & ~inside].sum())
            usable = ~aid.missing & inside
            for reason, mask in getattr(aid, "refused_rows", {}).items():
                acc.refuse(reason, int(w[mask & usable].sum()))  # known unusable up front
                usable &= ~mask
            rows = np.flatnonzero(usable)
            in_gap = in_imu_gap(t_imu, gaps, aid.t[rows])
            acc.refuse("imu_gap", int(w[rows[in_gap]].sum()))
            rows = rows[~in_gap]
            parts.append(np.column_stack([aid.t[rows], np.full(rows.size, a), rows]))
        queue = np.concatenate(parts) if parts else np.empty((0, 3))
        return queue[np.lexsort((queue[:, 1], queue[:, 0]))]

    def smoother_epochs(self) -> np.ndarray:
        """The epochs the smoother stands on: the first and last, every epoch with a queued
        measurement or an output tick, and both sides of each restart. Nothing is fused
        between two of them, so one composed transition links them exactly and the
        covariance need not be kept at the epochs between."""
        E = len(self.epoch_index)
        return np.unique(np.r_[0, E - 1, self.epoch, np.flatnonzero(self.output),
                               self.restarts - 1, self.restarts]).astype(np.int64)  # fmt: skip

    def group_arrays(self):
        """(epoch, first, end) arrays: each run of queued measurements sharing an epoch."""
        starts = np.flatnonzero(np.r_[True, np.diff(self.epoch) != 0]) if len(self.epoch) else []
        starts = np.asarray(starts, np.int64)
        ends = np.r_[starts[1:], len(self.epoch)].astype(np.int64)
        return self.epoch[starts].astype(np.int64), starts, ends


class SmootherStore:
    """What the RTS pass keeps of the forward covariances, at the smoother epochs ``kept``.

    The covariance log: the posterior P at checkpoints (P_store, packed upper triangles,
    row p_row[j] for smoother epoch j, -1 elsewhere) and, at the other smoother epochs,
    the downdate factors of their updates (U_store rows u_end[j - 1]:u_end[j], one per
    measurement dimension: eskf.downdate_factor), from which the smoother replays
    P(+) = P(-) - sum u u^T after propagating the previous epoch's P(+). A DVL update
    logs 3 rows of n numbers where P takes n (n + 1) / 2. Checkpoints are pinned
    (checkpoint_at) at the first epoch, every CHECKPOINT_EVERY epochs, after each IMU-gap
    restart and after a re-acquisition inflation; an epoch whose downdates would take
    more room than P becomes one too (covariance_log.store_epoch). Both stores are allocated at
    their largest size and filled from the front; the operating system commits memory
    on first write, so only the rows written take memory.
    Within TRANSITION_STORE_MB, T_store (K, covariance_log.transition_width) holds the transition
    from each smoother epoch's predecessor (covariance_log.keep_transition).
    """

    def __init__(self, kept: np.ndarray, n_epochs: int, n: int, restart_epochs: np.ndarray):
        K = len(kept)
        self.kept = kept
        self.slot = np.full(n_epochs, -1, np.int64)
        self.slot[kept] = np.arange(K)
        # next_slot[e]: the row of the first smoother epoch at or after e
        self.next_slot = np.minimum(np.searchsorted(kept, np.arange(n_epochs)),
                                    max(K - 1, 0)).astype(np.int64)  # fmt: skip
        width = transition_width(n)
        fits = width * K * 8 <= TRANSITION_STORE_MB * 2**20
        self.T_store = np.empty((K if fits else 0, width))
        self.P_store = np.empty((K, n * (n + 1) // 2))
        self.p_row = np.full(K, -1, np.int64)
        self.U_store = np.empty((0, n))
        self.u_end = np.zeros(K, np.int64)
        self.checkpoint_at = np.zeros(K, bool)
        self.checkpoint_at[::CHECKPOINT_EVERY] = True
        if K:
            self.checkpoint_at[self.slot[restart_epochs]] = True
        self.cursor = np.zeros(2, np.int64)  # next free rows of U_store and P_store

    def size_log(self, rows: int) -> None:
        """Room for ``rows`` downdate rows (an update of m dimensions logs m rows)."""
        if len(self.kept):
            self.U_store = np.empty((rows, self.U_store.shape[1]))

    def arrays(self) -> tuple:
        """The tuple the compiled code reads, in the order of covariance_log's member indices (SLOT,
        NEXT_SLOT, T_STORE, P_STORE, P_ROW, U_STORE, U_END, CHECKPOINT_AT, CURSOR)."""
        return (self.slot, self.next_slot, self.T_store, self.P_store, self.p_row,
                self.U_store, self.u_end, self.checkpoint_at, self.cursor)  # fmt: skip

    def release(self) -> None:
        """Free the log once the smoother has read it."""
        self.P_store = self.U_store = self.T_store = None


@dataclass
class FilterMemory:
    """What the filter carries from one epoch to the next: the nominal navigation state
    ``x_nav`` (10,) and corrected gyro sample ``omega`` (3,) at the epoch, P, the nominal
    augmented states, the process noise ``q`` with its online IMU scale, and per aid the
    gates' state, refusal runs, noise scales and innovation memory that loop.fuse reads
    and moves (``gates``, made by ForwardPass.run for its aids when None). A ForwardPass
    given one starts from it and leaves it at its last epoch, so consecutive passes over
    consecutive spans of the IMU record filter as one pass over their union does."""

    x_nav: np.ndarray
    omega: np.ndarray
    P: np.ndarray
    nominal: np.ndarray
    q: np.ndarray
    imu_scale: np.ndarray = field(default_factory=lambda: np.ones(1))
    gates: GateMemory | None = None

    @classmethod
    def start(cls, init: InitialState, model: ProcessModel, gyro: np.ndarray) -> FilterMemory:
        """The filter at the initial epoch: biases and augmented states zero, P diagonal."""
        P = np.diag(np.r_[init.sigma, model.sigma0[9:]] ** 2)
        return cls(init.x_nav.copy(), gyro[init.k0].copy(), P, np.zeros(len(P)), model.q.copy())


def _gate_memory(A: int, n: int) -> GateMemory:
    """The per-aid state loop.fuse carries (FilterMemory.gates), before any sample: gate
    states, refusal runs (nu, t, R, dx, count), the sum of corrections, noise scales and
    their sample counts, innovation memory (last whitened innovation, its correlation)."""
    return GateMemory(gate_states(A), np.zeros((A, RUN_MAX, RUN_DOF)), np.zeros((A, RUN_MAX)),
                      np.zeros((A, RUN_MAX, RUN_DOF, RUN_DOF)), np.zeros((A, RUN_MAX, n)),
                      np.zeros(A, np.int64), np.zeros(n), np.ones(A), np.zeros(A, np.int64),
                      np.zeros((A, RUN_DOF)), np.zeros(A))  # fmt: skip


class ForwardPass:
    """Closed-loop ESKF over the IMU record; keeps what outputs and the smoother need.

    After ``run``, per epoch: X_e (E, 10) nominal navigation states (corrected),
    means (E, 6) the interval-mean bias-corrected gyro and accelerometer rates of the
    interval ending there, omega_e (E, 3) the corrected gyro sample, variances (E, n)
    (no rows when smoothing), nominal_store (E, n), corrections (E, n) fed back; when
    smoothing, ``store`` (SmootherStore) the covariance log at the K smoother epochs
    ``kept`` (Schedule.smoother_epochs), ``slot`` mapping an epoch to its row, and the
    transitions the smoother would otherwise rebuild. Nothing is kept per IMU sample.
    ``monitor`` checks P after every propagation span and update (navfusion.filter.health:
    NaN always; symmetry and definiteness, after every epoch, in debug mode);
    ``restart(k, x_held, gap_s, P_held) -> (x_nav, sigma)`` gives the state to restart
    from after an IMU clock gap (navfusion.filter.health.GapRestart). ``memory``
    (FilterMemory) resumes a filter at epoch 0 instead of starting one from ``init``.
    """

    def __init__(self, t, gyro, accel, init: InitialState, model: ProcessModel, n: int,
                 schedule: Schedule, store_covariance: bool,
                 monitor: CovarianceMonitor | None = None,
                 restart=None, imu_step: float = 0.0,
                 memory: FilterMemory | None = None):  # fmt: skip
        E = len(schedule.epoch_index)
        self.memory = memory or FilterMemory.start(init, model, gyro)
        self.monitor = monitor or CovarianceMonitor([f"state_{i}" for i in range(n)])
        self.restart = restart
        self.t, self.gyro, self.accel = t, gyro, accel
        self.model = model
        self.schedule = schedule
        self.X_e = np.empty((E, 10))
        self.X_e[0] = self.memory.x_nav
        self.means = np.zeros((E, 6))
        self.omega_e = np.empty((E, 3))
        self.nominal, self.P = self.memory.nominal, self.memory.P
        self.omega_e[0] = self.memory.omega
        # the smoothed variances replace these when smoothing, but for the position's,
        # which the forward-smoothed consistency check reads (pipeline._consistency)
        self.variances = np.empty((E, 3 if store_covariance else n))
        self.nominal_store = np.empty((E, n))
        # the smoother's covariances, only at its epochs: slot[e] is epoch e's row or -1
        self.kept = schedule.smoother_epochs() if store_covariance else np.empty(0, np.int64)
        self.store = SmootherStore(self.kept, E, n, schedule.restarts)
        self.slot = self.store.slot
        self.corrections = np.zeros((E, n))
        # the online IMU-noise scale (filter.loop.fuse) and the q it gives, and the scale
        # each epoch's propagation ran with (the smoother rebuilds its transitions from it)
        self.imu_scale, self.imu_step = self.memory.imu_scale, float(imu_step)
        self.q = self.memory.q
        self.q_scale_e = np.ones(E)
        self.updated = np.zeros(E, bool)
        self._store(0)

    def _store(self, e: int) -> None:
        store_epoch(e, self.P, self.nominal, self.variances, self.nominal_store,
                    self.store.arrays())  # fmt: skip

    def _advance(self, e0: int, e1: int) -> None:
        """Time update e0 -> e1, restarting after any IMU gap instead of integrating it."""
        for g in self.schedule.restarts[(self.schedule.restarts > e0)
                                        & (self.schedule.restarts <= e1)]:  # fmt: skip
            self._propagate(e0, g - 1)
            self._restart(g)
            e0 = g
        self._propagate(e0, e1)

    def _epoch_log(self) -> EpochLog:
        return EpochLog(self.X_e, self.means, self.omega_e, self.schedule.epoch_index,
                        self.variances, self.nominal_store, self.corrections, self.updated,
                        self.q_scale_e)  # fmt: skip

    def _kalman(self) -> KalmanState:
        m = self.model
        return KalmanState(self.P, self.nominal, self.q, m.q, self.imu_scale, self.imu_step,
                           m.augmented, m.tau)  # fmt: skip

    def _propagate(self, e0: int, e1: int) -> None:
        steps = range(e0, e1) if self.monitor.debug else [e0]
        self.q_scale_e[e0 + 1 : e1 + 1] = self.imu_scale[0]
        for e in steps:
            end = e + 1 if self.monitor.debug else e1
            advance(self._epoch_log(), ImuSamples(self.t, self.gyro, self.accel),
                    self._kalman(), e, end, self.store.arrays())  # fmt: skip
            self.monitor.check(self.P, self.t[self.schedule.epoch_index[end]], "propagation")

    def _restart(self, g: int) -> None:
        """Epoch g follows an IMU gap: take the restart state and navigation covariance
        (navfusion.filter.health.GapRestart) instead of integrating the gap."""
        k = self.schedule.epoch_index[g]
        k_prev = self.schedule.epoch_index[g - 1]
        gap_s = self.t[k] - self.t[k_prev]
        if self.restart is None:
            raise ValueError(f"IMU gap of {gap_s:.3f} s at t = {self.t[k]:.3f} s and no restart")
        self.X_e[g], sigma = self.restart(k, self.X_e[g - 1], gap_s, self.P)
        self.omega_e[g] = self.gyro[k] - self.nominal[BG]
        restart_covariance(self.P, sigma)
        self._store(g)

    def run(self, aids, gates, accounts: dict, progress: bool = False,
            grid_args=(0.0, 1.0)) -> dict:  # fmt: skip
        """Filter to the last IMU sample; returns the re-acquisition count per stream.

        The groups run compiled (navfusion.filter.loop.fuse) in chunks; Python steps in
        between chunks for IMU-gap restarts and the progress bar, and afterwards for the
        accounting. ``grid_args`` is the current profile's (top, thickness).
        """
        s = self.schedule
        M = len(s.t)
        pack = _pack(aids)
        dof = np.empty(M, np.int64)
        threshold = np.empty(M)
        for a, (aid, gate) in enumerate(zip(aids, gates, strict=True)):
            rows = s.aid == a
            if not rows.any():  # an aid with no row queued (a Navigator's window)
                continue
            dof[rows] = aid.row_dof(s.row[rows])
            # a few distinct dimensions among thousands of rows: one quantile for each
            levels, which = np.unique(dof[rows], return_inverse=True)
            threshold[rows] = chi2.ppf(gate.probability, levels)[which]
        # an update logs at most as many rows as it has dimensions or states
        self.store.size_log(int(np.minimum(dof, self.P.shape[0]).sum()))
        self.code = np.full(M, NOT_RUN, np.int64)
        self.nis = np.full(M, np.nan)
        reacquired = np.zeros(M, bool)
        self.softened = np.zeros(M, bool)
        reacquire_after = np.array([g.reacquire_after for g in gates], np.int64)
        outage = np.array([g.reacquire_outage for g in gates], float)
        soft_limit = np.array([g.soft_limit for g in gates], float)
        agree_needed = np.array([agreement_needed(g.reacquire_after) for g in gates], np.int64)
        if self.memory.gates is None:
            self.memory.gates = _gate_memory(len(aids), self.P.shape[0])
        scale_step = np.array([g.adapt_step for g in gates], float)
        self.noise_scale = np.full(M, np.nan)
        g_epoch, g_first, g_end = s.group_arrays()
        G = len(g_epoch)
        cuts = np.r_[0, np.searchsorted(g_epoch, s.restarts), np.arange(0, G, CHUNK_GROUPS), G]
        cuts = np.unique(np.clip(cuts, 0, G))
        indices = aids[0].layout.measurement_indices if aids else np.zeros(6, np.int64)
        water = aids[0].layout.water_states if aids else np.zeros(self.P.shape[0])
        packed = PackedAids(*pack, indices, *grid_args, water)
        map_within = np.array([aid.map_within_lock for aid in aids], float)
        lock_aid = next((a for a, aid in enumerate(aids) if aid.stream == "dvl"), -1)
        queue = MeasurementQueue(g_epoch, g_first, g_end, s.aid, s.row, s.t, dof, threshold)
        settings = GateSettings(reacquire_after, agree_needed, outage, soft_limit, scale_step,
                                map_within, lock_aid)  # fmt: skip
        out = Outcomes(self.code, self.nis, self.noise_scale, reacquired, self.softened)
        bar = _progress(progress and G >= PROGRESS_MIN_GROUPS, G)
        e_prev = 0
        for g0, g1 in zip(cuts[:-1], cuts[1:], strict=True):
            self._advance(e_prev, g_epoch[g0])
            _, e_prev, fail_j, problem, state, epoch = fuse(
                g0, g1, g_epoch[g0], queue, ImuSamples(self.t, self.gyro, self.accel),
                self._epoch_log(), self._kalman(), packed, settings, self.memory.gates,
                self.store.arrays(), out, self.monitor.debug,
            )  # fmt: skip
            if fail_j != -1:
                self._fail(fail_j, problem, state, epoch, aids)
            if bar is not None:
                bar[0].update(bar[1], completed=g1)
        self._advance(e_prev, len(s.epoch_index) - 1)
        self.memory.x_nav, self.memory.omega = self.X_e[-1].copy(), self.omega_e[-1].copy()
        if bar is not None:
            bar[0].stop()
        self.dof, self.threshold = dof, threshold
        return self._account(aids, accounts, reacquired)

    def release_imu(self) -> None:
        """Drop the IMU samples and the restart source once the forward pass is done: the
        smoother and the outputs need only the per-epoch records (four hours of 200 Hz
        samples are 140 MB)."""
        self.gyro = self.accel = self.restart = None

    def _fail(self, j: int, problem: int, state: int, epoch: int, aids) -> None:
        if j == PROPAGATION:
            t, step = self.t[self.schedule.epoch_index[epoch]], "propagation"
        else:
            t, step = self.schedule.t[j], f"{aids[self.schedule.aid[j]].stream} update"
        raise CovarianceError(t, self.monitor.names[state], PROBLEMS[problem], step)

    def _account(self, aids, accounts: dict, reacquired: np.ndarray) -> dict:
        """Count every queued measurement's outcome, weighted by the stream rows it
        stands for; returns the re-acquisitions per stream."""
        s = self.schedule
        reacquisitions = {a.stream: 0 for a in aids}
        for a, aid in enumerate(aids):
            rows = s.aid == a
            code = self.code[rows]
            w = aid.samples[s.row[rows]] if hasattr(aid, "samples") else np.ones(code.size, int)
            account = accounts[aid.stream]
            account.used += int(w[code == USED].sum())
            account.refuse("gate", int(w[code == GATED].sum()))
            account.refuse("reacquire_inconsistent", int(w[code == INCONSISTENT].sum()))
            for c, reason in REASONS.items():
                account.refuse(reason, int(w[code == c].sum()))
            reacquisitions[aid.stream] += int(reacquired[rows].sum())
        return reacquisitions

    def innovations(self, aids, gates):
        """innovations.csv (gating.innovations_frame) per gated measurement,
        with the online noise scale and the soft gate's mark."""
        s = self.schedule
        gated = (self.code == USED) | (self.code == GATED) | (self.code == INCONSISTENT)
        streams = np.array([aid.stream for aid in aids], dtype=object)
        return innovations_frame(
            s.t[gated], streams[s.aid[gated]], self.nis[gated], self.dof[gated],
            self.threshold[gated], self.code[gated] == USED,
            noise_scale=self.noise_scale[gated], softened=self.softened[gated],
        )  # fmt: skip

    def softened_counts(self, aids) -> dict:
        """Per stream, the samples used at a softened weight (GateConfig.soft_limit)."""
        return {aid.stream: int(self.softened[self.schedule.aid == a].sum())
                for a, aid in enumerate(aids)}  # fmt: skip


def _pack(aids):
    """The aids' packed models side by side: kinds, items, item starts, spans, span
    starts, params and the re-acquisition slices (navfusion.aiding.base)."""
    if not aids:
        empty = np.zeros(0, np.int64)
        return (empty, np.zeros((0, ITEM_WIDTH)), empty, np.zeros((0, 2), np.int64), empty,
                np.zeros((0, PARAMS_WIDTH)), np.zeros((0, 2), np.int64))  # fmt: skip
    kinds = np.array([a.kind for a in aids], np.int64)
    item_start = np.cumsum([0] + [len(a.items) for a in aids[:-1]]).astype(np.int64)
    span_start = np.cumsum([0] + [len(a.spans) for a in aids[:-1]]).astype(np.int64)
    reacq = np.array([[a.reacquire.start, a.reacquire.stop] for a in aids], np.int64)
    return (kinds, np.concatenate([a.items for a in aids]), item_start,
            np.concatenate([a.spans for a in aids]), span_start,
            np.stack([a.params for a in aids]), reacq)  # fmt: skip


def _progress(show: bool, total: int):
    if not show:
        return None
    from rich.progress import Progress

    bar = Progress(transient=True)
    bar.start()
    return bar, bar.add_task("filtering", total=total)
