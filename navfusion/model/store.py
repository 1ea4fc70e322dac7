"""Save and load identified 3-DOF parameters as TOML, one file per vehicle configuration.

A name resolves to ``vehicles/NAME.toml`` (the ``vehicles`` catalogue); anything ending in
``.toml`` is a path of the user's own. Layout:

    [vehicle]            # free description of the configuration (name, length, payload, ...)
    [model]              # kind, xn [N/rpm^2], surge_mass [kg], alpha, beta, gamma, and
                         # optionally alpha_sigma, beta_sigma, gamma_sigma: standard errors
    [identification]     # optional provenance: method, samples, rms errors, ...
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import tomli_w

from navfusion.catalog import catalog_dir, entry_path, read_toml
from navfusion.errors import MissionError
from navfusion.model.three_dof import ThreeDofParams

_TABLES = {"vehicle", "model", "identification"}
_AXES = ("alpha", "beta", "gamma")
_SIGMA_KEYS = tuple(f"{axis}_sigma" for axis in _AXES)
_MODEL_KEYS = {"kind", "xn", "surge_mass", *_AXES, *_SIGMA_KEYS}


def vehicle_path(name_or_path: str | Path) -> Path:
    """Where ``save_params`` writes: the path itself, or vehicles/NAME.toml for a bare name."""
    p = Path(name_or_path)
    return p if p.suffix == ".toml" else catalog_dir("vehicles") / f"{p.name}.toml"


def save_params(
    params: ThreeDofParams,
    name_or_path: str | Path,
    vehicle: dict | None = None,
    identification: dict | None = None,
) -> Path:
    """Write ``params`` (and optional description tables) to TOML; returns the path.

    The coefficients' standard errors (``params.sigma``) go to alpha_sigma, beta_sigma and
    gamma_sigma when the model carries a covariance."""
    path = vehicle_path(name_or_path)
    doc: dict = {}
    if vehicle:
        doc["vehicle"] = dict(vehicle)
    doc["model"] = {
        "kind": params.kind,
        "xn": float(params.xn),
        "surge_mass": float(params.surge_mass),
        "alpha": [float(x) for x in params.alpha],
        "beta": [float(x) for x in params.beta],
        "gamma": [float(x) for x in params.gamma],
    }
    if params.sigma is not None:
        split = np.cumsum([params.alpha.size, params.beta.size])
        for key, sig in zip(_SIGMA_KEYS, np.split(params.sigma, split), strict=True):
            doc["model"][key] = [float(x) for x in sig]
    if identification:
        doc["identification"] = _plain(identification)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(tomli_w.dumps(doc))
    return path


def load_params(name_or_path: str | Path) -> ThreeDofParams:
    """Read the [model] table of a vehicle entry; unknown tables or keys are errors.

    Standard errors (alpha_sigma, beta_sigma, gamma_sigma, all three or none) become a
    diagonal ``covariance``; ``source`` is the entry's path."""
    path = entry_path("vehicles", name_or_path)
    doc = read_toml(path)
    for key in doc:
        if key not in _TABLES:
            raise MissionError(path, f"unknown table {key!r}", column=key)
    model = doc.get("model")
    if not isinstance(model, dict):
        raise MissionError(path, "missing [model] table", column="model")
    for key in model:
        if key not in _MODEL_KEYS:
            raise MissionError(path, f"unknown key {key!r}", column=f"model.{key}")
    for key in ("alpha", "beta", "gamma"):
        if key not in model:
            raise MissionError(path, "missing coefficients", column=f"model.{key}")
    given = [key for key in _SIGMA_KEYS if key in model]
    if given and len(given) < 3:
        missing = sorted(set(_SIGMA_KEYS) - set(given))[0]
        raise MissionError(path, "standard errors need all three axes", column=f"model.{missing}")
    try:
        covariance = None
        if given:
            sigma = np.concatenate([np.array(model[k], dtype=float) for k in _SIGMA_KEYS])
            if np.any(sigma < 0.0):
                raise ValueError("standard errors must not be negative")
            covariance = np.diag(sigma**2)
        return ThreeDofParams(
            np.array(model["alpha"], dtype=float),
            np.array(model["beta"], dtype=float),
            np.array(model["gamma"], dtype=float),
            xn=float(model.get("xn", 95e-6)),
            surge_mass=float(model.get("surge_mass", 70.75)),
            kind=str(model.get("kind", "linear")),
            covariance=covariance,
            source=str(path),
        )
    except (TypeError, ValueError) as exc:
        raise MissionError(path, str(exc), column="model") from exc


def _plain(d: dict) -> dict:
    """numpy scalars and arrays to TOML-writable Python values."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out[k] = _plain(v)
        elif isinstance(v, np.ndarray):
            out[k] = v.tolist()
        elif isinstance(v, np.generic):
            out[k] = v.item()
        else:
            out[k] = v
    return out
