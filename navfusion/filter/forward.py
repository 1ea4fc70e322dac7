"""The forward pass: covariance epochs, the time-ordered measurement queue, the updates.

The filter stands on a grid of covariance epochs (IMU rows): every row at which a
measurement is valid, every row that starts a new covariance interval, every output tick.
Between epochs the strapdown and the covariance propagation run compiled
(navfusion.filter.eskf.advance). At an epoch the aids' measurements are processed one by
one strictly in order of their time of validity: post-processing has every sample, so
sorting the queue by ``t`` is legitimate, and a late-arriving USBL fix is fused at its
ping time, never at its arrival. A measurement valid between IMU rows k and k+1 is taken
at row k with its prediction extrapolated over t - t_k (less than one IMU interval).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from navfusion.filter.eskf import (
    advance,
    apply_update,
    gate_statistics,
    innovation_covariance,
    store_epoch,
)
from navfusion.filter.gating import REACQUIRE, REFUSE, Gate, StreamAccount, inflate
from navfusion.filter.health import CovarianceMonitor, imu_gaps, in_imu_gap, restart_covariance
from navfusion.filter.initialization import InitialState
from navfusion.filter.noise import ProcessModel

PROGRESS_MIN_GROUPS = 1000  # runs shorter than this finish before a bar is worth drawing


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
        (``missing_value``; ``no_lock`` for the DVL); rows before the initial
        epoch or after the last IMU sample are counted ``outside_span``; rows valid inside
        an IMU clock gap are refused ``imu_gap``.
        """
        gaps = imu_gaps(t_imu)
        gaps = gaps[gaps > k0]
        parts = []
        for a, aid in enumerate(aids):
            acc = accounts[aid.stream]
            inside = (aid.t >= t_imu[k0]) & (aid.t <= t_imu[-1])
            # an aid row may stand for several stream rows (the bins of an ADCP ensemble)
            w = getattr(aid, "samples", np.ones(len(aid.t), np.int64))
            acc.refuse(aid.missing_reason, int(w[aid.missing].sum()))
            for reason, count in getattr(aid, "extra_refusals", {}).items():
                acc.refuse(reason, count)  # stream rows no aid row stands for
            acc.outside_span = int(w[~aid.missing & ~inside].sum())
            rows = np.flatnonzero(~aid.missing & inside)
            in_gap = in_imu_gap(t_imu, gaps, aid.t[rows])
            acc.refuse("imu_gap", int(w[rows[in_gap]].sum()))
            rows = rows[~in_gap]
            parts.append(np.c_[aid.t[rows], np.full(rows.size, a), rows])
        queue = np.concatenate(parts) if parts else np.empty((0, 3))
        queue = queue[np.lexsort((queue[:, 1], queue[:, 0]))]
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
        return cls(
            epoch_index,
            output,
            queue[:, 0],
            queue[:, 1].astype(np.int64),
            queue[:, 2].astype(np.int64),
            np.searchsorted(epoch_index, k).astype(np.int64),
            np.searchsorted(epoch_index, gaps).astype(np.int64),
        )

    def smoother_epochs(self) -> np.ndarray:
        """The epochs the smoother stands on: the first and last, every epoch with a queued
        measurement or an output tick, and both sides of each restart. Nothing is fused
        between two of them, so one composed transition links them exactly and the
        covariance need not be kept at the epochs between."""
        E = len(self.epoch_index)
        return np.unique(np.r_[0, E - 1, self.epoch, np.flatnonzero(self.output),
                               self.restarts - 1, self.restarts]).astype(np.int64)  # fmt: skip

    def groups(self):
        """(epoch, first, end) of each run of queued measurements sharing an epoch."""
        if not len(self.epoch):
            return []
        starts = np.flatnonzero(np.r_[True, np.diff(self.epoch) != 0])
        ends = np.r_[starts[1:], len(self.epoch)]
        return [(int(self.epoch[s]), int(s), int(e)) for s, e in zip(starts, ends, strict=True)]


class ForwardPass:
    """Closed-loop ESKF over the IMU record; keeps what outputs and the smoother need.

    After ``run``, per epoch: X_e (E, 10) nominal navigation states (corrected),
    means (E, 6) the interval-mean bias-corrected gyro and accelerometer rates of the
    interval ending there, omega_e (E, 3) the corrected gyro sample, variances (E, n),
    nominal_store (E, n), corrections (E, n) fed back; when smoothing, P_store
    (K, n (n + 1) / 2) the posterior covariances at the K smoother epochs ``kept``
    (Schedule.smoother_epochs; upper triangles, eskf.pack_upper), ``slot`` mapping an
    epoch to its row. Nothing is kept per IMU sample.
    ``monitor`` checks P after every propagation span and update (navfusion.filter.health:
    NaN always; symmetry and definiteness, after every epoch, in debug mode);
    ``restart(k, x_held, gap_s, P_held) -> (x_nav, sigma)`` gives the state to restart
    from after an IMU clock gap (navfusion.filter.health.GapRestart).
    """

    def __init__(self, t, gyro, accel, init: InitialState, model: ProcessModel, n: int,
                 schedule: Schedule, store_covariance: bool,
                 monitor: CovarianceMonitor | None = None,
                 restart=None):  # fmt: skip
        E = len(schedule.epoch_index)
        self.monitor = monitor or CovarianceMonitor([f"state_{i}" for i in range(n)])
        self.restart = restart
        self.t, self.gyro, self.accel = t, gyro, accel
        self.model = model
        self.schedule = schedule
        self.X_e = np.empty((E, 10))
        self.X_e[0] = init.x_nav
        self.means = np.zeros((E, 6))
        self.omega_e = np.empty((E, 3))
        self.nominal = np.zeros(n)
        self.P = np.diag(np.r_[init.sigma, model.sigma0[9:]] ** 2)
        self.omega_e[0] = gyro[init.k0]  # the biases start at zero
        self.variances = np.empty((E, n))
        self.nominal_store = np.empty((E, n))
        # the smoother's covariances, only at its epochs: slot[e] is epoch e's row or -1
        self.kept = schedule.smoother_epochs() if store_covariance else np.empty(0, np.int64)
        self.slot = np.full(E, -1, np.int64)
        self.slot[self.kept] = np.arange(len(self.kept))
        self.P_store = np.empty((len(self.kept), n * (n + 1) // 2))
        self.corrections = np.zeros((E, n))
        self.updated = np.zeros(E, bool)
        # one (t, aid, nis, accepted) per gated measurement: a few per second, not per sample
        self.decisions: list[tuple[float, int, float, bool, int, float]] = []
        self._store(0)

    def _store(self, e: int) -> None:
        store_epoch(e, self.P, self.nominal, self.variances, self.nominal_store, self.P_store,
                    self.slot)  # fmt: skip

    def _advance(self, e0: int, e1: int) -> None:
        """Time update e0 -> e1, restarting after any IMU gap instead of integrating it."""
        for g in self.schedule.restarts[(self.schedule.restarts > e0)
                                        & (self.schedule.restarts <= e1)]:  # fmt: skip
            self._propagate(e0, g - 1)
            self._restart(g)
            e0 = g
        self._propagate(e0, e1)

    def _propagate(self, e0: int, e1: int) -> None:
        m = self.model
        steps = range(e0, e1) if self.monitor.debug else [e0]
        for e in steps:
            end = e + 1 if self.monitor.debug else e1
            advance(self.X_e, self.means, self.omega_e, self.t, self.gyro, self.accel,
                    self.schedule.epoch_index, e, end, self.P, self.nominal, m.q, m.augmented,
                    m.tau, self.variances, self.nominal_store, self.P_store,
                    self.slot)  # fmt: skip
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
        self.omega_e[g] = self.gyro[k] - self.nominal[12:15]
        restart_covariance(self.P, sigma)
        self._store(g)

    def _update(self, e: int, a: int, aid, gate: Gate, account: StreamAccount, row: int,
                t_valid: float, reacquisitions: dict) -> None:  # fmt: skip
        """Gate and apply one measurement at epoch e; count what happened to it."""
        k = self.schedule.epoch_index[e]
        x_nav = self.X_e[e]
        result = aid.compute(row, t_valid - self.t[k], x_nav, self.nominal, self.omega_e[e])
        w = int(aid.samples[row]) if hasattr(aid, "samples") else 1
        if isinstance(result, str):
            account.refuse(result, w)
            return
        nu_raw, H, R = result
        nu, H, R, S, PHt, nis = gate_statistics(self.P, H, R, nu_raw)
        verdict = gate.check(nis)
        self.decisions.append((t_valid, a, nis, verdict != REFUSE, len(nu_raw), gate.threshold))
        if verdict == REFUSE:
            account.refuse("gate", w)
            return
        if verdict == REACQUIRE:
            inflate(self.P, aid.reacquire, nu_raw)
            S, PHt = innovation_covariance(self.P, H, R)
            reacquisitions[aid.stream] += 1
        apply_update(self.P, H, R, nu, S, PHt, x_nav, self.nominal, self.corrections[e])
        self.monitor.check(self.P, t_valid, f"{aid.stream} update")
        self.updated[e] = True
        account.used += w

    def run(self, aids, gates, accounts: dict, progress: bool = False) -> dict:
        """Filter to the last IMU sample; returns the re-acquisition count per stream."""
        s = self.schedule
        reacquisitions = {a.stream: 0 for a in aids}
        groups = s.groups()
        bar = None
        if progress and len(groups) >= PROGRESS_MIN_GROUPS:
            from rich.progress import Progress

            bar = Progress(transient=True)
            bar.start()
            task = bar.add_task("filtering", total=len(groups))
        e_prev = 0
        for g, (e, first, end) in enumerate(groups):
            self._advance(e_prev, e)
            for j in range(first, end):
                a = s.aid[j]
                self._update(e, a, aids[a], gates[a], accounts[aids[a].stream], s.row[j], s.t[j],
                             reacquisitions)  # fmt: skip
            self._store(e)
            e_prev = e
            if bar is not None and g % 500 == 0:
                bar.update(task, completed=g)
        self._advance(e_prev, len(s.epoch_index) - 1)
        if bar is not None:
            bar.stop()
        return reacquisitions

    def innovations(self, aids, gates):
        """The gate's record: t, stream, nis, dof, threshold, accepted per gated measurement."""
        import pandas as pd

        rec = np.array(self.decisions, dtype=float).reshape(-1, 6)
        a = rec[:, 1].astype(np.int64)
        return pd.DataFrame({
            "t": rec[:, 0],
            "stream": np.array([aid.stream for aid in aids], dtype=object)[a],
            "nis": rec[:, 2],
            "dof": rec[:, 4].astype(np.int64),
            "threshold": rec[:, 5],
            "accepted": rec[:, 3].astype(bool),
        })  # fmt: skip
