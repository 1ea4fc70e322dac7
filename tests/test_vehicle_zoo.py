"""The simulator's vehicle classes: each has a 6-DOF truth, a 3-DOF entry derived from it and
a scenario that flies it."""

import numpy as np
import pytest

from navfusion.catalog import list_entries
from navfusion.model import load_params
from navfusion.sim.scenario import load_scenario
from navfusion.sim.vehicle import VehicleModel, VehicleParams, three_dof_truth

CLASSES = {"gavia": (2.7, 70.0), "remus100": (1.6, 37.0), "remus600": (3.25, 240.0)}


@pytest.mark.parametrize("name", sorted(CLASSES))
def test_each_class_has_its_truth_its_3dof_entry_and_a_scenario(name):
    hull = VehicleParams.load(name).hull
    assert (hull.length, hull.mass) == CLASSES[name]
    entry = load_params(f"{name}-3dof")
    derived = three_dof_truth(hull)
    scale = np.maximum(np.abs(derived.theta), 1e-3)
    # gavia-3dof was derived by hand (docs/currents.md): 0.6 % on r|r|, q|q|
    np.testing.assert_array_less(np.abs(entry.theta - derived.theta) / scale, 0.007)
    assert entry.xn == pytest.approx(hull.thrust_coefficient)
    assert entry.sigma is not None
    flown = [s for s in list_entries("scenarios") if load_scenario(s)[0].vehicle.name == name]
    assert flown, f"no scenario flies {name}"


@pytest.mark.parametrize("name", sorted(CLASSES))
def test_the_3dof_entry_keeps_the_design_point_of_its_truth(name):
    # steady surge of the 3-DOF model at the design rpm = the 6-DOF truth's design speed
    hull = VehicleParams.load(name).hull
    p = load_params(f"{name}-3dof")
    u = hull.design_rpm * np.sqrt(p.xn / (-p.alpha[2] * p.surge_mass))
    assert u == pytest.approx(hull.design_speed, rel=1e-3)
    assert VehicleModel(hull).rpm_for_speed(hull.design_speed) == pytest.approx(hull.design_rpm)
