"""Chi-square innovation gate with re-acquisition, and the per-stream sample accounting.

A measurement is refused when its normalized innovation squared exceeds the chi-square
quantile of the configured probability for its degrees of freedom (innovation-based
outlier detection, Groves section 17.3). A run of ``reacquire_after`` consecutive
refusals means the filter, not the sensor, is more likely wrong (e.g. an overconfident
position after a DVL gap): the covariance of the states the sensor observes is inflated
by the innovation's squared length and the measurement is used, so a gate can never lock
the filter out.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.stats import chi2

ACCEPT, REFUSE, REACQUIRE = "accept", "refuse", "reacquire"
VERDICTS = (ACCEPT, REFUSE, REACQUIRE)  # what gate_verdict's codes 0, 1, 2 mean
# a stream's gate state, one row per stream (gate_states)
CONSECUTIVE, LAST_ACCEPTED, LAST_REFUSED, RUN_START = range(4)


def gate_states(n: int) -> np.ndarray:
    """The state of n gates before any sample: no refusal run, nothing accepted or refused."""
    state = np.full((n, 4), -np.inf)
    state[:, CONSECUTIVE] = 0.0
    return state


@njit(cache=True)
def gate_verdict(nis: float, threshold: float, t: float, others_refused: float,
                 state: np.ndarray, reacquire_after: int, outage: float) -> int:  # fmt: skip
    """0 accept, 1 refuse, 2 re-acquire (VERDICTS) one sample at time ``t``; updates
    ``state`` (a row of gate_states).

    Refused above the chi-square quantile ``threshold``. The refusal that completes a run
    of ``reacquire_after`` re-acquires when the last accepted sample is ``outage`` s or
    more before ``t``, or when another stream was refused (latest at ``others_refused``)
    since the run began (filter.config.GateConfig). A NaN ``t`` (no clock) lets the run
    alone decide.
    """
    if nis <= threshold:
        state[CONSECUTIVE] = 0.0
        state[LAST_ACCEPTED] = t
        return 0
    state[CONSECUTIVE] += 1.0
    if state[CONSECUTIVE] == 1.0:
        state[RUN_START] = t
    outage_passed = not (t - state[LAST_ACCEPTED] < outage)
    if state[CONSECUTIVE] >= reacquire_after and (
        outage_passed or others_refused >= state[RUN_START]
    ):
        state[CONSECUTIVE] = 0.0
        state[LAST_ACCEPTED] = t
        return 2
    state[LAST_REFUSED] = t
    return 1


@dataclass
class Gate:
    """NIS gate of one stream: its settings, threshold and state (gate_verdict)."""

    probability: float
    dof: int
    reacquire_after: int
    reacquire_outage: float = 0.0
    threshold: float = field(init=False)
    state: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.threshold = float(chi2.ppf(self.probability, self.dof))
        self.state = gate_states(1)[0]

    @property
    def consecutive(self) -> int:
        """The length of the current run of refusals."""
        return int(self.state[CONSECUTIVE])

    @property
    def last_refused(self) -> float:
        return float(self.state[LAST_REFUSED])

    def check(self, nis: float, t: float | None = None, others_refused: float = -np.inf) -> str:
        """ACCEPT, REFUSE or REACQUIRE (gate_verdict); without ``t`` only the run counts."""
        t = np.nan if t is None else t
        verdict = gate_verdict(nis, self.threshold, t, others_refused, self.state,
                               self.reacquire_after, self.reacquire_outage)  # fmt: skip
        return VERDICTS[verdict]


@njit(cache=True)
def inflate_variances(P: np.ndarray, start: int, stop: int, amount: float) -> None:
    """Add ``amount`` (|nu|^2 of the innovation) to the variances of states start..stop-1
    so the innovation becomes plausible.

    Adding a positive multiple of the identity keeps P symmetric positive definite and
    leaves the cross-covariances (what the other states know) as they were.
    """
    for i in range(start, stop):
        P[i, i] += amount


def inflate(P: np.ndarray, states: slice, nu: np.ndarray) -> None:
    """inflate_variances of the slice ``states`` by |nu|^2."""
    start, stop, _ = states.indices(P.shape[0])
    inflate_variances(P, start, stop, float(nu @ nu))


@dataclass
class StreamAccount:
    """rows = used + sum(refused) + outside_span, as metrics.json reports it."""

    rows: int
    used: int = 0
    refused: Counter = field(default_factory=Counter)
    outside_span: int = 0

    def refuse(self, reason: str, count: int = 1) -> None:
        if count:
            self.refused[reason] += count

    def as_dict(self) -> dict:
        return {
            "rows": self.rows,
            "used": self.used,
            "refused": dict(sorted(self.refused.items())),
            "outside_span": self.outside_span,
        }

    @property
    def balanced(self) -> bool:
        return self.rows == self.used + sum(self.refused.values()) + self.outside_span
