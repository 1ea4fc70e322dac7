"""Chi-square gate, re-acquisition and stream accounting."""

import numpy as np
import pytest
from scipy.stats import chi2

from navfusion.filter.eskf import innovation_covariance, normalized_innovation_squared
from navfusion.filter.gating import ACCEPT, REACQUIRE, REFUSE, Gate, StreamAccount, inflate


def _fix_nis(P, offset, sigma=1.0):
    H = np.zeros((2, 15))
    H[0, 0] = H[1, 1] = 1.0
    S, _ = innovation_covariance(P, H, np.eye(2) * sigma**2)
    return normalized_innovation_squared(np.asarray(offset, float), S), H


def test_gate_refuses_a_30_m_outlier_and_accepts_good_fixes():
    P = np.eye(15) * 1e-4
    P[0, 0] = P[1, 1] = 0.5**2
    gate = Gate(probability=0.999, dof=2, reacquire_after=5)
    assert gate.threshold == pytest.approx(chi2.ppf(0.999, 2))
    nis, _ = _fix_nis(P, [30.0, 0.0])
    assert gate.check(nis) == REFUSE
    rng = np.random.default_rng(1)
    S_sd = np.sqrt(0.5**2 + 1.0)
    verdicts = [gate.check(_fix_nis(P, rng.normal(0, S_sd, 2))[0]) for _ in range(2000)]
    refused = verdicts.count(REFUSE) / len(verdicts)
    assert refused < 0.005  # 0.1 % expected
    assert gate.consecutive == 0


def test_reacquisition_after_a_run_of_refusals_makes_the_fix_usable():
    P = np.eye(15) * 1e-4
    gate = Gate(probability=0.999, dof=2, reacquire_after=3)
    offset = np.array([25.0, -10.0])
    nis, H = _fix_nis(P, offset)
    assert [gate.check(nis) for _ in range(3)] == [REFUSE, REFUSE, REACQUIRE]
    assert gate.consecutive == 0
    inflate(P, slice(0, 3), offset)
    assert np.linalg.eigvalsh(P).min() > 0 and np.array_equal(P, P.T)
    nis_after, _ = _fix_nis(P, offset)
    assert nis_after < 1.0 and gate.check(nis_after) == ACCEPT
    assert P[3, 3] == pytest.approx(1e-4)  # only the observed states are inflated


def test_account_balances():
    acc = StreamAccount(rows=10, used=6, outside_span=1)
    acc.refuse("gate", 2)
    acc.refuse("missing_value")
    acc.refuse("no_lock", 0)
    assert acc.balanced
    assert acc.as_dict() == {
        "rows": 10,
        "used": 6,
        "refused": {"gate": 2, "missing_value": 1},
        "outside_span": 1,
    }


def test_reacquisition_waits_for_the_outage():
    """Refusals right after accepted samples do not re-acquire before reacquire_outage."""
    gate = Gate(0.99, 1, reacquire_after=3, reacquire_outage=10.0)
    assert gate.check(0.1, t=0.0) == ACCEPT
    verdicts = [gate.check(1e6, t=float(t)) for t in range(1, 13)]
    assert verdicts[:9] == [REFUSE] * 9  # 3 refusals in a row, but only 1-9 s since 0 s
    assert verdicts[9] == REACQUIRE  # t = 10 s: the last accepted sample is 10 s old
    assert verdicts[10:] == [REFUSE, REFUSE]


def test_another_stream_refused_during_the_run_lets_it_reacquire():
    """Within the outage, a run of refusals re-acquires when another stream's gate also
    refused since the run began: then the filter, not this sensor, is off."""
    gate = Gate(0.99, 1, reacquire_after=3, reacquire_outage=60.0)
    assert gate.check(0.1, t=0.0) == ACCEPT
    assert [gate.check(1e6, t=t, others_refused=-1.0) for t in (1.0, 2.0, 3.0)] == [REFUSE] * 3
    assert gate.check(1e6, t=4.0, others_refused=1.5) == REACQUIRE  # refused after 1.0 s


def test_without_times_only_the_run_counts():
    gate = Gate(0.99, 1, reacquire_after=2, reacquire_outage=60.0)
    assert gate.check(0.1) == ACCEPT
    assert [gate.check(1e6) for _ in range(4)] == [REFUSE, REACQUIRE, REFUSE, REACQUIRE]
