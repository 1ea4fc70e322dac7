"""Vehicle motion-response model for model aiding: the observer paper's 3-DOF model, its
nonlinear extension, a prior from the vehicle's geometry, identification from its own log
(regularised by that prior), and per-vehicle storage."""

from navfusion.model.geometry import (
    FACTORS,
    GeometryPrior,
    HullPhysics,
    derive_three_dof,
    geometry_prior,
)
from navfusion.model.hull import lamb_k_factors, spheroid_added_mass
from navfusion.model.identification import (
    RegressionData,
    RlsResult,
    least_squares_fit,
    output_floor,
    prediction_error_fit,
    regression_data,
    rls_identify,
    settling_time,
    signed_projection,
    standard_errors,
)
from navfusion.model.store import load_params, save_params
from navfusion.model.three_dof import (
    ThreeDofParams,
    body_rates_from_euler,
    regressor_names,
    regressors,
    simulate_calm_water,
    time_derivative,
    trim_velocity,
)

__all__ = [
    "FACTORS",
    "GeometryPrior",
    "HullPhysics",
    "RegressionData",
    "RlsResult",
    "ThreeDofParams",
    "body_rates_from_euler",
    "derive_three_dof",
    "geometry_prior",
    "lamb_k_factors",
    "least_squares_fit",
    "load_params",
    "prediction_error_fit",
    "regression_data",
    "regressor_names",
    "regressors",
    "rls_identify",
    "save_params",
    "output_floor",
    "settling_time",
    "signed_projection",
    "spheroid_added_mass",
    "standard_errors",
    "simulate_calm_water",
    "time_derivative",
    "trim_velocity",
]
