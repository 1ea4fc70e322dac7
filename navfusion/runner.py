"""``navfusion run``: simulate a scenario, process it and write its drift report in one call.

The run folder RUN holds (docs/user-guide.md):

- ``RUN/mission/``: the simulated mission folder (docs/mission-format.md), with truth;
- ``RUN/FILTER/`` and ``RUN/FILTER-smoothed/``: one ``navfusion process`` output folder per
  filter the scenario names (its ``filters`` key), forward pass and RTS-smoothed;
- with ``runs > 1``: ``RUN/campaign.csv``, ``campaign.json`` and ``campaign-nees.csv``, a
  Monte Carlo campaign of seeds seed, seed + 1, ... (navfusion.montecarlo);
- ``RUN/report.html`` and its figures ``RUN/report-*.png`` (navfusion.report).
"""

from __future__ import annotations

import contextlib
import dataclasses
from pathlib import Path

from navfusion.filter.config import load_filter
from navfusion.io import save_mission
from navfusion.montecarlo import FILES as CAMPAIGN_FILES
from navfusion.montecarlo import run_campaign
from navfusion.pipeline import process
from navfusion.report import build_report
from navfusion.sim.scenario import ScenarioSpec, load_scenario, simulate

MISSION_FOLDER = "mission"
REPORT_FILE = "report.html"


def pass_folder(out: str | Path, filter_name: str, smoothed: bool) -> Path:
    """RUN/FILTER or RUN/FILTER-smoothed."""
    return Path(out) / f"{filter_name}{'-smoothed' if smoothed else ''}"


class _Steps:
    """One rich progress bar over the run's steps (and a second over campaign runs)."""

    def __init__(self, progress: bool, total: int):
        self.bar = None
        if progress:
            from rich.progress import Progress, TimeElapsedColumn

            self.bar = Progress(*Progress.get_default_columns(), TimeElapsedColumn())
            self.task = self.bar.add_task("run", total=total)

    def __enter__(self):
        if self.bar is not None:
            self.bar.start()
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.stop()

    def start(self, what: str) -> None:
        if self.bar is not None:
            self.bar.update(self.task, description=what)

    def done(self, line: str | None = None) -> None:
        if self.bar is not None:
            self.bar.advance(self.task)
            if line:
                self.bar.console.print(line, markup=False, highlight=False, soft_wrap=True)

    def runs(self, total: int):
        """A callback advancing a bar over the campaign's runs, or None without progress."""
        if self.bar is None:
            return None
        task = self.bar.add_task("campaign runs", total=total)
        return lambda: self.bar.advance(task)


def _accuracy_line(label: str, solution) -> str:
    whole = solution.metrics.get("accuracy", {}).get("whole_run")
    if not whole:
        return f"  {label}: no truth to score"
    return (
        f"  {label}: final {whole['final_pct_dt']:.3f} %DT, peak {whole['peak_pct_dt']:.3f} %DT "
        f"over {whole['distance_m']:.0f} m ({solution.metrics['run_time_s']:.1f} s)"
    )


def run_scenario(
    scenario: str | Path | ScenarioSpec,
    out: str | Path,
    seed: int | None = None,
    smooth: bool = True,
    filters: list[str | Path] | None = None,
    runs: int = 1,
    scheduler=None,
    workers: int | None = None,
    progress: bool = False,
) -> Path:
    """Simulate ``scenario``, process it with each filter and write the report; returns
    the path of RUN/report.html.

    ``seed`` defaults to the scenario's, ``filters`` to its ``filters`` key. ``runs > 1``
    adds a Monte Carlo campaign of that many seeds from ``seed`` (forward and, with
    ``smooth``, smoothed passes) to the report, on a local pool of ``workers`` processes or
    on the dask.distributed cluster at ``scheduler`` (navfusion.montecarlo.run_campaign).
    """
    spec = scenario if isinstance(scenario, ScenarioSpec) else load_scenario(scenario)[0]
    seed = spec.seed if seed is None else seed
    # Parse the filters before simulating, so a misspelt name fails at once.
    configs = [load_filter(f) for f in (filters or spec.filters)]
    passes = [(c, s) for c in configs for s in ((False, True) if smooth else (False,))]
    out = Path(out)
    folders = []
    with _Steps(progress, total=2 + len(passes) + (runs > 1)) as steps:
        steps.start(f"simulating {spec.name} (seed {seed})")
        mission = simulate(spec, seed=seed)
        mission_dir = save_mission(mission, out / MISSION_FOLDER)
        # metrics.json then names the saved mission, as with `navfusion process`
        mission = dataclasses.replace(mission, path=mission_dir)
        steps.done(f"{spec.name} seed {seed} -> {mission_dir}")
        for config, smoothed in passes:
            label = f"{config.name}{' smoothed' if smoothed else ''}"
            steps.start(f"processing {label}")
            solution = process(mission, filter=config, smooth=smoothed)
            folders.append(solution.write(pass_folder(out, config.name, smoothed)))
            steps.done(_accuracy_line(label, solution))
        if runs > 1:
            steps.start(f"campaign of {runs} runs")
            result = run_campaign(
                spec, runs, seed, configs, scheduler, smooth, workers,
                on_run_done=steps.runs(runs),
            )  # fmt: skip
            result.write(out)
            steps.done(f"campaign: {runs} runs in {result.wall_time_s:.1f} s on {result.executor}")
        else:
            # a campaign left by an earlier run of this folder describes other runs
            for name in CAMPAIGN_FILES:
                with contextlib.suppress(FileNotFoundError):
                    (out / name).unlink()
        steps.start("writing the report")
        report = build_report(folders, out_html=out / REPORT_FILE, mission=mission_dir)
        steps.done()
    return report
