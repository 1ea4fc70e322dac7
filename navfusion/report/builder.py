"""``build_report``: processed runs in, one self-contained drift report (HTML + PNGs) out."""

from __future__ import annotations

import os
import re
import time
from datetime import UTC, datetime
from pathlib import Path

import pandas as pd

from navfusion import __version__
from navfusion.io.output import write_file_atomic
from navfusion.report import analysis, figures, html
from navfusion.report import campaign as monte_carlo
from navfusion.report.runs import Run, find_mission, load_reference_mission, load_runs

REPORT_NAME = "report.html"


def default_output(paths: list[Path]) -> Path:
    """report.html in the one folder given, or in the folders' common parent."""
    if len(paths) == 1:
        return paths[0] / REPORT_NAME
    return Path(os.path.commonpath([p.resolve() for p in paths])) / REPORT_NAME


def _slug(label: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", label.lower()).strip("-")


class _Figures:
    """Renders figures once: PNG files beside the page and the same bytes embedded in it."""

    def __init__(self, out_html: Path):
        self.out_html = out_html

    def add(self, name: str, fig, caption: str) -> str:
        data = figures.png(fig)
        self.out_html.with_name(f"{self.out_html.stem}-{name}.png").write_bytes(data)
        return html.figure(data, alt=name, caption=caption)


def _summary(runs: list[Run], ref: analysis.Reference) -> html.Section:
    published = pd.DataFrame(
        [{"family": p.family, "published": p.text, "source": p.source}
         for p in analysis.PUBLISHED.values()]
    )  # fmt: skip
    if ref.has_truth:
        intro = html.paragraph(
            "Whole run against truth. Final: error at the end over the distance travelled; "
            "peak: the largest error over the same distance."
        )
        body = intro + html.table(analysis.summary_table(runs, ref))
    else:
        body = html.paragraph(
            "No truth in the mission: %DT cannot be scored. The error section compares the "
            "solution with the position fixes instead.",
            note=True,
        )
    return html.Section("Summary: drift per filter", body + html.table(published))


def run_verdicts(run: Run) -> list[dict]:
    """The run's verdicts: metrics.json ``verdicts``, else recomputed from its metrics
    and innovations (navfusion.verdicts)."""
    from navfusion.verdicts import verdicts

    if "verdicts" in run.metrics:
        return list(run.metrics["verdicts"])
    return verdicts(run.metrics, run.innovations)


def _verdicts(runs: list[Run]) -> html.Section:
    lines = [(run.label, v["text"]) for run in runs for v in run_verdicts(run)]
    if not lines:
        body = html.paragraph(
            "No stream lost more than 10 % of its rows and every mean NIS is inside its band."
        )
    else:
        body = html.paragraph(
            "Streams that lost more than 10 % of their rows, or whose mean NIS is outside "
            "its band (the same lines navfusion process prints):",
            note=True,
        ) + "".join(html.paragraph(f"{label}: {text}") for label, text in lines)
    ids = ", ".join(f"{run.label}: {run.metrics.get('run_id') or 'no run id'}" for run in runs)
    return html.Section("Verdicts", body + html.paragraph(f"Runs: {ids}."))


def _errors(runs, curves, ref, figs: _Figures) -> list[html.Section]:
    if all(c is None for c in curves):
        note = html.paragraph("No truth and no position fixes: the error is not known.", True)
        return [html.Section("Horizontal error", note)]
    what = "against truth" if ref.has_truth else "as residuals to the USBL/GNSS fixes"
    sections = [
        html.Section(
            "Horizontal error and 3σ bound",
            figs.add(
                "horizontal-error",
                figures.horizontal_error(runs, curves, ref),
                f"Horizontal position error {what}; dashed: 3·sqrt(σN² + σE²) of the filter; "
                "shaded: dropout windows from mission.toml [scenario].",
            ),
        )
    ]
    if ref.has_truth:
        body = figs.add(
            "percent-dt",
            figures.percent_dt(runs, curves, ref),
            "Horizontal error over the distance travelled since the start (shown from "
            f"{analysis.MIN_DISTANCE_M:g} m), beside the published figures.",
        )
        windows = analysis.windows_table(runs, ref)
        if not windows.empty:
            body += html.paragraph(
                "Drift accumulated inside each window (error at its start removed):"
            )
            body += html.table(windows)
        sections.append(html.Section("Drift in %DT", body))
    return sections


def _currents(runs, ref, figs: _Figures) -> html.Section:
    estimates = [
        (f"{run.label}: {method}", i, table)
        for i, run in enumerate(runs)
        for method, table in analysis.current_estimates(run).items()
    ]
    if not estimates:
        return html.Section("Water current", html.paragraph("No current estimated.", note=True))
    body = figs.add(
        "currents",
        figures.currents(estimates, ref),
        f"Current per run and method; reference: {ref.current_label or 'none'}.",
    )
    if ref.current is not None:
        body += html.paragraph(
            f"Error against {ref.current_label}; SE = 3/sqrt(n)·RMS (WVAM eq. 2):"
        )
        body += html.table(analysis.current_table(runs, ref))
    return html.Section("Water current", body)


def _innovations(runs, ref, figs: _Figures) -> html.Section:
    parts = []
    for run in runs:
        if run.innovations is None or run.innovations.empty:
            parts.append(html.paragraph(f"{run.label}: not recorded.", note=True))
            continue
        gates = analysis.gate_probabilities(run)
        parts.append(
            figs.add(
                f"nis-{_slug(run.label)}",
                figures.nis(run, gates, ref),
                f"{run.label}: NIS per stream; dashed: the chi-square gate of the filter.",
            )
        )
        parts.append(
            html.paragraph("Mean NIS should be near dof, the fraction above the gate near 1 − P:")
        )
        parts.append(html.table(analysis.nis_table(run)))
    return html.Section("Innovations and NIS against the gate", "\n".join(parts))


def build_report(
    run_dirs: list[Path] | Path,
    out_html: Path | None = None,
    mission: Path | None = None,
    campaign: Path | None = None,
) -> Path:
    """Write the drift report of one or more processed runs and return the HTML's path.

    ``run_dirs``: OUT folders of ``navfusion process`` or folders of them; ``mission``:
    the mission folder (default: metrics.json's ``mission``, else found next to the runs);
    ``campaign``: the folder of a Monte Carlo campaign's campaign.json (default: a given
    folder or a run folder's parent holding one). The figures are also written as
    OUT_HTML_STEM-NAME.png beside the page.
    """
    started = time.perf_counter()
    paths = [Path(run_dirs)] if isinstance(run_dirs, str | Path) else [Path(p) for p in run_dirs]
    runs = load_runs(paths)
    mission_path = find_mission(paths, runs, mission)
    ref = analysis.build_reference(
        load_reference_mission(mission_path) if mission_path else None, runs
    )
    out_html = Path(out_html) if out_html is not None else default_output(paths)
    out_html.parent.mkdir(parents=True, exist_ok=True)
    figs = _Figures(out_html)
    curves = [analysis.error_curve(run, ref) for run in runs]

    track_caption = "Tracks in metres from the datum" + (
        ", truth in black" if ref.has_truth else ", position fixes in grey"
    )
    campaign = campaign if campaign is not None else monte_carlo.find_campaign(paths)
    sections = [
        _summary(runs, ref),
        _verdicts(runs),
        *([monte_carlo.section(Path(campaign), figs)] if campaign is not None else []),
        html.Section("Track", figs.add("track", figures.track(runs, ref), track_caption)),
        *_errors(runs, curves, ref, figs),
        _currents(runs, ref, figs),
        _innovations(runs, ref, figs),
        html.Section(
            "Refused measurements by stream and reason",
            html.paragraph("From metrics.json: rows = used + refused + outside_span.")
            + html.table(analysis.refused_table(runs)),
        ),
        html.Section(
            "Settings",
            html.table(analysis.mission_settings(ref, mission_path))
            + html.table(analysis.run_settings(runs)),
        ),
    ]
    scenario = ((ref.mission.settings.scenario or {}) if ref.mission else {}).get("name")
    name = scenario or (mission_path.name if mission_path else paths[0].name)
    title = f"navfusion drift report: {name}"
    meta = (
        f"navfusion {__version__} · {len(runs)} run(s) · generated "
        f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC in {time.perf_counter() - started:.2f} s"
    )
    page = html.page(title, meta, sections)
    return write_file_atomic(out_html, lambda tmp: tmp.write_text(page, encoding="utf-8"))
