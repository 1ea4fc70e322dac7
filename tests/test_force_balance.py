"""Surge through water from the force balance with the water's acceleration: the root of
eq. (6) against the calm-water trim, the kinematic surge acceleration, and a turbulent
mission where the balance follows the water and the calm-water simulation cannot."""

import numpy as np
import pytest

from navfusion.aiding import _model_velocity
from navfusion.aiding.force_balance import force_balance_surge, surge_acceleration
from navfusion.errors import MissionError
from navfusion.filter.config import load_filter, parse_filter
from navfusion.filter.mission_fit import fit_to_mission
from navfusion.metrics import interpolate_to
from navfusion.model import load_params, trim_velocity
from navfusion.model.three_dof import acceleration, stack_inputs
from navfusion.sim.scenario import ScenarioSpec, simulate

TURBULENT = {
    "name": "turbulent-level",
    "description": "4 min level at 10 m in 30 m of water, fast turbulence, bottom lock",
    "seed": 5,
    "datum": {"lat": 50.4, "lon": -4.2},
    "sensors": {"adcp": "dvl-1200khz"},
    "rates": {"imu": 100.0, "dvl": 5.0, "adcp": 1.0},
    "vehicle": {"initial_depth": 10.0},
    "current": {"speed": 0.3, "direction_deg": 160.0, "turbulence_sigma": 0.1,
                "turbulence_tau": 5.0},
    "seabed": {"depth": 30.0},
    "plan": [{"heading_deg": 340.0, "depth": 10.0, "rpm": 700, "duration": 240}],
}  # fmt: skip


def _f_u(params, u, inputs_row):
    alpha, beta, gamma = params.coefficients
    out = np.zeros(3)
    acceleration(params.kind_code, alpha, beta, gamma, params.thrust_gain, np.array([u, 0, 0.0]),
                 inputs_row, np.zeros(len(alpha)), np.zeros(len(beta)), np.zeros(len(gamma)),
                 out)  # fmt: skip
    return out[0]


def test_surge_root_is_the_trim_in_steady_flight_and_balances_an_acceleration():
    params = load_params("gavia-3dof")
    row = stack_inputs(*(np.array([x]) for x in (700.0, 0.0, 0.0, 0.0, 0.0, 0.0)))
    u_trim = trim_velocity(params, row[0])[0]
    zeros = np.zeros(1)
    root = force_balance_surge(params, row, np.array([1.5]), zeros, zeros, zeros, 0.99)
    assert root[0] == pytest.approx(u_trim, abs=1e-9)
    # water accelerating forwards at 0.05 m/s^2 carries the vehicle: less drag is needed
    root = force_balance_surge(params, row, np.array([1.5]), zeros, zeros, np.array([0.05]), 0.99)
    assert root[0] < u_trim
    assert _f_u(params, root[0], row[0]) == pytest.approx(0.99 * 0.05, abs=1e-10)
    # no root (stopped propeller, a large forward acceleration): NaN, not a number
    still = stack_inputs(*(np.array([x]) for x in (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)))
    assert np.isnan(force_balance_surge(params, still, np.ones(1), zeros, zeros, np.ones(1), 1.0))


def test_surge_acceleration_removes_gravity_and_rotation():
    g = 9.81
    pitch = np.radians([0.0, 10.0, -25.0])
    v_b = np.array([[2.0, 0.0, 0.0], [2.0, 0.3, 0.1], [2.0, 0.0, 0.0]])
    q, r = np.array([0.0, 0.02, 0.0]), np.array([0.0, 0.05, 0.0])
    # at rest in the water column the accelerometer reads the reaction to gravity only
    f_x = g * np.sin(pitch) + q * v_b[:, 2] - r * v_b[:, 1]
    np.testing.assert_allclose(surge_acceleration(f_x, pitch, g, v_b, q, r), 0.0, atol=1e-12)
    np.testing.assert_allclose(surge_acceleration(f_x + 0.1, pitch, g, v_b, q, r), 0.1)


def test_surge_choice_is_validated():
    with pytest.raises(MissionError, match="surge"):
        parse_filter({"description": "x", "aiding": {"model_velocity": {"surge": "tow"}}},
                     "f.toml")  # fmt: skip


def test_force_balance_follows_accelerating_water():
    """In 0.1 m/s, 5 s turbulence the calm-water surge errs by centimetres; the force
    balance on the forward pass's attitude follows the water to a few millimetres."""
    mission = simulate(ScenarioSpec.model_validate(TURBULENT))
    full = fit_to_mission(load_filter("full"), mission)
    layout = full.layout()
    c = full.aiding.model_velocity
    surge = {}
    for mode in ("calm_water", "force_balance"):
        config = full.model_copy(update={"aiding": full.aiding.model_copy(
            update={"model_velocity": c.model_copy(update={"surge": mode})})})  # fmt: skip
        aid = _model_velocity(mission, config, layout)
        surge[mode] = (aid.t, aid.items[:, 0], aid.items[:, 3])
    truth = mission.get("truth")
    t, u_fb, var_fb = surge["force_balance"]
    cols = ["roll", "pitch", "yaw", "vn", "ve", "vd", "current_n", "current_e", "current_d"]
    tr = interpolate_to(t, truth, cols)
    p, y = np.radians(tr[:, 1]), np.radians(tr[:, 2])
    w_n = tr[:, 3:6] - tr[:, 6:9]
    u_true = (np.cos(p) * np.cos(y) * w_n[:, 0] + np.cos(p) * np.sin(y) * w_n[:, 1]
              - np.sin(p) * w_n[:, 2])  # fmt: skip
    keep = t > 30.0  # past the start's transient
    calm_err = np.std((surge["calm_water"][1] - u_true)[keep])
    fb_err = np.std((u_fb - u_true)[keep])
    assert fb_err < 0.01 < calm_err
    assert fb_err < calm_err / 4
    assert np.all(var_fb[keep] == pytest.approx(c.surge_sigma**2))
    assert np.all(surge["calm_water"][2] == pytest.approx(c.sigma**2))
