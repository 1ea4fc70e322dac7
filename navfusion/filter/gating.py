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
from scipy.stats import chi2

ACCEPT, REFUSE, REACQUIRE = "accept", "refuse", "reacquire"


@dataclass
class Gate:
    """NIS gate of one stream; ``consecutive`` counts the current run of refusals."""

    probability: float
    dof: int
    reacquire_after: int
    reacquire_outage: float = 0.0
    consecutive: int = 0
    last_accepted: float = -np.inf
    run_start: float = -np.inf
    threshold: float = field(init=False)

    def __post_init__(self) -> None:
        self.threshold = float(chi2.ppf(self.probability, self.dof))

    def check(self, nis: float, t: float | None = None, others_refused: float = -np.inf) -> str:
        """ACCEPT, REFUSE, or REACQUIRE when this refusal completes the configured run and
        either the last accepted sample is ``reacquire_outage`` s or more before ``t`` or
        another stream was refused (latest at ``others_refused``) since the run began
        (filter.config.GateConfig). Without ``t`` only the run counts."""
        if nis <= self.threshold:
            self.consecutive = 0
            if t is not None:
                self.last_accepted = t
            return ACCEPT
        self.consecutive += 1
        if self.consecutive == 1 and t is not None:
            self.run_start = t
        outage = t is None or t - self.last_accepted >= self.reacquire_outage
        if self.consecutive >= self.reacquire_after and (
            outage or others_refused >= self.run_start
        ):
            self.consecutive = 0
            if t is not None:
                self.last_accepted = t
            return REACQUIRE
        return REFUSE


def inflate(P: np.ndarray, states: slice, nu: np.ndarray) -> None:
    """Add |nu|^2 to the variances of ``states`` so the innovation becomes plausible.

    Adding a positive multiple of the identity keeps P symmetric positive definite and
    leaves the cross-covariances (what the other states know) as they were.
    """
    idx = np.arange(P.shape[0])[states]
    P[idx, idx] += float(nu @ nu)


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
