"""The command line never prints a traceback for what a user can cause, never reads text
as markup, checks its options before the run, and prints the run's verdicts (issue 24,
issue 23 item 7)."""

from __future__ import annotations

import json
import os
import tomllib

import pytest
import tomli_w
from robust_mission import FILTER, write_small_mission
from typer.testing import CliRunner

from navfusion.cli import app

runner = CliRunner()


@pytest.fixture(scope="module")
def mission_dir(tmp_path_factory):
    return write_small_mission(tmp_path_factory.mktemp("cli") / "m")


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def one_error_line(result, code=2) -> str:
    assert result.exit_code == code, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert lines and lines[-1].startswith("error: ") or "internal error" in lines[-1]
    assert "Traceback" not in result.output
    return lines[-1]


@pytest.mark.parametrize(
    ("args", "text"),
    [(["process", "--help"], "[Hz]"), (["import", "pd0", "--help"], "[deg]"),
     (["import", "pd0", "--help"], "[m/s]")],
)  # fmt: skip
def test_help_keeps_its_brackets(args, text):
    result = invoke(*args)
    assert result.exit_code == 0 and text in result.output


def test_a_path_with_brackets_is_printed_as_it_is(mission_dir, tmp_path):
    odd = tmp_path / "a[" / "x]"  # the path text holds "[/x]", rich's closing tag
    odd.parent.mkdir()
    odd.symlink_to(mission_dir, target_is_directory=True)
    result = invoke("validate", odd)
    assert result.exit_code == 0, result.output
    assert "[/x]" in result.output.replace("\n", "")
    result = invoke("validate", tmp_path / "[bold]missing[/x]")
    assert "[bold]missing[/x]" in one_error_line(result)


@pytest.mark.parametrize("rate", ["0", "nan", "-1", "inf"])
def test_a_bad_rate_is_refused_before_the_run(tmp_path, rate):
    line = one_error_line(invoke("process", tmp_path / "no-mission", "--out", tmp_path / "o",
                                 "--rate", rate))  # fmt: skip
    assert line.startswith("error: --rate")


def test_a_rate_too_low_for_the_mission_is_refused_before_the_run(mission_dir, tmp_path):
    line = one_error_line(invoke("process", mission_dir, "--out", tmp_path / "o", "--rate",
                                 "1e-9"))  # fmt: skip
    assert "fewer than two output epochs" in line and not (tmp_path / "o").exists()


def test_a_bad_format_is_refused_before_the_run(tmp_path):
    line = one_error_line(invoke("process", tmp_path / "m", "--out", tmp_path / "o",
                                 "--format", "xml"))  # fmt: skip
    assert line.startswith("error: --format") and "xml" in line
    line = one_error_line(invoke("export", tmp_path, "--format", "xml"))
    assert line.startswith("error: --format")


def test_an_out_that_is_a_file_is_refused_before_the_run(tmp_path):
    taken = tmp_path / "taken"
    taken.write_text("x")
    line = one_error_line(invoke("process", tmp_path / "not-loaded", "--out", taken))
    assert str(taken) in line and "not a folder" in line


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files without read permission")
def test_an_unreadable_stream_is_one_line(mission_dir, tmp_path):
    import shutil

    copy = shutil.copytree(mission_dir, tmp_path / "m")
    (copy / "usbl.csv").chmod(0)
    line = one_error_line(invoke("validate", copy))
    assert "usbl.csv" in line and "unreadable" in line


def test_near_miss_stream_files_are_named(mission_dir, tmp_path):
    import shutil

    for variant in ("USBL.csv", "usbl.csv.gz", "dangling", "directory"):
        copy = shutil.copytree(mission_dir, tmp_path / variant)
        usbl = copy / "usbl.csv"
        if variant == "dangling":
            usbl.unlink()
            usbl.symlink_to(tmp_path / "nowhere.csv")
        elif variant == "directory":
            usbl.unlink()
            usbl.mkdir()
        else:
            usbl.rename(copy / variant)
        line = one_error_line(invoke("validate", copy))
        named = "usbl.csv" if variant in ("dangling", "directory") else variant
        assert f"{copy / named}:" in line


def test_a_divergence_is_one_line_and_debug_shows_the_traceback(mission_dir, tmp_path,
                                                                 monkeypatch):  # fmt: skip
    import navfusion.pipeline
    from navfusion.filter.health import CovarianceError

    def diverge(*args, **kwargs):
        raise CovarianceError(12.5, "vel_e", "not positive definite", "usbl update")

    monkeypatch.setattr(navfusion.pipeline, "process", diverge)
    line = one_error_line(invoke("process", mission_dir, "--out", tmp_path / "o"))
    assert "diverged" in line and "12.5" in line and "usbl update" in line
    result = invoke("--debug", "process", mission_dir, "--out", tmp_path / "o")
    assert isinstance(result.exception, CovarianceError)


def test_an_internal_error_is_one_line_with_status_1(mission_dir, tmp_path, monkeypatch):
    import navfusion.pipeline

    def bug(*args, **kwargs):
        raise KeyError("oops")

    monkeypatch.setattr(navfusion.pipeline, "process", bug)
    line = one_error_line(invoke("process", mission_dir, "--out", tmp_path / "o"), code=1)
    assert "internal error KeyError" in line and "--debug" in line


def test_process_prints_recoveries_and_verdicts_and_strict_exits_3(mission_dir, tmp_path):
    import shutil

    copy = shutil.copytree(mission_dir, tmp_path / "m")
    rows = (copy / "usbl.csv").read_text().splitlines(keepends=True)
    (copy / "usbl.csv").write_text("".join(rows[:11] + rows[6:11] + rows[11:]))  # a block twice
    settings = tomllib.loads((copy / "mission.toml").read_text())
    settings["dvl"]["sigma"] = 0.0003  # the simulated DVL's is 0.0032 m/s
    (copy / "mission.toml").write_text(tomli_w.dumps(settings))
    result = invoke("process", copy, "--out", tmp_path / "o", "--filter", FILTER)
    assert result.exit_code == 0, result.output
    assert "usbl: 5 duplicate (refused before filtering)" in result.output
    assert "dvl: innovations" in result.output
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["streams"]["usbl"]["refused"]["duplicate"] == 5
    dvl = {v["problem"]: v for v in metrics["verdicts"] if v["stream"] == "dvl"}
    # gated, overconfident or its sigma raised online (how much of the excess the online
    # scales take up, the DVL's or the IMU's as the innovations' memory blames, decides
    # which): said either way, and the run repeated from the learnt scales, said too
    assert {"lost_rows", "nis_high", "noise_raised"} & set(dvl)
    raised = [v for v in metrics["verdicts"] if v["problem"] == "noise_raised"]
    assert {v["stream"] for v in raised} & {"dvl", "imu"}
    assert "the whole run was repeated" in result.output
    start = metrics["learned_scales"]["start_factors"]
    assert max(start["dvl"], start["imu"]) >= 1.5 and start["dvl"] > 1.0
    assert metrics["sigmas"]["dvl"] == {"used": 0.0003, "unit": "m/s", "stated": 0.0003,
                                        "key": "[dvl] sigma"}  # fmt: skip
    strict = invoke("process", copy, "--out", tmp_path / "o", "--filter", FILTER, "--strict")
    assert strict.exit_code == 3


def test_a_run_that_must_compile_says_so_and_one_that_loads_says_nothing(
    mission_dir, tmp_path, monkeypatch
):
    import navfusion.compiled_cache as compiled_cache

    note = "this run compiles it"
    invoke("process", mission_dir, "--out", tmp_path / "a", "--filter", FILTER)  # cached now
    loaded = invoke("process", mission_dir, "--out", tmp_path / "a", "--filter", FILTER)
    assert loaded.exit_code == 0 and note not in loaded.output
    monkeypatch.setattr(compiled_cache, "has_compiled_filter", lambda: False)
    cold = invoke("process", mission_dir, "--out", tmp_path / "b", "--filter", FILTER)
    assert cold.exit_code == 0 and note in cold.output


def test_a_clean_run_has_no_verdict_and_strict_passes(mission_dir, tmp_path):
    result = invoke("process", mission_dir, "--out", tmp_path / "o", "--filter", FILTER,
                    "--strict")  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "verdicts: none" in result.output


def test_a_stream_the_system_refuses_to_read_is_one_line(mission_dir, tmp_path, monkeypatch):
    """As root every file is readable, so the refusal is the system's, simulated."""
    import pathlib

    real_open = pathlib.Path.open

    def refuse(self, *args, **kwargs):
        if self.name == "usbl.csv":
            raise PermissionError(13, "Permission denied", str(self))
        return real_open(self, *args, **kwargs)

    monkeypatch.setattr(pathlib.Path, "open", refuse)
    line = one_error_line(invoke("validate", mission_dir))
    assert f"{mission_dir / 'usbl.csv'}: unreadable: Permission denied" in line


def test_a_rate_that_leaves_nan_figures_writes_valid_json(tmp_path):
    from robust_mission import small_mission

    from navfusion.pipeline import process

    out = process(small_mission(), filter=FILTER, rate_hz=1e-9).write(tmp_path / "o")
    text = (out / "metrics.json").read_text()
    json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in metrics.json"))
