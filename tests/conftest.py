"""Test-session setup: caches the library writes go to a temporary folder, not the user's."""

import pytest


@pytest.fixture(autouse=True, scope="session")
def _private_design_cache(tmp_path_factory):
    """Observer designs (navfusion.currents.design_cache) are cached per session: a test
    run must neither read a stale design from the user's cache nor leave one there."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("NAVFUSION_CACHE_DIR", str(tmp_path_factory.mktemp("navfusion-cache")))
        yield
