"""Wheel build hook: the wheel carries numba's compiled cache of navfusion's filters, so
that the first ``navfusion process`` after ``pip install .`` loads machine code instead of
compiling for about a minute (navfusion.compiled_cache).

The hook asks for the project's runtime dependencies in the build environment
(``dependencies``) and runs navfusion.compiled_cache.warm in a child process of it, with
numba's cache pointed at a temporary folder, then exports the files in the package's
layout and adds them to the wheel. The cache is valid where it was built (this machine's
CPU, Python and numba), which is where ``pip install .`` uses it; elsewhere numba ignores
it and compiles. An editable install (``pip install -e .``) is not warmed: its code is
being changed, and each change recompiles what it touches anyway. ``NAVFUSION_NO_WARM=1``
skips the warm-up and its dependencies (a wheel meant for other machines). A failed
warm-up is reported and leaves a wheel without the cache: the install never fails for it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

SKIP_VARIABLE = "NAVFUSION_NO_WARM"
WARM_AND_EXPORT = (
    "import sys; from navfusion.compiled_cache import warm, export; "
    "passes = warm(); files = export(sys.argv[1]); "
    "print(f'navfusion: {len(passes)} warm passes, {files} cache files')"
)


class CompiledCacheHook(BuildHookInterface):
    PLUGIN_NAME = "custom"

    def dependencies(self) -> list[str]:
        """What the warm-up imports: the project's runtime dependencies."""
        return [] if os.environ.get(SKIP_VARIABLE) else list(self.metadata.core.dependencies)

    def initialize(self, version: str, build_data: dict) -> None:
        if self.target_name != "wheel" or version != "standard" or os.environ.get(SKIP_VARIABLE):
            return
        self._scratch = Path(tempfile.mkdtemp(prefix="navfusion-cache-"))
        tree = self._scratch / "wheel"
        path = os.pathsep.join(p for p in (self.root, os.environ.get("PYTHONPATH")) if p)
        env = dict(os.environ, PYTHONPATH=path, NUMBA_CACHE_DIR=str(self._scratch / "numba"))
        self.app.display_info("navfusion: compiling the filters for the wheel's numba cache")
        result = subprocess.run(
            [sys.executable, "-c", WARM_AND_EXPORT, str(tree)],
            env=env, cwd=self._scratch, capture_output=True, text=True,
        )  # fmt: skip
        if result.returncode != 0:
            self.app.display_warning(
                "navfusion: the compile cache was not built (the first run will compile):\n"
                + result.stderr[-3000:]
            )
            return
        self.app.display_info(result.stdout.strip())
        for file in tree.rglob("*"):
            if file.is_file():
                build_data["force_include"][str(file)] = file.relative_to(tree).as_posix()

    def finalize(self, version: str, build_data: dict, artifact_path: str) -> None:
        scratch = getattr(self, "_scratch", None)
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)
