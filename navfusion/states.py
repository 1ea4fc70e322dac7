"""Layout of the error-state vector: the 15 base states and the augmented ones.

Every error state is ``truth - estimate`` (the correction that is added to the nominal
state): the negative of Groves' ``estimate - truth`` (Groves section 14.1.1). The
linearized model is linear, so flipping the sign of every state leaves Groves' system
matrix (eqs. 14.63-14.71) unchanged; measurement matrices are derivatives of the
measurement with respect to the true state.

=========  =====  ==============================================================
slice      size   meaning
=========  =====  ==============================================================
POS        3      position error in NED metres at the estimate: (R_N+h) dlat,
                  (R_E+h) cos(lat) dlon, -dh
VEL        3      velocity error dv_n [m/s]
ATT        3      attitude error psi [rad]: C_bn_true = (I + [psi x]) C_bn_est,
                  Groves' small-angle misalignment in NED with the sign flipped
BA         3      accelerometer bias error [m/s^2], first-order Gauss-Markov
BG         3      gyro bias error [rad/s], first-order Gauss-Markov
dvl_scale  1      DVL scale-factor error (dimensionless), random constant
dvl_mis    3      DVL misalignment [rad], small rotation, random constant
current    3      water current in NED [m/s], first-order Gauss-Markov
depth_bias 1      pressure-depth offset [m], random constant
dvl_bias   3      DVL velocity offset in body axes [m/s], random constant
model_bias 3      error of the model-aided velocity in body axes [m/s], first-order
                  Gauss-Markov: the model's error is correlated over seconds
heading_b  1      slowly wandering error of the attitude stream's heading [rad] (a
                  compass's deviation with the vehicle's own magnetism), random walk
profile    2 L    current-profile layers: north, east water current [m/s] of L depth
                  layers (random walks or Gauss-Markov), the depth profile the ADCP
                  water track maps
=========  =====  ==============================================================

Augmented states come in this order, each only when the filter configuration declares it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

POS = slice(0, 3)
VEL = slice(3, 6)
ATT = slice(6, 9)
BA = slice(9, 12)
BG = slice(12, 15)
N_BASE = 15
# the states driven by the IMU's noise (velocity, attitude, the biases): what the online
# IMU-noise scale multiplies (filter.loop.fuse)
IMU_NOISE = slice(VEL.start, BG.stop)

ABSENT = -1  # index of an augmented state that the configuration does not declare
# the members of StateLayout.augmented, which the compiled error and aid models read
AUG_DVL_SCALE, AUG_DVL_MISALIGNMENT, AUG_CURRENT, AUG_PROFILE, AUG_N_LAYERS, AUG_MODEL_BIAS = range(
    6
)
# the members of StateLayout.measurement_indices (navfusion.aiding.kernels.measure)
IDX_N, IDX_DVL_SCALE, IDX_DVL_MISALIGNMENT, IDX_DVL_BIAS, IDX_DEPTH_BIAS, IDX_HEADING_BIAS = range(
    6
)
# the members of ProcessModel.tau: correlation times [s] (navfusion.filter.noise)
TAU_ACCEL_BIAS, TAU_GYRO_BIAS, TAU_CURRENT, TAU_PROFILE, TAU_MODEL_BIAS = range(5)


@dataclass(frozen=True)
class StateLayout:
    """Where each state lives in the error vector; augmented starts are ABSENT when unused."""

    n: int
    dvl_scale: int = ABSENT
    dvl_misalignment: int = ABSENT
    current: int = ABSENT
    depth_bias: int = ABSENT
    dvl_bias: int = ABSENT
    model_bias: int = ABSENT
    heading_bias: int = ABSENT
    current_profile: int = ABSENT
    n_layers: int = 0

    @classmethod
    def build(
        cls,
        dvl_scale: bool,
        dvl_misalignment: bool,
        current: bool,
        depth_bias: bool = False,
        n_layers: int = 0,
        dvl_bias: bool = False,
        model_bias: bool = False,
        heading_bias: bool = False,
    ) -> StateLayout:
        """Base states followed by the declared augmented states, in the documented order.

        ``n_layers`` > 0 declares the current profile: layer j's north and east current
        are states ``current_profile + 2 j`` and ``+ 2 j + 1``.
        """
        n = N_BASE
        starts = {}
        for name, size, wanted in (
            ("dvl_scale", 1, dvl_scale),
            ("dvl_misalignment", 3, dvl_misalignment),
            ("current", 3, current),
            ("depth_bias", 1, depth_bias),
            ("dvl_bias", 3, dvl_bias),
            ("model_bias", 3, model_bias),
            ("heading_bias", 1, heading_bias),
            ("current_profile", 2 * n_layers, n_layers > 0),
        ):
            if wanted:
                starts[name] = n
                n += size
        return cls(n=n, n_layers=n_layers, **starts)

    @property
    def augmented(self) -> np.ndarray:
        """(dvl_scale, dvl_misalignment, current, current_profile, n_layers, model_bias):
        the starts (ABSENT when undeclared) and layer count the compiled models read."""
        return np.array([self.dvl_scale, self.dvl_misalignment, self.current,
                         self.current_profile, self.n_layers, self.model_bias],
                        np.int64)  # fmt: skip

    @property
    def measurement_indices(self) -> np.ndarray:
        """(n, dvl_scale, dvl_misalignment, dvl_bias, depth_bias, heading_bias): what the
        compiled measurement models read (navfusion.aiding.kernels)."""
        return np.array([self.n, self.dvl_scale, self.dvl_misalignment, self.dvl_bias,
                         self.depth_bias, self.heading_bias], np.int64)  # fmt: skip

    @property
    def profile(self) -> slice:
        """The current-profile layer states (empty without a profile)."""
        start = max(self.current_profile, 0)
        return slice(start, start + 2 * self.n_layers)

    @property
    def water_states(self) -> np.ndarray:
        """1.0 on the current and current-profile states, 0.0 elsewhere (n,): what an
        ensemble that only maps the water may update (navfusion.filter.eskf.consider)."""
        mask = np.zeros(self.n)
        if self.current != ABSENT:
            mask[self.current : self.current + 3] = 1.0
        mask[self.profile] = 1.0
        return mask

    @property
    def has_current(self) -> bool:
        """The filter estimates the water current (at the vehicle, in layers, or both)."""
        return self.current != ABSENT or self.current_profile != ABSENT

    @property
    def names(self) -> list[str]:
        """One short name per state, for tables and error messages."""
        names = [f"{g}_{a}" for g in ("pos", "vel", "att") for a in "ned"]
        names += [f"{g}_{a}" for g in ("ba", "bg") for a in "xyz"]
        if self.dvl_scale != ABSENT:
            names.append("dvl_scale")
        if self.dvl_misalignment != ABSENT:
            names += [f"dvl_mis_{a}" for a in "xyz"]
        if self.current != ABSENT:
            names += [f"current_{a}" for a in "ned"]
        if self.depth_bias != ABSENT:
            names.append("depth_bias")
        if self.dvl_bias != ABSENT:
            names += [f"dvl_bias_{a}" for a in "xyz"]
        if self.model_bias != ABSENT:
            names += [f"model_bias_{a}" for a in "xyz"]
        if self.heading_bias != ABSENT:
            names.append("heading_bias")
        for j in range(self.n_layers):
            names += [f"layer{j}_n", f"layer{j}_e"]
        return names


@dataclass(frozen=True)
class ProfileGrid:
    """Depth layers of the current profile: centres at top + (j + 1/2) thickness.

    The current at a depth is the linear interpolation between the two nearest layer
    centres (held constant above the first centre and below the last).
    """

    top: float
    thickness: float
    n_layers: int

    def weights(self, depth: np.ndarray):
        """Lower layer j0, weights (w0 on j0, w1 on j0 + 1) and dw1/d(depth) per depth
        (layer_weight at each)."""
        depth = np.asarray(depth, dtype=float)
        return _layer_weights(depth.ravel(), self.top, self.thickness, self.n_layers)


@njit(cache=True)
def layer_weight(depth: float, top: float, thickness: float, n_layers: int):
    """(j0, f, dw): the lower of the two layers whose centres bracket ``depth``, the weight
    f of the upper one (1 - f of the lower; held at 0 or 1 above the first centre and
    below the last) and df/d(depth) (0 where f is held)."""
    s = (depth - top) / thickness - 0.5
    j0 = int(min(max(np.floor(s), 0.0), n_layers - 2.0))
    f = s - j0
    dw = 1.0 / thickness if 0.0 < f < 1.0 else 0.0
    return j0, min(max(f, 0.0), 1.0), dw


@njit(cache=True)
def _layer_weights(depth: np.ndarray, top: float, thickness: float, n_layers: int):
    m = depth.shape[0]
    j0 = np.empty(m, np.int64)
    w1 = np.empty(m)
    dw = np.empty(m)
    for k in range(m):
        j0[k], w1[k], dw[k] = layer_weight(depth[k], top, thickness, n_layers)
    return j0, 1.0 - w1, w1, dw


def grid_args(grid: ProfileGrid | None) -> tuple[float, float]:
    """(top, thickness) of the grid for the compiled current_at (unused without layers)."""
    return (grid.top, grid.thickness) if grid is not None else (0.0, 1.0)


@njit(cache=True)
def current_terms(nominal: np.ndarray, augmented: np.ndarray, top: float, thickness: float,
                  depth: float):  # fmt: skip
    """current_at without arrays, for kernels that call it per ADCP bin: (c_n, c_e, c_d,
    dc_n/dd, dc_e/dd, k0, f), k0 the first of the four layer columns (north and east of
    layer j0 of layer_weight, then of layer j0 + 1; -1 without layers) and f the weight
    of layer j0 + 1 (1 - f of layer j0)."""
    c_n = c_e = c_d = 0.0
    dn = de = 0.0
    i_cur, i_prof = augmented[AUG_CURRENT], augmented[AUG_PROFILE]
    n_layers = augmented[AUG_N_LAYERS]
    k0, f = -1, 0.0
    if i_cur >= 0:
        c_n, c_e, c_d = nominal[i_cur], nominal[i_cur + 1], nominal[i_cur + 2]
    if i_prof >= 0:
        j0, f, dw = layer_weight(depth, top, thickness, n_layers)
        k0 = i_prof + 2 * j0
        c_n += (1.0 - f) * nominal[k0] + f * nominal[k0 + 2]
        c_e += (1.0 - f) * nominal[k0 + 1] + f * nominal[k0 + 3]
        dn = dw * (nominal[k0 + 2] - nominal[k0])
        de = dw * (nominal[k0 + 3] - nominal[k0 + 1])
    return c_n, c_e, c_d, dn, de, k0, f


@njit(cache=True)
def current_at(nominal: np.ndarray, augmented: np.ndarray, top: float, thickness: float,
               depth: float, J: np.ndarray):  # fmt: skip
    """Water current in NED at one depth from the estimated states, and its Jacobian.

    c(d) = c_vehicle + sum_j w_j(d) [L_j; 0]: the Gauss-Markov current (uniform, the part
    that varies fast) plus the profile layers linearly interpolated (layer_weight; the part
    that varies with depth), each only when declared (``augmented`` is
    StateLayout.augmented; ``top``, ``thickness`` the grid's). Writes dc/d(dx) into the
    current and layer columns of J (3, n), which the caller zeroes, and returns c (3,) and
    dc/d(depth) (3,) (current_terms).
    """
    c_n, c_e, c_d, dn, de, k0, f = current_terms(nominal, augmented, top, thickness, depth)
    i_cur = augmented[AUG_CURRENT]
    if i_cur >= 0:
        for a in range(3):
            J[a, i_cur + a] = 1.0
    if k0 >= 0:
        for a in range(2):
            J[a, k0 + a] = 1.0 - f
            J[a, k0 + 2 + a] = f
    return np.array([c_n, c_e, c_d]), np.array([dn, de, 0.0])


def vehicle_current(layout: StateLayout, grid: ProfileGrid | None, nominal: np.ndarray,
                    variances: np.ndarray, depth: np.ndarray):  # fmt: skip
    """Current in NED at the vehicle per epoch (E, 3) and its one-sigma (E, 3).

    The estimate is ``current_at``'s, with the layer weights of ProfileGrid.weights; the
    sigma combines the variances of the contributing states as if they were uncorrelated
    (only variances are kept per epoch).
    """
    E = len(depth)
    c = np.zeros((E, 3))
    var = np.zeros((E, 3))
    if layout.current != ABSENT:
        s = slice(layout.current, layout.current + 3)
        c += nominal[:, s]
        var += variances[:, s]
    if layout.current_profile != ABSENT:
        j0, w0, w1, _ = grid.weights(depth)
        rows = np.arange(E)
        for a in range(2):
            k0 = layout.current_profile + 2 * j0 + a
            c[:, a] += w0 * nominal[rows, k0] + w1 * nominal[rows, k0 + 2]
            var[:, a] += w0**2 * variances[rows, k0] + w1**2 * variances[rows, k0 + 2]
    return c, np.sqrt(var)
