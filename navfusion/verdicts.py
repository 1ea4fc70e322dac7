"""Plain-words verdicts on a processed run: which streams it lost, which it disbelieved.

A run is suspect for a stream when

- the stream lost more than ``LOST_FRACTION`` (10 %) of its rows: refused for any reason
  but ``not_fused`` / ``not_selected`` (the configuration's choice, not a loss) and
  ``duplicate`` (a repeated row is no measurement; it is not counted in the rows either),
  or outside the IMU's span; or
- the mean normalised innovation squared (NIS) of its accepted measurements lies outside
  its band. For a consistent filter, NIS = nu^T S^-1 nu is chi-square with dof degrees
  of freedom (Bar-Shalom, Li & Kirubarajan 2001, sec. 5.4), so the mean of n of them lies
  in [chi2.ppf(0.0005, n dof), chi2.ppf(0.9995, n dof)] / n with probability 0.999 when
  they are independent. A filter's innovations are not quite independent and a good
  model never matches a real sensor exactly, so the band is widened to at least
  [dof / 4, 2 dof]: innovations half or 1.4 times the size their sigma predicts pass.

Each verdict names the stream, the counts by reason, and, for the NIS, how many times the
size its sigma allows the innovations are (sqrt(mean NIS / dof)), the sigma the filter
used and the one mission.toml states. ``verdicts`` works from metrics.json and
innovations.csv alone, so a report can recompute them from a run folder.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.stats import chi2

from navfusion.rotation import wrap_degrees

LOST_FRACTION = 0.10
BAND_PROBABILITY = 0.999
BAND_FLOOR = (0.25, 2.0)  # the band is at least [0.25 dof, 2 dof]
# the configuration's choice, and a logger's repeated rows: not measurements lost
NOT_A_LOSS = ("not_fused", "not_selected", "duplicate")
# stream -> (mission.toml key, unit) of the sigma mission.toml states for it
STATED = {"dvl": ("[dvl] sigma", "m/s"), "depth": ("[depth] sigma", "m"),
          "usbl": ("[usbl] sigma_h", "m"), "gnss": ("[gnss] sigma_h", "m"),
          "attitude": ("[heading] sigma", "deg"), "adcp": ("[adcp] sigma", "m/s")}  # fmt: skip
NOISE_RAISED = 1.5  # an online noise factor from which the stated figure is called wrong
SMOOTHED_OUTSIDE = 0.01  # forward-smoothed disagreement at more epochs is inconsistent
SOFTENED_SAID = 0.05  # a stream with more of its used samples softened is said so
UNITS = {"dvl": "m/s", "depth": "m", "usbl": "m", "gnss": "m", "adcp": "m/s", "attitude": "deg",
         "model_velocity": "m/s", "wvam": "m/s", "observer": "m/s"}  # fmt: skip


def nis_band(n: int, dof: float) -> tuple[float, float]:
    """The band the mean of ``n`` NIS values of ``dof`` degrees of freedom should lie in.

    Parameters
    ----------
    n : int
        Number of NIS values averaged.
    dof : float
        Degrees of freedom of each.

    Returns
    -------
    tuple of float
        (low, high): the two-sided BAND_PROBABILITY chi-square interval of the mean,
        widened to at least BAND_FLOOR times dof.
    """
    tail = (1.0 - BAND_PROBABILITY) / 2.0
    low = chi2.ppf(tail, n * dof) / n
    high = chi2.ppf(1.0 - tail, n * dof) / n
    return min(low, BAND_FLOOR[0] * dof), max(high, BAND_FLOOR[1] * dof)


def stream_sigmas(mission, config=None) -> dict[str, dict]:
    """The measurement sigma the filter used per aided stream and the one mission.toml states.

    Parameters
    ----------
    mission : navfusion.io.Mission
        The mission processed.
    config : navfusion.filter.config.FilterConfig or None
        The filter configuration (None for dead reckoning, which has no gate).

    Returns
    -------
    dict
        stream -> {"used", "unit", "stated", "key"}; ``stated`` and ``key`` are None where
        mission.toml has no sigma for the stream. ``used`` is the median per-fix sigma_h
        for USBL and GNSS fixes that carry one.
    """
    s = mission.settings
    out: dict[str, dict] = {}

    def put(stream, used, stated=None):
        key = STATED.get(stream, (None,))[0] if stated is not None else None
        out[stream] = {"used": float(used), "unit": UNITS.get(stream, ""),
                       "stated": None if stated is None else float(stated), "key": key}  # fmt: skip

    def per_fix(name, default):
        frame = mission.get(name)
        if frame is not None and "sigma_h" in frame:
            sigma = frame["sigma_h"].to_numpy(float)
            sigma = sigma[np.isfinite(sigma) & (sigma > 0)]
            if sigma.size:
                return float(np.median(sigma))
        return default

    aiding = getattr(config, "aiding", None)

    def scale(name):  # a tuned filter's sigma_scale on the mission's figure
        c = getattr(aiding, name, None)
        return getattr(c, "sigma_scale", 1.0) if c is not None else 1.0

    # the same rules as the aids' builders (navfusion.aiding): the mission's figures win
    put("dvl", s.dvl.sigma * scale("dvl"), s.dvl.sigma)
    put("depth", s.depth.sigma * scale("depth"), s.depth.sigma)
    put("usbl", per_fix("usbl", s.usbl.sigma_h) * scale("usbl"), s.usbl.sigma_h)
    gnss = s.gnss.sigma_h
    if gnss is None:
        from navfusion.sensor_specs import load_sensor

        gnss = load_sensor("gnss").sigma_h_m
    put("gnss", per_fix("gnss", gnss) * scale("gnss"), s.gnss.sigma_h)
    put("attitude", s.heading.sigma * scale("attitude"), s.heading.sigma)
    adcp = getattr(aiding, "adcp", None)
    if adcp is not None:
        stated = s.adcp.sigma
        put("adcp", (stated if stated is not None else adcp.sigma) * adcp.sigma_scale, stated)
    for name in ("model_velocity", "wvam", "observer"):
        c = getattr(aiding, name, None)
        if c is not None:
            put(name, c.sigma * c.sigma_scale)
    present = set(mission.streams) | set(getattr(aiding, "enabled", ()))
    return {name: entry for name, entry in out.items() if name in present}


def _lost(stream: str, entry: dict) -> dict | None:
    rows = int(entry.get("rows", 0)) - int(entry.get("refused", {}).get("duplicate", 0))
    refused = {k: int(v) for k, v in entry.get("refused", {}).items() if k not in NOT_A_LOSS}
    outside = int(entry.get("outside_span", 0))
    if outside:
        refused["outside_span"] = outside
    lost = sum(refused.values())
    if not rows or lost <= LOST_FRACTION * rows:
        return None
    reasons = ", ".join(f"{k} {v}" for k, v in sorted(refused.items(), key=lambda kv: -kv[1]))
    return {
        "stream": stream, "problem": "lost_rows", "rows": rows, "lost": lost,
        "by_reason": dict(sorted(refused.items())),
        "text": f"{stream}: lost {lost} of its {rows} rows ({lost / rows:.0%}): {reasons}",
    }  # fmt: skip


def nis_summary(table: pd.DataFrame) -> tuple[int, float, float, float, float] | None:
    """The mean NIS of a stream's accepted samples and the band it should lie in.

    Parameters
    ----------
    table : pandas.DataFrame
        One stream's rows of innovations.csv (nis, dof, accepted).

    Returns
    -------
    tuple or None
        (n, dof, mean, low, high): the accepted samples, their median dof, mean NIS and
        ``nis_band``; None without an accepted sample or with an absurd mean.
    """
    accepted = table[table["accepted"].astype(bool)]
    if accepted.empty:
        return None
    n = len(accepted)
    dof = float(np.median(accepted["dof"].to_numpy(float)))
    mean = float(np.mean(accepted["nis"].to_numpy(float)))
    if not (dof > 0 and np.isfinite(mean)):
        return None
    return (n, dof, mean, *nis_band(n, dof))


def _nis(stream: str, table: pd.DataFrame, sigma: dict | None) -> dict | None:
    summary = nis_summary(table)
    if summary is None:
        return None
    n, dof, mean, low, high = summary
    if low <= mean <= high:
        return None
    ratio = float(np.sqrt(mean / dof))
    size = f"innovations {ratio:.2g}x the size"
    if sigma is not None:
        size += f" its sigma {sigma['used']:.3g} {sigma['unit']} allows".replace("  ", " ")
    else:
        size += " the filter allows"
    text = (f"{stream}: {size} (mean NIS {mean:.3g} over {n} accepted, "
            f"band {low:.3g} to {high:.3g} for dof {dof:g})")  # fmt: skip
    if sigma is not None and sigma.get("stated") is not None:
        text += f"; mission.toml {sigma['key']} is {sigma['stated']:.3g} {sigma['unit']}"
    text += (": the filter is overconfident for it" if mean > high
             else ": its sigma is pessimistic")  # fmt: skip
    return {
        "stream": stream, "problem": "nis_high" if mean > high else "nis_low",
        "mean_nis": mean, "n": n, "dof": dof, "band": [low, high], "ratio": ratio,
        "sigma_used": None if sigma is None else sigma["used"],
        "sigma_stated": None if sigma is None else sigma.get("stated"), "text": text,
    }  # fmt: skip


def verdicts(metrics: dict, innovations: pd.DataFrame | None = None,
             sigmas: dict | None = None) -> list[dict]:  # fmt: skip
    """One verdict per stream that lost more than 10 % of its rows or whose mean NIS is
    outside its band (module docstring), in the order of metrics.json ``streams``.

    Parameters
    ----------
    metrics : dict
        metrics.json of the run (its ``streams``; ``sigmas`` when ``sigmas`` is None).
    innovations : pandas.DataFrame or None
        innovations.csv of the run (t, stream, nis, dof, threshold, accepted).
    sigmas : dict or None
        ``stream_sigmas`` of the run; default metrics.json ``sigmas``.

    Returns
    -------
    list of dict
        Each with ``stream``, ``problem`` (``lost_rows``, ``nis_high``, ``nis_low``), the
        figures and ``text``, a one-line plain-words statement.
    """
    sigmas = sigmas if sigmas is not None else metrics.get("sigmas", {})
    out = []
    streams = metrics.get("streams", {})
    for stream, entry in streams.items():
        verdict = _lost(stream, entry)
        if verdict is not None:
            out.append(verdict)
    if innovations is not None and len(innovations):
        for stream, table in innovations.groupby("stream", sort=False):
            verdict = _nis(str(stream), table, sigmas.get(str(stream)))
            if verdict is not None:
                out.append(verdict)
    out += _filter_verdicts(metrics, sigmas)
    order = {name: i for i, name in enumerate(streams)}
    return sorted(out, key=lambda v: (order.get(v["stream"], len(order)), v["problem"]))


def _filter_verdicts(metrics: dict, sigmas: dict) -> list[dict]:
    """What the filter itself found wrong: the sigmas it raised online (metrics.json
    ``adaptation``, filter.loop.fuse), a smoothed track departing from the forward one
    (``consistency``), a vehicle model refused (``model_integrity``), a declared heading
    replaced (``initialization.heading_search``) and a run repeated from the noise scales
    its first pass learnt (``learned_scales``)."""
    out = []
    for stream, entry in metrics.get("adaptation", {}).items():
        if stream == "imu":
            factor = entry.get("noise_factor_median", 1.0)
            if factor >= NOISE_RAISED:
                out.append({
                    "stream": "imu", "problem": "noise_raised", "factor": factor,
                    "text": f"imu: the innovations say the IMU's noise is {factor:.2g}x what "
                    "mission.toml [imu] states (or its grade's figures); the filter raised its "
                    f"process noise online (largest {entry.get('noise_factor_max', factor):.2g}x)",
                })  # fmt: skip
            continue
        factor = entry.get("sigma_factor_median", 1.0)
        if factor < NOISE_RAISED:
            continue
        sigma = sigmas.get(stream)
        text = f"{stream}: innovations {factor:.2g}x the size its stated sigma allows"
        if sigma is not None and sigma.get("stated") is not None:
            text += f" (mission.toml {sigma['key']} is {sigma['stated']:.3g} {sigma['unit']})"
        text += (f"; the filter raised its sigma online to about {factor:.2g}x (largest "
                 f"{entry.get('sigma_factor_max', factor):.2g}x)")  # fmt: skip
        out.append({"stream": stream, "problem": "noise_raised", "factor": factor,
                    "text": text})  # fmt: skip
    learned = metrics.get("learned_scales")
    if learned is not None:
        factors = ", ".join(f"{k} {v:.2g}x" for k, v in learned["start_factors"].items()
                            if v >= learned["threshold"])  # fmt: skip
        out.append({
            "stream": "filter", "problem": "learned_scales", "factors": learned["start_factors"],
            "text": f"the stated figures are too small for these data ({factors}): the whole "
            "run was repeated starting from the noise its first pass learnt, so that its "
            "start is not overconfident",
        })  # fmt: skip
    streams = metrics.get("streams", {})
    for stream, count in metrics.get("events", {}).get("softened", {}).items():
        used = streams.get(stream, {}).get("used", 0)
        if used and count > SOFTENED_SAID * used:
            out.append({
                "stream": stream, "problem": "softened", "count": count,
                "text": f"{stream}: {count} of {used} used samples ({count / used:.0%}) lay "
                "beyond the gate and were used at a reduced weight: the filter's own sigma "
                "fell behind its error there (IMU errors larger than stated, or long gaps "
                "of the velocity aids)",
            })  # fmt: skip
    check = metrics.get("consistency", {}).get("forward_vs_smoothed")
    if check and check.get("outside_fraction", 0.0) > SMOOTHED_OUTSIDE:
        out.append({
            "stream": "smoother", "problem": "smoothed_inconsistent", **check,
            "text": f"smoother: the smoothed track departs from the forward one beyond their "
            f"sigmas at {check['outside_fraction']:.1%} of epochs (largest "
            f"{check['max_disagreement_m']:.3g} m at t = {check['at_t']:.1f} s): the data "
            "contradict each other there (a clock jump, fixes that jump back, a wrong "
            "model); do not trust the smoothed sigma there",
        })  # fmt: skip
    model = metrics.get("model_integrity")
    if model:
        out.append({"stream": "model_velocity", "problem": "model_inconsistent", **model,
                    "text": f"model_velocity: {model['message']}"})  # fmt: skip
    search = metrics.get("initialization", {}).get("heading_search")
    if search:
        declared, chosen = search["declared_yaw_deg"], search["chosen_yaw_deg"]
        kept = abs(wrap_degrees(chosen - declared)) < 1e-6
        if "disagreement_deg" in search:
            finding = (f"(sigma {search['declared_sigma_yaw_deg']:g} deg) disagrees by "
                       f"{abs(search['disagreement_deg']):.1f} deg with the heading the "
                       f"first minutes of data give ({search['disagreement_normalised']:.1f} "
                       "times what that sigma allows), which fits them better")  # fmt: skip
        else:
            finding = (
                f"left {search['declared_refused_fraction']:.0%} of a stream's first "
                "measurements refused"
            )
        outcome = (f"the filter kept it, with its sigma widened to "
                   f"{search['sigma_yaw_deg']:g} deg" if kept
                   else f"a search over headings started the filter from {chosen:.1f} deg "
                   "instead")  # fmt: skip
        out.append({
            "stream": "initialization",
            "problem": "heading_widened" if kept else "heading_replaced", **search,
            "text": f"initialization: the declared heading {declared:.1f} deg {finding}; "
            f"{outcome} (check mission.toml [initial] yaw and sigma_attitude, and [heading] "
            "declination)",
        })  # fmt: skip
    return out
