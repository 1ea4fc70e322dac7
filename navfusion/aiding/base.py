"""What every aiding plug-in provides (the pattern pyins calls ``compute_matrices``).

An aid holds its stream as numpy arrays, packed once for the compiled measurement models
(navfusion.aiding.kernels): ``items`` (items, ITEM_WIDTH) the numbers of its rows,
``spans`` (rows, 2) each row's first item and item count (an ADCP ensemble spans its
bins), ``params`` (PARAMS_WIDTH,) its constants, ``kind`` the model that reads them.
``compute(i, dt, x_nav, nominal, omega_ib_b)`` returns the innovation nu = z - h(x_est),
the Jacobian H = dh/d(dx) for dx = truth - estimate (navfusion.states) and the
noise covariance R of row ``i``, or a short snake_case reason when the row cannot be
used. ``dt = t_i - t_epoch >= 0`` is how far the measurement's time of validity lies
after the IMU epoch the filter stands at; aids extrapolate the prediction over it. The
compiled forward loop calls the same models directly.

Every aid's module owns all there is of it: its ``[aiding.NAME]`` schema (a subclass of
AidConfig), the Aid subclass that packs its stream, its kind code ``KIND``, its compiled
``measurement_model`` (with the signature of navfusion.aiding.kernels.measure, which
dispatches on the kind code), and
``build(mission, config, context)``. navfusion.aiding.REGISTRY lists them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np
import pandas as pd
from numba import njit
from pydantic import Field

from navfusion.states import ProfileGrid, StateLayout
from navfusion.validation import FrozenModel

Positive = Annotated[float, Field(gt=0)]
Probability = Annotated[float, Field(gt=0, lt=1)]

ITEM_WIDTH = 4
PARAMS_WIDTH = 6
# what a model returns for a row it cannot use
OK, OUT_OF_RANGE, SUBMERGED = 0, 1, 2
REASONS = {OUT_OF_RANGE: "out_of_range", SUBMERGED: "submerged"}


class GateConfig(FrozenModel):
    """Chi-square gate on the NIS and the run of refusals that triggers re-acquisition.

    ``reacquire_outage`` [s]: within this time of the stream's last accepted sample,
    re-acquisition also needs another stream's gate to have refused a sample during the
    run. A consistent filter aided by the sensor a moment ago cannot have drifted past
    its gate; if every other sensor still agrees with it, the run of refusals (a DVL
    false lock on a fish school or a water layer) means the sensor is wrong, and it is
    refused. When others disagree too, the filter is off (overconfident) and re-acquires.

    ``adapt_step``: the step of the stream's online measurement-noise scale
    (filter.gating.noise_scale_step), which raises the stated sigma where the innovations
    say the sensor is noisier than stated and never lowers it below; 0 keeps the stated
    sigma throughout.

    ``soft_limit``: a sample the gate refuses with an NIS below ``soft_limit`` times the
    threshold is used instead, its R inflated until its NIS sits at the threshold (a
    Huber-type robust update, filter.gating.soft_inflation): a fix only somewhat beyond
    the gate is more often a filter whose own sigma fell behind its error (a coast on
    biases larger than stated) than a blunder, and refusing it lets the error grow
    unchecked. 1 (the default) refuses every sample beyond the gate."""

    probability: Probability = 0.9999
    reacquire_after: Annotated[int, Field(ge=1)] = 10
    reacquire_outage: Annotated[float, Field(ge=0)] = 0.0
    adapt_step: Annotated[float, Field(ge=0, le=1)] = 0.05
    soft_limit: Annotated[float, Field(ge=1)] = 1.0


class AidConfig(FrozenModel):
    """An aiding sensor with its gate.

    ``sigma_scale`` multiplies the measurement sigma the mission states (a tuned filter,
    ``navfusion tune``, writes it); 1 uses the mission's figures as they are.
    """

    gate: GateConfig = GateConfig()
    sigma_scale: Positive = 1.0


@dataclass(frozen=True)
class BuildContext:
    """What an aid's ``build`` needs beyond its mission and its own table.

    ``layout`` the filter's error states, ``grid`` its current profile (None without),
    ``source`` the filter file (for messages), ``model`` its ``[aiding.model_velocity]``
    table (the vehicle model the model velocity, WVAM and observer read, and how it is
    identified), ``first_pass`` the solution of a first forward pass with the calm-water
    surge when the force balance needs one (navfusion.pipeline runs it)."""

    layout: StateLayout
    grid: ProfileGrid | None = None
    source: str = "filter"
    model: FrozenModel | None = None
    first_pass: pd.DataFrame | None = None


@njit(cache=True)
def accepted(nu, H, R):
    """What a model returns for a row it uses: (OK, nu, H, R, residual 0, |nu|^2)."""
    return OK, nu, H, R, 0.0, float(nu @ nu)


@njit(cache=True)
def refused(code, n):
    """What a model returns for a row it cannot use (``code`` one of REASONS)."""
    return code, np.zeros(0), np.zeros((0, n)), np.zeros((0, 0)), 0.0, 0.0


class Aid:
    """Base of the aiding plug-ins: stream name, dof, the states re-acquisition inflates."""

    stream: str = ""
    dof: int = 0
    kind: int = -1
    model = None  # the compiled model of ``kind``: staticmethod(the module's model)
    reacquire: slice = slice(0, 0)
    missing_reason: str = "missing_value"  # what an empty row means for this stream
    map_within_lock: float = 0.0  # s; > 0: only maps the water while the DVL is locked

    def __init__(self, t: np.ndarray, values: np.ndarray, layout: StateLayout):
        self.t = np.asarray(t, dtype=float)
        self.layout = layout
        self.missing = ~np.isfinite(values).all(axis=1)
        self.grid_args = (0.0, 1.0)  # (top, thickness) of the current profile, if any

    def pack(self, items: np.ndarray, *params: float, spans: np.ndarray | None = None):
        """Keep the row numbers and constants in the layout the compiled models read."""
        items = np.asarray(items, dtype=float).reshape(len(items), -1)
        self.items = np.zeros((len(items), ITEM_WIDTH))
        self.items[:, : items.shape[1]] = items
        if spans is None:
            spans = np.c_[np.arange(len(items)), np.ones(len(items))]
        self.spans = np.ascontiguousarray(spans, dtype=np.int64)
        self.params = np.zeros(PARAMS_WIDTH)
        self.params[: len(params)] = params

    def row_dof(self, rows: np.ndarray) -> np.ndarray:
        """Degrees of freedom of the given rows' measurements (what their gate reads)."""
        return np.full(len(rows), self.dof, np.int64)

    def compute(self, i, dt, x_nav, nominal, omega_ib_b):
        """(nu, H, R) of row i, or the reason it is refused (see the module docstring)."""
        code, nu, H, R, _, _ = self.model(
            self.spans[i, 0], self.spans[i, 1], self.items, self.params,
            self.layout.measurement_indices, self.layout.augmented, *self.grid_args, dt,
            np.ascontiguousarray(x_nav, dtype=float), np.ascontiguousarray(nominal, dtype=float),
            np.ascontiguousarray(omega_ib_b, dtype=float), False,
        )  # fmt: skip
        return REASONS[code] if code else (nu, H, R)
