"""What happened to a mission's rows before the filter saw them, and how metrics.json says so.

The loader drops exact duplicate rows (``duplicate``) and a cut last CSV row
(``truncated``); the plausibility checks (navfusion.io.plausibility) set impossible samples
to NaN, so the filter bridges or skips them like a missing value, and remember which rows
(``out_of_range``). ``apply_to_streams`` moves those counts into the filter's per-stream
accounting so that ``rows = used + sum(refused) + outside_span`` still holds over the rows
of the file.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

# reasons under which the filter counts a row it found NaN, in the order they are taken
# back when the row was NaN because the plausibility checks refused it
_BRIDGED_AS = ("missing_value", "no_lock", "not_fused", "imu_gap")


@dataclass
class Intake:
    """Per stream: rows dropped by the loader, rows refused as out of range, warnings.

    ``dropped`` maps stream -> reason -> rows no longer in the table (``duplicate``,
    ``truncated``); ``out_of_range`` maps stream -> bool mask over the table's rows that
    were set to NaN; ``empty`` lists optional streams without a row (a 0-byte file, a
    header alone, an empty table) treated as absent;
    ``warnings`` are one-line notes for the console and metrics.json; ``files`` maps
    stream -> the file it was read from (for messages).
    """

    dropped: dict[str, Counter] = field(default_factory=dict)
    out_of_range: dict[str, np.ndarray] = field(default_factory=dict)
    empty: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    files: dict[str, object] = field(default_factory=dict)
    plausible: bool = False  # the plausibility checks have run
    # the tables (and settings) the checks passed, by identity: a Mission whose tables were
    # replaced since (dataclasses.replace) is checked again
    loaded: dict[str, object] = field(default_factory=dict, repr=False, compare=False)
    verified: dict[str, object] = field(default_factory=dict, repr=False, compare=False)
    settings: object = field(default=None, repr=False, compare=False)

    def copy(self) -> Intake:
        """An independent copy (the tables it refers to are shared, not copied)."""
        return Intake(
            dropped={k: Counter(v) for k, v in self.dropped.items()},
            out_of_range=dict(self.out_of_range), empty=list(self.empty),
            warnings=list(self.warnings), files=dict(self.files), plausible=self.plausible,
            loaded=dict(self.loaded), verified=dict(self.verified), settings=self.settings,
        )  # fmt: skip

    def passed(self, mission) -> bool:
        """Whether ``mission`` holds exactly the tables and settings the checks passed."""
        streams = mission.streams
        return (
            self.plausible
            and self.settings is mission.settings
            and isinstance(streams, dict)
            and streams.keys() == self.verified.keys()
            and all(streams[n] is f for n, f in self.verified.items())
        )

    def drop(self, stream: str, reason: str, count: int) -> None:
        """Count ``count`` rows of ``stream`` dropped for ``reason``."""
        if count:
            self.dropped.setdefault(stream, Counter())[reason] += int(count)

    def refuse(self, stream: str, mask: np.ndarray) -> None:
        """Mark the rows of ``mask`` as refused out_of_range (merged with earlier marks)."""
        mask = np.asarray(mask, bool)
        if stream in self.out_of_range:
            mask = mask | self.out_of_range[stream]
        if mask.any():
            self.out_of_range[stream] = mask

    def counts(self) -> dict[str, dict[str, int]]:
        """stream -> reason -> rows, for every reason the intake itself decided."""
        out: dict[str, dict[str, int]] = {}
        for stream, reasons in self.dropped.items():
            out.setdefault(stream, {}).update(reasons)
        for stream, mask in self.out_of_range.items():
            out.setdefault(stream, {})["out_of_range"] = int(mask.sum())
        return out

    def lines(self) -> list[str]:
        """Console lines: what was dropped or refused, and the warnings."""
        lines = []
        for stream, reasons in self.counts().items():
            what = ", ".join(f"{n} {reason}" for reason, n in sorted(reasons.items()))
            lines.append(f"{stream}: {what} (refused before filtering)")
        lines.extend(f"warning: {name}: no rows, treated as absent" for name in self.empty)
        return lines + list(self.warnings)


def apply_to_streams(streams: dict, intake: Intake | None, t_start: float | None = None,
                     stream_t: dict | None = None) -> dict:  # fmt: skip
    """metrics.json ``streams`` with the intake's refusals folded in (a new dict).

    Rows the loader dropped are added to ``rows`` and to ``refused`` under their reason.
    Rows set to NaN as out of range were counted by the filter as missing (or not fused,
    or in an IMU gap, or, for a stream read whole, used): that many are moved to
    ``out_of_range``. IMU rows before ``t_start`` (the filter's first epoch) are left
    where the filter put them (``outside_span``); ``stream_t`` maps stream to its t.
    Empty streams get an entry with zero rows.

    Parameters
    ----------
    streams : dict
        metrics.json ``streams`` as the filter counted them.
    intake : Intake or None
        What the loader and the plausibility checks did.
    t_start : float or None
        The filter's first epoch (metrics.json ``initialization.t``).
    stream_t : dict or None
        stream -> its t (only the IMU's is read).

    Returns
    -------
    dict
        The new ``streams``; ``rows = used + sum(refused) + outside_span`` holds for each.
    """
    out = {name: {**entry, "refused": dict(entry.get("refused", {}))}
           for name, entry in streams.items()}  # fmt: skip
    if intake is None:
        return out
    for name in intake.empty:
        out.setdefault(name, {"rows": 0, "used": 0, "refused": {}, "outside_span": 0})
    for name, mask in intake.out_of_range.items():
        entry = out.get(name)
        if entry is None:
            continue
        n = int(mask.sum())
        if name == "imu" and t_start is not None and stream_t and name in stream_t:
            n = int((mask & (np.asarray(stream_t[name]) >= t_start)).sum())
        refused = entry["refused"]
        for reason in _BRIDGED_AS:
            take = min(n, refused.get(reason, 0))
            if take:
                refused[reason] -= take
                refused["out_of_range"] = refused.get("out_of_range", 0) + take
                if not refused[reason]:
                    del refused[reason]
                n -= take
        if n:  # a stream read whole (a vehicle-model source) counted them used
            take = min(n, entry["used"])
            entry["used"] -= take
            refused["out_of_range"] = refused.get("out_of_range", 0) + take
    for name, reasons in intake.dropped.items():
        entry = out.get(name)
        if entry is None:
            continue
        entry["rows"] += sum(reasons.values())
        for reason, n in reasons.items():
            entry["refused"][reason] = entry["refused"].get(reason, 0) + n
    for entry in out.values():
        entry["refused"] = dict(sorted(entry["refused"].items()))
    return out
