"""The on-disk cache of observer designs: solved once per model, read back after."""

import os

import numpy as np
import pytest

from navfusion.currents import design_cache, observer
from navfusion.model import load_params


@pytest.fixture
def counted(monkeypatch, tmp_path):
    """design_observer replaced by a counter (the real LMI solve takes seconds)."""
    monkeypatch.setenv("NAVFUSION_CACHE_DIR", str(tmp_path / "cache"))
    calls = []

    def design(params):
        calls.append(params)
        return {"gain": float(np.sum(params.theta)), "n": len(calls)}

    monkeypatch.setattr(observer, "design_observer", design)
    return calls


def test_a_design_is_solved_once_and_read_back(counted, tmp_path):
    params = load_params("gavia-3dof")
    first = design_cache.cached_design(params)
    again = design_cache.cached_design(params)
    assert len(counted) == 1 and again == first
    (entry,) = (tmp_path / "cache").glob("observer-*.pkl")
    other = params.with_theta(params.theta * 1.01)  # another vehicle's model: another design
    design_cache.cached_design(other)
    assert len(counted) == 2 and len(list((tmp_path / "cache").glob("*.pkl"))) == 2
    entry.write_bytes(b"not a pickle")  # an unreadable entry is designed again
    assert design_cache.cached_design(params)["n"] == 3


def test_an_unwritable_cache_costs_only_the_solve(counted, tmp_path, monkeypatch):
    blocked = tmp_path / "blocked"
    blocked.write_text("a file where the folder should be")
    monkeypatch.setenv("NAVFUSION_CACHE_DIR", str(blocked / "cache"))
    params = load_params("gavia-3dof")
    assert design_cache.cached_design(params)["n"] == 1
    assert design_cache.cached_design(params)["n"] == 2
    assert not os.path.isdir(blocked)
