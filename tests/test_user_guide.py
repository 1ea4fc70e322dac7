"""Every command of docs/user-guide.md, run in order in one scratch folder.

The ```bash blocks run in bash (``navfusion`` is the checkout's CLI), the ```python blocks
as scripts. Where the guide's example is long, SHORTER gives the test's smaller figure;
the install and the 30 min bundled scenario are marked slow.
"""

import json
import os
import re
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
GUIDE = (ROOT / "docs" / "user-guide.md").read_text()
BLOCKS = [(m[1], m[2]) for m in re.finditer(r"^```(bash|python)\n(.*?)^```", GUIDE, re.M | re.S)]
TIMEOUT_S = 300
# The install builds the wheel, which compiles every catalogue filter for its cache.
INSTALL_TIMEOUT_S = 900

# The guide's figure -> the test's (each must appear in the guide as written).
SHORTER = {"--runs 20": "--runs 2", "runs=20": "runs=2", "--nworkers 2": "--nworkers 1"}
SLOW = ("pip install .", "navfusion run usbl-survey")

# A block (found by a text it holds) -> files it must leave in the scratch folder.
MAKES = {
    "cat > my-survey.toml": ["my-survey.toml", "runs/my-survey/report.html",
                             "runs/my-survey/mission/truth.csv",
                             "runs/my-survey/ins-dvl/metrics.json",
                             "runs/my-survey/ins-dvl-smoothed/metrics.json",
                             "runs/my-survey/ins-depth-smoothed/solution.csv"],
    "--seed 7": ["runs/my-survey-seed-7/ins-dvl/metrics.json",
                 "runs/my-survey-seed-7/report.html"],
    "my-survey-tactical.toml <<": ["runs/my-survey-tactical/ins-dvl-smoothed/metrics.json",
                                   "runs/my-survey-tactical/report.html"],
    "rm my-log/truth.csv": ["my-log/mission.toml", "my-log/imu.csv", "my-log/usbl.csv"],
    "navfusion process my-log": ["my-log-out/solution.csv", "my-log-out/report.html",
                                 "my-log-out/track.geojson"],
    "--out runs/my-campaign": ["runs/my-campaign/campaign.csv",
                               "runs/my-campaign/campaign.json",
                               "runs/my-campaign/report-campaign-nees.png"],
    "dask scheduler": ["runs/my-cluster-campaign/campaign.json"],
    "usbl-survey --out runs/usbl-survey": ["runs/usbl-survey/report.html",
                                           "runs/usbl-survey/ins-usbl-smoothed/metrics.json"],
}  # fmt: skip


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _test_version(text: str) -> str:
    for guide, short in SHORTER.items():
        text = text.replace(guide, short)
    if "pip install ." in text:
        text = text.replace("pip install .", f"pip install {ROOT}")
    return text.replace("8786", str(_free_port()))


def _cases():
    cases = []
    for i, (language, text) in enumerate(BLOCKS):
        marks = [pytest.mark.slow] if any(s in text for s in SLOW) else []
        first = re.sub(r"[^a-z0-9]+", "-", text.splitlines()[0].lower()).strip("-")[:40]
        cases.append(pytest.param(i, language, text, marks=marks, id=f"{i}-{first}"))
    return cases


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("guide")


def _environment() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env["PATH"]])
    env["COLUMNS"] = "120"
    return env


def _run(command: list[str], cwd: Path, timeout_s: float = TIMEOUT_S,
         env: dict | None = None) -> subprocess.CompletedProcess:  # fmt: skip
    """Run in a session of its own, so that a hang is ended with everything it started."""
    proc = subprocess.Popen(command, cwd=cwd, env=env or _environment(), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True)  # fmt: skip
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        pytest.fail(f"timed out after {timeout_s} s:\n{out}")
    return subprocess.CompletedProcess(command, proc.returncode, out)


def _check_installed_cache(scratch: Path) -> None:
    """The installed copy (not the checkout: no PYTHONPATH) finds the compiled forward loop
    in its own cache, which the wheel build put there (hatch_build.py)."""
    env = {k: v for k, v in _environment().items() if k != "PYTHONPATH"}
    probe = ("import navfusion, navfusion.compiled_cache as c; "
             "print(navfusion.__file__, c.has_compiled_filter())")  # fmt: skip
    result = _run([str(scratch / ".venv" / "bin" / "python"), "-c", probe], scratch, env=env)
    assert result.returncode == 0, result.stdout
    where, compiled = result.stdout.split()[-2:]
    assert "site-packages" in where and compiled == "True", result.stdout


def test_the_guide_has_its_sections_and_every_shortening_applies():
    for title in ("## Install", "## Process your own log", "## Run and vary a scenario",
                  "## Read a drift report", "## Run a campaign", "on a cluster"):  # fmt: skip
        assert title in GUIDE
    blocks = "\n".join(text for _, text in BLOCKS)
    for guide in [*SHORTER, *SLOW]:
        assert guide in blocks, guide
    for key in MAKES:
        assert sum(key in text for _, text in BLOCKS) == 1, key


@pytest.mark.parametrize(("index", "language", "text"), _cases())
def test_guide_block_runs(index, language, text, scratch):
    code = _test_version(text)
    installs = "pip install" in code
    if language == "bash":
        shim = f'navfusion() {{ "{sys.executable}" -m navfusion.cli "$@"; }}\n'
        if installs:
            shim = ""  # the installed console script itself
        # background servers (dask) end with the block, even when a command fails
        prelude = "set -euo pipefail\ntrap 'kill $(jobs -p) 2>/dev/null || true' EXIT\n"
        timeout_s = INSTALL_TIMEOUT_S if installs else TIMEOUT_S
        result = _run(["bash", "-c", prelude + shim + code], scratch, timeout_s)
    else:
        script = scratch / f"guide_block_{index}.py"
        script.write_text(code)
        result = _run([sys.executable, str(script)], scratch)
    assert result.returncode == 0, f"block {index} failed:\n{code}\n---\n{result.stdout}"
    if installs and language == "bash":
        _check_installed_cache(scratch)
    for key, files in MAKES.items():
        if key in text:
            for name in files:
                assert (scratch / name).is_file(), f"block {index} did not make {name}"
    if "rm my-log/truth.csv" in text:
        assert not (scratch / "my-log" / "truth.csv").exists()
        assert "stream" in result.stdout and "imu" in result.stdout
    if "--out runs/my-campaign" in text:
        table = pd.read_csv(scratch / "runs/my-campaign/campaign.csv")
        assert list(table["seed"]) == [21, 21, 22, 22] and set(table["filter"]) == {"ins-dvl"}
    if "dask scheduler" in text:
        summary = json.loads((scratch / "runs/my-cluster-campaign/campaign.json").read_text())
        assert summary["executor"].startswith("dask.distributed") and summary["runs"] == 2
    if language == "python":
        assert "final_pct_dt" in result.stdout and "mean" in result.stdout
