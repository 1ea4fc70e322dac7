"""Closed-loop error-state Kalman filter: discretization, propagation, update, feedback.

The error state is ``truth - estimate`` (navfusion.states). After every update the
estimate is added to the nominal strapdown state and the error state is reset to zero
(closed loop, Groves section 14.1.1), so the filter carries only P between updates.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from navfusion.earth import radii_of_curvature
from navfusion.ins import Q
from navfusion.linalg import live_columns
from navfusion.rotation import quat_multiply, quat_normalize, rotvec_to_quat
from navfusion.states import ATT, TAU_ACCEL_BIAS, TAU_GYRO_BIAS
from navfusion.states import N_BASE as N_CORE

MAX_SUBSTEP = 1.0  # s: longer intervals are split so the series below stays short
MIN_TERMS = 4  # the longest chain of F (position <- gyro bias) has length 3
MAX_TERMS = 20
# the discretization series stops when a term moves no entry of Phi by more than
# PHI_TOLERANCE and no entry of Qd by more than QD_TOLERANCE of its variances' geometric mean
PHI_TOLERANCE = 1e-15
QD_TOLERANCE = 1e-13


@njit(cache=True)
def _sparse_entries(A: np.ndarray):
    n = A.shape[0]
    count = 0
    for i in range(n):
        for j in range(n):
            if A[i, j] != 0.0:
                count += 1
    rows = np.empty(count, np.int64)
    cols = np.empty(count, np.int64)
    vals = np.empty(count)
    c = 0
    for i in range(n):
        for j in range(n):
            if A[i, j] != 0.0:
                rows[c], cols[c], vals[c] = i, j, A[i, j]
                c += 1
    return rows, cols, vals


@njit(cache=True)
def _all_within(A: np.ndarray, tolerance: float) -> bool:
    """Every |A_ij| <= tolerance (stops at the first that is not)."""
    n, m = A.shape
    for i in range(n):
        for j in range(m):
            if abs(A[i, j]) > tolerance:
                return False
    return True


@njit(cache=True)
def _upper_within(M: np.ndarray, coef: float, sd: np.ndarray, tolerance: float) -> bool:
    """Every |coef M_ij| <= tolerance sd_i sd_j on the upper triangle (stops at the first
    that is not)."""
    n = M.shape[0]
    for i in range(n):
        for j in range(i, n):
            if abs(coef * M[i, j]) > tolerance * sd[i] * sd[j]:
                return False
    return True


@njit(cache=True)
def _series(F: np.ndarray, q: np.ndarray, dt: float):
    """Phi = exp(F dt) and Qd = int_0^dt exp(F s) Q exp(F s)^T ds by their Taylor series.

    Phi = sum_k (F dt)^k / k!, and Qd = sum_k dt^(k+1)/(k+1)! M_k with M_0 = Q,
    M_k = F M_(k-1) + M_(k-1) F^T: the series of the blocks of Van Loan's exponential
    (Van Loan 1978, eq. 1.3) term by term, so the result equals it to rounding. F is a
    chain of near-integrators (position <- velocity <- attitude <- gyro bias) whose
    other couplings are Earth, Schuler and 1/tau rates of at most 1e-2 /s, so the terms
    fall fast; the series stops when a term changes no entry of Phi by more than
    PHI_TOLERANCE and no entry of Qd by more than QD_TOLERANCE times the geometric mean
    of its two variances (a few units of rounding: 6 terms at the 0.2 s interval). F is
    sparse, so each product touches only its non-zeros; M and Qd are symmetric, so only
    their upper triangles are summed.
    """
    n = F.shape[0]
    rows, cols, vals = _sparse_entries(F)
    nnz = rows.shape[0]
    Phi = np.eye(n)
    term = np.eye(n)
    nxt = np.empty((n, n))
    Qd = np.zeros((n, n))
    M = np.zeros((n, n))
    FM = np.empty((n, n))
    sd = np.empty(n)
    for i in range(n):
        M[i, i] = q[i]
        Qd[i, i] = q[i] * dt
    coef = dt
    for k in range(1, MAX_TERMS + 1):
        # term <- (F dt / k) @ term and FM <- F M, over F's non-zeros, row by row
        nxt[:, :] = 0.0
        FM[:, :] = 0.0
        s = dt / k
        for e in range(nnz):
            i, j, f = rows[e], cols[e], vals[e]
            a = f * s
            nxt_i, term_j, FM_i, M_j = nxt[i], term[j], FM[i], M[j]
            for c in range(n):
                nxt_i[c] += a * term_j[c]
            for c in range(n):
                FM_i[c] += f * M_j[c]
        term, nxt = nxt, term
        coef *= dt / (k + 1)
        for i in range(n):
            Phi_i, term_i = Phi[i], term[i]
            for c in range(n):
                Phi_i[c] += term_i[c]
        # converged when this term moves no entry beyond its tolerance: tested apart from
        # the sums, which then stay branch-free, and only until one entry fails
        done = k >= MIN_TERMS and _all_within(term, PHI_TOLERANCE)
        if done:
            for i in range(n):
                sd[i] = np.sqrt(abs(Qd[i, i]))  # the variances before this term
        for i in range(n):  # M <- F M + (F M)^T, upper triangle, then mirrored
            for c in range(i, n):
                m_ic = FM[i, c] + FM[c, i]
                M[i, c] = m_ic
                M[c, i] = m_ic
                Qd[i, c] += coef * m_ic
        if done and _upper_within(M, coef, sd, QD_TOLERANCE):
            break
    for i in range(n):
        for c in range(i):
            Qd[i, c] = Qd[c, i]
    return Phi, Qd


@njit(cache=True)
def discretize(F: np.ndarray, q: np.ndarray, dt: float):
    """Transition matrix Phi and process noise Qd over dt for dx' = F dx + w, E[w w^T] = diag(q).

    Exact discretization (Van Loan); intervals longer than MAX_SUBSTEP are split into equal
    sub-steps composed as Phi = Phi_s^m, Qd = Phi_s Qd Phi_s^T + Qd_s.
    """
    m = max(1, int(np.ceil(dt / MAX_SUBSTEP)))
    Phi_s, Qd_s = _series(F, q, dt / m)
    if m == 1:
        return Phi_s, Qd_s
    Phi = Phi_s.copy()
    Qd = Qd_s.copy()
    for _ in range(m - 1):
        Phi = Phi_s @ Phi
        Qd = Phi_s @ Qd @ Phi_s.T + Qd_s
    return Phi, Qd


@njit(cache=True)
def discretize_blocks(F: np.ndarray, q: np.ndarray, dt: float):
    """discretize for an error model whose states N_CORE.. are each their own process.

    Only the navigation and IMU-bias states (0..N_CORE) are coupled through F
    (navfusion.filter.error_model); every augmented state is a random constant, random
    walk or first-order Gauss-Markov process with F_ii = 0 or -1/tau and no other entry.
    exp(F dt) is then block diagonal: Phi_c, Qd_c of the coupled block by ``discretize``,
    and for each other state d_i = exp(F_ii dt), Qd_ii = q_i (1 - d_i^2) / (-2 F_ii)
    (q_i dt for F_ii = 0), the exact discrete first-order process.
    """
    Phi_c, Qd_c = discretize(F[:N_CORE, :N_CORE].copy(), q[:N_CORE].copy(), dt)
    m = F.shape[0] - N_CORE
    d = np.ones(m)
    qd = np.empty(m)
    for a in range(m):
        i = N_CORE + a
        f = F[i, i]
        if f == 0.0:
            qd[a] = q[i] * dt
        else:
            d[a] = np.exp(f * dt)
            qd[a] = q[i] * (1.0 - d[a] * d[a]) / (-2.0 * f)
    return Phi_c, Qd_c, d, qd


@njit(cache=True)
def propagate_blocks(P: np.ndarray, Phi_c: np.ndarray, Qd_c: np.ndarray, d: np.ndarray,
                     qd: np.ndarray) -> None:  # fmt: skip
    """P(-) = Phi P(+) Phi^T + Qd in place (Groves section 3.2.2, Kalman filter step 4) for
    Phi = diag(Phi_c, diag(d)), Qd = diag(Qd_c, diag(qd)) of ``discretize_blocks``.

    Blockwise: P_cc <- Phi_c P_cc Phi_c^T + Qd_c, P_ca <- Phi_c P_ca diag(d),
    P_aa <- diag(d) P_aa diag(d) + diag(qd): O(c^3 + c^2 n + n^2) instead of O(n^3), the
    difference between 15 and 86 states being a factor of 40. Exactly symmetric.
    """
    c = Phi_c.shape[0]
    n = P.shape[0]
    Pcc = Phi_c @ np.ascontiguousarray(P[:c, :c]) @ Phi_c.T + Qd_c
    Pca = Phi_c @ np.ascontiguousarray(P[:c, c:])
    for i in range(c):
        for j in range(c):
            P[i, j] = 0.5 * (Pcc[i, j] + Pcc[j, i])
        for a in range(n - c):
            P[i, c + a] = Pca[i, a] * d[a]
            P[c + a, i] = P[i, c + a]
    for a in range(n - c):
        for b in range(n - c):
            P[c + a, c + b] *= d[a] * d[b]
        P[c + a, c + a] += qd[a]


@njit(cache=True)
def transition_product(Phi_c: np.ndarray, d: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Phi M for the block-diagonal Phi of ``discretize_blocks`` (the smoother's gain)."""
    c = Phi_c.shape[0]
    out = np.empty_like(M)
    out[:c] = Phi_c @ M[:c]
    for a in range(d.shape[0]):
        out[c + a] = d[a] * M[c + a]
    return out


@njit(cache=True)
def _cholesky(S: np.ndarray) -> np.ndarray:
    """The lower-triangular L with L L^T = S for a small symmetric S (m, m); NaN where S
    is not positive definite (the square root of a negative pivot)."""
    m = S.shape[0]
    L = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            acc = S[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = np.sqrt(acc) if i == j else acc / L[j, j]
    return L


@njit(cache=True)
def _cholesky_solve(S: np.ndarray, B: np.ndarray) -> np.ndarray:
    """S^-1 B for the small symmetric positive-definite S (m, m) and B (m, k), by Cholesky.

    A non-positive-definite S gives NaN, which the gate refuses (NaN is not <= its
    threshold) and the covariance check stops on: never a silent number.
    """
    m = S.shape[0]
    L = _cholesky(S)
    X = B.copy()
    k_cols = X.shape[1]
    for i in range(m):  # L Y = B
        for k in range(i):
            for c in range(k_cols):
                X[i, c] -= L[i, k] * X[k, c]
        for c in range(k_cols):
            X[i, c] /= L[i, i]
    for i in range(m - 1, -1, -1):  # L^T X = Y
        for k in range(i + 1, m):
            for c in range(k_cols):
                X[i, c] -= L[k, i] * X[k, c]
        for c in range(k_cols):
            X[i, c] /= L[i, i]
    return X


@njit(cache=True)
def innovation_covariance(P: np.ndarray, H: np.ndarray, R: np.ndarray):
    """S = H P H^T + R and H P (m, n) (innovation covariance, Groves section 3.2.2), summed
    over the columns H touches only.

    H P is (P H^T)^T: row a gathers the rows of the symmetric P at H's live columns,
    contiguous sweeps with no reduction in the innermost loop; S is summed on its upper
    triangle and mirrored, so it is exactly symmetric.
    """
    n = P.shape[0]
    m = H.shape[0]
    cols = live_columns(H)
    c = cols.shape[0]
    HP = np.zeros((m, n))
    for a in range(m):
        for k in range(c):
            h = H[a, cols[k]]
            P_row = P[cols[k]]
            for j in range(n):
                HP[a, j] += h * P_row[j]
    S = np.empty((m, m))
    for a in range(m):
        for b in range(a, m):
            acc = R[a, b]
            for k in range(c):
                acc += H[a, cols[k]] * HP[b, cols[k]]
            S[a, b] = acc
            S[b, a] = acc
    return S, HP


@njit(cache=True)
def normalized_innovation_squared(nu: np.ndarray, S: np.ndarray) -> float:
    """NIS = nu^T S^-1 nu, chi-square with dim(nu) degrees of freedom when consistent."""
    y = _cholesky_solve(S, nu.reshape(-1, 1).copy())
    acc = 0.0
    for a in range(nu.shape[0]):
        acc += nu[a] * y[a, 0]
    return acc


@njit(cache=True)
def consider(P: np.ndarray, H: np.ndarray, R: np.ndarray, free: np.ndarray):
    """(H_f, R_f) of a measurement that may update only the states where ``free`` is 1.

    The other ("considered") states keep their estimate and covariance: their part of the
    measurement, H_c = H diag(1 - free), is folded into the noise, R_f = R + H_c P H_c^T,
    and H_f = H diag(free). With no covariance between the free and the considered states
    S, the free states' gain and their covariance are those of the Schmidt-Kalman update
    (Schmidt 1966; Simon, *Optimal State Estimation*, section 7.5), and the considered
    states' gain is zero. The cross covariance the Schmidt update would leave,
    -P_cc H_c^T K_f^T, is dropped: the considered states' error is taken as white from
    one measurement to the next, which holds while they are held by a far better sensor
    (the DVL's velocity against the water's).
    """
    m, n = H.shape
    H_f = H * free
    H_c = H - H_f
    HcP = H_c @ P
    R_f = R + HcP @ H_c.T
    for a in range(m):  # symmetric to rounding
        for b in range(a):
            v = 0.5 * (R_f[a, b] + R_f[b, a])
            R_f[a, b] = v
            R_f[b, a] = v
    return H_f, R_f


@njit(cache=True)
def joseph_update(
    P: np.ndarray, H: np.ndarray, R: np.ndarray, nu: np.ndarray, S: np.ndarray, HP: np.ndarray
) -> np.ndarray:
    """Kalman update of P in place in Joseph form; returns the error-state estimate K nu.

    P(+) = (I - K H) P (I - K H)^T + K R K^T (Joseph form, Groves section 3.3), expanded
    for any gain K as P - K (H P) - (H P)^T K^T + K S K^T with S = H P H^T + R: the same
    matrix without n x n x n products, O(n^2 m): one contiguous rank-2 sweep of P per
    measurement row, then P averaged with its transpose.
    """
    m, n = HP.shape
    Kt = _cholesky_solve(S, HP)  # K^T = S^-1 H P
    KSt = np.zeros((m, n))  # (K S)^T = S K^T
    for a in range(m):
        for b in range(m):
            s_ab = S[a, b]
            for j in range(n):
                KSt[a, j] += s_ab * Kt[b, j]
    for a in range(m):  # P += (K S - P H^T) K^T - K (H P), row by row
        KS_a, HP_a, K_a = KSt[a], HP[a], Kt[a]
        for i in range(n):
            alpha = KS_a[i] - HP_a[i]
            beta = K_a[i]
            P_i = P[i]
            for j in range(n):
                P_i[j] += alpha * K_a[j] - beta * HP_a[j]
    for i in range(n):
        for j in range(i):
            v = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = v
            P[j, i] = v
    dx = np.zeros(n)
    for a in range(m):
        for i in range(n):
            dx[i] += Kt[a, i] * nu[a]
    return dx


@njit(cache=True)
def downdate_factor(S: np.ndarray, HP: np.ndarray) -> np.ndarray:
    """U (n, m) = P H^T L^-T for S = L L^T: the covariance an update removes is U U^T.

    P(+) = P(-) - P H^T S^-1 H P (Groves section 3.2.2, Kalman filter step 7, which the
    Joseph form equals for the optimal gain) = P(-) - U U^T: m columns of n numbers
    give P(+) from P(-), where P(+) itself takes n (n + 1) / 2 (the smoother's
    covariance log, store_epoch).
    """
    m, n = HP.shape
    L = _cholesky(S)
    U = np.empty((n, m))
    for i in range(n):  # U L^T = P H^T = (H P)^T, row by row: forward substitution
        for a in range(m):
            acc = HP[a, i]
            for b in range(a):
                acc -= L[a, b] * U[i, b]
            U[i, a] = acc / L[a, a]
    return U


@njit(cache=True)
def gate_statistics(P: np.ndarray, H: np.ndarray, R: np.ndarray, nu: np.ndarray):
    """What the gate and the update need of one measurement, in one compiled call:
    S and H P (innovation_covariance) and the NIS."""
    S, HP = innovation_covariance(P, H, R)
    return S, HP, normalized_innovation_squared(nu, S)


@njit(cache=True)
def apply_update(P: np.ndarray, H: np.ndarray, R: np.ndarray, nu: np.ndarray, S: np.ndarray,
                 HP: np.ndarray, x_nav: np.ndarray, nominal: np.ndarray,
                 correction: np.ndarray) -> None:  # fmt: skip
    """Joseph update of P, feedback of the estimate into the nominal state (closed loop)
    and its sum into ``correction`` (what the smoother needs), in one compiled call."""
    dx = joseph_update(P, H, R, nu, S, HP)
    inject(x_nav, nominal, dx)
    correction += dx


@njit(cache=True)
def inject(x_nav: np.ndarray, nominal: np.ndarray, dx: np.ndarray) -> None:
    """Add the error estimate dx to the nominal state in place (closed-loop feedback).

    Position: dlat = dN/(R_N+h), dlon = dE/((R_E+h) cos lat), dh = -dD; velocity additive;
    attitude C_bn <- R(psi) C_bn, i.e. q_nb <- q(psi) * q_nb (the closed-loop attitude
    correction of Groves section 14.1.1 in quaternion form, with this layout's sign); the
    remaining states are additive on ``nominal`` (entries 9.. hold the bias, scale-factor,
    misalignment and current estimates).
    """
    lat, h = x_nav[0], x_nav[2]
    r_n, r_e = radii_of_curvature(lat)
    x_nav[0] = lat + dx[0] / (r_n + h)
    x_nav[1] += dx[1] / ((r_e + h) * np.cos(lat))
    x_nav[2] = h - dx[2]
    for i in range(3):
        x_nav[3 + i] += dx[3 + i]
    q = quat_multiply(rotvec_to_quat(dx[ATT].copy()), x_nav[Q].copy())
    x_nav[Q] = quat_normalize(q)
    for i in range(9, dx.shape[0]):
        nominal[i] += dx[i]


@njit(cache=True)
def decay_nominal(nominal: np.ndarray, dt: float, tau: np.ndarray, d: np.ndarray) -> None:
    """Gauss-Markov estimates relax toward zero as their model does: b <- b exp(-dt/tau).

    The IMU biases with their correlation times (TAU_ACCEL_BIAS, TAU_GYRO_BIAS); the
    augmented states by their transition d of ``discretize_blocks`` (1 for random
    constants and random walks).
    """
    ea = np.exp(-dt / tau[TAU_ACCEL_BIAS])
    eg = np.exp(-dt / tau[TAU_GYRO_BIAS])
    for i in range(3):
        nominal[9 + i] *= ea
        nominal[12 + i] *= eg
    for a in range(d.shape[0]):
        nominal[N_CORE + a] *= d[a]


@njit(cache=True)
def compose_transitions(Phi_c, Qd_c, d, qd, Phi_s, Qd_s, d_s, qd_s):
    """The blockwise transition and noise of two steps in sequence, first (Phi_c, Qd_c, d,
    qd) then (Phi_s, Qd_s, d_s, qd_s): Phi = Phi_s Phi, Qd = Phi_s Qd Phi_s^T + Qd_s,
    qd = d_s^2 qd + qd_s, d = d_s d (discretize_blocks' blocks), Qd symmetrized."""
    Qd = Phi_s @ Qd_c @ Phi_s.T + Qd_s
    return Phi_s @ Phi_c, 0.5 * (Qd + Qd.T), d_s * d, d_s * d_s * qd + qd_s
