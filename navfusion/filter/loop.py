"""The compiled forward loop: time updates, measurement models, gates and updates.

``fuse`` runs a chunk of the measurement groups of navfusion.filter.forward.Schedule
without returning to Python: for each group it propagates to the group's epoch
(eskf.advance), then takes each queued measurement in order of its time of validity
through its aid's model (navfusion.aiding.kernels.measure), the chi-square gate with
re-acquisition (navfusion.filter.gating), the Joseph update and the closed-loop feedback
(eskf.gate_statistics, eskf.apply_update), and checks the covariance after every step
(health.covariance_problem). What happened to each
measurement is written to ``code``, its NIS to ``nis``; Python does the accounting.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from navfusion.aiding.kernels import measure
from navfusion.filter.eskf import (
    advance,
    apply_update,
    gate_statistics,
    innovation_covariance,
    log_downdate,
    pin_checkpoint,
    store_epoch,
)
from navfusion.filter.gating import LAST_REFUSED, gate_verdict, inflate_variances
from navfusion.filter.health import covariance_problem

NOT_RUN, USED, GATED = -1, 100, 101  # measurement outcomes besides the models' refusals
PROPAGATION = -2  # fail_j of a failure in a time update


@njit(cache=True)
def fuse(g0, g1, e_prev, g_epoch, g_first, g_end,
         X_e, means, omega_e, t, gyro, accel, epoch_index, P, nominal, q, augmented, tau,
         variances, nominal_store, store, corrections, updated,
         q_aid, q_row, q_t, threshold, kinds, items, item_start, spans, span_start, params,
         reacq, reacquire_after, outage, gate_state, layout_idx, top, thickness, debug,
         code, nis_out, reacquired):  # fmt: skip
    """Groups g0..g1-1 from epoch e_prev; no IMU-gap restart may lie inside (the caller
    cuts chunks there). Returns (g, e_prev, fail_j, problem, state, epoch): g the first
    group not done, fail_j -1 when all went well, else the failing measurement (or
    PROPAGATION) with health's problem code, the state concerned and the epoch."""
    for g in range(g0, g1):
        e = g_epoch[g]
        for e_step in range(e_prev, e):
            last = e if not debug else e_step + 1
            advance(X_e, means, omega_e, t, gyro, accel, epoch_index, e_step, last, P, nominal,
                    q, augmented, tau, variances, nominal_store, store)  # fmt: skip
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
            S, HP, nis = gate_statistics(P, H_c, R_c, nu_c)
            nis += residual  # what compression set aside (eskf.compress_measurement)
            nis_out[j] = nis
            others = -np.inf  # the latest refusal of another stream
            for b in range(gate_state.shape[0]):
                if b != a:
                    others = max(others, gate_state[b, LAST_REFUSED])
            verdict = gate_verdict(nis, threshold[j], q_t[j], others, gate_state[a],
                                   reacquire_after[a], outage[a])  # fmt: skip
            if verdict == 1:
                code[j] = GATED
                continue
            if verdict == 2:
                # the filter, not the sensor, is likely wrong: inflate and use it
                inflate_variances(P, reacq[a, 0], reacq[a, 1], nu_sq)
                pin_checkpoint(e, store)  # no downdate gives the inflated P
                problem, state = covariance_problem(P, debug)  # an absurd reading inflates to inf
                if problem:
                    return g, e_prev, j, problem, state, e
                S, HP = innovation_covariance(P, H_c, R_c)
                reacquired[j] = True
            log_downdate(e, S, HP, store)
            apply_update(P, H_c, R_c, nu_c, S, HP, X_e[e], nominal, corrections[e])
            problem, state = covariance_problem(P, debug)
            if problem:
                return g, e_prev, j, problem, state, e
            updated[e] = True
            code[j] = USED
        store_epoch(e, P, nominal, variances, nominal_store, store)
        e_prev = e
    return g1, e_prev, -1, 0, -1, e_prev
