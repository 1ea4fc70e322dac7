"""Motion-response currents (WVAM, high-gain observer) as measurements of the current states."""

from __future__ import annotations

import numpy as np
import pandas as pd

from navfusion.aiding.base import Aid
from navfusion.filter.states import ProfileGrid, StateLayout, current_at, grid_args

COLUMNS = ["current_n", "current_e", "current_d"]


class CurrentFixAid(Aid):
    """z = a current estimate in NED at the vehicle (WVAM paper eq. 1 or the observer's
    state, observer paper eq. 14), one every ``interval`` seconds.

    Model: z = c(d), the current model of navfusion.filter.states.current_at at the
    vehicle's depth d; H = dc/dx on the current and layer states, dc/dd on dD.
    ``method`` names the estimator (the stream this aid reports as); ``table`` keeps the
    estimator's whole output for currents.csv.
    """

    dof = 3

    def __init__(self, method: str, table: pd.DataFrame, sigma: float, interval: float,
                 datum_height: float, layout: StateLayout,
                 grid: ProfileGrid | None):  # fmt: skip
        self.stream = method
        self.table = table[["t", *COLUMNS]].assign(method=method)
        t_all = table["t"].to_numpy(float)
        picks = np.unique(np.searchsorted(t_all, np.arange(t_all[0], t_all[-1], interval)))
        values = table[COLUMNS].to_numpy(float)[picks]
        super().__init__(t_all[picks], values, layout)
        self.z_n = values
        self.R = np.eye(3) * sigma**2
        self.datum_height = datum_height
        self.augmented = layout.augmented
        self.grid_args = grid_args(grid)
        self.samples = np.ones(len(self.t), np.int64)
        self.reacquire = (
            slice(layout.current, layout.current + 3)
            if layout.current >= 0
            else slice(layout.current_profile, layout.current_profile + 2 * layout.n_layers)
        )

    def compute(self, i, dt, x_nav, nominal, omega_ib_b):
        depth = self.datum_height - x_nav[2] + x_nav[5] * dt
        H = np.zeros((3, self.layout.n))
        c, dc_dd = current_at(nominal, self.augmented, *self.grid_args, depth, H)
        H[:, 2] += dc_dd
        return self.z_n[i] - c, H, self.R
