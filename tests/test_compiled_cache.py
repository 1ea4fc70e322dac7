"""navfusion.compiled_cache: the compile cache one process packs loads in another without
compiling (what a dask campaign ships to its workers), the cache one process exports loads
in an installed copy of the package (what the wheel carries), and the install's warm-up
covers every catalogue filter."""

import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

from navfusion.backends.dvl_ahrs.config import is_dvl_ahrs
from navfusion.catalog import list_entries
from navfusion.compiled_cache import WARM_PASSES
from navfusion.filter.config import load_filter
from navfusion.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]

COMPILE_AND_PACK = """
import pickle, sys
from navfusion import compiled_cache
from navfusion.earth import radii_of_curvature
radii_of_curvature(0.7)
open(sys.argv[1], "wb").write(pickle.dumps(compiled_cache.pack()))
"""

INSTALL_AND_CALL = """
import pickle, sys
from navfusion import compiled_cache
from navfusion.earth import radii_of_curvature
written = compiled_cache.install(pickle.loads(open(sys.argv[1], "rb").read()))
again = compiled_cache.install(pickle.loads(open(sys.argv[1], "rb").read()))
radii_of_curvature(0.7)
stats = radii_of_curvature.stats
print(written, again, sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))
"""

COMPILE_AND_EXPORT = """
import sys
from navfusion import compiled_cache
from navfusion.earth import radii_of_curvature
radii_of_curvature(0.7)
print(compiled_cache.export(sys.argv[1]))
"""

CALL = """
from navfusion.earth import radii_of_curvature
import navfusion
radii_of_curvature(0.7)
stats = radii_of_curvature.stats
print(navfusion.__file__, sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))
"""


def _run(script, cache_dir, *args, path=ROOT, cwd=ROOT):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(path)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(cache_dir)
    done = subprocess.run([sys.executable, "-c", script, *args], env=env, cwd=cwd,
                          capture_output=True, text=True, check=True)  # fmt: skip
    return done.stdout.split()


def test_a_packed_cache_loads_elsewhere_without_compiling(tmp_path):
    packed = tmp_path / "packed.pickle"
    _run(COMPILE_AND_PACK, tmp_path / "first", str(packed))
    modules = pickle.loads(packed.read_bytes())
    files = modules["navfusion.earth"]
    assert any(name.startswith("earth.radii_of_curvature-") for name in files)
    assert {Path(name).suffix for name in files} == {".nbi", ".nbc"}
    second = _run(INSTALL_AND_CALL, tmp_path / "second", str(packed))
    written, again, hits, misses = map(int, second)
    # one function per index written the first time, none the second (kept whole)
    assert written == sum(name.endswith(".nbi") for m in modules.values() for name in m)
    assert again == 0
    assert (hits, misses) == (1, 0)


def test_an_exported_cache_loads_in_an_installed_copy_without_compiling(tmp_path):
    site = tmp_path / "site"
    (written,) = _run(COMPILE_AND_EXPORT, tmp_path / "build-cache", str(site))
    exported = sorted(p.name for p in (site / "navfusion" / "__pycache__").iterdir())
    assert int(written) >= 2 and any(n.startswith("earth.radii_of_curvature-") for n in exported)
    # the installed copy: the package's sources beside the exported files, numba's default
    # (in-tree) cache, as after ``pip install .``
    shutil.copytree(ROOT / "navfusion", site / "navfusion", dirs_exist_ok=True,
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    where, hits, misses = _run(CALL, None, path=site, cwd=tmp_path)
    assert Path(where).is_relative_to(site)
    assert (int(hits), int(misses)) == (1, 0)


def _enabled_aids(filter_name: str) -> set[str]:
    return {aid for aid, table in load_filter(filter_name).aiding if table is not None}


def test_the_warm_up_runs_every_catalogue_filter_and_every_aid_they_enable():
    assert set(WARM_PASSES) == set(list_entries("filters"))
    eskf = [f for f in list_entries("filters") if not is_dvl_ahrs(f)]
    warmed = set()
    for filter_name, scenario in WARM_PASSES.items():
        assert scenario in list_entries("scenarios")
        if filter_name in eskf:
            sensors = load_scenario(scenario)[0].sensors.model_dump()
            # an aid reads its own sensor's stream; the model-derived aids read the controls
            warmed |= {a for a in _enabled_aids(filter_name) if sensors.get(a, sensors["control"])}
    assert set().union(*map(_enabled_aids, eskf)) <= warmed
