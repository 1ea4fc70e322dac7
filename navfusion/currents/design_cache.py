"""On-disk cache of observer designs.

The LMI behind the high-gain observer's gain (navfusion.currents.lmi, observer paper eq.
16) takes about two seconds to solve, and its inputs are only the vehicle's 3-DOF model.
Every process that fuses the observer's current would solve it again; ``cached_design``
keeps each design in the user's cache (``$NAVFUSION_CACHE_DIR``, else
``$XDG_CACHE_HOME/navfusion`` or ``~/.cache/navfusion``, else the temporary folder), keyed
by the model's numbers and the source of the design code, so a changed model or a changed
design gets a new entry. An unreadable entry is designed again; a cache that cannot be
written costs only the solve.
"""

from __future__ import annotations

import hashlib
import inspect
import os
import pickle
import tempfile
from pathlib import Path

import numpy as np

from navfusion.currents import lmi, observer
from navfusion.model.three_dof import ThreeDofParams


def cache_dir() -> Path:
    """Where designs are kept (see the module docstring)."""
    if os.environ.get("NAVFUSION_CACHE_DIR"):
        return Path(os.environ["NAVFUSION_CACHE_DIR"])
    user = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "navfusion"
    try:
        user.mkdir(parents=True, exist_ok=True)
        if os.access(user, os.W_OK):
            return user
    except OSError:
        pass
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir()) / f"navfusion-{uid}"


def _key(params: ThreeDofParams) -> str:
    digest = hashlib.sha256()
    digest.update(repr((params.kind, params.xn, params.surge_mass)).encode())
    digest.update(np.asarray(params.theta, dtype=float).tobytes())
    for module in (lmi, observer):  # a changed design method is a new design
        digest.update(inspect.getsource(module).encode())
    return digest.hexdigest()[:32]


def cached_design(params: ThreeDofParams) -> observer.ObserverDesign:
    """observer.design_observer(params), from the cache when it holds it."""
    path = cache_dir() / f"observer-{_key(params)}.pkl"
    try:
        return pickle.loads(path.read_bytes())
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError):
        pass
    design = observer.design_observer(params)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_suffix(f".{os.getpid()}.tmp")
        partial.write_bytes(pickle.dumps(design))
        partial.replace(path)  # atomic: a concurrent reader sees all of it or nothing
    except OSError:
        pass
    return design
