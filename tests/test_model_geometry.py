"""Hull physics and the geometry prior of the 3-DOF model (navfusion.model.hull, .geometry)."""

import numpy as np
import pytest

from navfusion.model import load_params
from navfusion.model.geometry import HullPhysics, derive_three_dof, geometry_prior
from navfusion.model.hull import lamb_k_factors, spheroid_added_mass

# Lamb (1932), Hydrodynamics, sec. 373: k-factors of prolate spheroids by a/b
LAMB_TABLE = [
    (1.50, 0.305, 0.621, 0.094),
    (2.00, 0.209, 0.702, 0.240),
    (2.99, 0.122, 0.803, 0.465),
    (3.99, 0.082, 0.860, 0.608),
    (4.99, 0.059, 0.895, 0.701),
    (6.01, 0.045, 0.918, 0.764),
    (8.01, 0.029, 0.945, 0.840),
    (9.97, 0.021, 0.960, 0.883),
]

GAVIA = {
    "length": 2.7,
    "diameter": 0.2,
    "mass": 70.0,
    "fin_area": 0.01,
    "fin_count": 4,
    "nominal_rpm": 700.0,
    "nominal_speed": 2.04,
    "cg": [0.0, 0.0, 0.01],
}


@pytest.mark.parametrize(("ratio", "k1", "k2", "k_rot"), LAMB_TABLE)
def test_k_factors_match_lambs_table(ratio, k1, k2, k_rot):
    got = lamb_k_factors(ratio, 1.0)
    np.testing.assert_allclose(got, (k1, k2, k_rot), atol=2.5e-3)


def test_k_factors_tend_to_the_slender_and_sphere_limits():
    # a sphere: k1 = k2 = 1/2, k' = 0; a slender body: k1 -> 0, k2 -> 1, k' -> 1
    np.testing.assert_allclose(lamb_k_factors(1.0001, 1.0), (0.5, 0.5, 0.0), atol=1e-3)
    k1, k2, k_rot = lamb_k_factors(200.0, 1.0)
    assert k1 < 1e-3 and k2 > 0.999 and k_rot > 0.99


def test_spheroid_added_mass_is_k_times_displaced_mass():
    # Gavia, docs/vehicle-model.md: m_s = 58.0 kg, X_udot = -0.75, Y_vdot = -56.5, M_qdot = -19.7
    added = spheroid_added_mass(2.7, 0.2, 1025.0)
    m_s = 4 / 3 * np.pi * 1025.0 * 1.35 * 0.1**2
    assert m_s == pytest.approx(58.0, abs=0.05)
    assert added["X_udot"] == pytest.approx(-0.75, abs=0.01)
    assert added["Y_vdot"] == added["Z_wdot"] == pytest.approx(-56.5, abs=0.05)
    assert added["M_qdot"] == added["N_rdot"] == pytest.approx(-19.7, abs=0.05)


def test_hull_physics_reproduce_the_hand_derived_gavia_entry():
    # docs/currents.md sec. 1 with Xn = 95e-6 known: the same physics term by term
    entry = load_params("gavia-3dof")
    hull = HullPhysics(2.7, 0.2, 70.0, 95e-6, 700.0, 2.04, buoyancy_excess=0.5, z_g=0.01)
    got = derive_three_dof(hull)
    assert got.surge_mass == pytest.approx(entry.surge_mass, rel=1e-4)
    scale = np.maximum(np.abs(entry.theta), 1e-3)
    # b3/g3 (r|r|, q|q|) differ by 0.6 %: the hand derivation's hull integral was coarser
    np.testing.assert_array_less(np.abs(got.theta - entry.theta) / scale, 0.007)


def test_gavia_prior_from_geometry_covers_the_entry():
    entry = load_params("gavia-3dof")
    prior = geometry_prior(GAVIA)
    sigma = prior.sigma
    # every coefficient within 2 sigma of the entry derived by hand (independent check);
    # coefficients of zero variance are symmetry zeros and match exactly
    dev = np.abs(prior.params.theta - entry.theta)
    assert np.all(dev <= 2.0 * sigma + 1e-9), np.flatnonzero(dev > 2.0 * sigma + 1e-9)
    # the design point is kept exactly: steady speed^2 / rpm^2 = Xn / (-a3 m_x)
    p = prior.params
    assert p.xn / (-p.alpha[2] * p.surge_mass) == pytest.approx(2.04**2 / 700**2, rel=1e-9)
    # damping is negative for certain (more than 2 sigma from zero)
    for value, s in ((p.alpha[2], sigma[2]), (p.beta[1], sigma[9]), (p.gamma[1], sigma[16])):
        assert value < -2.0 * s


def test_prior_of_a_bare_geometry_is_wider_and_still_damps():
    bare = geometry_prior({"length": 1.6, "diameter": 0.19, "mass": 37.0})
    full = geometry_prior({**GAVIA, "length": 1.6, "diameter": 0.19, "mass": 37.0})
    # no design point: thrust from the propeller law of an assumed propeller, wider than
    # thrust = drag at a stated design point
    assert bare.xn_sigma / bare.params.xn > full.xn_sigma / full.params.xn
    assert bare.params.alpha[2] < 0 and bare.params.beta[1] < 0 and bare.params.gamma[1] < 0
    assert np.all(np.linalg.eigvalsh(bare.covariance) > -1e-12)
    with pytest.raises(ValueError, match="positive mass"):
        geometry_prior({"length": 1.6, "diameter": 0.19})


@pytest.mark.parametrize("name", ["gavia", "remus100", "remus600"])
def test_bare_priors_cover_each_class_truth(name):
    """From length, diameter, mass and the logged cruise rpm alone, every coefficient of the
    class's 3-DOF truth (derived from its 6-DOF entry) lies within 2 sigma of the prior, and
    the prior cruises at the typical 1.7 m/s at that rpm."""
    from navfusion.sim.vehicle import VehicleParams, three_dof_truth

    hull = VehicleParams.load(name).hull
    truth = three_dof_truth(hull)
    prior = geometry_prior({"length": hull.length, "diameter": hull.diameter,
                            "mass": hull.mass, "cruise_rpm": hull.design_rpm})  # fmt: skip
    dev = np.abs(prior.params.theta - truth.theta)
    assert np.all(dev <= 2.0 * prior.sigma + 1e-9), np.flatnonzero(dev > 2.0 * prior.sigma)
    p = prior.params
    speed = hull.design_rpm * np.sqrt(p.xn / (-p.alpha[2] * p.surge_mass))
    assert speed == pytest.approx(1.7, rel=1e-9)


def test_mission_settings_take_the_optional_geometry_keys():
    from navfusion.errors import MissionError
    from navfusion.io.settings import validate_settings

    base = {"datum": {"lat": 41.5, "lon": -70.6}}
    vehicle = {"name": "x", "length": 1.6, "diameter": 0.19, "mass": 37.0, "fin_area": 0.007,
               "fin_count": 4, "propeller_diameter": 0.14, "nominal_rpm": 1500,
               "nominal_speed": 1.54, "cg": [0.0, 0.0, 0.02]}  # fmt: skip
    s = validate_settings({**base, "vehicle": vehicle}, "mission.toml").vehicle
    assert (s.fin_count, s.nominal_rpm, s.cg) == (4, 1500.0, (0.0, 0.0, 0.02))
    prior = geometry_prior({k: getattr(s, k) for k in s.model_fields_set})
    assert prior.params.xn == pytest.approx(0.3 * 1025 * 0.14**4 / 3600)  # propeller law
    for bad in ({"cg": [0.0, 0.02]}, {"fin_count": 0}, {"nominal_speed": -1.0}):
        with pytest.raises(MissionError):
            validate_settings({**base, "vehicle": {**vehicle, **bad}}, "mission.toml")
