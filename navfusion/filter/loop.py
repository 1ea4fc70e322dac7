"""The compiled forward loop: time updates, measurement models, gates and updates.

``fuse`` runs a chunk of the measurement groups of navfusion.filter.forward.Schedule
without returning to Python: for each group it propagates to the group's epoch
(advance), then takes each queued measurement in order of its time of validity
through its aid's model (navfusion.aiding.kernels.measure), the chi-square gate with
re-acquisition (navfusion.filter.gating), the Joseph update and the closed-loop feedback
(eskf.gate_statistics, eskf.apply_update), and checks the covariance after every step
(health.covariance_problem). What happened to each
measurement is written to ``code``, its NIS to ``nis``; Python does the accounting.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from navfusion.aiding.kernels import measure
from navfusion.filter.covariance_log import (
    keep_transition,
    log_downdate,
    pin_checkpoint,
    store_epoch,
)
from navfusion.filter.error_model import system_matrix
from navfusion.filter.eskf import (
    apply_update,
    consider,
    decay_nominal,
    discretize_blocks,
    gate_statistics,
    innovation_covariance,
    propagate_blocks,
)
from navfusion.filter.gating import (
    ACCEPTED,
    CONSECUTIVE,
    HELD_BACK,
    LAST_ACCEPTED,
    LAST_REFUSED,
    REACQUIRED,
    REFUSED,
    gate_verdict,
    inflate_along,
    inflate_variances,
    innovation_memory,
    noise_scale_step,
    run_agreement,
    soft_inflation,
)
from navfusion.filter.health import covariance_problem
from navfusion.ins import integrate_corrected
from navfusion.states import BA, BG, IMU_NOISE

# measurement outcomes besides the models' refusals
NOT_RUN, USED, GATED, INCONSISTENT = -1, 100, 101, 102
# the refused innovations a stream keeps to judge a re-acquisition (gating.run_agreement):
# at most RUN_DOF components each (larger, compressed measurements re-acquire by the run
# alone, their variances inflated by |nu|^2) and the last RUN_MAX refusals
RUN_DOF, RUN_MAX = 3, 32
PROPAGATION = -2  # fail_j of a failure in a time update


class ImuSamples(NamedTuple):
    """The IMU record the strapdown integrates (navfusion.ins.integrate_corrected)."""

    t: np.ndarray  # (K,) s
    gyro: np.ndarray  # (K, 3) omega_ib_b, rad/s
    accel: np.ndarray  # (K, 3) f_ib_b, m/s^2


class EpochLog(NamedTuple):
    """What the forward pass keeps per covariance epoch (navfusion.filter.forward
    .ForwardPass): the nominal navigation state, the interval-mean IMU rates, the corrected
    gyro sample, the epochs' IMU rows, diag(P), the nominal augmented states, the
    corrections fed back, whether an update was used, the IMU-noise scale propagated with."""

    X_e: np.ndarray  # (E, 10)
    means: np.ndarray  # (E, 6)
    omega_e: np.ndarray  # (E, 3)
    epoch_index: np.ndarray  # (E,) int64
    variances: np.ndarray  # (E, 3 or n), or no rows
    nominal_store: np.ndarray  # (E, n)
    corrections: np.ndarray  # (E, n)
    updated: np.ndarray  # (E,) bool
    q_scale_e: np.ndarray  # (E,)


class KalmanState(NamedTuple):
    """The filter between epochs: P, the nominal augmented states, the white-noise density
    q (``q_base`` with its IMU entries, states.IMU_NOISE, times ``imu_scale[0]``), the
    online IMU-noise scale and its step, the augmented-state starts and correlation times
    (navfusion.filter.noise.ProcessModel)."""

    P: np.ndarray  # (n, n)
    nominal: np.ndarray  # (n,)
    q: np.ndarray  # (n,)
    q_base: np.ndarray  # (n,)
    imu_scale: np.ndarray  # (1,)
    imu_step: float
    augmented: np.ndarray  # StateLayout.augmented
    tau: np.ndarray  # ProcessModel.tau


class MeasurementQueue(NamedTuple):
    """The time-ordered queue (navfusion.filter.forward.Schedule): per group of
    measurements sharing an epoch, its epoch, first and end; per measurement its aid, row,
    time of validity, dof and chi-square threshold."""

    group_epoch: np.ndarray
    group_first: np.ndarray
    group_end: np.ndarray
    aid: np.ndarray
    row: np.ndarray
    t: np.ndarray
    dof: np.ndarray
    threshold: np.ndarray


class PackedAids(NamedTuple):
    """The aids' packed models side by side (navfusion.aiding.base): kind codes, items
    and their starts, spans and their starts, params, the re-acquisition state slices,
    the layout's measurement indices and the current profile's grid."""

    kinds: np.ndarray
    items: np.ndarray
    item_start: np.ndarray
    spans: np.ndarray
    span_start: np.ndarray
    params: np.ndarray
    reacquire: np.ndarray  # (aids, 2) start, stop
    layout_idx: np.ndarray  # StateLayout.measurement_indices
    top: float
    thickness: float
    water_states: np.ndarray  # StateLayout.water_states


class GateSettings(NamedTuple):
    """Per aid, its gate's settings (navfusion.aiding.base.GateConfig); ``map_within``
    [s] per aid (0: never), while the bottom-lock aid ``lock_aid`` (-1: none) accepted a
    sample within that time, the aid only maps the water (eskf.consider)."""

    reacquire_after: np.ndarray
    agree_needed: np.ndarray
    outage: np.ndarray
    soft_limit: np.ndarray
    scale_step: np.ndarray
    map_within: np.ndarray
    lock_aid: int


class GateMemory(NamedTuple):
    """Per aid, what its gate carries from sample to sample (and from one run of fuse to
    the next, navfusion.filter.forward.FilterMemory): gate state, the run of refusals
    (innovations, times, R, corrections since, length), the sum of every correction fed
    back, the online noise scale and its sample count, the innovation memory."""

    state: np.ndarray  # (aids, 4) gating.gate_states
    run_nu: np.ndarray  # (aids, RUN_MAX, RUN_DOF)
    run_t: np.ndarray  # (aids, RUN_MAX)
    run_R: np.ndarray  # (aids, RUN_MAX, RUN_DOF, RUN_DOF)
    run_dx: np.ndarray  # (aids, RUN_MAX, n)
    run_count: np.ndarray  # (aids,)
    cum_dx: np.ndarray  # (n,)
    noise_scale: np.ndarray  # (aids,)
    scale_count: np.ndarray  # (aids,)
    last_w: np.ndarray  # (aids, RUN_DOF)
    memory: np.ndarray  # (aids,)


class Outcomes(NamedTuple):
    """Per queued measurement, what fuse did with it: outcome code, NIS, the noise scale
    it was judged with, whether it re-acquired, whether it was used softened."""

    code: np.ndarray
    nis: np.ndarray
    scale: np.ndarray
    reacquired: np.ndarray
    softened: np.ndarray


@njit(cache=True)
def advance(log: EpochLog, imu: ImuSamples, kalman: KalmanState, e0: int, e1: int,
            store) -> None:  # fmt: skip
    """Forward time update from epoch e0 to epoch e1 (no measurements in between).

    For each interval: bias-corrected strapdown over the IMU samples
    (ins.integrate_corrected), F at the interval's start state with the interval-mean IMU
    rates, exact blockwise discretization and P propagation (discretize_blocks,
    propagate_blocks). Keeps per epoch the nominal state X_e, the interval means
    (omega_ib_b, f_ib_b) the smoother rebuilds F from, the corrected gyro sample at the
    epoch (omega_e, for lever arms), store_epoch's diag(P), nominal states and
    covariance log, and, when T_store has rows, the transitions between smoother epochs
    (keep_transition).
    """
    X_e, means, omega_e, epoch_index = log.X_e, log.means, log.omega_e, log.epoch_index
    t, gyro, accel = imu.t, imu.gyro, imu.accel
    P, nominal, q = kalman.P, kalman.nominal, kalman.q
    augmented, tau = kalman.augmented, kalman.tau
    n = P.shape[0]
    F = np.zeros((n, n))
    for e in range(e0 + 1, e1 + 1):
        k0, k1 = epoch_index[e - 1], epoch_index[e]
        dt = t[k1] - t[k0]
        x = X_e[e - 1].copy()
        w, f, omega = integrate_corrected(x, k0, k1, t, gyro, accel, nominal[BG],
                                          nominal[BA])  # fmt: skip
        system_matrix(F, X_e[e - 1], f, w, augmented, tau)
        X_e[e] = x
        means[e, :3] = w
        means[e, 3:] = f
        omega_e[e] = omega
        Phi_c, Qd_c, d, qd = discretize_blocks(F, q, dt)
        propagate_blocks(P, Phi_c, Qd_c, d, qd)
        keep_transition(e, Phi_c, Qd_c, d, qd, store)
        decay_nominal(nominal, dt, tau, d)
        store_epoch(e, P, nominal, log.variances, log.nominal_store, store)


@njit(cache=True)
def fuse(g0: int, g1: int, e_prev: int, queue: MeasurementQueue, imu: ImuSamples,
         log: EpochLog, kalman: KalmanState, aids: PackedAids, gates: GateSettings,
         gate_memory: GateMemory, store, out: Outcomes, debug: bool):  # fmt: skip
    """Groups g0..g1-1 from epoch e_prev; no IMU-gap restart may lie inside (the caller
    cuts chunks there). Returns (g, e_prev, fail_j, problem, state, epoch): g the first
    group not done, fail_j -1 when all went well, else the failing measurement (or
    PROPAGATION) with health's problem code, the state concerned and the epoch.

    The arguments are the named bundles above: the queue, the IMU record, the epoch log,
    the Kalman state, the packed aids, their gates' settings and memory, the smoother's
    covariance log (``store``, navfusion.filter.covariance_log) and the outcomes written
    per measurement. The gate memory's run of refusals feeds the re-acquisition agreement
    test (gating.run_agreement); its ``noise_scale`` is each stream's online
    measurement-noise scale, moved after every gated sample by ``scale_step`` (0: fixed;
    gating.noise_scale_step), more for its first ``scale_count`` samples, on the sensor's
    share of S less the stream's innovation memory (``last_w``, ``memory``:
    gating.innovation_memory); ``out.scale`` gets the scale each measurement was judged
    with. ``kalman.imu_scale[0]`` is the online IMU-noise scale (moved by ``imu_step`` on
    the INS's share of each innovation): ``q`` is ``q_base`` with its IMU entries
    (IMU_NOISE) times it, and ``log.q_scale_e[e]`` records the scale the propagation into
    epoch e ran with, for the smoother."""
    g_epoch, g_first, g_end = queue.group_epoch, queue.group_first, queue.group_end
    q_aid, q_row, q_t, q_dof, threshold = queue.aid, queue.row, queue.t, queue.dof, queue.threshold
    t = imu.t
    X_e, omega_e, epoch_index = log.X_e, log.omega_e, log.epoch_index
    corrections, updated, q_scale_e = log.corrections, log.updated, log.q_scale_e
    P, nominal, q, q_base, imu_scale = (kalman.P, kalman.nominal, kalman.q, kalman.q_base,
                                        kalman.imu_scale)  # fmt: skip
    imu_step, augmented = kalman.imu_step, kalman.augmented
    kinds, items, item_start, spans = aids.kinds, aids.items, aids.item_start, aids.spans
    span_start, params, reacq, layout_idx = (aids.span_start, aids.params, aids.reacquire,
                                             aids.layout_idx)  # fmt: skip
    top, thickness, water_states = aids.top, aids.thickness, aids.water_states
    reacquire_after, agree_needed, outage = gates.reacquire_after, gates.agree_needed, gates.outage
    soft_limit, scale_step = gates.soft_limit, gates.scale_step
    map_within, lock_aid = gates.map_within, gates.lock_aid
    gate_state, run_nu, run_t, run_R = (gate_memory.state, gate_memory.run_nu,
                                        gate_memory.run_t, gate_memory.run_R)  # fmt: skip
    run_dx, run_count, cum_dx = gate_memory.run_dx, gate_memory.run_count, gate_memory.cum_dx
    noise_scale, scale_count = gate_memory.noise_scale, gate_memory.scale_count
    last_w, memory = gate_memory.last_w, gate_memory.memory
    code, nis_out, scale_out = out.code, out.nis, out.scale
    reacquired, softened = out.reacquired, out.softened
    for g in range(g0, g1):
        e = g_epoch[g]
        q_scale_e[e_prev + 1 : e + 1] = imu_scale[0]
        for e_step in range(e_prev, e):
            last = e if not debug else e_step + 1
            advance(log, imu, kalman, e_step, last, store)
            problem, state = covariance_problem(P, debug)
            if problem:
                return g, e_prev, PROPAGATION, problem, state, last
            if not debug:
                break
        k = epoch_index[e]
        for j in range(g_first[g], g_end[g]):
            a = q_aid[j]
            s = span_start[a] + q_row[j]
            c, nu_c, H_c, R_c, residual, nu_sq = measure(
                kinds[a], item_start[a] + spans[s, 0], spans[s, 1], items, params[a],
                layout_idx, augmented, top, thickness, q_t[j] - t[k], X_e[e], nominal,
                omega_e[e], True,
            )  # fmt: skip
            if c:
                code[j] = c
                continue
            d = nu_c.shape[0]
            small = d <= RUN_DOF and residual == 0.0  # kept whole for memory and agreement
            scale = noise_scale[a]
            if scale != 1.0:
                R_c = R_c * scale
                residual = residual / scale
            lock_age = q_t[j] - gate_state[lock_aid, LAST_ACCEPTED] if lock_aid >= 0 else np.inf
            mapping = map_within[a] > 0.0 and lock_age <= map_within[a]
            if mapping:
                # bottom lock holds the navigation: the water's turbulence, which the
                # current states cannot follow, must not move it
                H_c, R_c = consider(P, H_c, R_c, water_states)
            S, HP, nis = gate_statistics(P, H_c, R_c, nu_c)
            nis += residual  # what compression set aside (navfusion.linalg.compress_measurement)
            nis_out[j] = nis
            scale_out[j] = scale
            share = np.trace(R_c) / np.trace(S)
            if small:
                # white innovations are the sensor's noise; innovations that repeat from
                # one sample to the next are the INS's error, which the IMU's scale owns
                share *= 1.0 - max(innovation_memory(nu_c, S, last_w, memory, a), 0.0)
            if scale_step[a] > 0.0:
                # Robbins-Monro's decreasing gain for a stream's first samples (it starts
                # where the mission says, and may be far off), then the constant one
                scale_count[a] += 1
                step = max(scale_step[a], 2.0 / (scale_count[a] + 4.0))
                noise_scale[a] = noise_scale_step(scale, nis, q_dof[j], step, share)
            if imu_step > 0.0 and not mapping:  # a mapping update does not judge the INS
                imu_scale[0] = noise_scale_step(imu_scale[0], nis, q_dof[j], imu_step,
                                                1.0 - share)  # fmt: skip
                for i in range(IMU_NOISE.start, IMU_NOISE.stop):
                    q[i] = q_base[i] * imu_scale[0]
            others = -np.inf  # the latest refusal of another stream
            for b in range(gate_state.shape[0]):
                if b != a:
                    others = max(others, gate_state[b, LAST_REFUSED])
            last_accepted = gate_state[a, LAST_ACCEPTED]
            verdict = gate_verdict(nis, threshold[j], q_t[j], others, gate_state[a],
                                   reacquire_after[a], outage[a])  # fmt: skip
            by_agreement = small and reacq[a, 1] > reacq[a, 0]
            consensus = np.empty(d)
            if verdict == REACQUIRED and by_agreement:
                members = min(run_count[a], RUN_MAX)
                agree = run_agreement(nu_c, q_t[j], R_c, H_c, cum_dx, run_nu[a], run_t[a],
                                      run_R[a], run_dx[a], members, threshold[j],
                                      consensus)  # fmt: skip
                if agree < agree_needed[a]:
                    # a lone measurement may not force itself in: refuse it, the run goes on
                    verdict = HELD_BACK
                    gate_state[a, CONSECUTIVE] = reacquire_after[a] - 1
                    gate_state[a, LAST_ACCEPTED] = last_accepted
                    gate_state[a, LAST_REFUSED] = q_t[j]
            if verdict != REACQUIRED and verdict != ACCEPTED:
                if by_agreement:  # keep the refusal for the run's agreement test
                    slot = run_count[a] % RUN_MAX
                    run_nu[a, slot, :d] = nu_c
                    run_t[a, slot] = q_t[j]
                    run_R[a, slot, :d, :d] = R_c
                    run_dx[a, slot] = cum_dx
                    run_count[a] += 1
                soften = (soft_inflation(nis, threshold[j], soft_limit[a])
                          if verdict == REFUSED else 0.0)  # fmt: skip
                if soften == 0.0:
                    code[j] = GATED if verdict == REFUSED else INCONSISTENT
                    continue
                # beyond the gate, not by much: used at the gate's weight (GateConfig
                # .soft_limit), yet still a member of the run of refusals, so a filter far
                # off (whose softened updates barely move it) still re-acquires
                R_c = R_c * soften
                S, HP = innovation_covariance(P, H_c, R_c)
                softened[j] = True
            else:
                run_count[a] = 0
            if verdict == REACQUIRED:
                # the filter, not the sensor, is likely wrong: open P and use the sample
                if by_agreement:
                    inflate_along(P, reacq[a, 0], reacq[a, 1], H_c, consensus)
                else:
                    inflate_variances(P, reacq[a, 0], reacq[a, 1], nu_sq)
                pin_checkpoint(e, store)  # no downdate gives the inflated P
                problem, state = covariance_problem(P, debug)  # an absurd reading inflates to inf
                if problem:
                    return g, e_prev, j, problem, state, e
                S, HP = innovation_covariance(P, H_c, R_c)
                reacquired[j] = True
            log_downdate(e, S, HP, store)
            cum_dx -= corrections[e]
            apply_update(P, H_c, R_c, nu_c, S, HP, X_e[e], nominal, corrections[e])
            cum_dx += corrections[e]  # this update's dx (apply_update adds it to the epoch's)
            problem, state = covariance_problem(P, debug)
            if problem:
                return g, e_prev, j, problem, state, e
            updated[e] = True
            code[j] = USED
        store_epoch(e, P, nominal, log.variances, log.nominal_store, store)
        e_prev = e
    return g1, e_prev, -1, 0, -1, e_prev
