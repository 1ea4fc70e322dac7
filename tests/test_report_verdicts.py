"""The drift report shows the run's verdicts and run ids, and refuses a folder that mixes
runs (issue 24)."""

from __future__ import annotations

import html
import json

import pytest
from robust_mission import FILTER, small_mission, write_small_mission

from navfusion.errors import MissionError
from navfusion.pipeline import process
from navfusion.report import build_report


@pytest.fixture(scope="module")
def processed(tmp_path_factory):
    """The small mission with a tenfold too small DVL sigma, processed and written."""
    root = tmp_path_factory.mktemp("report-verdicts")
    mission = small_mission()
    dvl = mission.settings.dvl.model_copy(update={"sigma": 0.0003})
    mission = type(mission)(mission.settings.model_copy(update={"dvl": dvl}), mission.streams,
                            write_small_mission(root / "mission"))  # fmt: skip
    solution = process(mission, filter=FILTER)
    return solution.write(root / "out"), solution


def test_the_report_prints_the_verdicts_process_printed(processed):
    out, solution = processed
    texts = [v["text"] for v in solution.metrics["verdicts"]]
    assert any(t.startswith("dvl: innovations") for t in texts)
    page = build_report(out).read_text()
    assert "<h2>Verdicts</h2>" in page or "Verdicts" in page
    for text in texts:  # the line up to its figures, as HTML writes it
        assert html.escape(text.split(" (")[0]) in page
    assert solution.metrics["run_id"] in page


def test_verdicts_are_recomputed_for_a_run_written_without_them(processed, tmp_path):
    import shutil

    out, solution = processed
    old = shutil.copytree(out, tmp_path / "old")
    metrics = json.loads((old / "metrics.json").read_text())
    for key in ("verdicts", "run_id"):
        metrics.pop(key)
    (old / "metrics.json").write_text(json.dumps(metrics))
    (old / "manifest.json").unlink()  # as written before run ids
    page = build_report(old, out_html=tmp_path / "r.html").read_text()
    assert "dvl: innovations" in page and "no run id" in page
    assert "the whole run was repeated" in page  # the learned_scales verdict, recomputed


def test_a_stale_output_of_another_run_is_refused(processed, tmp_path):
    import shutil

    out, _ = processed
    mixed = shutil.copytree(out, tmp_path / "mixed")
    (mixed / "currents.csv").write_text("t,method,current_n,current_e,current_d\n0,filter,0,0,0\n")
    with pytest.raises(MissionError, match="not in manifest.json"):
        build_report(mixed)
