"""The drift report in a real browser: headless Chromium loads it without console errors and
the figures render (the screenshot holds the plot colours, not a blank page)."""

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from test_report import write_mission, write_run

from navfusion.report import build_report

CHROMIUM = Path("/usr/bin/chromium")
pytestmark = pytest.mark.skipif(
    not CHROMIUM.exists(),
    reason="headless Chromium not installed (/usr/bin/chromium, Debian package 'chromium')",
)
FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run",
    "--enable-logging=stderr", "--v=0",
)  # fmt: skip
RUN_COLOURS = {"C0": (31, 119, 180), "C1": (255, 127, 14)}  # matplotlib's first two


def chromium(page: Path, profile: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(CHROMIUM), *FLAGS, f"--user-data-dir={profile}", *args, page.resolve().as_uri()],
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip


def console_messages(stderr: str) -> list[str]:
    """Lines Chromium logs for the page's console (errors, uncaught exceptions, warnings)."""
    return [line for line in stderr.splitlines() if ":CONSOLE" in line]


def screenshot(page: Path, tmp_path: Path) -> tuple[np.ndarray, list[str]]:
    shot = tmp_path / f"{page.stem}-screenshot.png"
    done = chromium(page, tmp_path / "profile", f"--screenshot={shot}", "--window-size=1280,2000")
    print(f"screenshot: {shot}")
    return np.asarray(Image.open(shot).convert("RGB"), dtype=float), console_messages(done.stderr)


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("browser") / "run"
    write_mission(root / "mission")
    write_run(root / "ins-dvl", innovations=True)
    write_run(root / "ins-dvl-smoothed", drift_rate=0.0015, smoothed=True)
    return build_report(root)


def test_console_scan_sees_a_page_error(tmp_path):
    bad = tmp_path / "bad.html"
    bad.write_text('<!DOCTYPE html><html><body><script>console.error("boom")</script></body>')
    _, messages = screenshot(bad, tmp_path)
    assert any('"boom"' in m for m in messages)


def test_report_loads_without_console_errors_and_figures_render(report, tmp_path):
    pixels, messages = screenshot(report, tmp_path)
    assert messages == []
    assert pixels.shape == (2000, 1280, 3)
    assert pixels.std() > 20.0  # not blank
    for name, rgb in RUN_COLOURS.items():
        near = np.abs(pixels - rgb).max(axis=2) < 30
        assert near.sum() > 500, f"the plotted {name} curves are not on the page"


def test_dom_holds_every_figure_inline(report, tmp_path):
    dom = chromium(report, tmp_path / "profile", "--dump-dom").stdout
    sources = re.findall(r'<img[^>]+src="([^"]*)"', dom)
    assert len(sources) == len(list(report.parent.glob("report-*.png"))) == 5
    assert all(s.startswith("data:image/png;base64,") for s in sources)
    assert len(re.findall(r"<h2>", dom)) == 9  # with the Verdicts section
